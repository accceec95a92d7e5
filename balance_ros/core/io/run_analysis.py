"""
Reading a recorded run bag back into arrays and judging it (ROS-free).

Used by the demo's summary and by the loop benchmark: did the robot stay up, how far did it
move, how much torque did it use, how well did the estimator track the true push, when did a
foot leave the ground, and how fast was the control loop.  Generic over the model: pushes are
horizontal force vectors (any direction), feet are whatever the simulator's /diagnostics name.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

from balance_ros.core.errors import BagError
from balance_ros.core.io import interfaces
from balance_ros.core.io.bag_io import BagReader, deserialize
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import (
    direction_difference, direction_vector, IMPULSE_DURATION, vector_direction,
)
import numpy as np

DETECTION_FORCE = 5.0
"""True push force (N) above which a push counts as started, for the detection delay."""
LIFTED = ' lifted'
"""The simulator's /diagnostics episode of a foot off the ground is '<foot> lifted'."""
SETTLED_AFTER_ONSET = 0.05
"""Seconds after onset after which a constant push's size and height are compared."""
SETTLED_AFTER_END = 0.05
"""Seconds after an impulse ended after which its estimate (the ended impulse) is compared."""


def _stamp(header: object) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _vector(v: object) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


@dataclass(frozen=True)
class RunRecord:
    """
    The time series of one run, each indexed by its own stamps (sim time, s).

    ``positions``, ``velocities``, ``efforts`` (n × joints); ``push_force`` (m × 3) the true push
    force vector (world), ``push_height`` (m,) its height; ``estimate`` (k × estimate fields).
    """

    joints: tuple[str, ...]
    state_time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray
    push_time: np.ndarray
    push_force: np.ndarray
    push_height: np.ndarray
    estimate_time: np.ndarray
    estimate: np.ndarray
    diagnostics: tuple[tuple[float, str, str, dict[str, str]], ...]

    def estimate_field(self, name: str) -> np.ndarray:
        """One field of the push estimate over time."""
        return self.estimate[:, interfaces.ESTIMATE_FIELDS.index(name)]

    def estimated_force(self) -> np.ndarray:
        """Return the estimated push force vector (k × 3, world) over time."""
        directions = self.estimate_field('direction') if self.estimate.size else np.zeros(0)
        return self.estimate_field('force')[:, None] * np.array(
            [direction_vector(d) for d in directions]).reshape(-1, 3)

    @property
    def push_size(self) -> np.ndarray:
        """Return the true push force's magnitude (N) over time."""
        return np.linalg.norm(self.push_force, axis=1)


def read_run(bag: str | Path, joints: tuple[str, ...]) -> RunRecord:
    """Load a run bag's joint states, true pushes, estimates and diagnostics."""
    reader = BagReader(Path(bag))
    for topic in (interfaces.JOINT_STATES, interfaces.PUSH_APPLIED):
        reader.require_topic(topic, interfaces.SUITE_TOPICS[topic])
    state_t, pos, vel, eff = [], [], [], []
    push_t, push_f, push_h = [], [], []
    est_t, est = [], []
    diags = []
    wanted = [
        interfaces.JOINT_STATES, interfaces.PUSH_APPLIED, interfaces.PUSH_ESTIMATE,
        interfaces.DIAGNOSTICS
    ]
    for message in reader.messages([t for t in wanted if t in reader.topics]):
        msg = deserialize(message.data, message.type_name)
        if message.topic == interfaces.JOINT_STATES:
            index = {name: i for i, name in enumerate(msg.name)}
            if any(j not in index for j in joints):
                raise BagError(
                    f'{bag}: joint state at {_stamp(msg.header):.3f} s lacks joints {joints}')
            order = [index[j] for j in joints]
            state_t.append(_stamp(msg.header))
            pos.append(np.asarray(msg.position)[order])
            vel.append(np.asarray(msg.velocity)[order])
            eff.append(
                np.asarray(msg.effort)[order] if len(msg.effort) else np.full(len(joints), np.nan))
        elif message.topic == interfaces.PUSH_APPLIED:
            force = _vector(msg.wrench.force)
            push = interfaces.PushWrench.from_wrench(force, _vector(msg.wrench.torque))
            push_t.append(_stamp(msg.header))
            push_f.append(force)
            push_h.append(push.height)
        elif message.topic == interfaces.PUSH_ESTIMATE:
            decoded = interfaces.PushEstimate.from_array(msg.layout.dim[0].label, list(msg.data))
            est_t.append(decoded.stamp)
            est.append(decoded.to_array())
        else:
            for status in msg.status:
                diags.append((_stamp(msg.header), status.name, status.message,
                              {kv.key: kv.value for kv in status.values}))
    if not state_t:
        raise BagError(f'{bag}: no joint states recorded')
    empty = np.zeros((0, len(interfaces.ESTIMATE_FIELDS)))
    return RunRecord(
        joints, np.array(state_t), np.array(pos), np.array(vel), np.array(eff),
        np.array(push_t), np.array(push_f).reshape(-1, 3), np.array(push_h),
        np.array(est_t), np.array(est) if est else empty, tuple(diags),
    )


