"""Push estimation from joint states and the foot force/torque sensor (no ground truth).

Two momentum observers run side by side at the sensor rate:

- linear momentum: d/dt(M v_com) = F_ground + F_push + M g, so the part of the momentum change
  the ground and gravity do not explain is the push force;
- generalized momentum p = M(q) q̇: ṗ = τ + τ_ext + C(q, q̇)ᵀ q̇ − g(q), so the part the joint
  torques, Coriolis and gravity do not explain is the push's generalized torque τ_ext = J_pᵀ F.

Both accumulate the unexplained momentum change S(t) (for the force, S is the push's impulse
so far) and filter its rate to residuals with the same first-order lag (``observer_gain``),
so the force and τ_ext stay consistent during transients.  The push height is the point of
the head chain whose J_pᵀ F best matches τ_ext in least squares over the samples of the
current push (closed form per link, since J_pᵀ F is affine in the height along a link).
Pushes are classified with onset/release hysteresis: one that ends within
``impulse_max_duration`` of its onset is an impulse, sized by its integrated impulse; a longer
one is a constant push, sized by its current force.

Sensor convention (the simulator's): the effort of a joint state is the torque held over the
period that ends at its stamp, and the foot wrench of that stamp was measured under it.  The
ground force jumps when the torque changes at a period start; the observer adds that jump
(M J_com M⁻¹ Δτ, exact at fixed state) to the previous reading before integrating over the
period, which keeps the residual free of the controller's torque steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.core.model.robot import GRAVITY, RobotModel
from balance_ros.core.model.push import IMPULSE_DURATION, PushKind
from balance_ros.core.model.joints import name_indices
from balance_ros.core.control.safety import match_joint_state
from balance_ros.core.settings import RobotSettings, positive, require, setting

STAMP_RESOLUTION = 1e-9
"""Stamps are whole nanoseconds: durations compare with this tolerance, so that float rounding of
the stamps never decides whether a push lasted exactly ``impulse_max_duration``."""


@dataclass(frozen=True)
class EstimatorSettings(RobotSettings):
    """Parameters of the push estimator."""

    observer_gain: float = setting(
        200.0, "bandwidth K_o (1/s) of the momentum observers: residuals follow the push with time constant 1/K_o")
    onset_threshold: float = setting(5.0, "estimated push force (N) at which a push starts")
    release_threshold: float = setting(
        2.5, "estimated push force (N) below which a push ends (at most onset_threshold)")
    impulse_max_duration: float = setting(
        0.15, "a push that ends within this time (s) of its onset is an impulse, a longer one is constant")
    max_gap: float = setting(
        0.1, "longest time (s) between two updates; after a longer gap (or a jump back in time) the observers restart")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("observer_gain", "onset_threshold", "release_threshold", "impulse_max_duration", "max_gap"):
            positive(name, getattr(self, name))
        require(self.release_threshold <= self.onset_threshold, "release_threshold", self.release_threshold,
                f"must be at most onset_threshold ({self.onset_threshold})")
        require(self.max_gap >= self.control_period, "max_gap", self.max_gap,
                f"must be at least control_period ({self.control_period})")


def finite_vector(name: str, values: Any, size: int) -> np.ndarray:
    """``values`` as a float vector of ``size`` finite entries, else ConfigError naming it."""
    try:
        array = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} is not a list of numbers ({exc})") from exc
    if array.size != size:
        raise ConfigError(f"{name} has {array.size} values, expected {size}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name} is not finite: {array.tolist()}")
    return array


def joint_state_arrays(
    names: Sequence[str], position: Any, velocity: Any, effort: Any, joints: Sequence[str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and efforts of ``joints`` (in that order) from a joint state.

    Names are matched like the controller's (:func:`safety.match_joint_state`: each joint once,
    no others); the efforts must be as many as the names and finite.  ConfigError otherwise.
    """
    q, v = match_joint_state(names, position, velocity, joints)
    tau = finite_vector("joint state effort", effort, len(names))[name_indices(names, joints, "joint state")]
    return q, v, tau


