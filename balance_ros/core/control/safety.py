"""
The torque controller's safety layer (ROS-free).

Input validation, lockstep pairing of joint states with the schedule, stale-input fallback and the
final torque guard.

:class:`SafeController` receives plain values from the node (stamps in seconds, wall times
from a steady clock) and returns an :class:`Output`: the command to publish, if any, and the
problems to report (``Problem``) or to end (``Cleared``); the node hands those to
``nodes.common.Diagnostics``, which publishes each problem once per episode.

Documented behaviours (each problem key below is one diagnostic episode, which ends with the
next good input of its kind: a valid joint state, gains, desired state or foot wrench, a
fresh foot wrench, a command paired in time, a finite torque):

* Joint states, desired states: names matched to the model's joints by name, in any order;
  unknown, missing or duplicate names, a velocity or position list of the wrong length, or a
  non-finite value reject the message (``joint state rejected`` / ``desired state rejected``).
  A desired state's efforts are u_d (one per name, or none: zeros).
* Joint states stamped at or before the last one used are dropped (``joint state out of
  order``).  A rejected or dropped joint state gets no command.
* Gains: the first two layout labels (``interfaces.gain_labels``) name efforts and states; K is
  mapped by name into the model order.  Unknown, missing or duplicate names, dimension sizes
  that do not match the labels, a data length that does not match the dimensions, or a
  non-finite gain reject the message (``gains rejected``); the last valid gains stay in use.
* The command is u = clip(u_d − K(x − x_d)) (``law.control_torque``), clipped per foot
  (``law.FootClip``): each foot's joints to margin × min(limit, lever × that foot's normal
  force); with ``predict_foot_load``, on the lower of the measured normal force and the one the
  command will leave (the load response at the upright posture times the change from the
  previous command).
* Startup: until valid gains / a valid desired state arrive, the startup table's entry for
  no push (size 0 at the head, direction 0) is used (its K, x_d and u_d), so the robot balances
  from the first joint state without the scheduler.
* Schedules: gains and a desired state make one schedule, stamped with the desired state's
  stamp (the joint state the scheduler computed it from).  Gains stamped in an optional third
  layout dimension (``interfaces.stamp_label``, as the shipped scheduler sends them) pair with
  the desired state of the same stamp, whichever arrives first (topics are not ordered with
  each other); unstamped gains (another scheduler) apply at once to every schedule held, and a
  desired state pairs with the newest of them.
* ``mode`` ``lockstep`` (one hop, deterministic): the joint state stamped t_{k+1} is commanded
  with the schedule computed from the previous commanded joint state (stamped t_k): the newest
  held schedule stamped ≤ t_k (if all are newer, the newest), and with each foot's wrench of its
  own stamp t_{k+1} (the simulator publishes them together, but DDS orders no two topics).  It
  goes out at once when a schedule stamped ≥ t_k and those wrenches are held (in a healthy loop
  the schedule arrived during the previous period), else as soon as the missing ones arrive, or
  at the first timer tick after ``schedule_timeout`` (wall) with the newest held (``schedule
  late``, or ``foot wrench late`` when only wrenches were missing).  When a newer schedule is
  held but not that of t_k (lost on its way), the command uses the newest older one and reports
  ``schedule lost``.  Only feet that have sent a
  valid wrench are waited for (a stack without a foot's sensor is not held up).  A joint state
  arriving while another still waits replaces it and is commanded at once (late).  The first
  joint state (and the first after a stale episode) does not wait for a schedule: it uses the
  newest held.  core/control/closed_loop.py runs the same rule offline.
* ``mode`` ``realtime`` (hardware): every joint state is commanded at once with the newest
  schedule held; one stamped more than ``schedule_age_periods`` control periods before the
  joint state is too old: the startup (no-push) schedule is used instead and ``schedule
  stale`` is reported, until a fresh schedule arrives.
* Each foot's normal force is F_z of its latest finite wrench (the sensor frame's z, up for a foot
  on the ground), used when its stamp is within ``foot_load_timeout`` control periods of the joint
  state's stamp.  Otherwise (never received, or old) that foot's joints are clipped as if its
  normal force were ``min(stale_foot_load × its upright normal force, its last valid one)``
  (``foot load stale``, naming the feet).  A wrench with a non-finite component is ignored
  (``foot wrench rejected``).
* Stale joint states: no valid joint state for ``stale_periods`` control periods of ROS-clock
  time (checked at each timer tick, one per control period) → a fallback command every tick
  (``joint states stale``): ``damping`` gives τ = u_d − D v_last (u_d: the desired efforts in
  use, e.g. the lateral knees' preload) while the last valid velocity is younger than
  ``damping_periods`` periods, then u_d; ``zero`` gives zero torque.  Fallback
  torques are clipped with the stale foot load.  After a stale episode the next valid joint
  state is accepted whatever its stamp (a restarted simulator is followed).  Nothing is
  published before the first valid joint state.
* Every command is finite and within ±effort limits: a final guard replaces a non-finite
  torque vector by zeros (``torque not finite``) and clips to the URDF effort limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
import math
from typing import Any

from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.control.law import FootClip, Schedule
from balance_ros.core.errors import ConfigError, TableError
from balance_ros.core.io.interfaces import parse_gain_labels, parse_stamp_label
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.joints import name_indices
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.settings import (
    NON_NEGATIVE, POSITIVE, Range, require, RobotSettings, setting,
)
import numpy as np

JOINT_REJECTED = 'joint state rejected'
OUT_OF_ORDER = 'joint state out of order'
STALE = 'joint states stale'
GAINS_REJECTED = 'gains rejected'
DESIRED_REJECTED = 'desired state rejected'
WRENCH_REJECTED = 'foot wrench rejected'
FOOT_STALE = 'foot load stale'
SCHEDULE_LATE = 'schedule late'
SCHEDULE_LOST = 'schedule lost'
WRENCH_LATE = 'foot wrench late'
SCHEDULE_STALE = 'schedule stale'
TORQUE_NOT_FINITE = 'torque not finite'

FALLBACKS = ('damping', 'zero')
MODES = ('lockstep', 'realtime')
HELD_SCHEDULES = 16
"""Received schedules kept for the lockstep pairing (the scheduler is at most this many periods
ahead)."""


@dataclass(frozen=True)
class ControllerSettings(RobotSettings):
    """
    Parameters of the torque controller node.

    (the dynamic ones apply from the next input or tick).
    """

    startup_table: str = setting(
        'gain_tables/sagittal_impulse.json',
        "gain table whose no-push entry (size 0 at the head) is used until the scheduler's gains "
        'and desired state arrive; absolute or relative to the package share directory')
    stale_periods: int = setting(
        5,
        'no valid joint state for this many control periods (ROS clock: sim time under '
        'use_sim_time) → fallback',
        Range(1), dynamic=True)
    mode: str = setting(
        'lockstep',
        "'lockstep': command the joint state of t_k+1 with the schedule computed from t_k (one "
        "hop, deterministic); 'realtime': command every joint state at once with the newest "
        'schedule')
    schedule_timeout: float = setting(
        0.05,
        'lockstep: wall seconds to wait for the schedule of the previous joint state and each '
        "foot's wrench of its own stamp before commanding with the newest held", POSITIVE,
        dynamic=True)
    schedule_age_periods: int = setting(
        10,
        'realtime: a schedule stamped more than this many control periods before the joint state '
        'is stale; the startup (no-push) schedule is used instead', Range(1), dynamic=True)
    cop_margin: float = setting(
        0.95,
        "each foot's joints are clipped to this margin x min(effort limit, sole lever x the "
        "foot's "
        'measured normal force)', Range(0.0, 1.0, open_low=True), dynamic=True)
    predict_foot_load: bool = setting(
        False,
        "clip on the lower of each foot's measured normal force and the one the command will "
        'leave (its load response at the upright posture x the change from the previous command)')
    foot_load_timeout: int = setting(
        5,
        'a foot wrench stamped more than this many control periods from the joint state is stale',
        Range(0), dynamic=True)
    stale_foot_load: float = setting(
        0.5,
        "while a foot's wrench is stale, its clip assumes this fraction of its upright normal "
        'force (never more than its last valid one)', Range(0.0, 1.0), dynamic=True)
    fallback: str = setting('damping', "command while joint states are stale: 'damping' or 'zero'",
                            dynamic=True)
    damping: float = setting(20.0,
                             'damping gain D (N m s/rad) of the fallback tau = u_d - D v_last',
                             NON_NEGATIVE, dynamic=True)
    damping_periods: int = setting(
        20,
        'the damping fallback uses the last valid velocity until it is this many control periods '
        'old (wall time), then commands the desired efforts u_d alone (at least stale_periods)',
        Range(1), dynamic=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.startup_table, str) and self.startup_table != '', 'startup_table',
                self.startup_table, 'must be a gain table path')
        require(self.mode in MODES, 'mode', self.mode, f'must be one of {MODES}')
        require(self.fallback in FALLBACKS, 'fallback', self.fallback,
                f'must be one of {FALLBACKS}')
        require(self.damping_periods >= self.stale_periods, 'damping_periods',
                self.damping_periods, f'must be at least stale_periods ({self.stale_periods})')


@dataclass(frozen=True)
class Problem:
    """A problem to report (a diagnostic episode starts unless one is already open)."""

    key: str
    message: str
    error: bool = False
    values: dict[str, Any] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class Cleared:
    """A problem that is over (its episode ends if one is open)."""

    key: str


Event = Problem | Cleared


@dataclass(frozen=True)
class Output:
    """
    What the node does after an input.

    Publish ``command`` (torques in the ``joints`` parameter order) unless it is None, and report
    ``events``.
    """

    command: np.ndarray | None
    events: tuple[Event, ...] = ()


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ConfigError(f'{what}: non-finite values {array.tolist()}')
    return array


def match_joint_state(names: Sequence[str], positions: Sequence[float],
                      velocities: Sequence[float],
                      expected_joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities in the order of ``expected_joints``, matched by name."""
    for label, values in (('positions', positions), ('velocities', velocities)):
        if len(values) != len(names):
            raise ConfigError(f'joint state: {len(names)} names but {len(values)} {label}')
    index = name_indices(names, expected_joints, 'joint state')
    q = _finite(positions, 'joint state positions')[index]
    v = _finite(velocities, 'joint state velocities')[index]
    return q, v


