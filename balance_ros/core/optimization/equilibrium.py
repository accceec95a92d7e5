"""Constant-push equilibria: the posture that leans into a push with zero joint torques."""

from __future__ import annotations

import functools

from balance_ros.core.dynamics.symbolic import SymbolicModel
from balance_ros.core.errors import EquilibriumError
from balance_ros.core.model.robot import PushPoint, RobotModel
import casadi as ca
import numpy as np


@functools.cache
def _static_torque(model: RobotModel, push_joint: int) -> ca.Function:
    sym = SymbolicModel(model)
    n = model.nq
    q, force, point = ca.SX.sym('q', n), ca.SX.sym('force', 3), ca.SX.sym('point', 3)
    zero = ca.SX.zeros(n)
    tau, _ = sym.rnea(q, zero, zero, True,
                      {push_joint: sym.push_wrench(q, force, push_joint, point)})
    return ca.Function('static_torque', [q, force, point], [tau, ca.jacobian(tau, q)])


def equilibrium(model: RobotModel, force_world: np.ndarray, point: PushPoint, steps: int = 40,
                tol: float = 1e-10,
                ) -> np.ndarray:
    """
    Zero-torque posture under a constant push, continued from upright (paper II-C).

    The push is ramped from zero in ``steps`` stages, Newton-solving at each, so the
    result is the lean connected to standing straight.  Raises EquilibriumError when the
    lean leaves the joint limits or Newton's method fails.
    """
    static = _static_torque(model, point.joint_id)
    q = np.zeros(model.nq)
    force_world = np.asarray(force_world, dtype=float)
    for fraction in np.linspace(0.0, 1.0, steps + 1)[1:]:
        force = fraction * force_world
        for _ in range(50):
            tau, jac = (np.array(v) for v in static(q, force, point.local_point))
            tau = tau.ravel()
            if np.max(np.abs(tau)) < tol:
                break
            try:
                q = q - np.linalg.solve(jac, tau)
            except np.linalg.LinAlgError as exc:
                raise EquilibriumError(
                    f'singular statics at q={q} for push {force_world} N') from exc
        else:
            raise EquilibriumError(
                f'no zero-torque posture found for push {force_world} N at {point.height} m')
        outside = (q <= model.position_lower) | (q >= model.position_upper)
        if np.any(outside):
            names = [n for n, o in zip(model.joint_names, outside) if o]
            raise EquilibriumError(
                f'the zero-torque lean for a push of {force_world[:2]} N at {point.height:.3f} m '
                f'leaves the limits of joint(s) {names} (reached at {fraction:.0%} of the push)'
            )
    return q