@dataclass(frozen=True)
class _Segment:
    """The part of the head chain one link covers: heights [low, high] and the affine
    body point local(h) = origin + (h − low) · slope in the link's joint frame."""

    joint_id: int
    low: float
    high: float
    origin: np.ndarray
    slope: np.ndarray


def _chain_segments(model: RobotModel) -> tuple[_Segment, ...]:
    """The links of the root-to-head chain, each with the upright heights it covers."""
    pm = model.pin_model
    data = pm.createData()
    pin.forwardKinematics(pm, data, np.zeros(model.nq))
    chain = []
    joint_id = pm.frames[pm.getFrameId(model.push_frame)].parentJoint
    while joint_id > 0:
        chain.append(joint_id)
        joint_id = pm.parents[joint_id]
    heights = [max(float(data.oMi[j].translation[2]), 0.0) for j in reversed(chain)] + [model.head_height()]
    segments = []
    for low, high in zip(heights, heights[1:]):
        if high - low < 1e-9:
            continue
        # two interior points fix the affine map (the ends may belong to the neighbouring links)
        first, second = (model.push_point(low + f * (high - low)) for f in (1 / 3, 2 / 3))
        slope = (second.local_point - first.local_point) / (second.height - first.height)
        origin = first.local_point - (first.height - low) * slope
        segments.append(_Segment(first.joint_id, low, high, origin, slope))
    return tuple(segments)


class _HeightFit:
    """Least-squares push height over samples: min_h Σ |J_p(h, q_k)ᵀ F_k − τ_ext,k|².

    On each link J_pᵀ F = a + b h, so the normal equations per link are three sums.
    """

    def __init__(self, model: RobotModel) -> None:
        self._model = model
        self._data = model.pin_model.createData()
        self._segments = _chain_segments(model)
        self.reset()

    def reset(self) -> None:
        """Forget the samples."""
        self._sums = np.zeros((len(self._segments), 3))

    def add(self, q: np.ndarray, force: np.ndarray, tau_ext: np.ndarray) -> None:
        """Add one sample: the push force (world) and generalized torque at posture q."""
        pm = self._model.pin_model
        pin.computeJointJacobians(pm, self._data, q)
        for i, seg in enumerate(self._segments):
            jac = pin.getJointJacobian(pm, self._data, seg.joint_id, pin.LOCAL_WORLD_ALIGNED)
            rotation = self._data.oMi[seg.joint_id].rotation
            # point velocity = v_o + ω × r  =>  J_pᵀ F = J_vᵀ F + J_ωᵀ (r × F), r affine in h
            b = jac[3:].T @ (pin.skew(rotation @ seg.slope) @ force)
            a = jac[:3].T @ force + jac[3:].T @ (pin.skew(rotation @ seg.origin) @ force) - seg.low * b
            err = tau_ext - a
            self._sums[i] += (b @ b, b @ err, err @ err)

    def height(self) -> float | None:
        """The best height over the samples so far; None when they carry no information."""
        best, best_residual = None, math.inf
        for seg, (bb, be, ee) in zip(self._segments, self._sums):
            if bb <= 1e-12:
                continue
            h = min(max(be / bb, seg.low), seg.high)
            residual = ee - 2 * h * be + h * h * bb
            if residual < best_residual:
                best, best_residual = h, residual
        return best


@dataclass(frozen=True)
class _Previous:
    """What the observers keep of the previous sample."""

    stamp: float
    q: np.ndarray
    tau: np.ndarray
    ground: np.ndarray
    linear: np.ndarray
    general: np.ndarray
    rest: np.ndarray