@dataclass(frozen=True)
class PushEpisode:
    """One true push in a run and how the estimator did on it."""

    start: float
    end: float
    impulsive: bool
    true_size: float
    true_height: float
    estimated_size: float
    estimated_height: float
    detection_delay: float
    true_direction: float
    estimated_direction: float
    """Push directions (rad, 0 forward, clockwise from above positive); the estimate's as its
    size (the settled impulse's, or the circular mean over the constant push)."""

    @property
    def size_error(self) -> float:
        """Relative size error (fraction of the true size)."""
        return abs(self.estimated_size - self.true_size) / max(abs(self.true_size), 1e-9)

    @property
    def height_error(self) -> float:
        """Absolute height error (m)."""
        return abs(self.estimated_height - self.true_height)

    @property
    def force(self) -> float:
        """Mean true push force over the episode (N; an impulse's size over its duration)."""
        return self.true_size / max(self.end - self.start, 1e-9) if self.impulsive else (
            self.true_size)

    @property
    def direction_error(self) -> float:
        """Absolute direction error (rad, at most π)."""
        return abs(direction_difference(self.estimated_direction, self.true_direction))


def _episode_bounds(run: RunRecord, active: np.ndarray) -> list[tuple[int, int]]:
    """
    [begin, finish) sample ranges of constant true push.

    A push that replaces another at once (a new force or height without a zero in between) starts a
    new episode.
    """
    changed = np.concatenate([[False],
                              (np.linalg.norm(np.diff(run.push_force, axis=0), axis=1) > 1e-6)
                              | (np.abs(np.diff(run.push_height)) > 1e-6)])
    starts = np.flatnonzero(active & (changed | ~np.concatenate([[False], active[:-1]])))
    bounds = []
    for begin in starts:
        finish = begin + 1
        while finish < active.size and active[finish] and not changed[finish]:
            finish += 1
        bounds.append((int(begin), int(finish)))
    return bounds


def push_episodes(run: RunRecord, until: float = math.inf) -> list[PushEpisode]:
    """
    Split the true push into episodes and score the estimate on each.

    Impulses (shorter than 1.5 × the 0.1 s impulse) compare the N·s the estimator reports
    SETTLED_AFTER_END after the push ended; constant pushes compare the mean estimated force and
    height from SETTLED_AFTER_ONSET after onset to the end.  The detection delay is the time from
    the true onset to the first estimate reporting a running push (force > 0).  Only estimates
    before the next push's onset count for a push, and for an impulse only one of an impulse
    detected since its onset: a push the estimator missed has an infinite delay (and an impulse
    no estimated size), not the delay to the next push's detection or the held size of the one
    before.  For a push that began before ``until`` (s; the robot's fall) only the estimates
    before it count: what the estimator reads of a falling robot says nothing of the push.  A push
    that began at or after ``until`` is no episode: it pushed a fallen robot.
    """
    active = run.push_size > DETECTION_FORCE
    episodes = []
    kind = run.estimate_field('kind') if run.estimate.size else np.zeros(0)
    bounds = _episode_bounds(run, active)
    onsets = [run.push_time[begin] for begin, _ in bounds[1:]] + [math.inf]
    for (begin, finish), next_onset in zip(bounds, onsets):
        start, end = run.push_time[begin], run.push_time[min(finish, len(run.push_time) - 1)]
        if start >= until:
            break
        limit = min(next_onset, until)
        dt = np.diff(run.push_time[begin:finish + 1]).mean() if finish - begin > 1 else 0.0
        impulsive = bool(end - start <= 1.5 * IMPULSE_DURATION)
        force = run.push_force[begin:finish]
        height = float(np.median(run.push_height[begin:finish]))
        own = (run.estimate_time >= start) & (run.estimate_time < limit)
        detected = np.flatnonzero(own & (kind > 0) & (run.estimate_field('force') > 0))
        delay = float(run.estimate_time[detected[0]] - start) if detected.size else math.inf
        if impulsive:
            true_size = float(np.linalg.norm(np.sum(force, axis=0)) * dt)
            detected_onset = run.estimate_time - run.estimate_field('elapsed')
            after = np.flatnonzero(own & (run.estimate_time >= end + SETTLED_AFTER_END - 1e-9)
                                   & (kind == 1) & (detected_onset >= start - 1e-9))
            row = run.estimate[after[0]] if after.size else None
            est_size = float(
                row[interfaces.ESTIMATE_FIELDS.index('size')]) if row is not None else math.nan
            est_height = float(
                row[interfaces.ESTIMATE_FIELDS.index('height')]) if row is not None else math.nan
            est_direction = float(row[interfaces.ESTIMATE_FIELDS.index(
                'direction')]) if row is not None else math.nan
        else:
            true_size = float(np.mean(np.linalg.norm(force, axis=1)))
            window = ((run.estimate_time >= start + SETTLED_AFTER_ONSET)
                      & (run.estimate_time < min(end, limit)))
            est_size = float(np.mean(
                run.estimate_field('force')[window])) if window.any() else math.nan
            est_height = float(np.mean(
                run.estimate_field('height')[window])) if window.any() else math.nan
            directions = run.estimate_field('direction')[window]
            est_direction = vector_direction(np.sum(
                [direction_vector(d) for d in directions], axis=0)) if window.any() else math.nan
        episodes.append(PushEpisode(float(start), float(end), impulsive, true_size, height,
                                    est_size, est_height, delay,
                                    vector_direction(np.sum(force, axis=0)), est_direction))
    return episodes


