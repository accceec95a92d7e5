"""
Closed-loop rollouts of τ = clip(−K(x − x_d)) as compiled, differentiable CasADi functions.

Physics runs at ``physics_dt`` (semi-implicit Euler, as the simulator); the controller holds
its torque over each control period (zero-order hold), after ``actuation_delay`` periods if the
drives lag (the simulator profile's option of that name).  A rollout returns the paper's cost
Σ T(ΔxᵀQΔx + τᵀRτ), smooth penalties for leaving the joint limits and for asking more of
the foot than the ground can give, and per-period traces for judging recovery.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import tempfile

from balance_ros.core.control.law import control_torque, effort_bounds
from balance_ros.core.dynamics.symbolic import SymbolicModel
from balance_ros.core.errors import ConfigError
from balance_ros.core.model.robot import PushPoint, RobotModel
import casadi as ca
import numpy as np

FOOT_CHECKS = ('lift_off', 'slip', 'cop_x', 'cop_y')
"""Names of the physical-foot margins, in the order rollouts report them."""

_JIT_DIRECTORY = tempfile.TemporaryDirectory(prefix='balance_ros_jit_')
_COMPILED = {
    'jit': True, 'compiler': 'shell', 'jit_cleanup': False, 'jit_options':
    {'flags': ['-O2'], 'verbose': False, 'cleanup': False, 'directory': _JIT_DIRECTORY.name},
}
"""CasADi options: compile with the system C compiler, temporaries in a private directory."""


@dataclass(frozen=True)
class RolloutSettings:
    """Timing, cost weights and penalty weights of a rollout."""

    control_period: float = 0.01
    physics_dt: float = 0.001
    horizon: float = 4.0
    state_weight: tuple[float, ...] = ()
    torque_weight: tuple[float, ...] = ()
    limit_penalty: float = 1.0e4
    foot_penalty: float = 1.0e-2
    friction_coefficient: float = 1.0
    cop_margin: float = 0.95
    actuation_delay: int = 0
    """Control periods between a command and its effect (the simulator profile's
    ``actuation_delay``): the torque acting over a period was commanded that many periods
    before (at the start, the command at the start state)."""

    def __post_init__(self) -> None:
        if not 0 <= self.actuation_delay <= 100:
            raise ConfigError(
                f'actuation_delay must be 0 to 100 control periods, not {self.actuation_delay}')

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.physics_dt))

    @property
    def periods(self) -> int:
        """Control periods in the horizon."""
        return int(round(self.horizon / self.control_period))


@dataclass(frozen=True)
class Trajectory:
    """
    Per-period traces of one rollout: states at period starts (plus the final one).

    ``foot_load`` is the foot's normal force over body weight as last measured before each
    period, the input of the foot-aware torque clip.
    """

    time: np.ndarray
    states: np.ndarray
    foot_load: np.ndarray
    torques: np.ndarray
    foot_margins: np.ndarray
    stage_costs: np.ndarray

    @property
    def cost(self) -> float:
        """Return the paper's total cost of this rollout."""
        return float(self.stage_costs.sum())