def match_gains(labels: Sequence[str], sizes: Sequence[int], data: Sequence[float], offset: int,
                joints: Sequence[str], states: Sequence[str]) -> tuple[np.ndarray, float | None]:
    """
    K (len(joints) × len(states)) from a row-major gains message, rows and columns by name.

    And its schedule stamp (s) from an optional third dimension of size 1
    (``interfaces.stamp_label``).
    """
    if len(labels) not in (2, 3) or len(sizes) != len(labels):
        raise ConfigError(
            f'gains: {len(labels)} layout dimensions, expected 2 (efforts, states) and '
            'optionally a stamp')
    stamp = None
    if len(labels) == 3:
        if sizes[2] != 1:
            raise ConfigError(f'gains: the stamp dimension has size {sizes[2]}, expected 1')
        stamp = parse_stamp_label(labels[2])
    efforts, columns = parse_gain_labels((labels[0], labels[1]))
    if (len(efforts), len(columns)) != tuple(sizes[:2]):
        raise ConfigError(f'gains: dimension sizes {list(sizes[:2])} do not match the labels '
                          f'({len(efforts)} efforts, {len(columns)} states)')
    if offset < 0 or len(data) != offset + len(efforts) * len(columns):
        raise ConfigError(f'gains: {len(data)} values with offset {offset} for a '
                          f'{len(efforts)}x{len(columns)} matrix')
    rows = name_indices(efforts, joints, 'gains efforts')
    cols = name_indices(columns, states, 'gains states')
    matrix = _finite(data[offset:], 'gains').reshape(len(efforts), len(columns))
    return matrix[np.ix_(rows, cols)], stamp


