"""
Discrete LQR on the constraint manifold of a robot standing on its feet.

With both feet on the ground the lateral chain is closed: 7 joints, but only 4 degrees of
freedom.  The controller's state x (joint positions and velocities, nx = 2·nu) is therefore
redundant, and an LQR in ℝⁿˣ would ask for motions the chain cannot make.  We parametrise
the motions the contacts allow by an orthonormal basis N (nv × r) of the null space of the
contact Jacobian at the equilibrium, δq = N δz, δv = N δż, linearise the control-period map
of :class:`ContactDynamics` in z = (δz, δż) by central differences, and solve the DARE there
with the cost Σ T(ΔxᵀQΔx + ΔuᵀRΔu) pulled back through the joint-state map C = blkdiag(S N, S N)
(S picks the controlled joints).  The gains in joint coordinates are K = K_z C⁺, nu × nx, as
the controller applies them: u = u_d − K(x − x_d).  For the bolted sagittal foot N spans the
two joints and this is the ordinary LQR.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from balance_ros.core.dynamics.contact import ContactDynamics, ContactState
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.statics import Equilibrium
import numpy as np
import pinocchio as pin
import scipy.linalg

DIFFERENCE_STEP = 1e-6
"""Central-difference step in the reduced coordinates (rad, m, rad/s, m/s) and efforts (N, N·m)."""
NULL_SPACE_TOLERANCE = 1e-9
"""Singular values of the contact Jacobian below this (relative to the largest) span its null
space."""


@dataclass(frozen=True)
class Linearization:
    """
    The control-period map linearised on the constraint manifold: z⁺ = A z + B Δu.

    ``basis`` N (nv × r), ``joint_map`` C (nx × 2r) from z to the controller state's deviation.
    """

    a: np.ndarray
    b: np.ndarray
    basis: np.ndarray
    joint_map: np.ndarray


def motion_basis(dynamics: ContactDynamics, state: ContactState) -> np.ndarray:
    """Orthonormal basis (nv × r) of the velocities the feet of the state's phase allow."""
    jacobian = dynamics.contact_jacobian(state.q, state.phase)
    if jacobian.shape[0] == 0:
        return np.eye(dynamics.robot.nv)
    _, singular, vt = np.linalg.svd(jacobian)
    rank = int(np.sum(singular > NULL_SPACE_TOLERANCE * singular[0]))
    return vt[rank:].T


def advance(dynamics: ContactDynamics, state: ContactState, efforts: np.ndarray,
            force_world: np.ndarray, point: PushPoint | None, dt: float,
            steps: int) -> ContactState:
    """
    Return the state after ``steps`` physics steps of ``dt``.

    Under held efforts and a constant push.
    """
    for _ in range(steps):
        state = dynamics.step(state, efforts, force_world, point, dt).state
    return state


def linearize(dynamics: ContactDynamics, equilibrium: Equilibrium, force_world: np.ndarray,
              point: PushPoint | None, physics_dt: float, substeps: int) -> Linearization:
    """Return A, B of the control-period map at an equilibrium under its constant push."""
    robot, model = dynamics.robot, dynamics.robot.pin_model
    rest = equilibrium.state
    basis = motion_basis(dynamics, rest)
    r = basis.shape[1]
    nominal = advance(dynamics, rest, equilibrium.efforts, force_world, point, physics_dt,
                      substeps)

    def reduced_next(dz: np.ndarray, du: np.ndarray) -> np.ndarray:
        start = replace(rest, q=np.array(pin.integrate(model, rest.q, basis @ dz[:r])),
                        v=basis @ dz[r:])
        end = advance(dynamics, start, equilibrium.efforts + du, force_world, point, physics_dt,
                      substeps)
        dq = np.array(pin.difference(model, nominal.q, end.q))
        return np.concatenate([basis.T @ dq, basis.T @ (end.v - nominal.v)])

    def jacobian(size: int, perturb) -> np.ndarray:
        columns = []
        for i in range(size):
            step = np.zeros(size)
            step[i] = DIFFERENCE_STEP
            columns.append((perturb(step) - perturb(-step)) / (2 * DIFFERENCE_STEP))
        return np.column_stack(columns)

    a = jacobian(2 * r, lambda dz: reduced_next(dz, np.zeros(robot.nu)))
    b = jacobian(robot.nu, lambda du: reduced_next(np.zeros(2 * r), du))
    selected = np.zeros((robot.nu, robot.nv))
    selected[np.arange(robot.nu), robot.v_index] = 1.0
    joint_map = scipy.linalg.block_diag(selected @ basis, selected @ basis)
    return Linearization(a, b, basis, joint_map)


def lqr_gains(dynamics: ContactDynamics, equilibrium: Equilibrium, force_world: np.ndarray,
              point: PushPoint | None,
              effort_scales: tuple[float, ...] | None = None) -> np.ndarray:
    """
    K (nu × nx) of u = u_d − K(x − x_d) minimising Σ T(ΔxᵀQΔx + ΔuᵀRΔu).

    (model file's T, Q, R; R's diagonal scaled per effort by ``effort_scales``, e.g. to seed
    another basin).
    """
    spec = dynamics.robot.spec
    lin = linearize(dynamics, equilibrium, force_world, point, spec.physics_dt, spec.substeps)
    period = spec.control_period
    q = period * lin.joint_map.T @ np.diag(spec.state_weight) @ lin.joint_map
    scales = np.ones(dynamics.robot.nu) if effort_scales is None else np.asarray(
        effort_scales, dtype=float)
    r = period * np.diag(np.asarray(spec.effort_weight) * scales)
    p = scipy.linalg.solve_discrete_are(lin.a, lin.b, q, r)
    reduced = np.linalg.solve(r + lin.b.T @ p @ lin.b, lin.b.T @ p @ lin.a)
    return reduced @ np.linalg.pinv(lin.joint_map)


def spectral_radius(lin: Linearization, gains: np.ndarray) -> float:
    """Largest |eigenvalue| of the closed loop A − B K C; below 1 the linearised loop is stable."""
    return float(np.max(np.abs(np.linalg.eigvals(lin.a - lin.b @ gains @ lin.joint_map))))
