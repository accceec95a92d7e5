"""Discrete LQR about an equilibrium, with the paper's cost weights and control period."""

from __future__ import annotations

from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.rollout import RolloutFactory
import casadi as ca
import numpy as np
import scipy.linalg


def linearize(
    factory: RolloutFactory, x_eq: np.ndarray, force_world: np.ndarray, point: PushPoint,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Return A, B of the control-period map x' = f(x, τ) at (x_eq, τ = 0).

    Under a constant push.
    """
    period = factory.open_loop_period(point.joint_id)
    x, tau = ca.MX.sym('x', factory.model.nx), ca.MX.sym('tau', factory.model.nq)
    nxt = period(x, tau, force_world, point.local_point)
    jac = ca.Function('period_jacobians', [x, tau], [ca.jacobian(nxt, x), ca.jacobian(nxt, tau)])
    a, b = jac(x_eq, np.zeros(factory.model.nq))
    return np.array(a), np.array(b)


def lqr_gains(
    factory: RolloutFactory, x_eq: np.ndarray, force_world: np.ndarray, point: PushPoint,
) -> np.ndarray:
    """K of τ = −K(x − x_eq) minimising Σ T(ΔxᵀQΔx + τᵀRτ) for the linearised system."""
    a, b = linearize(factory, x_eq, force_world, point)
    st = factory.settings
    q = st.control_period * np.diag(st.state_weight)
    r = st.control_period * np.diag(st.torque_weight)
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def closed_loop_spectral_radius(factory: RolloutFactory, gains: np.ndarray, x_eq: np.ndarray,
                                force_world: np.ndarray, point: PushPoint,
                                ) -> float:
    """Largest |eigenvalue| of A − BK; below 1 means the linearised loop is stable."""
    a, b = linearize(factory, x_eq, force_world, point)
    return float(np.max(np.abs(np.linalg.eigvals(a - b @ gains))))