def foot_clip(statics: Statics, cop_margin: float | None, predict_foot_load: bool) -> FootClip:
    """
    Return the clip of the feet of ``statics``' robot (``law.FootClip``).

    On the measured loads, or with ``predict_foot_load`` also on the ones a command will leave:
    the load response at the upright posture under its efforts.
    """
    model, upright = statics.robot, statics.upright
    response = (statics.dynamics.load_response(upright.state, upright.efforts)
                if predict_foot_load else None)
    return FootClip(np.asarray(model.effort_limit, dtype=float), model.foot_levers(), cop_margin,
                    response)


def guard_torque(tau: np.ndarray, effort_limit: np.ndarray) -> tuple[np.ndarray, bool]:
    """τ clipped to ±effort limit, or zeros and False if any entry is not finite."""
    tau = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(tau)):
        return np.zeros_like(effort_limit), False
    return np.clip(tau, -effort_limit, effort_limit), True


def fallback_torque(mode: str, damping: float, efforts: np.ndarray, velocity: np.ndarray | None,
                    bounds: np.ndarray) -> np.ndarray:
    """
    Fallback command (nu,): for 'damping' the desired efforts u_d (nu,) − D v.

    (without a velocity: u_d alone), clipped to ±bounds; for 'zero' zeros.
    """
    if mode != 'damping':
        return np.zeros_like(bounds)
    with np.errstate(all='ignore'):
        tau = efforts if velocity is None else efforts - damping * velocity
        return np.clip(tau, -bounds, bounds)


