"""The torque controller's safety layer (ROS-free): input validation, lockstep pairing of
joint states with the schedule, stale-input fallback and the final torque guard.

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
* Gains: the two layout labels (``interfaces.gain_labels``) name efforts and states; K is
  mapped by name into the model order.  Unknown, missing or duplicate names, dimension sizes
  that do not match the labels, a data length that does not match the dimensions, or a
  non-finite gain reject the message (``gains rejected``); the last valid gains stay in use.
* The command is u = clip(u_d − K(x − x_d)) (``law.control_torque``), clipped per foot
  (``law.foot_bounds``): each foot's joints to margin × min(limit, lever × that foot's normal force).
* Startup: until valid gains / a valid desired state arrive, the startup table's entry for
  no push (size 0 at the head, direction 0) is used (its K, x_d and u_d), so the robot balances
  from the first joint state without the scheduler.
* Lockstep pairing: once a desired state has been received, the command for a joint state
  stamped t_k goes out as soon as a desired state stamped ≥ t_k is held, else at the first
  timer tick after ``schedule_timeout`` (wall) with the latest schedule (``schedule late``).
  A joint state arriving while another still waits replaces it and is commanded at once with
  the latest schedule (``schedule late``: the scheduler is more than a period behind).  Before
  any desired state there is no scheduler to wait for: commands go out at once.  The latest
  valid gains and desired state are held whatever their stamps (gains carry none).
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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.errors import ConfigError, TableError
from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.io.interfaces import parse_gain_labels
from balance_ros.core.model.joints import name_indices
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.settings import RobotSettings, positive, require, setting

JOINT_REJECTED = "joint state rejected"
OUT_OF_ORDER = "joint state out of order"
STALE = "joint states stale"
GAINS_REJECTED = "gains rejected"
DESIRED_REJECTED = "desired state rejected"
WRENCH_REJECTED = "foot wrench rejected"
FOOT_STALE = "foot load stale"
SCHEDULE_LATE = "schedule late"
TORQUE_NOT_FINITE = "torque not finite"

FALLBACKS = ("damping", "zero")


def _count(name: str, value: Any, minimum: int) -> None:
    require(isinstance(value, int) and not isinstance(value, bool) and value >= minimum, name, value,
            f"must be an integer >= {minimum}")


def _fraction(name: str, value: Any, low_open: bool) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value) and value <= 1.0
    ok = ok and (value > 0.0 if low_open else value >= 0.0)
    require(ok, name, value, "must be in (0, 1]" if low_open else "must be in [0, 1]")


@dataclass(frozen=True)
class ControllerSettings(RobotSettings):
    """Parameters of the torque controller node."""

    startup_table: str = setting(
        "gain_tables/sagittal_impulse.json",
        "gain table whose no-push entry (size 0 at the head) is used until the scheduler's gains "
        "and desired state arrive; absolute or relative to the package share directory")
    stale_periods: int = setting(5, "no valid joint state for this many control periods (ROS clock: sim time under use_sim_time) → fallback")
    schedule_timeout: float = setting(
        0.05, "wall seconds to wait for a desired state stamped >= the joint state's before commanding "
              "with the latest schedule")
    cop_margin: float = setting(
        0.95, "each foot's joints are clipped to this margin x min(effort limit, sole lever x the foot's "
              "measured normal force)")
    foot_load_timeout: int = setting(
        5, "a foot wrench stamped more than this many control periods from the joint state is stale")
    stale_foot_load: float = setting(
        0.5, "while a foot's wrench is stale, its clip assumes this fraction of its upright normal force "
             "(never more than its last valid one)")
    fallback: str = setting("damping", "command while joint states are stale: 'damping' or 'zero'")
    damping: float = setting(20.0, "damping gain D (N m s/rad) of the fallback tau = u_d - D v_last")
    damping_periods: int = setting(
        20, "the damping fallback uses the last valid velocity until it is this many control periods old "
            "(wall time), then commands the desired efforts u_d alone")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.startup_table, str) and self.startup_table != "", "startup_table",
                self.startup_table, "must be a gain table path")
        _count("stale_periods", self.stale_periods, 1)
        positive("schedule_timeout", self.schedule_timeout)
        _fraction("cop_margin", self.cop_margin, low_open=True)
        _count("foot_load_timeout", self.foot_load_timeout, 0)
        _fraction("stale_foot_load", self.stale_foot_load, low_open=False)
        require(self.fallback in FALLBACKS, "fallback", self.fallback, f"must be one of {FALLBACKS}")
        require(isinstance(self.damping, (int, float)) and math.isfinite(self.damping) and self.damping >= 0,
                "damping", self.damping, "must be a finite number >= 0")
        _count("damping_periods", self.damping_periods, self.stale_periods)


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
    """What the node does after an input: publish ``command`` (torques in the ``joints``
    parameter order) unless it is None, and report ``events``."""

    command: np.ndarray | None
    events: tuple[Event, ...] = ()


@dataclass(frozen=True)
class Schedule:
    """Gains K (nu × nx), desired state x_d (nx,) and desired efforts u_d (nu,), in model order."""

    gains: np.ndarray
    desired: np.ndarray
    efforts: np.ndarray


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{what}: non-finite values {array.tolist()}")
    return array


def match_joint_state(names: Sequence[str], positions: Sequence[float], velocities: Sequence[float],
                      expected_joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities in the order of ``expected_joints``, matched by name."""
    for label, values in (("positions", positions), ("velocities", velocities)):
        if len(values) != len(names):
            raise ConfigError(f"joint state: {len(names)} names but {len(values)} {label}")
    index = name_indices(names, expected_joints, "joint state")
    q = _finite(positions, "joint state positions")[index]
    v = _finite(velocities, "joint state velocities")[index]
    return q, v