@dataclass(eq=False)
class RolloutFactory:
    """Builds and caches compiled rollout functions for one model and settings."""

    model: RobotModel
    settings: RolloutSettings
    _sym: SymbolicModel = field(init=False)

    def __post_init__(self) -> None:
        self._sym = SymbolicModel(self.model)
        n = self.model.nq
        if len(self.settings.state_weight) != 2 * n or len(self.settings.torque_weight) != n:
            raise ValueError(f'cost weights need {2 * n} state and {n} torque entries')

    def _integrate(
        self, x: ca.SX, tau: ca.SX, force: ca.SX, point: ca.SX, push_joint: int,
    ) -> tuple[tuple[ca.SX, ca.SX], ca.SX, ca.SX, ca.SX]:
        """
        Hold τ over one control period.

        Returns the end (q, v), the foot penalty integral, the worst foot margins and the
        last foot load (normal force over body weight) a sensor would have read.
        """
        model, st, sym = self.model, self.settings, self._sym
        foot = model.foot_limits(st.friction_coefficient)
        n = model.nq
        q, v = x[:n], x[n:]
        margins = None
        foot_violation = 0
        for _ in range(st.substeps):
            fext = {push_joint: sym.push_wrench(q, force, push_joint, point)}
            accel, root = sym.forward(q, v, tau, fext)
            fz = root[2]
            sub = ca.vertcat(
                -fz,
                ca.sqrt(root[0] ** 2 + root[1] ** 2 + 1e-9) - foot.friction_coefficient * fz,
                ca.sqrt(root[4] ** 2 + 1e-9) - foot.cop_half_length * fz,
                ca.sqrt(root[3] ** 2 + 1e-9) - foot.cop_half_width * fz,
            )
            margins = sub if margins is None else ca.fmax(margins, sub)
            foot_violation += st.physics_dt * ca.sumsqr(ca.fmax(sub, 0))
            v = v + st.physics_dt * accel
            q = q + st.physics_dt * v
        return (q, v), foot_violation, margins, fz / model.weight

    @functools.cache
    def open_loop_period(self, push_joint: int) -> ca.Function:
        """One control period with a held torque: (x, τ, force, point) -> x'."""
        nx, n = self.model.nx, self.model.nq
        x, tau = ca.SX.sym('x', nx), ca.SX.sym('tau', n)
        force, point = ca.SX.sym('force', 3), ca.SX.sym('point', 3)
        (q, v), _, _, _ = self._integrate(x, tau, force, point, push_joint)
        return ca.Function('open_loop_period', [x, tau, force, point], [ca.vertcat(q, v)])

    @functools.cache
    def period_function(self, push_joint: int) -> ca.Function:
        """
        One control period: (s, K, x_d, u_d, force, point) -> (s', cost, limits, foot, τ, margins).

        s (:meth:`augmented_start`) is the state x, the last measured foot load and the commands
        still on their way to the drives (``actuation_delay`` × n, oldest first); τ is the torque
        acting over the period (the oldest of them; without delay, this period's command) and the
        cost weighs τ − u_d.
        """
        model, st = self.model, self.settings
        n, nx, delay = model.nq, model.nx, st.actuation_delay
        augmented = ca.SX.sym('s', nx + 1 + delay * n)
        x, load, pending = augmented[:nx], augmented[nx], augmented[nx + 1:]
        gains = ca.SX.sym('K', n, nx)
        desired = ca.SX.sym('xd', nx)
        desired_effort = ca.SX.sym('ud', n)
        force = ca.SX.sym('force', 3)
        point = ca.SX.sym('point', 3)
        bounds = effort_bounds(ca.DM(model.effort_limit), ca.DM(model.foot_joint_mask), load,
                               st.cop_margin, ca.fmin, ca.fmax,
                               )
        command = control_torque(gains, x, desired, bounds, ca.fmin, ca.fmax,
                                 desired_effort=desired_effort)
        tau, pending_next = (pending[:n], ca.vertcat(pending[n:], command)) if delay else (command,
                                                                                           pending)
        error, effort_error = x - desired, tau - desired_effort
        cost = st.control_period * (
            ca.dot(error, ca.DM(st.state_weight) * error)
            + ca.dot(effort_error, ca.DM(st.torque_weight) * effort_error)
        )
        (q, v), foot_violation, margins, load_next = self._integrate(x, tau, force, point,
                                                                     push_joint)
        upper, lower = ca.DM(model.position_upper), ca.DM(model.position_lower)
        limits = st.control_period * ca.sumsqr(ca.fmax(q - upper, 0) + ca.fmax(lower - q, 0))
        return ca.Function(f'period_{push_joint}', [
            augmented, gains, desired, desired_effort, force, point
        ], [ca.vertcat(q, v, load_next, pending_next), cost, limits, foot_violation, tau, margins],
                           ['x', 'K', 'xd', 'ud', 'force', 'point'],
                           ['x_next', 'cost', 'limits', 'foot', 'tau', 'margins'],
                           )

    def augmented_start(self, start: ca.MX, gains: ca.MX, desired: ca.MX,
                        desired_effort: ca.MX) -> ca.MX:
        """
        Return a rollout's first s (see :meth:`period_function`) from its state x (nx,).

        The foot fully loaded and, with an actuation delay, every pending command the one at x (at
        rest there).
        """
        model, st = self.model, self.settings
        if not st.actuation_delay:
            return ca.vertcat(start, 1.0)
        bounds = effort_bounds(ca.DM(model.effort_limit), ca.DM(model.foot_joint_mask), 1.0,
                               st.cop_margin, ca.fmin, ca.fmax)
        command = control_torque(gains, start, desired, bounds, ca.fmin, ca.fmax,
                                 desired_effort=desired_effort)
        return ca.vertcat(start, 1.0, ca.repmat(command, st.actuation_delay, 1))

    @functools.cache
    def _horizon_function(self, push_joint: int) -> ca.Function:
        n_periods = self.settings.periods
        return self.period_function(push_joint).mapaccum('horizon', n_periods)

    @functools.cache
    def objective(self, push_joint: int, n_initial: int) -> ca.Function:
        """
        Total penalised cost over ``n_initial`` rollouts and its gradient in K.

        Inputs: K (nu × nx), x_d, u_d, X0 (nx × n_initial), force profile (3 × periods), point.
        Outputs: J, dJ/dK, paper cost, limit penalty, foot penalty.
        """
        model, st = self.model, self.settings
        n, nx, periods = model.nq, model.nx, st.periods
        gains = ca.MX.sym('K', n, nx)
        desired = ca.MX.sym('xd', nx)
        desired_effort = ca.MX.sym('ud', n)
        starts = ca.MX.sym('X0', nx, n_initial)
        profile = ca.MX.sym('profile', 3, periods)
        point = ca.MX.sym('point', 3)
        horizon = self._horizon_function(push_joint)
        cost = limits = foot = 0
        for i in range(n_initial):
            out = horizon(x=self.augmented_start(starts[:, i], gains, desired, desired_effort),
                          K=ca.repmat(gains, 1, periods), xd=ca.repmat(desired, 1, periods),
                          ud=ca.repmat(desired_effort, 1,
                                       periods), force=profile, point=ca.repmat(point, 1, periods),
                          )
            cost += ca.sum2(out['cost'])
            limits += ca.sum2(out['limits'])
            foot += ca.sum2(out['foot'])
        total = cost + st.limit_penalty * limits + st.foot_penalty * foot
        return ca.Function(
            f'objective_{push_joint}_{n_initial}',
            [gains, desired, desired_effort, starts, profile, point],
            [total, ca.gradient(total, gains), cost, limits, foot],
            ['K', 'xd', 'ud', 'X0', 'profile', 'point'],
            ['J', 'dJ', 'cost', 'limits', 'foot'],
            _COMPILED,
        )

    @functools.cache
    def simulator(self, push_joint: int) -> ca.Function:
        """Per-period traces of one rollout (compiled)."""
        model, st = self.model, self.settings
        n, nx, periods = model.nq, model.nx, st.periods
        gains = ca.MX.sym('K', n, nx)
        desired = ca.MX.sym('xd', nx)
        start = ca.MX.sym('x0', nx)
        profile = ca.MX.sym('profile', 3, periods)
        point = ca.MX.sym('point', 3)
        start_augmented = self.augmented_start(start, gains, desired, ca.DM.zeros(n))
        out = self._horizon_function(push_joint)(
            x=start_augmented, K=ca.repmat(gains, 1, periods), xd=ca.repmat(desired, 1, periods),
            ud=ca.DM.zeros(n, periods), force=profile, point=ca.repmat(point, 1, periods),
        )
        return ca.Function(
            f'simulate_{push_joint}',
            [gains, desired, start, profile, point],
            [ca.horzcat(start_augmented, out['x_next']), out['tau'], out['margins'], out['cost']],
            ['K', 'xd', 'x0', 'profile', 'point'],
            ['X', 'U', 'margins', 'costs'],
            _COMPILED,
        )

    def simulate(
        self, gains: np.ndarray, desired: np.ndarray, start: np.ndarray,
        profile: np.ndarray, point: PushPoint,
    ) -> Trajectory:
        """Roll out one closed loop and return its traces."""
        out = self.simulator(point.joint_id)(gains, desired, start, profile, point.local_point)
        augmented, torques, margins, costs = (np.array(o) for o in out)
        time = np.arange(augmented.shape[1]) * self.settings.control_period
        nx = self.model.nx
        return Trajectory(time, augmented[:nx], augmented[nx], torques, margins, costs.ravel())