def match_efforts(names: Sequence[str], efforts: Sequence[float],
                  expected_joints: Sequence[str]) -> np.ndarray:
    """
    Return a desired state's efforts u_d in the order of ``expected_joints``; none at all.

    Zeros.
    """
    if len(efforts) == 0:
        return np.zeros(len(expected_joints))
    if len(efforts) != len(names):
        raise ConfigError(
            f'desired state: {len(names)} names but {len(efforts)} efforts (give one per name, or '
            'none)'
        )
    return _finite(efforts, 'desired state efforts')[name_indices(names, expected_joints,
                                                                  'desired state')]


def startup_schedule(table: GainTable, model: ContactRobot) -> Schedule:
    """
    Return the table's no-push schedule.

    Size 0, at the head, direction 0 (TableError if it does not fit).
    """
    table.check_model(model)
    if table.states != model.state_names:
        raise TableError(
            f"{table.path}: state order {table.states} differs from the model's "
            f'{model.state_names}'
        )
    lookup = table.lookup(0.0, model.head_height(), 0.0)
    return Schedule(lookup.gains, lookup.desired, lookup.u_desired)


def _newest(waiting: dict[float, Any]) -> dict[float, Any]:
    """Return the HELD_SCHEDULES newest entries of a stamp-keyed dict."""
    return dict(sorted(waiting.items())[-HELD_SCHEDULES:])


@dataclass(frozen=True)
class _Pending:
    """
    A joint state waiting (lockstep) for its inputs.

    A schedule stamped at least ``needs`` (-inf: none) and each foot's wrench of its ``stamp``;
    it is commanded with the newest schedule stamped ≤ ``until``.
    """

    stamp: float
    state: np.ndarray
    wall: float
    needs: float
    until: float