def match_gains(labels: Sequence[str], sizes: Sequence[int], data: Sequence[float], offset: int,
                joints: Sequence[str], states: Sequence[str]) -> np.ndarray:
    """K (len(joints) × len(states)) from a row-major gains message, rows and columns by name."""
    if len(labels) != 2 or len(sizes) != 2:
        raise ConfigError(f"gains: {len(labels)} layout dimensions, expected 2 (efforts, states)")
    efforts, columns = parse_gain_labels((labels[0], labels[1]))
    if (len(efforts), len(columns)) != tuple(sizes):
        raise ConfigError(f"gains: dimension sizes {list(sizes)} do not match the labels "
                          f"({len(efforts)} efforts, {len(columns)} states)")
    if offset < 0 or len(data) != offset + len(efforts) * len(columns):
        raise ConfigError(f"gains: {len(data)} values with offset {offset} for a "
                          f"{len(efforts)}x{len(columns)} matrix")
    rows = name_indices(efforts, joints, "gains efforts")
    cols = name_indices(columns, states, "gains states")
    matrix = _finite(data[offset:], "gains").reshape(len(efforts), len(columns))
    return matrix[np.ix_(rows, cols)]


def guard_torque(tau: np.ndarray, effort_limit: np.ndarray) -> tuple[np.ndarray, bool]:
    """τ clipped to ±effort limit, or zeros and False if any entry is not finite."""
    tau = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(tau)):
        return np.zeros_like(effort_limit), False
    return np.clip(tau, -effort_limit, effort_limit), True


def fallback_torque(mode: str, damping: float, efforts: np.ndarray, velocity: np.ndarray | None,
                    bounds: np.ndarray) -> np.ndarray:
    """Fallback command (nu,): for 'damping' the desired efforts u_d (nu,) − D v (without a
    velocity: u_d alone), clipped to ±bounds; for 'zero' zeros."""
    if mode != "damping":
        return np.zeros_like(bounds)
    with np.errstate(all="ignore"):
        tau = efforts if velocity is None else efforts - damping * velocity
        return np.clip(tau, -bounds, bounds)


def match_efforts(names: Sequence[str], efforts: Sequence[float], expected_joints: Sequence[str]) -> np.ndarray:
    """A desired state's efforts u_d in the order of ``expected_joints``; none at all: zeros."""
    if len(efforts) == 0:
        return np.zeros(len(expected_joints))
    if len(efforts) != len(names):
        raise ConfigError(f"desired state: {len(names)} names but {len(efforts)} efforts (give one per name, or none)")
    return _finite(efforts, "desired state efforts")[name_indices(names, expected_joints, "desired state")]


def startup_schedule(table: GainTable, model: ContactRobot) -> Schedule:
    """The table's no-push schedule: size 0, at the head, direction 0 (TableError if it does not fit)."""
    table.check_model(model)
    if table.states != model.state_names:
        raise TableError(f"{table.path}: state order {table.states} differs from the model's {model.state_names}")
    lookup = table.lookup(0.0, model.head_height(), 0.0)
    return Schedule(lookup.gains, lookup.desired, lookup.u_desired)


@dataclass(frozen=True)
class _Pending:
    stamp: float
    state: np.ndarray
    wall: float


