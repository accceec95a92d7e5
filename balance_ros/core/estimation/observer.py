"""Push estimation from joint states and the feet's force/torque sensors (no ground truth).

The robot stands on its feet (a :class:`ContactRobot`); each sample is the controlled joints'
state and efforts and every foot's wrench (its sensor frame, about the sole centre).  The full
configuration is reconstructed first: a foot is on the ground while its normal force is above
``contact_threshold``; the base is placed so that a foot on the ground sits on its upright anchor
(the push contact if it is down, else the first foot down, else the push contact anyway) and
moves so that this foot stays still.  Bolted (bilateral) feet are always on the ground.

Two momentum observers then run side by side at the sensor rate:

- linear momentum: d/dt(m v_com) = Σ F_ground + F_push + m g over every foot, so the part of the
  momentum change the feet and gravity do not explain is the push force;
- generalized momentum p = M(q) v over the full state (base included):
  ṗ = S u + τ_passive + Σ J_cᵀ w + τ_ext + C(q, v)ᵀ v − g(q), with each foot's measured wrench w
  through its frame Jacobian J_c, so the part the efforts, springs, feet, Coriolis and gravity do
  not explain is the push's generalized force τ_ext = J_pᵀ F.

Both accumulate the unexplained momentum change S(t) (for the force, S is the push's impulse
so far) and filter its rate to residuals with the same first-order lag (``observer_gain``),
so the force and τ_ext stay consistent during transients.  The push height is the point of
the push chain whose J_pᵀ F best matches τ_ext in least squares over the samples of the
current push (closed form per body, since J_pᵀ F is affine in the height along a body).
Pushes are classified with onset/release hysteresis: one that ends within
``impulse_max_duration`` of its onset is an impulse, sized by its integrated impulse; a longer
one is a constant push, sized by its current force.  The direction is that of the horizontal
force (0 forward, clockwise from above positive): any direction, ±π/2 for the lateral model.

Sensor convention (the simulator's): the effort of a joint state is the actuator effort held over
the period that ends at its stamp, and the foot wrenches of that stamp were measured under it, as
averages over the last ``wrench_window`` seconds (the simulator's last physics step, its impacts
included: core.dynamics.simulation.Sample).  Over a period the feet's forces are taken as that
reading for its last ``wrench_window`` and, before, as running linearly from the period start to
it.  At the start they jump with the efforts; the observers add that jump (the constrained
response at fixed state: Δa = N (Nᵀ M N)⁻¹ Nᵀ S Δu on the motions N the feet on the ground allow,
the ground force m J_com Δa, the feet's generalized force M Δa − S Δu) to the previous readings,
which keeps the residuals free of the controller's steps.  With a 1 ms control period and 1 ms
physics (the lateral model) the quadrature is exact, feet landing and lifting included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from balance_ros.core.errors import ConfigError
from balance_ros.core.dynamics.contact import ContactDynamics, ContactState
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.robot import GRAVITY
from balance_ros.core.model.push import IMPULSE_DURATION, PushKind
from balance_ros.core.model.joints import name_indices
from balance_ros.core.control.safety import match_joint_state
from balance_ros.core.optimization.constrained_lqr import motion_basis
from balance_ros.core.settings import RobotSettings, positive, require, setting

STAMP_RESOLUTION = 1e-9
"""Stamps are whole nanoseconds: durations compare with this tolerance, so that float rounding of
the stamps never decides whether a push lasted exactly ``impulse_max_duration``."""
WRENCH_SIZE = 6
"""A foot wrench: force (3) then moment (3), in the foot's sensor frame."""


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
    wrench_window: float = setting(
        0.001, "the foot wrenches are readings averaged over this time (s) before their stamp: the "
               "simulator's physics_dt (its readings are its last physics step); 0 for instantaneous sensors")
    contact_threshold: float = setting(
        5.0, "a foot is on the ground while its measured normal force (N) is above this; the base is placed "
             "on such a foot (the push contact if it is down)")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("observer_gain", "onset_threshold", "release_threshold", "impulse_max_duration", "max_gap",
                     "contact_threshold"):
            positive(name, getattr(self, name))
        require(self.release_threshold <= self.onset_threshold, "release_threshold", self.release_threshold,
                f"must be at most onset_threshold ({self.onset_threshold})")
        require(self.max_gap >= self.control_period, "max_gap", self.max_gap,
                f"must be at least control_period ({self.control_period})")
        require(isinstance(self.wrench_window, (int, float)) and 0.0 <= self.wrench_window <= self.control_period,
                "wrench_window", self.wrench_window, f"must be between 0 and control_period ({self.control_period})")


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
    """The part of the push chain one body covers: heights [low, high] and the affine
    body point local(h) = origin + (h − low) · slope in the body's joint frame."""

    joint_id: int
    low: float
    high: float
    origin: np.ndarray
    slope: np.ndarray


