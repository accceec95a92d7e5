"""
The simulator's engine (ROS-free): a robot on its feet under a held command and scheduled pushes.

The engine integrates any :class:`ContactRobot` with :class:`ContactDynamics` (every foot a weld
while on the ground, lift-off when a normal force would turn negative, rigid touchdown; the
sagittal model's bolted foot never lifts) at ``physics_dt``, holding the last command (efforts of
the controlled joints, the lateral knees' forces included, clipped to the URDF effort limits).
Pushes arrive as wrenches with the sim time they apply from (docs/nodes.md): each is applied
exactly at its stamp, at physics-step resolution (from the first physics step that starts at
or after the stamp), and held until the next one.

Rest (the start, and after :meth:`Simulation.reset`): every foot on the ground at the rest
posture (upright unless ``initial_positions``), at rest, holding the upright efforts of
:class:`Statics` (zero for the sagittal model; the lateral knees carry their share of the weight).

A fall (a controlled joint outside its URDF position limits, or a non-finite state) freezes the
robot where it fell: positions stay, velocities read zero, the foot wrenches keep their last
values; time and the push schedule go on, and :meth:`Simulation.reset` brings it back to rest.

A robot profile (``core.dynamics.profile``) makes the robot a real one: its sensors read with
noise, quantisation and bias, its drives act a delay later with ripple, and the robot simulated
(:attr:`Simulation.true_robot`) has its link inertias off from the model that everybody else uses.

Everything is in model joint order; ``settings.joint_order`` maps a message's joint order to it.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
import math

from balance_ros.core.dynamics.contact import ContactDynamics, ContactState, flat_on_ground
from balance_ros.core.dynamics.profile import (
    Actuation, NOMINAL, perturbed_robot, RobotProfile, Sensors,
)
from balance_ros.core.dynamics.rigid import GroundReaction
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.settings import (
    NON_NEGATIVE, POSITIVE, Range, require, RobotSettings, setting,
)
import numpy as np

MODES = ('lockstep', 'realtime')
"""Simulator modes: wait for the controller each period, or run against wall time."""

STAMP_TOLERANCE = 1e-6
"""Fraction of a physics step by which a stamp may precede a step and still count as on it."""

WRENCH_TOLERANCE = 1e-6
"""Relative mismatch allowed between a push request and the horizontal push it encodes."""

LINE_TOLERANCE = 1e-3
"""Largest distance (m) between a push's line of action and the body point it is applied at."""

REST_TOLERANCE = 1e-6
"""Largest height (m) or tilt (rad) of a foot off the ground accepted at the rest posture."""


@dataclass(frozen=True)
class SimulatorSettings(RobotSettings):
    """Parameters of the simulator node (the dynamic ones apply from the next period)."""

    physics_dt: float = setting(0.001,
                                'physics step (s); control_period must be an integer multiple',
                                POSITIVE)
    mode: str = setting(
        'lockstep',
        "'lockstep': each period wait for the controller's command; 'realtime': step against wall "
        'time',
    )
    real_time_factor: float = setting(
        1.0, 'realtime mode: sim seconds per wall second the physics is paced at (below 1 for a '
        'machine too slow for the loop in real time)', POSITIVE)
    lockstep_timeout: float = setting(
        1.0, "wall seconds to wait for a command before applying the last one ('controller late')",
        POSITIVE, dynamic=True,
    )
    initial_positions: tuple[float, ...] = setting((
    ), 'rest posture at start and on reset (rad or m), one per joint in `joints` order, every '
                                                   'foot on the ground; empty: upright',
                                                   )
    duration: float = setting(0.0,
                              'stop after this much sim time (s) and exit; 0: run until stopped',
                              NON_NEGATIVE, dynamic=True)
    min_subscribers: int = setting(
        1,
        'the run starts once /joint_states has this many matched subscribers (in lockstep also '
        'the commands a publisher): 3 for estimator, controller and recorder, so none misses the '
        'start',
        Range(1))
    min_push_publishers: int = setting(
        0, 'the run also waits for /push/request to have this many matched publishers, as seen '
        'by the simulator: 1 with a push player, whose first request a reader not yet matched to '
        "it would lose (the player's own subscriber count shows only its side of the match)",
        Range(0))
    latency_window: int = setting(
        1000, 'periods in the rolling latency and real-time-factor statistics', Range(1))
    profile: str = setting(
        '', 'robot profile file (config/profiles/*.yaml: sensor noise, actuation delay, '
        'model error), absolute or relative to the package share directory; empty: '
        'the ideal robot')

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.mode in MODES, 'mode', self.mode, f'must be one of {MODES}')
        ratio = self.control_period / self.physics_dt
        require(
            round(ratio) >= 1 and abs(ratio - round(ratio)) < 1e-6, 'control_period',
            self.control_period, f'must be an integer multiple of physics_dt = {self.physics_dt}')
        require(
            (not self.joints or len(self.initial_positions) in (0, len(self.joints)))
            and all(isinstance(v, (int, float)) and math.isfinite(v)
                    for v in self.initial_positions),
            'initial_positions', self.initial_positions,
            'must be empty or finite numbers, one per joint of `joints` '
            f'{list(self.joints)} (the model has them when `joints` is empty)')

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.physics_dt))