class SafeController:
    """The controller's state machine; every method returns what to publish and report.

    Stamps are message stamps in seconds (finite: builtin Time), ``now`` is steady wall time
    (the schedule timeout), ``clock`` the node's ROS clock (staleness): sim time under
    use_sim_time, so a lockstep simulator that waits for a slow loop never looks stale, while
    a silent robot (or a realtime simulator) does.  ``clock`` defaults to ``now``.
    """

    def __init__(self, settings: ControllerSettings, model: ContactRobot, startup: Schedule) -> None:
        self._settings = settings
        self._model = model
        # model joint m is command entry where[m]; the command lists tau in the inverse order
        where = name_indices(settings.joints, model.joint_names, "parameter 'joints'")
        self._command_index = np.argsort(where)
        self._limit = np.asarray(model.effort_limit, dtype=float)
        self._levers = model.foot_levers()
        self._feet = tuple(c.name for c in model.contacts)
        upright = Statics(model).upright.wrenches
        self._upright_normal = np.array([upright[name][2] for name in self._feet])
        self._gains = np.array(startup.gains, dtype=float)
        self._desired = np.array(startup.desired, dtype=float)
        self._efforts = np.array(startup.efforts, dtype=float)
        self._desired_stamp: float | None = None
        self._normal = np.full(len(self._feet), np.nan)  # nan: no valid wrench yet
        self._wrench_stamp = np.full(len(self._feet), np.nan)
        self._last_stamp: float | None = None
        self._last_clock: float | None = None
        self._last_velocity: np.ndarray | None = None
        self._pending: _Pending | None = None

    @property
    def feet(self) -> tuple[str, ...]:
        """The feet whose wrenches the controller takes (model contact order)."""
        return self._feet

    @property
    def schedule(self) -> Schedule:
        """The gains, desired state and desired efforts in use."""
        return Schedule(self._gains.copy(), self._desired.copy(), self._efforts.copy())

    def on_gains(self, labels: Sequence[str], sizes: Sequence[int], data: Sequence[float], offset: int) -> Output:
        """A gains message (layout labels and sizes, data, data offset)."""
        try:
            self._gains = match_gains(labels, sizes, data, offset, self._model.joint_names, self._model.state_names)
        except ConfigError as exc:
            return Output(None, (Problem(GAINS_REJECTED, f"kept the last valid gains: {exc}",
                                         values={"reason": str(exc)}),))
        return Output(None, (Cleared(GAINS_REJECTED),))

    def on_desired(self, stamp: float, names: Sequence[str], positions: Sequence[float],
                   velocities: Sequence[float], efforts: Sequence[float] = ()) -> Output:
        """A desired state (x_d, and u_d in its efforts: none means zeros); commands a waiting
        joint state it is stamped for."""
        try:
            q, v = match_joint_state(names, positions, velocities, self._model.joint_names)
            u = match_efforts(names, efforts, self._model.joint_names)
        except ConfigError as exc:
            return Output(None, (Problem(DESIRED_REJECTED, f"kept the last valid desired state: {exc}",
                                         values={"reason": str(exc), "stamp": stamp}),))
        self._desired = np.concatenate([q, v])
        self._efforts = u
        self._desired_stamp = stamp
        events: list[Event] = [Cleared(DESIRED_REJECTED)]
        if self._pending is None or stamp < self._pending.stamp:
            return Output(None, tuple(events))
        pending, self._pending = self._pending, None
        events.append(Cleared(SCHEDULE_LATE))
        return self._command(pending.stamp, pending.state, events)

    def on_foot_wrench(self, foot: str, stamp: float, wrench: Sequence[float]) -> Output:
        """A foot's wrench (force xyz, torque xyz in its sensor frame) stamped ``stamp``."""
        index = self._feet.index(foot)
        values = np.asarray(wrench, dtype=float)
        if not np.all(np.isfinite(values)):
            return Output(None, (Problem(WRENCH_REJECTED, f"ignored a wrench of {foot} with values {values.tolist()}",
                                         values={"foot": foot, "stamp": stamp}),))
        self._normal[index] = values[2]
        self._wrench_stamp[index] = stamp
        return Output(None, (Cleared(WRENCH_REJECTED),))

    def on_joint_state(self, stamp: float, names: Sequence[str], positions: Sequence[float],
                       velocities: Sequence[float], now: float, clock: float | None = None) -> Output:
        """A joint state received at wall time ``now``; commands it unless it must wait for its schedule."""
        try:
            q, v = match_joint_state(names, positions, velocities, self._model.joint_names)
        except ConfigError as exc:
            return Output(None, (Problem(JOINT_REJECTED, f"no command: {exc}",
                                         values={"reason": str(exc), "stamp": stamp}),))
        if self._last_stamp is not None and stamp <= self._last_stamp:
            return Output(None, (Problem(OUT_OF_ORDER, f"dropped a joint state stamped {stamp} (last used "
                                         f"{self._last_stamp})", values={"stamp": stamp, "last": self._last_stamp}),))
        self._last_stamp, self._last_clock, self._last_velocity = stamp, now if clock is None else clock, v
        events: list[Event] = [Cleared(JOINT_REJECTED), Cleared(OUT_OF_ORDER), Cleared(STALE)]
        state = np.concatenate([q, v])
        if self._pending is not None:
            self._pending = None
            events.append(self._late(stamp, "a newer joint state arrived before the schedule"))
        elif self._desired_stamp is not None and self._desired_stamp < stamp:
            self._pending = _Pending(stamp, state, now)
            return Output(None, tuple(events))
        elif self._desired_stamp is not None:
            events.append(Cleared(SCHEDULE_LATE))
        return self._command(stamp, state, events)

    def tick(self, now: float, clock: float | None = None) -> Output:
        """The control-period timer at wall time ``now``: schedule timeout, stale detection, fallback."""
        settings = self._settings
        if self._pending is not None:
            if now - self._pending.wall < settings.schedule_timeout:
                return Output(None)
            pending, self._pending = self._pending, None
            return self._command(pending.stamp, pending.state,
                                 [self._late(pending.stamp, f"no desired state within {settings.schedule_timeout} s")])
        if self._last_clock is None:
            return Output(None)
        age = (now if clock is None else clock) - self._last_clock
        if age < settings.stale_periods * settings.control_period:
            return Output(None)
        self._last_stamp = None
        velocity = self._last_velocity if age < settings.damping_periods * settings.control_period else None
        bounds = self._bounds(self._stale_normals(np.ones(len(self._feet), dtype=bool)))
        tau = fallback_torque(settings.fallback, settings.damping, self._efforts, velocity, bounds)
        problem = Problem(STALE, f"no valid joint state for {age:.3f} s: {settings.fallback} fallback",
                          error=True, values={"age": age, "fallback": settings.fallback})
        return self._publish(tau, [problem])

    def _late(self, stamp: float, why: str) -> Problem:
        return Problem(SCHEDULE_LATE, f"commanded the joint state of {stamp} with the latest schedule: {why}",
                       values={"stamp": stamp, "desired_stamp": self._desired_stamp})

    def _stale_normals(self, stale: np.ndarray) -> np.ndarray:
        """Each foot's normal force for the clip: the measured one, or for a ``stale`` foot the
        fraction ``stale_foot_load`` of its upright one (never more than its last valid one)."""
        assumed = self._settings.stale_foot_load * self._upright_normal
        return np.where(stale, np.fmin(assumed, self._normal), self._normal)

    def _bounds(self, normals: np.ndarray) -> np.ndarray:
        return foot_bounds(self._limit, self._levers, normals, self._settings.cop_margin)

    def _command(self, stamp: float, state: np.ndarray, events: list[Event]) -> Output:
        timeout = self._settings.foot_load_timeout * self._settings.control_period
        with np.errstate(invalid="ignore"):
            stale = ~(np.abs(stamp - self._wrench_stamp) <= timeout + 1e-9)
        normals = self._stale_normals(stale)
        if stale.any():
            feet = [f for f, s in zip(self._feet, stale) if s]
            events.append(Problem(FOOT_STALE, f"no wrench of {', '.join(feet)} within {timeout} s of {stamp}: "
                                  f"their joints clipped at normal force(s) {normals[stale].round(3).tolist()} N",
                                  values={"stamp": stamp, "feet": ",".join(feet)}))
        else:
            events.append(Cleared(FOOT_STALE))
        with np.errstate(all="ignore"):
            tau = control_torque(self._gains, state, self._desired, self._bounds(normals),
                                 desired_effort=self._efforts)
        return self._publish(tau, events)

    def _publish(self, tau: np.ndarray, events: list[Event]) -> Output:
        safe, finite = guard_torque(tau, self._limit)
        events.append(Cleared(TORQUE_NOT_FINITE) if finite else Problem(
            TORQUE_NOT_FINITE, "commanded zero torque instead of a non-finite one", error=True,
            values={"torque": np.asarray(tau).tolist()}))
        return Output(safe[self._command_index], tuple(events))
