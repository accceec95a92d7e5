"""The simulator's engine (ROS-free): Pinocchio physics under a held command and scheduled pushes.

The engine integrates the model with :meth:`Dynamics.step` (semi-implicit Euler, the same
physics as :mod:`balance_ros.core.optimization.rollout`) at ``physics_dt``, holding the last command.
Pushes arrive as wrenches with the sim time they apply from (docs/nodes.md): each is applied
exactly at its stamp, at physics-step resolution (from the first physics step that starts at
or after the stamp), and held until the next one.

A fall (a joint outside its URDF position limits, or a non-finite state) freezes the robot
where it fell: positions stay, velocities read zero, the foot wrench keeps its last value;
time and the push schedule go on, and :meth:`Simulation.reset` brings it back to rest.

Everything is in model joint order; :class:`JointOrder` maps a message's joint order to it.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from balance_ros.core.dynamics.rigid import Dynamics, GroundReaction
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.model.joints import JointOrder
from balance_ros.core.model.robot import PushPoint, RobotModel
from balance_ros.core.settings import RobotSettings, positive, require, setting

MODES = ("lockstep", "realtime")
"""Simulator modes: wait for the controller each period, or run against wall time."""

STAMP_TOLERANCE = 1e-6
"""Fraction of a physics step by which a stamp may precede a step and still count as on it."""

WRENCH_TOLERANCE = 1e-6
"""Relative mismatch allowed between a push request and the horizontal push it encodes."""


@dataclass(frozen=True)
class SimulatorSettings(RobotSettings):
    """Parameters of the simulator node."""

    physics_dt: float = setting(0.001, "physics step (s); control_period must be an integer multiple")
    mode: str = setting(
        "lockstep",
        "'lockstep': each period wait for the controller's command; 'realtime': step against wall time",
    )
    lockstep_timeout: float = setting(
        1.0, "wall seconds to wait for a command before applying the last one ('controller late')",
    )
    initial_positions: tuple[float, ...] = setting(
        (), "rest posture at start and on reset (rad), one per joint in `joints` order; empty: upright",
    )
    duration: float = setting(0.0, "stop after this much sim time (s) and exit; 0: run until stopped")
    min_subscribers: int = setting(
        1, "the run starts once /joint_states has this many matched subscribers (in lockstep also the "
           "commands a publisher): 3 for estimator, controller and recorder, so none misses the start")
    latency_window: int = setting(1000, "periods in the rolling latency and real-time-factor statistics")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.mode in MODES, "mode", self.mode, f"must be one of {MODES}")
        positive("physics_dt", self.physics_dt)
        positive("lockstep_timeout", self.lockstep_timeout)
        ratio = self.control_period / self.physics_dt
        require(round(ratio) >= 1 and abs(ratio - round(ratio)) < 1e-6, "control_period", self.control_period,
                f"must be an integer multiple of physics_dt = {self.physics_dt}")
        require(len(self.initial_positions) in (0, len(self.joints))
                and all(isinstance(v, (int, float)) and math.isfinite(v) for v in self.initial_positions),
                "initial_positions", self.initial_positions,
                f"must be empty or {len(self.joints)} finite numbers (one per joint of {list(self.joints)})")
        require(isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration >= 0,
                "duration", self.duration, "must be a finite number >= 0")
        require(isinstance(self.latency_window, int) and not isinstance(self.latency_window, bool)
                and self.latency_window >= 1, "latency_window", self.latency_window, "must be an integer >= 1")
        require(isinstance(self.min_subscribers, int) and not isinstance(self.min_subscribers, bool)
                and self.min_subscribers >= 1, "min_subscribers", self.min_subscribers, "must be an integer >= 1")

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
    problem: str = ""


@dataclass(frozen=True)
class Sample:
    """What the simulator publishes at a period boundary (model joint order).

    ``effort`` is the torque applied in the last physics step; ``ground`` the foot's ground
    reaction at the last physics step of the period (what a foot F/T sensor last read);
    ``push_force``/``push_moment`` the push in force from ``time`` on (ground truth).
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    ground: GroundReaction
    push_force: np.ndarray
    push_moment: np.ndarray
    fall: str | None