def _chain_segments(robot: ContactRobot) -> tuple[_Segment, ...]:
    """The bodies of the push chain, each with the upright heights it covers."""
    segments = []
    for joint_id, low, high in robot.push_segments():
        # two interior points fix the affine map (the ends may belong to the neighbouring bodies)
        first, second = (robot.push_point(low + f * (high - low)) for f in (1 / 3, 2 / 3))
        slope = (second.local_point - first.local_point) / (second.height - first.height)
        origin = first.local_point - (first.height - low) * slope
        segments.append(_Segment(joint_id, low, high, origin, slope))
    return tuple(segments)


class _HeightFit:
    """Least-squares push height over samples: min_h Σ |J_p(h, q_k)ᵀ F_k − τ_ext,k|².

    On each body J_pᵀ F = a + b h, so the normal equations per body are three sums.
    """

    def __init__(self, robot: ContactRobot) -> None:
        self._robot = robot
        self._data = robot.pin_model.createData()
        self._segments = _chain_segments(robot)
        self.reset()

    def reset(self) -> None:
        """Forget the samples."""
        self._sums = np.zeros((len(self._segments), 3))

    def add(self, q: np.ndarray, force: np.ndarray, tau_ext: np.ndarray) -> None:
        """Add one sample: the push force (world) and generalized force (nv,) at configuration q (nq,)."""
        pm = self._robot.pin_model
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
class Reconstruction:
    """The full state of a sample: configuration (nq,), velocity (nv,), the feet on the ground
    (bolted, or loaded), the foot the base was placed on, and the feet's ground force (3,, world)
    and generalized force Σ J_cᵀ w (nv,)."""

    q: np.ndarray
    v: np.ndarray
    phase: Phase
    reference: str
    ground_force: np.ndarray
    contact_force: np.ndarray


class _Reconstructor:
    """Full states from joint states and foot wrenches (see the module docstring)."""

    def __init__(self, robot: ContactRobot, threshold: float) -> None:
        self._robot = robot
        self._threshold = threshold
        self._dynamics = ContactDynamics(robot)
        self._anchors = dict(self._dynamics.standing_state().anchors)
        self._data = robot.pin_model.createData()

    def __call__(self, q: np.ndarray, v: np.ndarray, wrenches: np.ndarray) -> Reconstruction:
        """``q``, ``v`` (nu,) of the controlled joints, ``wrenches`` (n_feet × 6) in contact order."""
        robot = self._robot
        names = [c.name for c in robot.contacts]
        phase = frozenset(c.name for c, w in zip(robot.contacts, wrenches)
                          if not c.spec.unilateral or w[2] > self._threshold)
        push_contact = robot.spec.push_contact
        reference = push_contact if push_contact in phase or not phase else next(n for n in names if n in phase)
        q_full = self._dynamics.configuration_on(q, reference, self._anchors[reference])
        v_full = self._dynamics.velocity_on(q_full, v, reference)
        pm, data = robot.pin_model, self._data
        pin.computeJointJacobians(pm, data, q_full)
        pin.updateFramePlacements(pm, data)
        ground, contact = np.zeros(3), np.zeros(robot.nv)
        for foot, wrench in zip(robot.contacts, wrenches):
            ground += data.oMf[foot.frame_id].rotation @ wrench[:3]
            contact += pin.getFrameJacobian(pm, data, foot.frame_id, pin.LOCAL).T @ wrench
        return Reconstruction(q_full, v_full, phase, reference, ground, contact)