@dataclass(frozen=True)
class _Push:
    """A push in force: world force, moment about the sole origin, where it acts."""

    force: np.ndarray
    moment: np.ndarray
    point: PushPoint | None


_NO_PUSH = _Push(np.zeros(3), np.zeros(3), None)


@dataclass(frozen=True)
class _Queued:
    stamp: float
    step: int
    push: _Push


@dataclass(frozen=True)
class RequestOutcome:
    """What became of a push request: accepted or not, and the problem if there is one."""

    accepted: bool
    problem: str = ''


@dataclass(frozen=True)
class Sample:
    """
    What the simulator publishes at a period boundary (model joint order, model contact order).

    ``position``, ``velocity``, ``effort`` (nu,) are the controlled joints' (rad or m, rad/s or
    m/s, N·m or N), positions and velocities as the encoders read them (the profile's noise and
    quantisation); ``effort`` is the actuator effort commanded to the drives in the last physics
    step (after the profile's actuation delay; its torque ripple is not in it, and the passive
    springs' forces are not either).  ``reactions`` maps every foot, in the model file's contact
    order, to what its F/T sensor reads (foot frame, about the sole centre; zero off the ground;
    plus the profile's noise and bias): its ground reaction at the last physics step of the period,
    plus the impact impulses of the period's touchdowns averaged over the period (a foot that keeps
    landing is carried by its impacts, which a real sensor reads; without touchdowns, as always for
    a bolted foot, the reading is the last step's reaction alone); ``phase`` the feet on the
    ground; ``events`` the contact events (time, ``'lift_off:<foot>'`` or ``'touchdown:<foot>'``)
    of the period that ends here; ``push_force``/``push_moment`` the push in force from ``time`` on
    (ground truth, moment about the sole origin).
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    reactions: dict[str, GroundReaction]
    phase: Phase
    events: tuple[tuple[float, str], ...]
    push_force: np.ndarray
    push_moment: np.ndarray
    fall: str | None


class Simulation:
    """The robot on its feet under a held command and scheduled pushes."""

    def __init__(self, robot: ContactRobot, settings: SimulatorSettings,
                 profile: RobotProfile = NOMINAL) -> None:
        self.robot = robot
        self.settings = settings
        self.profile = profile
        self.order = settings.joint_order(robot.joint_names)
        self.true_robot = perturbed_robot(robot, profile)
        """The robot simulated: ``robot`` with the profile's model error (``robot`` itself
        without)."""
        self._dynamics = ContactDynamics(self.true_robot)
        self._dt = settings.physics_dt
        self._substeps = settings.substeps
        self._sensors = Sensors(robot, profile)
        self._actuation = Actuation(profile, self._substeps)
        self._n = robot.nu
        self._middle = (robot.position_upper + robot.position_lower) / 2
        self._half_range = (robot.position_upper - robot.position_lower) / 2
        require(
            len(settings.initial_positions) in (0, robot.nu), 'initial_positions',
            settings.initial_positions,
            f'must be empty or {robot.nu} numbers (one per joint of {list(self.order.names)})')
        rest = (self.order.to_model(settings.initial_positions) if settings.initial_positions
                else np.zeros(robot.nu))
        require(
            bool(np.all(rest > robot.position_lower) and np.all(rest < robot.position_upper)),
            'initial_positions', settings.initial_positions,
            f'must lie inside the joint limits {robot.position_lower.tolist()} .. '
            f'{robot.position_upper.tolist()}'
        )
        self._rest = self._rest_state(rest)
        self._rest_effort = Statics(robot).upright.efforts
        self._steps = 0
        self._last_stamp = 0.0
        self.reset()

    def _rest_state(self, joint_positions: np.ndarray) -> ContactState:
        """
        Every foot on the ground at a posture.

        The push contact on its upright anchor, the others where they then stand (ConfigError
        unless they stand flat on the ground).
        """
        robot, dynamics = self.robot, self._dynamics
        upright = dynamics.standing_state()
        push_contact = robot.spec.push_contact
        q = dynamics.configuration_on(joint_positions, push_contact, upright.anchor(push_contact))
        anchors = []
        for contact in robot.contacts:
            placement = dynamics.foot_placement(q, contact.name)
            flat = flat_on_ground(placement)
            error = float(np.max(np.abs(flat.actInv(placement).homogeneous - np.eye(4))))
            require(
                error < REST_TOLERANCE, 'initial_positions', self.settings.initial_positions,
                f'foot {contact.name!r} is not flat on the ground at this posture (off by '
                f'{error:.3g})'
            )
            anchors.append((contact.name, flat))
        return ContactState(q, np.zeros(robot.nv), robot.all_contacts, tuple(anchors))

    @property
    def time(self) -> float:
        """Sim time, in s."""
        return self._steps * self._dt

    @property
    def at_period_boundary(self) -> bool:
        """Whether the time is a control-period boundary."""
        return self._steps % self._substeps == 0

    @property
    def fall(self) -> str | None:
        """Why the robot fell, or None while it stands."""
        return self._fall

    def reset(self) -> None:
        """
        Back to rest (the rest posture, every foot down, zero velocity, the upright efforts).

        Pushes and fall cleared.

        Time goes on; push requests stamped before the reset are rejected from then on.
        """
        self._state = self._rest
        self._command = self._rest_effort.copy()
        self._applied = self._command
        self._actuation.reset(self._command)
        self._push = _NO_PUSH
        self._queue: list[_Queued] = []
        self._events: list[tuple[float, str]] = []
        self._last_stamp = max(self._last_stamp, self.time)
        self._fall: str | None = None
        tau = self._dynamics.generalized_force(self._state.q, self._state.v, self._command,
                                               _NO_PUSH.force, None)
        _, _, wrenches = self._dynamics.solve(self._state, tau)
        self._reactions = {c.name: GroundReaction(wrenches[c.name][:3], wrenches[c.name][3:])
                           for c in self.robot.contacts}

    def clip_command(self, effort: np.ndarray) -> np.ndarray:
        """
        Efforts (model order) clipped to the URDF effort limits.

        ConfigError unless nu finite values.
        """
        effort = np.asarray(effort, dtype=float)
        if effort.shape != (self._n,) or not np.all(np.isfinite(effort)):
            raise ConfigError(f'command must be {self._n} finite torques, got {effort.tolist()}')
        return np.clip(effort, -self.robot.effort_limit, self.robot.effort_limit)

    def command(self, effort: np.ndarray) -> None:
        """
        Hold these efforts (model order, see :meth:`clip_command`).

        From the next physics step.
        """
        self._command = self.clip_command(effort)

    def request(self, stamp: float, force: Sequence[float],
                moment: Sequence[float]) -> RequestOutcome:
        """
        Schedule a push wrench from sim time ``stamp`` (0: now) until the next request.

        Rejected (not a crash): a wrench that is not a finite horizontal force at a height on
        the body, or a stamp earlier than the last applied push (or the last reset).  A stamp
        in the past but not before that is applied at once and reported late.
        """
        try:
            push = self._push_from_wrench(force, moment)
        except BalanceError as exc:
            return RequestOutcome(False, f'push request rejected: {exc}')
        now = self.time
        stamp = now if stamp == 0.0 else float(stamp)
        if stamp < self._last_stamp:
            return RequestOutcome(
                False, f'push request stamped {stamp:.6f} s rejected: earlier than the '
                f'last applied push or reset ({self._last_stamp:.6f} s)')
        step = max(math.ceil(stamp / self._dt - STAMP_TOLERANCE), 0)
        if step <= self._steps:
            self._apply(stamp, push)
            if step < self._steps:
                return RequestOutcome(True, f'push request stamped {stamp:.6f} s arrived late, '
                                            f'applied at {now:.6f} s')
            return RequestOutcome(True)
        stamps = [queued.stamp for queued in self._queue]
        index = bisect.bisect_left(stamps, stamp)
        if index < len(stamps) and stamps[index] == stamp:
            self._queue[index] = _Queued(stamp, step, push)
        else:
            self._queue.insert(index, _Queued(stamp, step, push))
        return RequestOutcome(True)

    def step(self) -> None:
        """One physics step under the held command and the push in force."""
        if self.at_period_boundary:
            self._events = []
            self._impulses = {c.name: np.zeros(6) for c in self.robot.contacts}
        if self._fall is None:
            push = self._push
            self._applied, delivered = self._actuation.step(self._command)
            result = self._dynamics.step(self._state, delivered, push.force, push.point, self._dt)
            self._fall = self._fall_reason(result.state)
            if self._fall is None or self._finite(result.state):
                for name, impulse in result.impulses.items():
                    self._impulses[name] += impulse
                if (self._steps + 1) % self._substeps == 0:
                    self._reactions = self._readings(result.reactions)
                self._state = result.state
                when = self.time + self._dt
                self._events += [(when, event) for event in result.events]
            if self._fall is not None:
                self._state = replace(self._state, v=np.zeros(self.robot.nv))
        self._steps += 1
        while self._queue and self._queue[0].step <= self._steps:
            queued = self._queue.pop(0)
            self._apply(queued.stamp, queued.push)

    def step_period(self) -> Sample:
        """Integrate to the next control-period boundary and return what to publish there."""
        self.step()
        while not self.at_period_boundary:
            self.step()
        return self.sample()

    def sample(self) -> Sample:
        """
        Return the current state and last foot wrenches as the sensors read them, applied efforts.

        phase, events and push in force.
        """
        robot, state = self.robot, self._state
        position, velocity, reactions = self._sensors.read(self._steps,
                                                           state.q[robot.q_index].copy(),
                                                           state.v[robot.v_index].copy(),
                                                           dict(self._reactions))
        return Sample(self.time, position, velocity, self._applied.copy(), reactions, state.phase,
                      tuple(self._events), self._push.force, self._push.moment, self._fall)

    def true_joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the controlled joints' positions and velocities (nu, each) as they are.

        Without the profile's sensor noise and quantisation: ground truth for judging a run.
        """
        robot, state = self.robot, self._state
        return state.q[robot.q_index].copy(), state.v[robot.v_index].copy()

    def _readings(self, reactions: dict[str, GroundReaction]) -> dict[str, GroundReaction]:
        """
        Return the feet's sensor readings at a period's end.

        The last step's reactions and the period's impact impulses over the period.
        """
        period = self.settings.control_period
        return {name: GroundReaction(r.force + self._impulses[name][:3] / period,
                                     r.moment + self._impulses[name][3:] / period)
                if np.any(self._impulses[name]) else r for name, r in reactions.items()}

    def _apply(self, stamp: float, push: _Push) -> None:
        self._push = push
        self._last_stamp = stamp

    def _push_from_wrench(self, force: Sequence[float], moment: Sequence[float]) -> _Push:
        """
        Return the push a request's wrench encodes.

        ConfigError/ModelError when it encodes none.
        """
        f, m = np.asarray(force, dtype=float), np.asarray(moment, dtype=float)
        if f.shape != (3,) or m.shape != (3,):
            raise ConfigError(
                f'force and moment need 3 components each, got {f.tolist()} and {m.tolist()}')
        wrench = PushWrench.from_wrench(f, m)
        expected_f, expected_m = wrench.to_wrench()
        scale = 1.0 + float(np.max(np.abs(np.concatenate([f, m]))))
        mismatch = float(np.max(np.abs(np.concatenate([f - expected_f, m - expected_m]))))
        if mismatch > WRENCH_TOLERANCE * scale:
            raise ConfigError(
                f'force {f.tolist()} N and moment {m.tolist()} N*m are not a horizontal force '
                f'at a height (moment about the sole origin (0, 0, h) x F)')
        if wrench.force == 0.0:
            return _NO_PUSH
        point = self.robot.push_point(wrench.height)
        miss = self.robot.line_miss(point, expected_f)
        if miss > LINE_TOLERANCE:
            raise ConfigError(
                f'a push in direction {wrench.direction:.4f} rad at {wrench.height:.4f} m misses '
                f'the body by {miss:.4f} m (the model moves in another plane)')
        return _Push(expected_f, expected_m, point)

    @staticmethod
    def _finite(state: ContactState) -> bool:
        return bool(np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.v)))

    def _fall_reason(self, state: ContactState) -> str | None:
        robot = self.robot
        q = state.q[robot.q_index]
        if (np.abs(q - self._middle) <= self._half_range).all() and self._finite(state):
            return None
        when = f'at t = {self.time + self._dt:.3f} s'
        if not self._finite(state):
            return f'non-finite state {robot.controller_state(state.q, state.v).tolist()} {when}'
        i = int(np.argmax((q < robot.position_lower) | (q > robot.position_upper)))
        return (f"joint '{robot.joint_names[i]}' at {q[i]:.4f} left its limits "
                f'[{robot.position_lower[i]}, {robot.position_upper[i]}] {when}')


