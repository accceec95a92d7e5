"""
Differentiable closed-loop rollouts of a robot standing on its feet (CasADi, compiled).

The same physics as :class:`~balance_ros.core.dynamics.contact.ContactDynamics` with every foot
on the ground: each foot's weld in its own frame with the same Baumgarte terms, solved as
the KKT system [M −Jᵀ; J 0] [a; λ] = [τ − b; −K_p e − K_d J v − J̇ v], transcribed from the
Pinocchio model (:class:`SymbolicModel`) so that a rollout and its exact gradient in K compile
to C.  A planar model's welds are rank deficient; only the rows of each foot's Jacobian that
can move at all are kept (the model's plane), which gives the same accelerations and wrenches
as Pinocchio's proximal solution.

In these rollouts the feet never lift: the optimiser's rollouts penalise what a unilateral
foot could not do (a pull, a slip, a centre of pressure off the sole) instead of switching
phase, as the sagittal optimiser does with its bolted foot.  Whether optimised gains recover
is always judged on :func:`run_contact_loop`, where feet lift and land.

Choice of gradients (measured on the lateral model, 4 s at 1 ms, 98 gains, one run): this
transcription takes 9 ms per rollout and 67 ms with its gradient after a one-off compile of
≈10 s; Pinocchio's analytic derivatives (``computeConstraintDynamicsDerivatives``) with a NumPy
adjoint take 95 ms and 257 ms and agree to 1e-12; crocoddyl 3.2 from PyPI is not binary
compatible with the pinned Pinocchio 4.1.  See docs/gradients.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.control.law import control_torque
from balance_ros.core.dynamics.contact import (
    BAUMGARTE_KD, BAUMGARTE_KP, ContactDynamics, ContactState,
)
from balance_ros.core.dynamics.symbolic import SymbolicModel
from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.constrained_lqr import linearize, lqr_gains, spectral_radius
from balance_ros.core.optimization.evaluation import Verdict
from balance_ros.core.optimization.rollout import _COMPILED, FOOT_CHECKS
from balance_ros.core.optimization.statics import Equilibrium, Statics
import casadi as ca
import numpy as np

ROW_TOLERANCE = 1e-9
"""A weld row whose Jacobian has no entry above this (any posture's motion leaves it at zero) is
dropped."""
SMOOTH = 1e-9
"""Smoothing (N², N²m²) inside the square roots of the friction and centre-of-pressure margins."""


@dataclass(frozen=True)
class ContactRolloutSettings:
    """
    Horizon and penalty weights.

    Of the optimiser's rollouts (timing and cost: the model file).
    """

    horizon: float = 4.0
    limit_penalty: float = 1.0e4
    foot_penalty: float = 1.0
    cop_margin: float | None = 0.95
    foot_margin: float = 1.0
    """The penalised foot bounds are the sole's and the friction cone's times this (< 1 leaves
    slack: the verdict counts any excess over the true bounds as a failure)."""

    def periods(self, robot: ContactRobot) -> int:
        """Control periods in the horizon."""
        return int(round(self.horizon / robot.spec.control_period))


def weld_rows(robot: ContactRobot) -> dict[str, np.ndarray]:
    """Per foot, the rows (of fx, fy, fz, mx, my, mz in the foot frame) its weld can act in."""
    dynamics = ContactDynamics(robot)
    rng = np.random.default_rng(0)
    rows = {}
    for contact in robot.contacts:
        used = np.zeros(6, dtype=bool)
        for scale in (0.0, 0.3):  # upright and a random posture, so no row is zero by coincidence
            q = robot.full_configuration(scale *
                                         rng.uniform(robot.position_lower, robot.position_upper))
            jacobian = dynamics.contact_jacobian(q, frozenset({contact.name}))
            used |= np.max(np.abs(jacobian), axis=1) > ROW_TOLERANCE
        rows[contact.name] = np.flatnonzero(used)
    return rows


@dataclass(eq=False)
class ContactRolloutFactory:
    """
    Compiled rollouts of u = clip(u_d − K(x − x_d)) for one contact robot and settings.

    A rollout's state s is the full (q, v) followed by each foot's last measured normal force
    (the input of the per-foot clip), n_s = 2·nv + n_feet.
    """

    robot: ContactRobot
    settings: ContactRolloutSettings
    _sym: SymbolicModel = field(init=False)

    def __post_init__(self) -> None:
        self._sym = SymbolicModel(self.robot)
        self._rows = weld_rows(self.robot)
        standing = ContactDynamics(self.robot).standing_state()
        self._anchors = {
            name: (np.array(a.rotation), np.array(a.translation))
            for name, a in standing.anchors
        }
        self._levers = self.robot.foot_levers()

    @property
    def state_size(self) -> int:
        """Size of a rollout state: full q, v and the feet's normal forces."""
        return 2 * self.robot.nv + len(self.robot.contacts)

    # --- dynamics -------------------------------------------------------------------------------
    def _foot(self, world: list[tuple[ca.SX, ca.SX]], name: str) -> tuple[ca.SX, ca.SX]:
        contact = self.robot.contact(name)
        rotation, translation = world[contact.joint_id - 1]
        placement = contact.placement
        return (rotation @ ca.DM(np.array(placement.rotation)),
                translation + rotation @ ca.DM(np.array(placement.translation)))

    def foot_alignment(self, q: ca.SX) -> ca.SX:
        """
        Return each foot's cosine of the angle to its anchor's orientation (n_feet,; in order).

        The weld error of :meth:`welds` takes the rotation error's skew part, which also vanishes
        at a half turn: a foot upside down on its anchor is "welded" as well as one standing on
        it. A problem whose postures are free (not integrated from rest) keeps these ≥ 0.
        """
        world = self._sym.world_transforms(q)
        cosines = []
        for contact in self.robot.contacts:
            rotation, _ = self._foot(world, contact.name)
            anchor_rotation, _ = self._anchors[contact.name]
            cosines.append(0.5 * (ca.trace(ca.DM(anchor_rotation.T) @ rotation) - 1.0))
        return ca.vertcat(*cosines)

    def welds(self, q: ca.SX, v: ca.SX) -> tuple[ca.SX, ca.SX, dict[str, tuple[int, np.ndarray]]]:
        """
        Every foot's weld rows stacked.

        The Jacobian (n_λ × nv) of the foot twists (foot frame), the wanted constraint acceleration
        (n_λ,) −K_p e − K_d J v − J̇ v (Baumgarte), and each foot's (offset, rows) in the stack.
        """
        world = self._sym.world_transforms(q)
        jacobians, targets, slices = [], [], {}
        offset = 0
        for contact in self.robot.contacts:
            rows = self._rows[contact.name]
            rotation, position = self._foot(world, contact.name)
            linear = rotation.T @ (ca.jacobian(position, q) @ v)
            spin = rotation.T @ ca.reshape(ca.jacobian(ca.vec(rotation), q) @ v, 3, 3)
            twist = ca.vertcat(linear, spin[2, 1], spin[0, 2], spin[1, 0])
            anchor_rotation, anchor_position = self._anchors[contact.name]
            error_rotation = ca.DM(anchor_rotation.T) @ rotation
            error = ca.vertcat(ca.DM(anchor_rotation.T) @ (position - ca.DM(anchor_position)),
                               0.5 * (error_rotation[2, 1] - error_rotation[1, 2]),
                               0.5 * (error_rotation[0, 2] - error_rotation[2, 0]),
                               0.5 * (error_rotation[1, 0] - error_rotation[0, 1]))
            jacobian = ca.jacobian(twist, v)
            drift = ca.jacobian(twist, q) @ v
            wanted = -BAUMGARTE_KP * error - BAUMGARTE_KD * twist - drift
            jacobians.append(jacobian[rows.tolist(), :])
            targets.append(wanted[rows.tolist()])
            slices[contact.name] = (offset, rows)
            offset += rows.size
        return ca.vertcat(*jacobians), ca.vertcat(*targets), slices

    def accelerations(self, q: ca.SX, v: ca.SX, tau: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        """Accelerations (nv,) with every foot welded, and each foot's wrench (6,; foot frame)."""
        mass, bias, _, _ = self._sym.mass_and_bias(q, v)
        jacobian, targets, slices = self.welds(q, v)
        offset = jacobian.shape[0]
        kkt = ca.blockcat([[mass, -jacobian.T], [jacobian, ca.SX.zeros(offset, offset)]])
        solution = ca.solve(kkt, ca.vertcat(tau - bias, targets))
        nv = self.robot.nv
        wrenches = {}
        for name, (start, rows) in slices.items():
            wrench = ca.SX.zeros(6)
            for k, row in enumerate(rows):
                wrench[int(row)] = solution[nv + start + k]
            wrenches[name] = wrench
        return solution[:nv], wrenches

    def _generalized_force(self, q: ca.SX, v: ca.SX, efforts: ca.SX, force: ca.SX, push_joint: int,
                           point: ca.SX) -> ca.SX:
        robot = self.robot
        tau = ca.SX.zeros(robot.nv)
        passive = -ca.DM(robot.stiffness) * q[robot.q_index.tolist()] - ca.DM(
            robot.damping) * v[robot.v_index.tolist()]
        for i, index in enumerate(robot.v_index):
            tau[int(index)] = efforts[i] + passive[i]
        rotation, translation = self._sym.world_transforms(q)[push_joint - 1]
        world_point = translation + rotation @ point
        return tau + ca.jacobian(world_point, q).T @ force

    @functools.cache
    def acceleration_function(self, push_joint: int) -> ca.Function:
        """
        (q, v, u, force, point) -> (a, wrenches 6 × n_feet).

        For checks against ContactDynamics.
        """
        robot = self.robot
        q, v, u = ca.SX.sym('q', robot.nv), ca.SX.sym('v', robot.nv), ca.SX.sym('u', robot.nu)
        force, point = ca.SX.sym('force', 3), ca.SX.sym('point', 3)
        a, wrenches = self.accelerations(
            q, v, self._generalized_force(q, v, u, force, push_joint, point))
        return ca.Function('contact_acceleration', [q, v, u, force, point],
                           [a, ca.horzcat(*[wrenches[c.name] for c in robot.contacts])])

    # --- one control period ----------------------------------------------------------------------
    @functools.cache
    def period_function(self, push_joint: int) -> ca.Function:
        """
        Map one period.

        (s, K, x_d, u_d, force, point) -> (s', cost, limits, foot, u, margins (4,)) over one
        period.
        """
        robot, spec, st = self.robot, self.robot.spec, self.settings
        nv, n_feet = robot.nv, len(robot.contacts)
        s = ca.SX.sym('s', self.state_size)
        gains, desired = ca.SX.sym('K', robot.nu, robot.nx), ca.SX.sym('xd', robot.nx)
        desired_effort = ca.SX.sym('ud', robot.nu)
        force, point = ca.SX.sym('force', 3), ca.SX.sym('point', 3)
        q, v, normals = s[:nv], s[nv:2 * nv], s[2 * nv:]
        q_s, v_s, u_s = ca.SX.sym('q', nv), ca.SX.sym('v', nv), ca.SX.sym('u', robot.nu)
        a_s, wrench_s = self.accelerations(
            q_s, v_s, self._generalized_force(q_s, v_s, u_s, force, push_joint, point))
        step = ca.Function('contact_step', [q_s, v_s, u_s, force, point],
                           [a_s, ca.horzcat(*[wrench_s[c.name] for c in robot.contacts])])
        x = ca.vertcat(q[robot.q_index.tolist()], v[robot.v_index.tolist()])
        bounds = self._bounds(normals)
        u = control_torque(gains, x, desired, bounds, ca.fmin, ca.fmax,
                           desired_effort=desired_effort)
        error, du = x - desired, u - desired_effort
        cost = spec.control_period * (ca.dot(error, ca.DM(spec.state_weight) * error)
                                      + ca.dot(du, ca.DM(spec.effort_weight) * du))
        margins, foot, fz = None, 0, []
        for _ in range(spec.substeps):
            a, wrenches = step(q, v, u, force, point)
            sub = ca.vertcat(*[self._foot_excess(wrenches[:, c], contact, st.foot_margin)
                               for c, contact in enumerate(robot.contacts)])
            sub = ca.reshape(sub, len(FOOT_CHECKS), n_feet)
            worst = ca.vertcat(*[ca.mmax(sub[i, :]) for i in range(len(FOOT_CHECKS))])
            margins = worst if margins is None else ca.fmax(margins, worst)
            foot += spec.physics_dt * ca.sumsqr(ca.fmax(sub, 0))
            fz = [wrenches[2, c] for c in range(n_feet)]
            v = v + spec.physics_dt * a
            q = q + spec.physics_dt * v
        joints = q[robot.q_index.tolist()]
        limits = spec.control_period * ca.sumsqr(
            ca.fmax(joints - ca.DM(robot.position_upper), 0) +
            ca.fmax(ca.DM(robot.position_lower) - joints, 0))
        return ca.Function(f'contact_period_{push_joint}',
                           [s, gains, desired, desired_effort, force, point],
                           [ca.vertcat(q, v, *fz), cost, limits, foot, u, margins],
                           ['s', 'K', 'xd', 'ud', 'force', 'point'],
                           ['s_next', 'cost', 'limits', 'foot', 'u', 'margins'])

    def _bounds(self, normals: ca.SX) -> ca.SX:
        """
        Return the per-foot clip of :func:`law.foot_bounds`.

        In CasADi (feet never lift here).
        """
        limit = ca.DM(self.robot.effort_limit)
        margin = self.settings.cop_margin
        if margin is None:
            return limit
        on_foot = ca.DM((np.any(self._levers > 0, axis=0)).astype(float))
        carried = ca.DM(self._levers).T @ ca.fmax(normals, 0)
        return limit * (1 - on_foot) + on_foot * margin * ca.fmin(limit, carried)

    @staticmethod
    def _foot_excess(wrench: ca.SX, contact, margin: float) -> ca.SX:
        """
        (pull, slip, CoP x, CoP y) excess.

        Of a foot's wrench (foot frame) over the foot's bounds times ``margin``; ≤ 0 is fine.
        """
        fz = wrench[2]
        spec = contact.spec
        return ca.vertcat(
            -fz,
            ca.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + SMOOTH) - margin * spec.friction * fz,
            ca.sqrt(wrench[4] ** 2 + SMOOTH) - margin * spec.half_length * fz,
            ca.sqrt(wrench[3] ** 2 + SMOOTH) - margin * spec.half_width * fz,
        )

    # --- horizons --------------------------------------------------------------------------------
    @functools.cache
    def _horizon(self, push_joint: int) -> ca.Function:
        return self.period_function(push_joint).mapaccum('horizon',
                                                         self.settings.periods(self.robot))

    @functools.cache
    def objective(self, push_joint: int, n_initial: int) -> ca.Function:
        """
        Penalised cost over ``n_initial`` rollouts and its gradient in K.

        Inputs: K (nu × nx), x_d (nx,), u_d (nu,), S0 (n_s × n_initial), force profile (3 ×
        periods), point (3,).  Outputs: J, dJ/dK, paper cost, limit penalty, foot penalty.
        """
        robot, st = self.robot, self.settings
        periods = st.periods(robot)
        gains, desired = ca.MX.sym('K', robot.nu, robot.nx), ca.MX.sym('xd', robot.nx)
        desired_effort = ca.MX.sym('ud', robot.nu)
        starts = ca.MX.sym('S0', self.state_size, n_initial)
        profile, point = ca.MX.sym('profile', 3, periods), ca.MX.sym('point', 3)
        horizon = self._horizon(push_joint)
        cost = limits = foot = 0
        for i in range(n_initial):
            out = horizon(s=starts[:, i], K=ca.repmat(gains, 1,
                                                      periods), xd=ca.repmat(desired, 1, periods),
                          ud=ca.repmat(desired_effort, 1,
                                       periods), force=profile, point=ca.repmat(point, 1, periods))
            cost += ca.sum2(out['cost'])
            limits += ca.sum2(out['limits'])
            foot += ca.sum2(out['foot'])
        total = cost + st.limit_penalty * limits + st.foot_penalty * foot
        return ca.Function(f'contact_objective_{push_joint}_{n_initial}',
                           [gains, desired, desired_effort, starts, profile, point],
                           [total, ca.gradient(total, gains), cost, limits, foot],
                           ['K', 'xd', 'ud', 'S0', 'profile', 'point'],
                           ['J', 'dJ', 'cost', 'limits', 'foot'], _COMPILED)

    @functools.cache
    def simulator(self, push_joint: int) -> ca.Function:
        """Per-period traces of one bolted-feet rollout (compiled): S, U, margins, costs."""
        robot, st = self.robot, self.settings
        periods = st.periods(robot)
        gains, desired = ca.MX.sym('K', robot.nu, robot.nx), ca.MX.sym('xd', robot.nx)
        desired_effort = ca.MX.sym('ud', robot.nu)
        start = ca.MX.sym('s0', self.state_size)
        profile, point = ca.MX.sym('profile', 3, periods), ca.MX.sym('point', 3)
        out = self._horizon(push_joint)(s=start, K=ca.repmat(gains, 1, periods),
                                        xd=ca.repmat(desired, 1, periods),
                                        ud=ca.repmat(desired_effort, 1, periods), force=profile,
                                        point=ca.repmat(point, 1, periods))
        return ca.Function(
            f'contact_simulate_{push_joint}',
            [gains, desired, desired_effort, start, profile, point],
            [ca.horzcat(start, out['s_next']), out['u'], out['margins'], out['cost']],
            ['K', 'xd', 'ud', 's0', 'profile', 'point'], ['S', 'U', 'margins', 'costs'], _COMPILED)

    def start_state(self, q: np.ndarray, v: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Return a rollout state (n_s,) from a full state and the feet's normal forces."""
        return np.concatenate([q, v, normals])


class ContactProblems:
    """
    The gain optimiser's view of a contact model (``optimize.GainProblems``).

    Rollout starts are full states with the feet's normal forces (``ContactRolloutFactory``);
    a constant push's starts are the equilibria of pushes spread between zero and it, the
    paper's "five postures which are the equilibrium states for the pushes between zero and
    the given push" (III-B).  Gains are judged on the unilateral simulation.
    """

    def __init__(self, robot: ContactRobot, settings: ContactRolloutSettings) -> None:
        self.model = robot
        self.settings = settings
        self.factory = ContactRolloutFactory(robot, settings)
        self.statics = Statics(robot)
        self.control_period = robot.spec.control_period
        self.periods = settings.periods(robot)

    def objective(self, push_joint: int, n_initial: int) -> ca.Function:
        return self.factory.objective(push_joint, n_initial)

    def _equilibrium(self, push: Push, fraction: float = 1.0) -> tuple[Equilibrium, np.ndarray]:
        if push.kind is PushKind.IMPULSE or fraction == 0.0 or push.size == 0.0:
            return self.statics.upright, np.zeros(3)
        force = fraction * push.world_force()
        return self.statics.lean(force, self.model.push_point(push.height)), force

    def equilibrium(self, push: Push) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        found, force = self._equilibrium(push)
        return found.desired, found.efforts, force

    def lqr(self, push: Push, effort_scales: tuple[float, ...] | None = None) -> np.ndarray:
        found, force = self._equilibrium(push)
        return lqr_gains(self.statics.dynamics, found, force, self.model.push_point(push.height),
                         effort_scales)

    def starts(self, push: Push, desired: np.ndarray, count: int,
               onset: tuple[np.ndarray, float] | None) -> np.ndarray:
        if onset is not None and onset[1] > 0:
            raise ConfigError(
                'optimizer.onset_prefix is not supported for contact models yet (set it to 0)')
        fractions = [0.0] if push.kind is PushKind.IMPULSE else np.linspace(
            0.0, 1.0, count, endpoint=False)
        columns = []
        for fraction in fractions:
            found, _ = self._equilibrium(push, fraction)
            normals = np.array([found.wrenches[c.name][2] for c in self.model.contacts])
            columns.append(self.factory.start_state(found.state.q, found.state.v, normals))
        return np.column_stack(columns)

    def closed_loop_radius(self, push: Push, gains: np.ndarray) -> float:
        """
        Spectral radius of the control-period map linearised at the push's equilibrium.

        Under the gains (on the constraint manifold); ≥ 1: the loop diverges, however slowly.
        """
        found, force = self._equilibrium(push)
        spec = self.model.spec
        lin = linearize(self.statics.dynamics, found, force, self.model.push_point(push.height),
                        spec.physics_dt, spec.substeps)
        return spectral_radius(lin, gains)

    def evaluate(self, problem, gains: np.ndarray) -> tuple[float, Verdict]:
        """
        As ``GainProblems.evaluate``; gains whose linearised loop is unstable never recover.

        A rollout of finite length would miss a slow divergence.
        """
        robot, standing = self.model, self.statics.upright.state
        total, worst = 0.0, Verdict(True, True, 'recovered')
        radius = self.closed_loop_radius(problem.push, gains)
        if radius >= 1.0:
            worst = Verdict(
                False, False,
                f'closed loop unstable at the equilibrium (spectral radius {radius:.6f})')
        for column in problem.starts.T:
            start = ContactState(column[:robot.nq].copy(),
                                 column[robot.nq:robot.nq + robot.nv].copy(), standing.phase,
                                 standing.anchors)
            run = run_contact_loop(self.statics.dynamics, gains, problem.desired,
                                   problem.desired_effort, problem.profile, problem.point, start,
                                   self.settings.cop_margin)
            total += run.cost
            verdict = judge_contact_run(robot, run)
            if (verdict.paper, verdict.physical) < (worst.paper, worst.physical):
                worst = verdict
        return total, worst
