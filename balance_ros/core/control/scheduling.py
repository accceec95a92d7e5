"""
Gain scheduling (paper II-C): the table controller for the current or the last detected push.

No push known: the impulse table at size 0 (at ``rest_height``, forward).  A push that runs, not
yet classified: the constant table at its force while that has stayed within its direction's
``running_constant_force``, else the impulse table at its running impulse.  An impulse, once it
has ended and for ``impulse_hold`` seconds: the impulse table at its size, height and direction.
A constant push: the constant table at its size, height and direction; once it has ended, the
schedule moves from its last one to the next linearly over ``release_blend`` seconds (unless a
push runs meanwhile).  An impulse estimate with
force 0 is one that has ended (:class:`estimation.PushEstimator`); its hold counts from the first
such estimate.  Lookups interpolate the tables (:meth:`GainTable.lookup`), clamp pushes outside
them and say so, and carry the tables' recovery flags so a push in a region that does not recover
can be reported.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from balance_ros.core.control.gain_table import GainTable, periodic_weights
from balance_ros.core.control.law import Schedule
from balance_ros.core.dynamics.profile import RobotProfile
from balance_ros.core.errors import ConfigError, TableError
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.settings import NON_NEGATIVE, RobotSettings, setting
import numpy as np


@dataclass(frozen=True)
class SchedulerSettings(RobotSettings):
    """Parameters of the gain scheduler (the dynamic ones apply from the next estimate)."""

    impulse_table: str = setting(
        'gain_tables/sagittal_impulse.json',
        'gain table of impulsive pushes, absolute or relative to the package share directory')
    constant_table: str = setting(
        'gain_tables/sagittal_constant.json',
        'gain table of constant pushes, absolute or relative to the package share directory')
    impulse_hold: float = setting(
        10.0,
        "after an impulse ends, keep its gains this long (s): the paper's 'last detected push'; "
        'long enough for the slowest recovery in the tables (switching to the no-push gains '
        'mid-recovery can topple a robot that the impulse gains would have brought back)',
        NON_NEGATIVE, dynamic=True)
    running_constant_force: tuple[float, ...] = setting(
        (),
        'a push running and not yet classified is scheduled on the constant table at its force '
        'while its force estimate has stayed at most this gate (N) at its estimated direction, '
        'and from its first estimate above it until it ends on the impulse table at the running '
        'impulse (the larger of force x 0.1 s and the impulse so far): a weak push is served as '
        'the constant push it may be, which needs its lean at once, while an impulse that weak '
        'still recovers on those gains; a stronger one as the impulse it may be. n gates for the '
        'directions 0, 2 pi/n, ..., 2 pi (n - 1)/n (rad, the push direction), linear around the '
        'circle between them; one gate: every direction; empty: the impulse table always (a '
        "model's values are measured, config/tuning/<model>.yaml)",
        NON_NEGATIVE, dynamic=True)
    release_blend: float = setting(
        0.0,
        'after a constant push ends, move from its last gains, x_d and u_d to the next schedule '
        'linearly over this time (s), unless a push runs meanwhile (0: at once; then the no-push '
        'gains take the robot back from its lean at once, and the swing of their torques can put '
        "a centre of pressure past its sole within a period; a model's value is measured, "
        'config/tuning/<model>.yaml)', NON_NEGATIVE, dynamic=True)
    rest_height: float = setting(
        1.4918,
        'height (m) whose size-0 impulse gains are used when no push is known (default: the '
        "sagittal head, as the torque controller's startup gains)", NON_NEGATIVE, dynamic=True)


NOISY_IMPULSE_HOLD = 3.0
"""impulse_hold (s) for noisy joint readings.  On them a held impulse entry's gains keep the robot
shaking (the hip at 0.068 rad/s rms 4 s after a 1 N·s push under the realistic profile, above the
settle test's 0.05; 20 of the delay1 suite's 21 failing impulse sizes were such, not falls), which
the no-push gains calm: held 0.5, 1, 1.5 or 3 s (the longest tried), 31 or 32 of those 32 sizes
recover (README)."""


def running_gate(gates: tuple[float, ...], direction: float) -> float:
    """
    Return the running gate (N) at a push direction (rad).

    ``gates``: (n,) the gates at the directions 2 pi i / n, linear around the circle between them
    (``running_constant_force``); empty: 0, no push is served as constant while it runs.
    """
    if not gates:
        return 0.0
    axis = 2 * np.pi * np.arange(len(gates)) / len(gates)
    return sum(weight * gates[i] for i, weight in periodic_weights(axis, direction))


def scheduler_sensor_settings(settings: SchedulerSettings,
                              profile: RobotProfile) -> SchedulerSettings:
    """
    Return ``settings`` for the joint readings of a robot profile.

    For noisy readings no running gate (``running_constant_force`` empty: their filtered force
    rises over 40-50 ms, so a model's gate for exact readings runs strong impulses on constant
    gains for longer; a model's gate measured for noisy readings is its tuning file's,
    ``parameters.sensor_node_settings``) and NOISY_IMPULSE_HOLD.  Unchanged for exact readings.
    """
    if not profile.noisy_readings:
        return settings
    return replace(settings, running_constant_force=(), impulse_hold=NOISY_IMPULSE_HOLD)


@dataclass(frozen=True)
class TableSchedule(Schedule):
    """A schedule (K, x_d, u_d) for a push, and how it was found in the tables."""

    kind: PushKind
    size: float
    height: float
    direction: float
    clamped: tuple[str, ...]
    recovered_paper: bool
    recovered_physical: bool
    reason: str

    @property
    def recovers(self) -> bool:
        """Whether every table entry used recovers by both criteria."""
        return self.recovered_paper and self.recovered_physical


class GainScheduler:
    """Chooses the table and looks up the gains for each push estimate."""

    def __init__(self, model: ContactRobot, settings: SchedulerSettings,
                 impulse_table: GainTable, constant_table: GainTable) -> None:
        self.model = model
        self.settings = settings
        self._tables = {PushKind.IMPULSE: impulse_table, PushKind.CONSTANT: constant_table}
        for kind, table in self._tables.items():
            if table.kind is not kind:
                raise TableError(
                    f"{table.path or '<gain table>'}: holds {table.kind.value} pushes, "
                    f'but it was given as the {kind.value} table')
            table.check_model(model)
            if table.states != model.state_names:
                raise TableError(
                    f"{table.path or '<gain table>'}: state order {table.states} differs from "
                    f"the model's {model.state_names}")
        order = settings.joint_order(model.joint_names)
        self.joints = order.names
        """The command order of the joints (the ``joints`` parameter's, else the model's)."""
        self._order = order.model_indices
        self._stamp: float | None = None
        self.out_of_order = False
        """Whether the last estimate was older than the one before it."""
        self._ended: tuple[
            float, float] | None = None  # (onset, first stamp seen ended) of the kept impulse
        self._running: tuple[float, bool] | None = None  # (onset, force exceeded the gate)
        self._release: tuple[TableSchedule, float | None] | None = None
        """A constant push's last schedule and the first stamp seen after its end (None before)."""

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names in command order: each joint's position, then each joint's velocity."""
        joints = self.joints
        return tuple(f'{j}.position' for j in joints) + tuple(f'{j}.velocity' for j in joints)

    def in_command_order(self, schedule: Schedule) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K (efforts × states), x_d and u_d permuted from model order to the ``joints`` order."""
        n = self.model.nu
        states = np.concatenate([self._order, n + self._order])
        return (schedule.gains[np.ix_(self._order, states)], schedule.desired[states],
                schedule.efforts[self._order])

    def knowing_the_kind(self) -> GainScheduler:
        """
        Return this scheduler for estimates that know a running push's kind (an oracle's).

        Its ``running_constant_force`` empty: a running impulse is then an impulse, not ambiguous.
        """
        return GainScheduler(self.model, replace(self.settings, running_constant_force=()),
                             self._tables[PushKind.IMPULSE], self._tables[PushKind.CONSTANT])

    def rest(self, reason: str = 'no push') -> TableSchedule:
        """Return the no-push schedule: the impulse table at size 0."""
        return self._lookup(PushKind.IMPULSE, 0.0, self.settings.rest_height, 0.0, reason)

    def schedule(self, estimate: PushEstimate) -> TableSchedule:
        """
        Return the schedule for an estimate, taken in arrival order.

        Raises ConfigError for a stamp that is no time (< 0 s or beyond 2³¹ s).  An estimate older
        than the previous one is still scheduled (``out_of_order`` tells); time going back
        restarts an impulse hold.
        """
        if not 0 <= estimate.stamp < 2**31:
            raise ConfigError(
                f'estimate stamp {estimate.stamp} s is not a time between 0 and 2^31 s')
        self.out_of_order = self._stamp is not None and estimate.stamp < self._stamp
        self._stamp = estimate.stamp
        return self._released(estimate, self._chosen(estimate))

    def _chosen(self, estimate: PushEstimate) -> TableSchedule:
        """Return the table schedule for an estimate (before any release blend)."""
        if estimate.kind is None:
            self._ended = None
            return self.rest()
        if estimate.kind is PushKind.CONSTANT:
            self._ended = None
            return self._at(PushKind.CONSTANT, estimate, 'constant push')
        if estimate.force > 0:
            self._ended = None
            if self._serves_constant(estimate):
                return self._lookup(
                    PushKind.CONSTANT, estimate.force, estimate.height, estimate.direction,
                    'push running (not yet classified): constant table at its force')
            return self._at(PushKind.IMPULSE, estimate, 'impulse running')
        onset = estimate.stamp - estimate.elapsed
        if self._ended is None or abs(self._ended[0] -
                                      onset) > 1e-6 or estimate.stamp < self._ended[1]:
            self._ended = (onset, estimate.stamp)
        left = self.settings.impulse_hold - (estimate.stamp - self._ended[1])
        if left <= 0:
            return self.rest('impulse hold expired')
        return self._at(PushKind.IMPULSE, estimate, f'last impulse held ({left:.2f} s left)')

    def _released(self, estimate: PushEstimate, chosen: TableSchedule) -> TableSchedule:
        """
        Return ``chosen``, or within ``release_blend`` of a constant push's end a blend.

        From the push's last schedule to ``chosen``, by the time since the first estimate after
        it ended; a running push, or time going back, ends the blend.
        """
        if estimate.kind is PushKind.CONSTANT:
            self._release = (chosen, None)
            return chosen
        blend = self.settings.release_blend
        if self._release is None or estimate.force > 0 or blend <= 0:
            self._release = None
            return chosen
        last, since = self._release
        if since is None:
            since = estimate.stamp
            self._release = (last, since)
        weight = (estimate.stamp - since) / blend
        if not 0 <= weight < 1:
            self._release = None
            return chosen
        return TableSchedule(
            (1.0 - weight) * last.gains + weight * chosen.gains,
            (1.0 - weight) * last.desired + weight * chosen.desired,
            (1.0 - weight) * last.efforts + weight * chosen.efforts, chosen.kind, chosen.size,
            chosen.height, chosen.direction, tuple(dict.fromkeys(last.clamped + chosen.clamped)),
            last.recovered_paper and chosen.recovered_paper,
            last.recovered_physical and chosen.recovered_physical,
            f'{chosen.reason}; blended from the constant push that ended '
            f'({blend - (estimate.stamp - since):.2f} s left)')

    def _serves_constant(self, estimate: PushEstimate) -> bool:
        """Whether a running push's force estimate has stayed within its running gate."""
        onset = estimate.stamp - estimate.elapsed
        if self._running is None or abs(self._running[0] - onset) > 1e-6:
            self._running = (onset, False)
        if estimate.force > running_gate(self.settings.running_constant_force,
                                         estimate.direction):
            self._running = (onset, True)
        return not self._running[1]

    def _at(self, kind: PushKind, estimate: PushEstimate, reason: str) -> TableSchedule:
        return self._lookup(kind, estimate.size, estimate.height, estimate.direction, reason)

    def _lookup(self, kind: PushKind, size: float, height: float, direction: float,
                reason: str) -> TableSchedule:
        found = self._tables[kind].lookup(size, height, direction)
        return TableSchedule(found.gains, found.desired, found.u_desired, kind, size, height,
                             direction, found.clamped, found.recovered_paper,
                             found.recovered_physical, reason)