class SafeController:
    """
    The controller's state machine; every method returns what to publish and report.

    Stamps are message stamps in seconds (finite: builtin Time), ``now`` is steady wall time
    (the schedule timeout), ``clock`` the node's ROS clock (staleness): sim time under
    use_sim_time, so a lockstep simulator that waits for a slow loop never looks stale, while
    a silent robot (or a realtime simulator) does.  ``clock`` defaults to ``now``.
    """

    def __init__(self, settings: ControllerSettings, model: ContactRobot,
                 startup: Schedule) -> None:
        self._settings = settings
        self._model = model
        # command entry c is model joint _command_index[c]
        self._command_index = settings.joint_order(model.joint_names).model_indices
        self._limit = np.asarray(model.effort_limit, dtype=float)
        self._feet = tuple(c.name for c in model.contacts)
        statics = Statics(model)
        upright = statics.upright.wrenches
        self._upright_normal = np.array([upright[name][2] for name in self._feet])
        self._clip = foot_clip(statics, settings.cop_margin, settings.predict_foot_load)
        self._previous_command: np.ndarray | None = None
        """The last command (model order), that the next measured loads are under."""
        self._startup = Schedule(*(np.array(a, dtype=float)
                                   for a in (startup.gains, startup.desired, startup.efforts)))
        self._gains = self._startup.gains.copy()
        """The newest valid unstamped gains (in use at once; a desired state without
        stamped gains pairs with them)."""
        self._stamped_gains: dict[float, np.ndarray] = {}
        """Stamped gains waiting for their desired state."""
        self._stamped_desired: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        """Desired states (x_d, u_d) waiting for their stamped gains."""
        self._stamping = False
        """Whether stamped gains were received: then every desired state waits for its own."""
        self._held: list[tuple[float, Schedule]] = []
        """Received schedules (stamp, schedule), oldest first, at most HELD_SCHEDULES."""
        self._active = self._startup
        self._normal = np.full(len(self._feet), np.nan)  # nan: no valid wrench yet
        self._wrench_stamp = np.full(len(self._feet), np.nan)
        self._last_stamp: float | None = None
        self._last_clock: float | None = None
        self._last_velocity: np.ndarray | None = None
        self._pending: _Pending | None = None

    def reconfigure(self, settings: ControllerSettings) -> None:
        """
        Use ``settings`` from the next input or tick on.

        A run-time change of the fields marked dynamic (the others shaped this controller and must
        stay those it was built with).
        """
        self._settings = settings
        self._clip = replace(self._clip, cop_margin=settings.cop_margin)

    @property
    def feet(self) -> tuple[str, ...]:
        """Return the feet whose wrenches the controller takes (model contact order)."""
        return self._feet

    @property
    def schedule(self) -> Schedule:
        """Return the newest valid schedule held (gains, desired state, desired efforts)."""
        latest = self._held[-1][1] if self._held else Schedule(self._gains, self._active.desired,
                                                               self._active.efforts)
        return Schedule(latest.gains.copy(), latest.desired.copy(), latest.efforts.copy())

    def on_gains(self, labels: Sequence[str], sizes: Sequence[int], data: Sequence[float],
                 offset: int) -> Output:
        """
        Return a gains message (layout labels and sizes, data, data offset).

        Stamped gains wait for the desired state of their stamp, unstamped ones pair with the next
        desired state.
        """
        try:
            gains, stamp = match_gains(labels, sizes, data, offset, self._model.joint_names,
                                       self._model.state_names)
        except ConfigError as exc:
            return Output(None, (Problem(GAINS_REJECTED, f'kept the last valid gains: {exc}',
                                         values={'reason': str(exc)}),))
        events: list[Event] = [Cleared(GAINS_REJECTED)]
        if stamp is None:  # a scheduler that does not stamp its gains: they apply at once
            self._gains = gains
            self._active = Schedule(gains, self._active.desired, self._active.efforts)
            self._held = [(t, Schedule(gains, h.desired, h.efforts)) for t, h in self._held]
            return Output(None, tuple(events))
        self._stamping = True
        if stamp in self._stamped_desired:
            desired, efforts = self._stamped_desired.pop(stamp)
            return self._hold(stamp, Schedule(gains, desired, efforts), events)
        self._stamped_gains = _newest({**self._stamped_gains, stamp: gains})
        return Output(None, tuple(events))

    def on_desired(self, stamp: float, names: Sequence[str], positions: Sequence[float],
                   velocities: Sequence[float], efforts: Sequence[float] = ()) -> Output:
        """
        Return a desired state (x_d, and u_d in its efforts: none means zeros).

        Paired with its gains into the schedule stamped ``stamp``; commands a waiting joint state
        it completes.
        """
        try:
            q, v = match_joint_state(names, positions, velocities, self._model.joint_names)
            u = match_efforts(names, efforts, self._model.joint_names)
        except ConfigError as exc:
            return Output(None,
                          (Problem(DESIRED_REJECTED, f'kept the last valid desired state: {exc}',
                                   values={'reason': str(exc), 'stamp': stamp}), ))
        events: list[Event] = [Cleared(DESIRED_REJECTED)]
        desired = np.concatenate([q, v])
        if stamp in self._stamped_gains:
            return self._hold(stamp, Schedule(self._stamped_gains.pop(stamp), desired, u), events)
        if self._stamping:  # a stamping scheduler: its gains are on their way
            self._stamped_desired = _newest({**self._stamped_desired, stamp: (desired, u)})
            return Output(None, tuple(events))
        return self._hold(stamp, Schedule(self._gains.copy(), desired, u), events)

    def _hold(self, stamp: float, schedule: Schedule, events: list[Event]) -> Output:
        """Keep a complete schedule; command a waiting joint state it completes."""
        self._held = [(t, h) for t, h in self._held if t < stamp
                      ][-(HELD_SCHEDULES - 1):] + [(stamp, schedule)]
        return self._release(events)

    def _missing(self, pending: _Pending) -> tuple[bool, list[str]]:
        """Return whether a waiting joint state lacks its schedule, and the feet it lacks."""
        schedule = bool(self._held) and self._held[-1][0] < pending.needs
        feet = [foot for foot, stamp in zip(self._feet, self._wrench_stamp)
                if stamp < pending.stamp]  # exact: both from one stamp; nan: never heard from
        return schedule, feet

    def _release(self, events: list[Event]) -> Output:
        """Command the waiting joint state if its schedule and foot wrenches are held."""
        pending = self._pending
        if pending is None or self._missing(pending) != (False, []):
            return Output(None, tuple(events))
        self._pending = None
        events += [Cleared(SCHEDULE_LATE), Cleared(WRENCH_LATE)]
        used = max((t for t, _ in self._held if t <= pending.until), default=math.inf)
        if used < pending.needs:  # a newer schedule came, but not this joint state's
            events.append(Problem(
                SCHEDULE_LOST, f'no schedule stamped {pending.needs} arrived (a newer one did): '
                f'commanded the joint state stamped {pending.stamp} with the one stamped {used}',
                values={'stamp': pending.stamp, 'used': used}))
        else:
            events.append(Cleared(SCHEDULE_LOST))
        return self._command(pending.stamp, pending.state, self._schedule_until(pending.until),
                             events)

    def on_foot_wrench(self, foot: str, stamp: float, wrench: Sequence[float]) -> Output:
        """Return a foot's wrench (force xyz, torque xyz in its sensor frame) stamped ``stamp``."""
        index = self._feet.index(foot)
        values = np.asarray(wrench, dtype=float)
        if not np.all(np.isfinite(values)):
            return Output(None, (Problem(
                WRENCH_REJECTED, f'ignored a wrench of {foot} with values {values.tolist()}',
                values={'foot': foot, 'stamp': stamp}), ))
        self._normal[index] = values[2]
        self._wrench_stamp[index] = stamp
        return self._release([Cleared(WRENCH_REJECTED)])

    def on_joint_state(self, stamp: float, names: Sequence[str], positions: Sequence[float],
                       velocities: Sequence[float], now: float,
                       clock: float | None = None) -> Output:
        """
        Return a joint state received at wall time ``now``.

        Commands it unless it must wait for its schedule.
        """
        try:
            q, v = match_joint_state(names, positions, velocities, self._model.joint_names)
        except ConfigError as exc:
            return Output(None, (Problem(JOINT_REJECTED, f'no command: {exc}',
                                         values={'reason': str(exc), 'stamp': stamp}),))
        previous = self._last_stamp
        if previous is not None and stamp <= previous:
            return Output(
                None, (Problem(OUT_OF_ORDER, f'dropped a joint state stamped {stamp} (last used '
                               f'{previous})', values={'stamp': stamp, 'last': previous}), ))
        self._last_stamp, self._last_clock, self._last_velocity = (
            stamp, now if clock is None else clock, v)
        events: list[Event] = [Cleared(JOINT_REJECTED), Cleared(OUT_OF_ORDER), Cleared(STALE)]
        state = np.concatenate([q, v])
        if self._settings.mode == 'realtime':
            return self._command(stamp, state, self._fresh_schedule(stamp, events), events)
        if self._pending is not None:
            waited, self._pending = self._pending, None
            events.append(self._late(waited, 'a newer joint state arrived before them'))
            return self._command(stamp, state, self._schedule_until(stamp), events)
        first = previous is None or not self._held
        self._pending = _Pending(stamp, state, now, -math.inf if first else previous,
                                 math.inf if first else previous)
        return self._release(events)

    def tick(self, now: float, clock: float | None = None) -> Output:
        """
        Return the control-period timer at wall time ``now``.

        Schedule timeout, stale detection, fallback.
        """
        settings = self._settings
        if self._pending is not None:
            if now - self._pending.wall < settings.schedule_timeout:
                return Output(None)
            pending, self._pending = self._pending, None
            return self._command(
                pending.stamp, pending.state, self._schedule_until(pending.until),
                [self._late(pending, f'not within {settings.schedule_timeout} s')])
        if self._last_clock is None:
            return Output(None)
        age = (now if clock is None else clock) - self._last_clock
        if age < settings.stale_periods * settings.control_period:
            return Output(None)
        self._last_stamp = None
        fresh = age < settings.damping_periods * settings.control_period
        velocity = self._last_velocity if fresh else None
        bounds = self._clip.bounds(self._stale_normals(np.ones(len(self._feet), dtype=bool)))
        tau = fallback_torque(settings.fallback, settings.damping, self._active.efforts, velocity,
                              bounds)
        problem = Problem(STALE,
                          f'no valid joint state for {age:.3f} s: {settings.fallback} fallback',
                          error=True, values={'age': age, 'fallback': settings.fallback})
        return self._publish(tau, [problem])

    def _schedule_until(self, stamp: float) -> Schedule:
        """
        Return the newest held schedule stamped ≤ ``stamp`` (older ones are dropped).

        When every held one is newer (a scheduler whose stamps are not joint-state stamps), the
        newest held.
        """
        older = [i for i, (t, _) in enumerate(self._held) if t <= stamp]
        if older:
            self._active = self._held[older[-1]][1]
            del self._held[: older[-1]]
        elif self._held:
            self._active = self._held[-1][1]
            del self._held[:-1]
        return self._active

    def _fresh_schedule(self, stamp: float, events: list[Event]) -> Schedule:
        """
        Realtime: the newest held schedule.

        Or the startup one when it is too old (``schedule stale``).
        """
        settings = self._settings
        newest = self._schedule_until(math.inf)
        age = stamp - self._held[-1][0] if self._held else 0.0
        if age <= settings.schedule_age_periods * settings.control_period:
            events.append(Cleared(SCHEDULE_STALE))
            return newest
        events.append(
            Problem(
                SCHEDULE_STALE, f'newest schedule is {age:.3f} s older than the joint state: '
                'startup (no-push) schedule', values={'stamp': stamp, 'age': age}))
        return self._startup

    def _late(self, pending: _Pending, why: str) -> Problem:
        """Return the problem of a joint state commanded without all its inputs."""
        schedule, feet = self._missing(pending)
        lacking = (['its schedule'] if schedule else []) + [f'the wrench of {f}' for f in feet]
        return Problem(
            SCHEDULE_LATE if schedule else WRENCH_LATE,
            f'commanded the joint state of {pending.stamp} with the newest inputs held: '
            f"{' and '.join(lacking)} did not arrive ({why})",
            values={'stamp': pending.stamp, 'feet': ','.join(feet)})

    def _stale_normals(self, stale: np.ndarray) -> np.ndarray:
        """
        Each foot's normal force for the clip.

        The measured one, or for a ``stale`` foot the fraction ``stale_foot_load`` of its upright
        one (never more than its last valid one).
        """
        assumed = self._settings.stale_foot_load * self._upright_normal
        return np.where(stale, np.fmin(assumed, self._normal), self._normal)

    def _command(self, stamp: float, state: np.ndarray, schedule: Schedule,
                 events: list[Event]) -> Output:
        timeout = self._settings.foot_load_timeout * self._settings.control_period
        with np.errstate(invalid='ignore'):
            stale = ~(np.abs(stamp - self._wrench_stamp) <= timeout + 1e-9)
        normals = self._stale_normals(stale)
        if stale.any():
            feet = [f for f, s in zip(self._feet, stale) if s]
            events.append(
                Problem(
                    FOOT_STALE, f"no wrench of {', '.join(feet)} within {timeout} s of {stamp}: "
                    'their joints clipped at normal force(s) '
                    f'{normals[stale].round(3).tolist()} N',
                    values={'stamp': stamp, 'feet': ','.join(feet)}))
        else:
            events.append(Cleared(FOOT_STALE))
        with np.errstate(all='ignore'):
            tau = self._clip.command(schedule, state, normals, self._previous_command)
        return self._publish(tau, events)

    def _publish(self, tau: np.ndarray, events: list[Event]) -> Output:
        safe, finite = guard_torque(tau, self._limit)
        self._previous_command = safe
        events.append(Cleared(TORQUE_NOT_FINITE) if finite else Problem(
            TORQUE_NOT_FINITE, 'commanded zero torque instead of a non-finite one', error=True,
            values={'torque': np.asarray(tau).tolist()}))
        return Output(safe[self._command_index], tuple(events))