class LoopStatistics:
    """Rolling window of the lockstep round-trip latency and of the real-time factor."""

    def __init__(self, window: int) -> None:
        self._latencies: deque[float] = deque(maxlen=window)
        self._progress: deque[tuple[float, float]] = deque(maxlen=window + 1)
        self.periods = 0
        self.late = 0

    def latency(self, seconds: float) -> None:
        """Wall time from publishing a joint state to receiving the command that answers it."""
        self._latencies.append(seconds)

    def period(self, sim_time: float, wall_time: float) -> None:
        """Count a period boundary reached at this wall time."""
        self._progress.append((wall_time, sim_time))
        self.periods += 1

    def missed(self) -> None:
        """Count a period the controller did not answer in time."""
        self.late += 1

    def summary(self) -> dict[str, float]:
        """Latency p50/p99/max (ms) and real-time factor over the window (nan while unknown)."""
        latencies = np.array(self._latencies) * 1e3
        p50, p99, peak = (np.percentile(latencies, [50, 99]).tolist() + [float(latencies.max())]
                          if latencies.size else [math.nan] * 3)
        factor = math.nan
        if len(self._progress) >= 2 and self._progress[-1][0] > self._progress[0][0]:
            (wall0, sim0), (wall1, sim1) = self._progress[0], self._progress[-1]
            factor = (sim1 - sim0) / (wall1 - wall0)
        return {'latency_p50_ms': p50, 'latency_p99_ms': p99, 'latency_max_ms': peak,
                'real_time_factor': factor, 'latency_samples': float(latencies.size),
                'periods': float(self.periods), 'late_periods': float(self.late)}
