"""
Static equilibria of a robot on its feet: the upright actuation and the lean into a push.

At rest the generalised forces balance: gravity (RNEA at zero velocity and acceleration) equals
the push's J_pᵀ f, the efforts, the passive springs and the contact wrenches J_cᵀ λ.  The
paper's constant-push equilibrium (II-C, III-B) is the posture "where the torques of each joint
are zero".  The lateral model's knees cannot carry zero force; shared/models.md gives their
desired force as f_d = f₀ − K_s·d_d.  We read it as the knee's total force along the joint, its
actuator plus its spring (d positive when the leg lengthens): the knee actuators keep the force
f₀ they need upright, and the springs deflect, by d_d, under the change of load.  So every
equilibrium holds the efforts of upright (zero on joints without springs, f₀ on sprung ones),
and the feet stay where they stand.  The 98-gain law then reads u = u_d − K(x − x_d) with u_d
the upright efforts; its cost weighs u − u_d, the paper's Δf for the knees and τ for the rest.

Where the sprung joints cannot hold the rest posture q = 0 (the 3-D model stands on bent
knees, with no springs) its efforts u_d are the least-norm ones that hold it, and the leans keep
them.  The unknowns are the full configuration and the contact wrenches; the residuals are the
statics, each foot's placement error and a tiny pull of the wrenches towards zero, which
picks the least-norm wrenches where a planar model's welds are redundant.  The push is ramped
from zero (continuation), so the lean found is the one connected to standing straight.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools

from balance_ros.core.dynamics.contact import ContactDynamics, ContactState
from balance_ros.core.errors import EquilibriumError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.model.spec import LEAST_EFFORT_CHANGE
import numpy as np
import pinocchio as pin
import scipy.linalg
import scipy.optimize

WRENCH_REGULARISATION = 1e-9
"""Weight of the pull of the contact wrenches towards zero (picks the least-norm wrenches)."""
TOLERANCE = 1e-9
"""Largest residual (N, N·m or m) of an accepted equilibrium."""
LEAST_EFFORT_STEPS = 4
"""Fractions of the push the least-effort-change lean is solved at in turn (each warm-starts
the next)."""
LEAST_EFFORT_ITERATIONS = 400
PLACEMENT_SCALE = 100.0
"""Weight of the foot placement errors (m, rad) beside the statics (N, N·m) in the SLSQP."""
LEAN_LIMIT_MARGIN = 0.1
"""Distance (rad or m) a least-effort-change lean keeps every joint inside its limits, so that
the controller holding it does not touch a stop (the simulator counts a joint beyond its limits
as a fall)."""
FEASIBILITY_SLACK = 1e-9
"""Largest violation of a feasibility margin accepted from SLSQP."""


@dataclass(frozen=True)
class Equilibrium:
    """
    A static posture: the standing state (full q, zero velocity).

    The controller's desired state x_d (nx,), the desired efforts u_d (nu,) that hold it, and each
    foot's wrench (6,).
    """

    state: ContactState
    desired: np.ndarray
    efforts: np.ndarray
    wrenches: dict[str, np.ndarray]


def _lexicographic_least_norm(system: np.ndarray, rhs: np.ndarray, first: int) -> np.ndarray:
    """
    Return a solution z of ``system @ z = rhs`` (least squares if none).

    Whose first ``first`` entries have the least norm, and the rest the least norm among the
    solutions with those.
    """
    z = np.linalg.lstsq(system, rhs, rcond=None)[0]
    free = scipy.linalg.null_space(system)
    for part in (slice(0, first), slice(first, None)):
        if free.shape[1] == 0:
            break
        block = free[part]
        z = z + free @ np.linalg.lstsq(block, -z[part], rcond=None)[0]
        free = free @ scipy.linalg.null_space(block) if block.size else free
    return z


class Statics:
    """Equilibria of one robot in its standing phase (every foot on the ground)."""

    def __init__(self, robot: ContactRobot) -> None:
        self.robot = robot
        self.dynamics = ContactDynamics(robot)
        self._data = robot.pin_model.createData()
        self._standing = self.dynamics.standing_state()
        self._sprung = robot.stiffness > 0

    @functools.cached_property
    def upright(self) -> Equilibrium:
        """
        Return the rest posture q = 0, held.

        By the sprung joints alone (the others carry nothing) when they can hold it, as in the
        lateral model; otherwise (the 3-D model's bent knees) by the least-norm efforts of all
        joints, with the least-norm foot wrenches among those that go with them.
        """
        robot, q = self.robot, self.robot.q_neutral
        gravity = self._gravity(q)
        wrench_columns = self.dynamics.contact_jacobian(q, robot.all_contacts).T
        sprung = np.flatnonzero(self._sprung)
        system = np.column_stack([robot.actuation(np.eye(robot.nu)[i]) for i in sprung] +
                                 [wrench_columns])
        solution, *_ = np.linalg.lstsq(system, gravity, rcond=None)
        efforts = np.zeros(robot.nu)
        if self._static_residual(system, solution, gravity) <= TOLERANCE * max(1.0, robot.weight):
            efforts[sprung] = solution[: sprung.size]
            return Equilibrium(self._standing, np.zeros(robot.nx), efforts,
                               self._wrenches(solution[sprung.size:]))
        system = np.column_stack([robot.actuation(np.eye(robot.nu)[i]) for i in range(robot.nu)]
                                 + [wrench_columns])
        solution = _lexicographic_least_norm(system, gravity, robot.nu)
        residual = self._static_residual(system, solution, gravity)
        if residual > TOLERANCE * max(1.0, robot.weight):
            raise EquilibriumError(
                f'{robot.spec.path}: no efforts and foot wrenches hold the rest posture '
                f'(static residual {residual:.3g})')
        return Equilibrium(self._standing, np.zeros(robot.nx), solution[: robot.nu],
                           self._wrenches(solution[robot.nu:]))

    @staticmethod
    def _static_residual(system: np.ndarray, solution: np.ndarray, gravity: np.ndarray) -> float:
        return float(np.max(np.abs(system @ solution - gravity)))

    def lean(self, force_world: np.ndarray, point: PushPoint, steps: int = 20) -> Equilibrium:
        """
        Return the equilibrium under a constant push (3,) at a body point, continued from upright.

        By the model file's ``lean`` rule: ``upright_efforts`` holds the upright efforts (zero
        torque at unsprung joints where they are zero, the paper's lean); ``least_effort_change``
        is the statically feasible posture whose efforts differ least from them
        (:meth:`least_effort_lean`).  Raises EquilibriumError when no equilibrium is found or it
        leaves the joint limits.
        """
        if self.robot.spec.lean == LEAST_EFFORT_CHANGE:
            return self.least_effort_lean(force_world, point)
        return self._held_lean(np.asarray(force_world, dtype=float), point, self.upright.efforts,
                               np.linspace(0.0, 1.0, steps + 1)[1:])

    def least_effort_lean(self, force_world: np.ndarray, point: PushPoint) -> Equilibrium:
        """
        Return the statically feasible lean under a push (3,) whose efforts differ least.

        From the upright efforts (least norm of the change), over the posture, the efforts and the
        foot wrenches: the statics hold, every foot stays on its anchor with its wrench inside the
        physical criterion's bounds (normal force ≥ 0, friction cone, centre of pressure on the
        sole), every effort within its limit and every joint LEAN_LIMIT_MARGIN inside its limits
        (SLSQP, the push ramped in LEAST_EFFORT_STEPS).  The posture is then solved again with
        those efforts held, to TOLERANCE.  Where the upright efforts' own lean (:meth:`lean` by
        ``upright_efforts``) is feasible this is that lean; past it, the least change that keeps
        the posture feasible.  (The least efforts themselves would straighten the 3-D model's
        knees onto their margin at any push, a jump from the stance.)  Raises
        EquilibriumError when no such posture is found: beyond the static bound of the push.
        """
        robot = self.robot
        force_world = np.asarray(force_world, dtype=float)
        nv, nu = robot.nv, robot.nu
        z = np.concatenate([np.zeros(nv), self.upright.efforts, self._flat(self.upright.wrenches)])

        standing = self.upright.efforts

        def effort_norm(z: np.ndarray) -> tuple[float, np.ndarray]:
            change = z[nv:nv + nu] - standing
            gradient = np.zeros_like(z)
            gradient[nv:nv + nu] = 2.0 * change
            return float(change @ change), gradient

        for fraction in np.linspace(0.0, 1.0, LEAST_EFFORT_STEPS + 1)[1:]:
            force = fraction * force_world
            result = scipy.optimize.minimize(
                effort_norm, z, jac=True, method='SLSQP', constraints=[
                    {'type': 'eq', 'fun': self._balance, 'args': (force, point)},
                    {'type': 'ineq', 'fun': self._feasibility}],
                options={'maxiter': LEAST_EFFORT_ITERATIONS, 'ftol': 1e-9})
            if not result.success or np.min(self._feasibility(result.x)) < -FEASIBILITY_SLACK:
                raise EquilibriumError(
                    'no statically feasible lean found for a push of '
                    f'{force_world[:2].tolist()} N '
                    f'at {point.height:.3f} m ({result.message} at {fraction:.0%} of the push)')
            z = result.x
        return self._held_lean(force_world, point, z[nv:nv + nu], [1.0],
                               np.concatenate([z[:nv], z[nv + nu:]]))

    def _held_lean(self, force_world: np.ndarray, point: PushPoint, efforts: np.ndarray,
                   fractions: list[float] | np.ndarray,
                   start: np.ndarray | None = None) -> Equilibrium:
        """
        Return the posture holding the push with these efforts (nu,) (and the springs).

        Solved at each fraction of the push in turn, from ``start`` (posture and wrenches,
        default upright).
        """
        robot = self.robot
        n_wrench = 6 * len(robot.contacts)
        unknowns = np.concatenate([np.zeros(robot.nv), self._flat(
            self.upright.wrenches)]) if start is None else start
        for fraction in fractions:
            force = fraction * force_world
            args = (force, point, efforts)
            result = scipy.optimize.least_squares(self._residuals, unknowns, args=args,
                                                  method='lm', xtol=1e-15, ftol=1e-15, gtol=1e-15)
            unknowns = result.x
            residual = float(np.max(np.abs(self._residuals(unknowns, *args)[:-n_wrench])))
            if residual > TOLERANCE * max(1.0, robot.weight):
                raise EquilibriumError(
                    f'no equilibrium found for a push of {force_world.tolist()} N at '
                    f'{point.height:.3f} m (residual {residual:.3g} at {fraction:.0%} of the push)'
                )
            q = self._configuration(unknowns)
            joints = q[robot.q_index]
            outside = (joints <= robot.position_lower) | (joints >= robot.position_upper)
            if np.any(outside):
                names = [n for n, o in zip(robot.joint_names, outside) if o]
                raise EquilibriumError(
                    f'the lean for a push of {force_world[:2].tolist()} N at {point.height:.3f} m '
                    f'leaves the limits of joint(s) {names} (reached at {fraction:.0%} of the '
                    'push)')
        q = self._configuration(unknowns)
        state = ContactState(q, np.zeros(robot.nv), self._standing.phase, self._standing.anchors)
        desired = np.concatenate([q[robot.q_index], np.zeros(robot.nu)])
        return Equilibrium(state, desired, np.array(efforts, dtype=float),
                           self._wrenches(unknowns[robot.nv:]))

    def _balance(self, z: np.ndarray, force: np.ndarray, point: PushPoint) -> np.ndarray:
        """Return statics (nv,) and foot placement errors (6 per foot, scaled) of z."""
        nv, nu = self.robot.nv, self.robot.nu
        residuals = self._residuals(np.concatenate([z[:nv], z[nv + nu:]]), force, point,
                                    z[nv:nv + nu])
        residuals[nv:nv + 6 * len(self.robot.contacts)] *= PLACEMENT_SCALE
        return residuals[:nv + 6 * len(self.robot.contacts)]

    def _feasibility(self, z: np.ndarray) -> np.ndarray:
        """
        Return the margins (≥ 0 when feasible) of (posture, u, wrenches).

        Per foot the normal force, the friction cone and the centre of pressure (over body
        weight); each effort to its limit; each joint to LEAN_LIMIT_MARGIN inside its limits.
        """
        robot = self.robot
        nv, nu = robot.nv, robot.nu
        weight = robot.weight
        margins = []
        for i, contact in enumerate(robot.contacts):
            fx, fy, fz, mx, my, _ = z[nv + nu + 6 * i: nv + nu + 6 * i + 6] / weight
            sole = contact.spec
            margins += [fz, (sole.friction * fz) ** 2 - fx ** 2 - fy ** 2,
                        sole.half_length * fz - my, sole.half_length * fz + my,
                        sole.half_width * fz - mx, sole.half_width * fz + mx]
        efforts = z[nv:nv + nu]
        joints = self._configuration(z)[robot.q_index]
        return np.concatenate([margins, 1.0 - efforts / robot.effort_limit,
                               1.0 + efforts / robot.effort_limit,
                               joints - robot.position_lower - LEAN_LIMIT_MARGIN,
                               robot.position_upper - LEAN_LIMIT_MARGIN - joints])

    def _configuration(self, unknowns: np.ndarray) -> np.ndarray:
        return np.array(
            pin.integrate(self.robot.pin_model, self.robot.q_neutral, unknowns[:self.robot.nv]))

    def _residuals(self, unknowns: np.ndarray, force: np.ndarray, point: PushPoint,
                   efforts: np.ndarray) -> np.ndarray:
        robot, dynamics = self.robot, self.dynamics
        q = self._configuration(unknowns)
        wrenches = unknowns[robot.nv:]
        efforts = efforts + robot.passive_efforts(q, np.zeros(robot.nv))
        jacobian = dynamics.contact_jacobian(q, robot.all_contacts)
        statics = (self._gravity(q) - dynamics.push_torque(q, force, point) -
                   robot.actuation(efforts) - jacobian.T @ wrenches)
        placement = [pin.log6(anchor.actInv(dynamics.foot_placement(q, name))).vector
                     for name, anchor in self._standing.anchors]
        return np.concatenate([statics, *placement, WRENCH_REGULARISATION * wrenches])

    def _gravity(self, q: np.ndarray) -> np.ndarray:
        zero = np.zeros(self.robot.nv)
        return np.array(pin.rnea(self.robot.pin_model, self._data, q, zero, zero))

    def _wrenches(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        return {c.name: flat[6 * i: 6 * i + 6].copy() for i, c in enumerate(self.robot.contacts)}

    def _flat(self, wrenches: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([wrenches[c.name] for c in self.robot.contacts])