@dataclass(frozen=True)
class LiftOff:
    """A foot off the ground: from its lift-off to its touchdown (or a reset; inf: still up)."""

    foot: str
    start: float
    end: float


@dataclass(frozen=True)
class RunSummary:
    """What a user wants to know about a run (peaks by joint: rad or m, N·m or N)."""

    duration: float
    fell: bool
    fall_reason: str
    peak_angles: dict[str, float]
    peak_torques: dict[str, float]
    episodes: list[PushEpisode]
    loop: dict[str, float]
    lift_offs: list[LiftOff]


def lift_offs(run: RunRecord) -> list[LiftOff]:
    """Return the feet's lift-offs, from the simulator's '<foot> lifted' /diagnostics episodes."""
    found, open_ = [], {}
    for _, name, message, values in run.diagnostics:
        key, _, _ = message.partition(':')
        if name != 'simulator' or not key.endswith(LIFTED) or values.get('event') not in ('start',
                                                                                          'end'):
            continue
        foot = key[: -len(LIFTED)]
        if values['event'] == 'start':
            open_[foot] = float(values['time'])
        elif foot in open_:
            found.append(LiftOff(foot, open_.pop(foot), float(values.get('time', math.nan))))
    found += [LiftOff(foot, start, math.inf) for foot, start in open_.items()]
    return sorted(found, key=lambda lift: lift.start)


def summarize(run: RunRecord, model: ContactRobot) -> RunSummary:
    """
    Judge a run: a fall is a joint outside its limits, a non-finite state.

    Or the simulator's 'fell:' diagnostic.
    """
    order = [model.joint_names.index(j) for j in run.joints]
    lower, upper = model.position_lower[order], model.position_upper[order]
    finite = np.all(np.isfinite(run.positions)) and np.all(np.isfinite(run.velocities))
    outside = (run.positions <= lower) | (run.positions >= upper)
    reason, fall = '', math.inf
    if not finite:
        bad = ~(np.all(np.isfinite(run.positions), axis=1)
                & np.all(np.isfinite(run.velocities), axis=1))
        reason, fall = 'non-finite joint state', float(run.state_time[np.argmax(bad)])
    elif outside.any():
        i, j = np.argwhere(outside)[0]
        reason = f'joint {run.joints[j]} left its limits at t={run.state_time[i]:.2f} s'
        fall = float(run.state_time[i])
    for stamp, _, message, _ in run.diagnostics:
        if message.startswith('fell:'):
            if not reason:
                reason = f'{message} (t={stamp:.2f} s)'
            fall = min(fall, float(stamp))
    loop: dict[str, float] = {}
    for _, name, _, values in run.diagnostics:
        if name == 'simulator/loop' and values:
            loop = {k: float(v) for k, v in values.items() if _is_number(v)}
    return RunSummary(
        duration=float(run.state_time[-1] - run.state_time[0]), fell=bool(reason),
        fall_reason=reason, peak_angles={
            j: float(np.max(np.abs(run.positions[:, k])))
            for k, j in enumerate(run.joints)
        }, peak_torques={
            j: float(np.nanmax(np.abs(run.efforts[:, k])))
            for k, j in enumerate(run.joints)
        }, episodes=push_episodes(run, fall), loop=loop, lift_offs=lift_offs(run),
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