class Simulation:
    """The robot on its bolted foot under a held command and scheduled pushes."""

    def __init__(self, model: RobotModel, settings: SimulatorSettings) -> None:
        self.model = model
        self.settings = settings
        self.order = JointOrder(model.joint_names, settings.joints, "parameter 'joints'")
        self._dynamics = Dynamics(model)
        self._dt = settings.physics_dt
        self._substeps = settings.substeps
        self._n = model.nq
        self._middle = (model.position_upper + model.position_lower) / 2
        self._half_range = (model.position_upper - model.position_lower) / 2
        rest = (self.order.to_model(settings.initial_positions) if settings.initial_positions
                else np.zeros(model.nq))
        require(bool(np.all(rest > model.position_lower) and np.all(rest < model.position_upper)),
                "initial_positions", settings.initial_positions,
                f"must lie inside the joint limits {model.position_lower.tolist()} .. {model.position_upper.tolist()}")
        self._rest = np.concatenate([rest, np.zeros(model.nq)])
        self._steps = 0
        self._last_stamp = 0.0
        self.reset()

    @property
    def time(self) -> float:
        """Sim time (s)."""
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
        """Back to rest (the initial posture, zero velocity, zero command), pushes and fall cleared.

        Time goes on; push requests stamped before the reset are rejected from then on.
        """
        self._x = self._rest.copy()
        self._command = np.zeros(self.model.nq)
        self._applied = self._command
        self._push = _NO_PUSH
        self._queue: list[_Queued] = []
        self._last_stamp = max(self._last_stamp, self.time)
        self._fall: str | None = None
        q, v = self._x[:self.model.nq], self._x[self.model.nq:]
        a = self._dynamics.acceleration(q, v, self._command, _NO_PUSH.force, None)
        self._ground = self._dynamics.ground_reaction(q, v, a, _NO_PUSH.force, None)

    def clip_command(self, torque: np.ndarray) -> np.ndarray:
        """Torques (model order) clipped to the URDF effort limits; ConfigError unless n finite values."""
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (self._n,) or not np.all(np.isfinite(torque)):
            raise ConfigError(f"command must be {self._n} finite torques, got {torque.tolist()}")
        return np.clip(torque, -self.model.effort_limit, self.model.effort_limit)

    def command(self, torque: np.ndarray) -> None:
        """Hold these torques (model order, see :meth:`clip_command`) from the next physics step."""
        self._command = self.clip_command(torque)

    def request(self, stamp: float, force: Sequence[float], moment: Sequence[float]) -> RequestOutcome:
        """Schedule a push wrench from sim time ``stamp`` (0: now) until the next request.

        Rejected (not a crash): a wrench that is not a finite horizontal force at a height on
        the body, or a stamp earlier than the last applied push (or the last reset).  A stamp
        in the past but not before that is applied at once and reported late.
        """
        try:
            push = self._push_from_wrench(force, moment)
        except BalanceError as exc:
            return RequestOutcome(False, f"push request rejected: {exc}")
        now = self.time
        stamp = now if stamp == 0.0 else float(stamp)
        if stamp < self._last_stamp:
            return RequestOutcome(False, f"push request stamped {stamp:.6f} s rejected: earlier than the "
                                         f"last applied push or reset ({self._last_stamp:.6f} s)")
        step = max(math.ceil(stamp / self._dt - STAMP_TOLERANCE), 0)
        if step <= self._steps:
            self._apply(stamp, push)
            if step < self._steps:
                return RequestOutcome(True, f"push request stamped {stamp:.6f} s arrived late, "
                                            f"applied at {now:.6f} s")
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
        if self._fall is None:
            push, n = self._push, self._n
            x, a = self._dynamics.step(self._x, self._command, push.force, push.point, self._dt)
            self._applied = self._command
            self._fall = self._fall_reason(x)
            if self._fall is None or np.all(np.isfinite(x)):
                if (self._steps + 1) % self._substeps == 0:
                    self._ground = self._dynamics.ground_reaction(
                        self._x[:n], self._x[n:], a, push.force, push.point)
                self._x = x
            if self._fall is not None:
                self._x[n:] = 0.0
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
        """The current state, applied torque, last foot wrench and push in force."""
        n = self.model.nq
        return Sample(self.time, self._x[:n].copy(), self._x[n:].copy(), self._applied.copy(),
                      self._ground, self._push.force, self._push.moment, self._fall)

    def _apply(self, stamp: float, push: _Push) -> None:
        self._push = push
        self._last_stamp = stamp

    def _push_from_wrench(self, force: Sequence[float], moment: Sequence[float]) -> _Push:
        """The push a request's wrench encodes; ConfigError/ModelError when it encodes none."""
        f, m = np.asarray(force, dtype=float), np.asarray(moment, dtype=float)
        if f.shape != (3,) or m.shape != (3,):
            raise ConfigError(f"force and moment need 3 components each, got {f.tolist()} and {m.tolist()}")
        wrench = PushWrench.from_wrench(f, m)
        expected_f, expected_m = wrench.to_wrench()
        scale = 1.0 + float(np.max(np.abs(np.concatenate([f, m]))))
        mismatch = float(np.max(np.abs(np.concatenate([f - expected_f, m - expected_m]))))
        if mismatch > WRENCH_TOLERANCE * scale:
            raise ConfigError(f"force {f.tolist()} N and moment {m.tolist()} N*m are not a horizontal force "
                              f"at a height (moment about the sole origin (0, 0, h) x F)")
        if wrench.force == 0.0:
            return _NO_PUSH
        return _Push(expected_f, expected_m, self.model.push_point(wrench.height))

    def _fall_reason(self, x: np.ndarray) -> str | None:
        n, model = self._n, self.model
        q = x[:n]
        if (np.abs(q - self._middle) <= self._half_range).all() and np.isfinite(x[n:]).all():
            return None
        when = f"at t = {self.time + self._dt:.3f} s"
        if not np.all(np.isfinite(x)):
            return f"non-finite state {x.tolist()} {when}"
        i = int(np.argmax((q < model.position_lower) | (q > model.position_upper)))
        return (f"joint '{model.joint_names[i]}' at {q[i]:.4f} rad left its limits "
                f"[{model.position_lower[i]}, {model.position_upper[i]}] {when}")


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
        """A period boundary reached at this wall time."""
        self._progress.append((wall_time, sim_time))
        self.periods += 1

    def missed(self) -> None:
        """A period the controller did not answer in time."""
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
        return {"latency_p50_ms": p50, "latency_p99_ms": p99, "latency_max_ms": peak,
                "real_time_factor": factor, "latency_samples": float(latencies.size),
                "periods": float(self.periods), "late_periods": float(self.late)}