class _Observers:
    """The linear and generalized momentum observers (see the module docstring)."""

    def __init__(self, model: RobotModel, gain: float) -> None:
        self._model = model
        self._data = model.pin_model.createData()
        self._gain = gain
        self._gravity = np.array([0.0, 0.0, -model.total_mass * GRAVITY])
        self.restart()

    def restart(self) -> None:
        """Forget the history: the next sample starts the observers at zero residual."""
        self._previous: _Previous | None = None
        self.impulse = np.zeros(3)
        """Unexplained linear momentum change since the start (N·s): the pushes' impulse so far."""
        self.force = np.zeros(3)
        """Linear momentum residual: the push force (N, world)."""
        self.tau_ext = np.zeros(self._model.nq)
        """Generalized momentum residual: the push's generalized torque (model joint order)."""

    def _mass(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q), symmetric."""
        mass = pin.crba(self._model.pin_model, self._data, q)
        return np.triu(mass) + np.triu(mass, 1).T

    def _terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear momentum, generalized momentum and C(q, q̇)ᵀ q̇ − g(q)."""
        pm, data = self._model.pin_model, self._data
        pin.centerOfMass(pm, data, q, v)
        linear = self._model.total_mass * np.array(data.vcom[0])
        coriolis = pin.computeCoriolisMatrix(pm, data, q, v)
        rest = coriolis.T @ v - pin.computeGeneralizedGravity(pm, data, q)
        return linear, self._mass(q) @ v, rest

    def _torque_jump(self, q: np.ndarray, dtau: np.ndarray) -> np.ndarray:
        """Change of the ground force when the joint torques change by ``dtau`` at posture q:
        the push is unchanged, so it is the mass times the change of the CoM acceleration."""
        jcom = pin.jacobianCenterOfMass(self._model.pin_model, self._data, q)
        return self._model.total_mass * jcom @ np.linalg.solve(self._mass(q), dtau)

    def update(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, ground: np.ndarray) -> None:
        """Advance to a sample (``tau`` held since the previous one; ``ground`` measured under it)."""
        linear, general, rest = self._terms(q, v)
        prev = self._previous
        if prev is not None:
            dt = t - prev.stamp
            # the ground force jumps with the torque at the period start: the previous sample's
            # reading was measured under the previous torque
            start = prev.ground + self._torque_jump(prev.q, tau - prev.tau)
            force_rate = (linear - prev.linear) / dt - 0.5 * (start + ground) - self._gravity
            torque_rate = (general - prev.general) / dt - tau - 0.5 * (prev.rest + rest)
            self.impulse = self.impulse + dt * force_rate
            alpha = 1.0 - math.exp(-self._gain * dt)
            self.force = self.force + alpha * (force_rate - self.force)
            self.tau_ext = self.tau_ext + alpha * (torque_rate - self.tau_ext)
        self._previous = _Previous(t, q, tau, ground, linear, general, rest)


def _size_direction(vector: np.ndarray) -> tuple[float, float]:
    """Horizontal magnitude and push direction (0 forward, clockwise from above positive)."""
    return float(math.hypot(vector[0], vector[1])), float(math.atan2(-vector[1], vector[0]))


@dataclass(frozen=True)
class _Impulse:
    """A detected impulse that has ended: kept as "the last detected push" until the next onset."""

    onset: float
    size: float
    height: float
    direction: float