@dataclass(frozen=True)
class _Previous:
    """What the observers keep of the previous sample."""

    stamp: float
    state: Reconstruction
    effort: np.ndarray
    linear: np.ndarray
    general: np.ndarray
    rest: np.ndarray


class _Observers:
    """The linear and generalized momentum observers (see the module docstring)."""

    def __init__(self, robot: ContactRobot, gain: float, window: float) -> None:
        self._robot = robot
        self._dynamics = ContactDynamics(robot)
        self._data = robot.pin_model.createData()
        self._gain = gain
        self._window = window
        self._gravity = np.array([0.0, 0.0, -robot.total_mass * GRAVITY])
        self.restart()

    def restart(self) -> None:
        """Forget the history: the next sample starts the observers at zero residual."""
        self._previous: _Previous | None = None
        self.impulse = np.zeros(3)
        """Unexplained linear momentum change since the start (N·s): the pushes' impulse so far."""
        self.force = np.zeros(3)
        """Linear momentum residual: the push force (N, world)."""
        self.tau_ext = np.zeros(self._robot.nv)
        """Generalized momentum residual: the push's generalized force (nv,, base included)."""

    def _mass(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (armatures included), symmetric."""
        mass = pin.crba(self._robot.pin_model, self._data, q)
        return np.triu(mass) + np.triu(mass, 1).T

    def _terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear momentum, generalized momentum and C(q, v)ᵀ v − g(q) + the springs' and dampers' forces."""
        robot, pm, data = self._robot, self._robot.pin_model, self._data
        pin.centerOfMass(pm, data, q, v)
        linear = robot.total_mass * np.array(data.vcom[0])
        coriolis = pin.computeCoriolisMatrix(pm, data, q, v)
        rest = coriolis.T @ v - pin.computeGeneralizedGravity(pm, data, q) + robot.actuation(robot.passive_efforts(q, v))
        return linear, self._mass(q) @ v, rest

    def _jump(self, state: Reconstruction, effort_change: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Change of the feet's ground force (3,) and generalized force (nv,) when the efforts change
        by ``effort_change`` at a fixed state (the push unchanged): the constrained response."""
        robot = self._robot
        mass = self._mass(state.q)
        tau = robot.actuation(effort_change)
        basis = motion_basis(self._dynamics, ContactState(state.q, state.v, state.phase, ()))
        acceleration = basis @ np.linalg.solve(basis.T @ mass @ basis, basis.T @ tau)
        jcom = pin.jacobianCenterOfMass(robot.pin_model, self._data, state.q)
        return robot.total_mass * jcom @ acceleration, mass @ acceleration - tau

    def update(self, t: float, state: Reconstruction, effort: np.ndarray) -> None:
        """Advance to a sample (``effort`` held since the previous one; the wrenches measured under it).

        """
        linear, general, rest = self._terms(state.q, state.v)
        prev = self._previous
        if prev is not None:
            dt = t - prev.stamp
            # the feet's forces jump with the efforts at the period start: the previous sample's
            # readings were measured under the previous efforts
            ground_jump, contact_jump = self._jump(prev.state, effort - prev.effort)
            # the last `window` of the period is the reading itself, the rest runs from the start
            # (the previous reading and the jump) to it
            last = min(self._window / dt, 1.0)
            ground = (last * state.ground_force
                      + (1.0 - last) * 0.5 * (prev.state.ground_force + ground_jump + state.ground_force))
            contact = (last * state.contact_force
                       + (1.0 - last) * 0.5 * (prev.state.contact_force + contact_jump + state.contact_force))
            force_rate = (linear - prev.linear) / dt - ground - self._gravity
            torque_rate = ((general - prev.general) / dt - self._robot.actuation(effort) - contact
                           - 0.5 * (prev.rest + rest))
            self.impulse = self.impulse + dt * force_rate
            alpha = 1.0 - math.exp(-self._gain * dt)
            self.force = self.force + alpha * (force_rate - self.force)
            self.tau_ext = self.tau_ext + alpha * (torque_rate - self.tau_ext)
        self._previous = _Previous(t, state, effort, linear, general, rest)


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
    """Push force, height, kind and size from joint states and the feet's wrenches.

    Between pushes the estimate is kind None with size and force 0 (height and direction of the
    last push), or the last detected impulse (force 0, impulse = size, elapsed counting on from
    its onset) until the next onset.
    During a push ``force`` is the current force: the kind is IMPULSE with the size predicted for
    a standard impulse (force × IMPULSE_DURATION) up to ``impulse_max_duration``, then CONSTANT.
    """

    def __init__(self, model: ContactRobot, settings: EstimatorSettings) -> None:
        self.model = model
        self.settings = settings
        self._reconstruct = _Reconstructor(model, settings.contact_threshold)
        self._observers = _Observers(model, settings.observer_gain, settings.wrench_window)
        self._fit = _HeightFit(model)
        self.state: Reconstruction | None = None
        """The full state of the last sample used."""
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

    def update(self, stamp: float, q: Any, v: Any, effort: Any, wrenches: Any) -> PushEstimate:
        """Process one sample and return the current estimate.

        q, v, effort (nu,) are in model joint order (the actuator efforts); ``wrenches``
        (n_feet × 6: force, moment) are each foot's ground reaction in its sensor frame about the sole
        centre, in the model file's contact order.  Raises ConfigError on non-finite or wrongly sized
        input or a stamp not after the previous one (at most ``max_gap`` before it); the sample is
        then ignored.  A jump of more than ``max_gap`` either way (a gap, a clock reset) restarts the
        observers and forgets the last push.
        """
        n, feet = self.model.nu, len(self.model.contacts)
        if not math.isfinite(stamp):
            raise ConfigError(f"stamp {stamp} is not finite")
        q, v, tau = (finite_vector(name, x, n) for name, x in (("q", q), ("v", v), ("effort", effort)))
        wrenches = finite_vector("foot wrenches", wrenches, feet * WRENCH_SIZE).reshape(feet, WRENCH_SIZE)
        if self._stamp is not None and 0 <= self._stamp - stamp <= self.settings.max_gap:
            raise ConfigError(f"stamp {stamp:.6f} s is not after the previous one ({self._stamp:.6f} s)")
        self.restarted = self._stamp is not None and abs(stamp - self._stamp) > self.settings.max_gap
        if self.restarted:
            self._observers.restart()
            self._forget_push()
        self.state = self._reconstruct(q, v, wrenches)
        self._observers.update(stamp, self.state, tau)
        self._stamp = stamp
        return self._classify(stamp, self.state.q)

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
    """Matches message streams (a joint state and every foot's wrench) by equal stamps.

    Items wait in a small buffer per stream; when a stamp is complete on every stream, its items
    are returned and everything older still waiting is dropped (a partner of it was lost).
    """

    def __init__(self, streams: int = 2, capacity: int = 10) -> None:
        self.capacity = capacity
        self._pending: tuple[dict[int, Any], ...] = tuple({} for _ in range(streams))

    def add(self, side: int, stamp: int, item: Any) -> tuple[tuple[Any, ...] | None, list[tuple[int, int]]]:
        """Add an item of stream ``side`` (0 … streams − 1) at ``stamp`` (ns).

        Returns the completed items (one per stream, in stream order) or None, and the (side, stamp)
        of the items dropped unmatched.
        """
        self._pending[side][stamp] = item
        dropped: list[tuple[int, int]] = []
        if all(stamp in pending for pending in self._pending):
            items = tuple(pending.pop(stamp) for pending in self._pending)
            for s, pending in enumerate(self._pending):
                for old in sorted(k for k in pending if k < stamp):
                    del pending[old]
                    dropped.append((s, old))
            return items, dropped
        mine = self._pending[side]
        while len(mine) > self.capacity:
            oldest = min(mine)
            del mine[oldest]
            dropped.append((side, oldest))
        return None, dropped