class PushEstimator:
    """Push force, height, kind and size from joint states and the foot wrench.

    Between pushes the estimate is kind None with size and force 0 (height and direction of the
    last push), or the last detected impulse (force 0, impulse = size, elapsed counting on from
    its onset) until the next onset.
    During a push ``force`` is the current force: the kind is IMPULSE with the size predicted for
    a standard impulse (force × IMPULSE_DURATION) up to ``impulse_max_duration``, then CONSTANT.
    """

    def __init__(self, model: RobotModel, settings: EstimatorSettings) -> None:
        self.model = model
        self.settings = settings
        self._observers = _Observers(model, settings.observer_gain)
        self._fit = _HeightFit(model)
        self._stamp: float | None = None
        self.restarted = False
        """Whether the last update restarted the observers (a jump of more than max_gap)."""
        self._forget_push()

    def _forget_push(self) -> None:
        self._onset: float | None = None
        self._start_impulse = np.zeros(3)  # impulse integral at the last quiet sample
        self._last_impulse: _Impulse | None = None
        self._height = 0.0
        self._direction = 0.0

    def update(
        self, stamp: float, q: Any, v: Any, effort: Any, foot_force: Any, foot_moment: Any,
    ) -> PushEstimate:
        """Process one sample and return the current estimate.

        q, v, effort are in model joint order; the foot wrench is the ground's on the robot
        (world frame, moment about the sole origin).  Raises ConfigError on non-finite or wrongly
        sized input or a stamp not after the previous one (at most ``max_gap`` before it); the sample
        is then ignored.  A jump of more than ``max_gap`` either way (a gap, a clock reset) restarts
        the observers and forgets the last push.  The foot moment is checked but not needed: the
        ground force and the joint torques determine the push.
        """
        n = self.model.nq
        if not math.isfinite(stamp):
            raise ConfigError(f"stamp {stamp} is not finite")
        q, v, tau = (finite_vector(name, x, n) for name, x in (("q", q), ("v", v), ("effort", effort)))
        ground = finite_vector("foot force", foot_force, 3)
        finite_vector("foot moment", foot_moment, 3)
        if self._stamp is not None and 0 <= self._stamp - stamp <= self.settings.max_gap:
            raise ConfigError(f"stamp {stamp:.6f} s is not after the previous one ({self._stamp:.6f} s)")
        self.restarted = self._stamp is not None and abs(stamp - self._stamp) > self.settings.max_gap
        if self.restarted:
            self._observers.restart()
            self._forget_push()
        self._observers.update(stamp, q, v, tau, ground)
        self._stamp = stamp
        return self._classify(stamp, q)

    def _classify(self, stamp: float, q: np.ndarray) -> PushEstimate:
        st, obs = self.settings, self._observers
        force, direction = _size_direction(obs.force)
        if self._onset is None:
            if force < st.release_threshold:
                self._start_impulse = obs.impulse
            elif force >= st.onset_threshold:
                self._onset, self._last_impulse = stamp, None
                self._fit.reset()
        elif force < st.release_threshold:
            if stamp - self._onset <= st.impulse_max_duration + STAMP_RESOLUTION:
                size, self._direction = _size_direction(obs.impulse - self._start_impulse)
                self._last_impulse = _Impulse(self._onset, size, self._height, self._direction)
            self._onset, self._start_impulse = None, obs.impulse
        if self._onset is None:
            kept = self._last_impulse
            if kept is None:
                return PushEstimate(stamp, None, 0.0, self._height, self._direction, 0.0, 0.0, 0.0)
            return PushEstimate(stamp, PushKind.IMPULSE, kept.size, kept.height, kept.direction, 0.0,
                                kept.size, stamp - kept.onset)
        self._fit.add(q, obs.force, obs.tau_ext)
        height = self._fit.height()
        if height is not None:
            self._height = height
        self._direction = direction
        elapsed = stamp - self._onset
        impulse, _ = _size_direction(obs.impulse - self._start_impulse)
        if elapsed <= st.impulse_max_duration + STAMP_RESOLUTION:
            kind, size = PushKind.IMPULSE, force * IMPULSE_DURATION
        else:
            kind, size = PushKind.CONSTANT, force
        return PushEstimate(stamp, kind, size, self._height, direction, force, impulse, elapsed)


class StampPairer:
    """Pairs two message streams (joint states and foot wrenches) by equal stamps.

    Items wait in a small buffer per stream; when a stamp is complete on both, the pair is
    returned and everything older still waiting is dropped (its partner was lost).
    """

    def __init__(self, capacity: int = 10) -> None:
        self.capacity = capacity
        self._pending: tuple[dict[int, Any], dict[int, Any]] = ({}, {})

    def add(self, side: int, stamp: int, item: Any) -> tuple[tuple[Any, Any] | None, list[tuple[int, int]]]:
        """Add an item of stream ``side`` (0 or 1) at ``stamp`` (ns).

        Returns the completed pair (side 0's item, side 1's item) or None, and the (side, stamp)
        of the items dropped unpaired.
        """
        mine, other = self._pending[side], self._pending[1 - side]
        dropped: list[tuple[int, int]] = []
        if stamp in other:
            partner = other.pop(stamp)
            mine.pop(stamp, None)
            for s, pending in enumerate(self._pending):
                for old in sorted(k for k in pending if k < stamp):
                    del pending[old]
                    dropped.append((s, old))
            return ((item, partner) if side == 0 else (partner, item)), dropped
        mine[stamp] = item
        while len(mine) > self.capacity:
            oldest = min(mine)
            del mine[oldest]
            dropped.append((side, oldest))
        return None, dropped
