"""
Push estimation from joint states and the feet's force/torque sensors (no ground truth).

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

The linear one is a Kalman filter (:class:`_LinearFilter`): its state is m·c, the momentum and
the push force (a random walk of intensity ``force_drift``), its readings m·c(q) and m v_com(q, v)
with the covariance of the joint readings' noise (``position_noise_*``, ``velocity_noise_*``)
through the com Jacobian; the positions carry the momentum far better than noisy velocities do.
With exact readings (the defaults) it reads the momentum alone and trusts it.  S(t), the
unexplained change of its momentum, is the push's impulse so far.  The generalized one filters
its residual rate with a first-order lag (``observer_gain``).  The push height is the point of
the push chain whose J_pᵀ F best matches τ_ext over the samples of the current push (closed form
per body, since J_pᵀ F is affine in the height along a body), F being the momentum reading's own
unexplained rate through that same lag: the same readings and dynamics as τ_ext.  Its noise
would bias a least-squares height low (errors in variables: −0.2 to −0.3 m at the head under
the realistic profile), so while the push may still be an impulse the fit is by instrumental
variables, the instrument the filter's rate of S through the lag (low noise; alone as F it lags
τ_ext, with the same bias).  A constant push, at a steady force, is fitted by least squares on
that instrument (its estimate varies less), as is one whose instrument is weak
(IV_MIN_STRENGTH).  With exact readings the two forces are one.  While no push runs, the
residuals' offsets (sensor bias, model error) and the rms of the force's fast part (NOISE_HIGHPASS)
are learnt (``tare_time``); the offsets are subtracted, and the thresholds rise with the rms
(``onset_sigmas``).
Pushes are classified with onset/release hysteresis: one that ends within
``impulse_max_duration`` of its onset is an impulse, sized by its integrated impulse; a longer
one is a constant push, sized by its current force.  A push ends once its force has stayed below
the release for ``release_dwell``; an impulse is reported ended from its first sample below it,
and a force back above the onset threshold within the dwell goes on with it (a weak constant push's
dip).  The direction is that of the horizontal
vector that gives the size (0 forward, clockwise from above positive): any direction, ±π/2 for
the lateral model.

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

from collections.abc import Sequence
from dataclasses import dataclass, replace
import math
from typing import Any

from balance_ros.core.control.safety import match_joint_state
from balance_ros.core.dynamics.contact import ContactDynamics, ContactState
from balance_ros.core.dynamics.profile import RobotProfile
from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import check_time, PushEstimate
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.joints import name_indices
from balance_ros.core.model.push import IMPULSE_DURATION, PushKind, vector_direction
from balance_ros.core.model.robot import GRAVITY
from balance_ros.core.optimization.constrained_lqr import motion_basis
from balance_ros.core.settings import NON_NEGATIVE, POSITIVE, require, RobotSettings, setting
import numpy as np
import pinocchio as pin

STAMP_RESOLUTION = 1e-9
"""Stamps are whole nanoseconds: durations compare with this tolerance, so that float rounding of
the stamps never decides whether a push lasted exactly ``impulse_max_duration``."""
WRENCH_SIZE = 6
"""A foot wrench: force (3) then moment (3), in the foot's sensor frame."""
NOISE_HIGHPASS = 0.5
"""Time constant (s) of the slow part of the tared force, which the noise rms leaves out.  A push
held below the onset, or missed and being tared away, is slower; the filtered force's noise is
faster (at rest under the realistic profile its rms is 1.04 N either way).  With the whole force's
rms, a weak push released as an impulse and then tared away raised it to several N, and the
thresholds with it: in the delayed realistic run of constant_series the 10, 15 and 20 N pushes
after the 6 N one were never seen."""


@dataclass(frozen=True)
class EstimatorSettings(RobotSettings):
    """Parameters of the push estimator (the dynamic ones apply from the next sample)."""

    observer_gain: float = setting(
        200.0,
        'bandwidth K_o (1/s) of the generalized momentum observer: its residual follows the push '
        'with time constant 1/K_o', POSITIVE)
    force_drift: float = setting(
        30.0,
        "how fast (N/sqrt(s), a random walk's intensity) the linear momentum filter lets the push "
        'force change: higher follows pushes faster and passes more sensor noise; it matters only '
        'with sensor noise',
        POSITIVE)
    position_noise_revolute: float = setting(
        0.0, "std (rad) of the noise of a revolute joint's position reading (0: exact readings)",
        NON_NEGATIVE)
    position_noise_prismatic: float = setting(
        0.0, "std (m) of the noise of a prismatic joint's position reading (0: exact readings)",
        NON_NEGATIVE)
    velocity_noise_revolute: float = setting(
        0.0, "std (rad/s) of the noise of a revolute joint's velocity reading (0: exact readings)",
        NON_NEGATIVE)
    velocity_noise_prismatic: float = setting(
        0.0, "std (m/s) of the noise of a prismatic joint's velocity reading (0: exact readings)",
        NON_NEGATIVE)
    tare_time: float = setting(
        5.0,
        "time constant (s) with which the residuals' offset (F/T bias, model error) is learnt "
        'while no push runs and subtracted (a plain mean over the first tare_time after a start)',
        POSITIVE)
    onset_sigmas: float = setting(
        4.0,
        'the onset and release thresholds rise, in proportion, so that a push starts only above '
        "this many times the rms of the estimated force's fast part (faster than "
        f'{NOISE_HIGHPASS} s) while no push runs (its measured noise; 0: off; with exact '
        'readings the rms is 0)', NON_NEGATIVE, dynamic=True)
    onset_threshold: float = setting(5.0, 'estimated push force (N) at which a push starts',
                                     POSITIVE, dynamic=True)
    release_threshold: float = setting(
        2.5, 'estimated push force (N) below which a push ends (at most onset_threshold)',
        POSITIVE, dynamic=True)
    impulse_max_duration: float = setting(
        0.15,
        'a push that ends within this time (s) of its onset is an impulse, a longer one is '
        'constant',
        POSITIVE, dynamic=True)
    release_dwell: float = setting(
        0.0,
        'a push ends once its force has stayed below the release threshold this long (s): the '
        "noise's dips do not end it (0: at once); one that went below it within "
        'impulse_max_duration of its onset is reported as that ended impulse meanwhile, and goes '
        'on only if its force comes back above the onset threshold', NON_NEGATIVE, dynamic=True)
    max_gap: float = setting(
        0.1,
        'longest time (s) between two updates; after a longer gap (or a jump back in time) the '
        'observers restart (at least control_period)', POSITIVE, dynamic=True)
    wrench_window: float = setting(
        0.001,
        'the foot wrenches are readings averaged over this time (s) before their stamp: the '
        "simulator's physics_dt (its readings are its last physics step); 0 for instantaneous "
        'sensors (at most control_period)', NON_NEGATIVE)
    contact_threshold: float = setting(
        5.0,
        'a foot is on the ground while its measured normal force (N) is above this; the base is '
        'placed on such a foot (the push contact if it is down)', POSITIVE)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.release_threshold <= self.onset_threshold, 'release_threshold',
                self.release_threshold,
                f'must be at most onset_threshold ({self.onset_threshold})')
        require(self.max_gap >= self.control_period, 'max_gap', self.max_gap,
                f'must be at least control_period ({self.control_period})')
        require(self.wrench_window <= self.control_period, 'wrench_window', self.wrench_window,
                f'must be at most control_period ({self.control_period})')


NOISY_OBSERVER_GAIN = 20.0
"""observer_gain (1/s) for noisy joint readings: at the realistic profile's 0.02 rad/s velocity
noise 200/s passes 75–84 N or N·m rms of noise into τ_ext's base and ankle rows at rest (the
heights wander by decimetres), 20/s 12–14."""
NOISY_FORCE_DRIFT = 10.0
"""force_drift (N/√s) for noisy joint readings: under the realistic profile the force's rms at rest
is 1.0 N with it, 2.4 N at 30 (the onset rises with it: none of the 6–20 N pushes of the shipped
constant_series is then seen)."""
NOISY_IMPULSE_MAX_DURATION = 0.25
"""impulse_max_duration (s) for noisy joint readings: the filtered force falls below the release
threshold 90–100 ms after a 0.1 s impulse ended (under the realistic profile), 0.16–0.18 s after
its onset was detected; at 0.15 s every impulse of the shipped bags was taken for a constant push
as it ended, and forgotten."""
NOISY_RELEASE_DWELL = 0.1
"""release_dwell (s) for noisy joint readings: under the realistic profile the filtered force of
a 4–5 N push dips below the 2.5 N release for up to 77–96 ms at a time; at once, such a push was
ended by a dip and what remained of it taken for an impulse, whose gains were held.  A dip within
impulse_max_duration of the onset ended a 6 N push as two impulses (the rest was tared away, and
the push read 91 % low) on the constant gains of the noisy running gate
(config/tuning/sagittal.yaml), so an impulse's end waits for the dwell too."""


def sensor_settings(settings: EstimatorSettings, profile: RobotProfile) -> EstimatorSettings:
    """
    Return ``settings`` for the joint readings of a robot profile.

    Its encoder noise and quantisation (std √(noise² + resolution²/12)) and velocity noise, and for
    noisy readings NOISY_OBSERVER_GAIN, NOISY_FORCE_DRIFT, NOISY_IMPULSE_MAX_DURATION and
    NOISY_RELEASE_DWELL. Unchanged for exact readings.
    """
    figures = {
        f'{figure}_{kind}': getattr(profile, f'{figure}_{kind}')
        for figure in ('position_noise', 'velocity_noise')
        for kind in ('revolute', 'prismatic')
    }
    for kind in ('revolute', 'prismatic'):
        figures[f'position_noise_{kind}'] = math.hypot(
            figures[f'position_noise_{kind}'],
            getattr(profile, f'encoder_resolution_{kind}') / math.sqrt(12))
    if not profile.noisy_readings:
        return settings
    return replace(settings, observer_gain=NOISY_OBSERVER_GAIN, force_drift=NOISY_FORCE_DRIFT,
                   impulse_max_duration=NOISY_IMPULSE_MAX_DURATION,
                   release_dwell=NOISY_RELEASE_DWELL, **figures)


MAX_MAGNITUDE = 1e150
"""Largest sample value (any unit) the estimator takes: the observers multiply two sample values at
most (M v, C(q, v)ᵀ v), so below this nothing overflows; 1e308 velocities or efforts turned the
observers' state to nan for good.  No sensor reads anything near it."""


def finite_vector(name: str, values: Any, size: int) -> np.ndarray:
    """
    ``values`` as a float vector of ``size`` finite entries within ±MAX_MAGNITUDE.

    Else ConfigError naming it.
    """
    try:
        array = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{name} is not a list of numbers ({exc})') from exc
    if array.size != size:
        raise ConfigError(f'{name} has {array.size} values, expected {size}')
    if not np.all(np.isfinite(array)):
        raise ConfigError(f'{name} is not finite: {array.tolist()}')
    if np.any(np.abs(array) > MAX_MAGNITUDE):
        raise ConfigError(
            f'{name} has values beyond ±{MAX_MAGNITUDE:g}, which overflow the observers: '
            f'{array.tolist()}')
    return array


def joint_state_arrays(
    names: Sequence[str], position: Any, velocity: Any, effort: Any, joints: Sequence[str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Positions, velocities and efforts of ``joints`` (in that order) from a joint state.

    Names are matched like the controller's (:func:`safety.match_joint_state`: each joint once,
    no others); the efforts must be as many as the names and finite.  ConfigError otherwise.
    """
    q, v = match_joint_state(names, position, velocity, joints)
    tau = finite_vector('joint state effort', effort,
                        len(names))[name_indices(names, joints, 'joint state')]
    return q, v, tau


@dataclass(frozen=True)
class _Segment:
    """
    The part of the push chain one body covers.

    Heights [low, high] and the affine body point local(h) = origin + (h − low) · slope in the
    body's joint frame.
    """

    joint_id: int
    low: float
    high: float
    origin: np.ndarray
    slope: np.ndarray


def _chain_segments(robot: ContactRobot) -> tuple[_Segment, ...]:
    """Return the bodies of the push chain, each with the upright heights it covers."""
    segments = []
    for joint_id, low, high in robot.push_segments():
        # two interior points fix the affine map (the ends may belong to the neighbouring bodies)
        first, second = (robot.push_point(low + f * (high - low)) for f in (1 / 3, 2 / 3))
        slope = (second.local_point - first.local_point) / (second.height - first.height)
        origin = first.local_point - (first.height - low) * slope
        segments.append(_Segment(joint_id, low, high, origin, slope))
    return tuple(segments)


def _affine(jac: np.ndarray, rotation: np.ndarray, seg: _Segment,
            force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    J_pᵀ F = a + b h on a body (a, b: nv, each).

    Of its joint's Jacobian (6 × nv, LOCAL_WORLD_ALIGNED) and rotation (3 × 3), a world force (3,).
    """
    # point velocity = v_o + ω × r  =>  J_pᵀ F = J_vᵀ F + J_ωᵀ (r × F), r affine in h
    b = jac[3:].T @ (pin.skew(rotation @ seg.slope) @ force)
    return jac[:3].T @ force + jac[3:].T @ (
        pin.skew(rotation @ seg.origin) @ force) - seg.low * b, b


IV_MIN_STRENGTH = 10.0
"""Least strength n ρ² / (1 − ρ²) of the instrument for the instrumental-variables height (the
usual rule of thumb against weak instruments: a first-stage F of 10), ρ = Σ b(Z)·b(F) /
√(Σ|b(Z)|² Σ|b(F)|²) the correlation of the instrument with the force over the n samples; weaker
ones make the height wild.  Measured under the realistic profile, by the release: the sagittal
impulses 23–118 (ρ 0.77–0.93 over 15–17 samples), the onsets of noise and of the rebound after
an impulse at most 4.8 (ρ −0.69 to 0.53 over 2–14 samples), the 3-D model's 30 N impulses
73–131 (ρ 0.59–0.70, but over 133–139 samples at 1 kHz)."""


class _HeightFit:
    """
    Push height over samples, τ_ext,k = J_p(h, q_k)ᵀ F_k + noise, two ways.

    On each body J_pᵀ F = a(F) + b(F) h; with instrument forces Z_k the instrumental-variables
    height is Σ b(Z)·(τ − a(F)) / Σ b(Z)·b(F) and the least-squares one
    Σ b(Z)·(τ − a(Z)) / Σ |b(Z)|², each clamped to the body, on the body of least residual of
    least squares on Z, Σ |τ − a(Z) − b(Z) h|² (that on F would be biased like its height): six
    sums per body (Σ |b(F)|² for the instrument's correlation).
    """

    def __init__(self, robot: ContactRobot) -> None:
        self._robot = robot
        self._data = robot.pin_model.createData()
        self._segments = _chain_segments(robot)
        self.reset()

    def reset(self) -> None:
        """Forget the samples."""
        # Σ b(Z)·b(F), Σ b(Z)·(τ − a(F)), Σ |b(F)|², Σ |b(Z)|², Σ b(Z)·(τ − a(Z)), Σ |τ − a(Z)|²
        self._sums = np.zeros((len(self._segments), 6))
        self._samples = np.zeros(len(self._segments))

    def add(self, q: np.ndarray, force: np.ndarray, instrument: np.ndarray,
            tau_ext: np.ndarray) -> None:
        """
        Add one sample: the push force and its instrument (world; 3, each), τ_ext (nv,).

        At configuration q (nq,).
        """
        pm = self._robot.pin_model
        pin.computeJointJacobians(pm, self._data, q)
        for i, seg in enumerate(self._segments):
            jac = pin.getJointJacobian(pm, self._data, seg.joint_id, pin.LOCAL_WORLD_ALIGNED)
            rotation = self._data.oMi[seg.joint_id].rotation
            a, b = _affine(jac, rotation, seg, force)
            a_z, b_z = _affine(jac, rotation, seg, instrument)
            err_z = tau_ext - a_z
            sums = np.array([b_z @ b, b_z @ (tau_ext - a), b @ b, b_z @ b_z, b_z @ err_z,
                             err_z @ err_z])
            if np.all(np.isfinite(
                    sums)):  # a sample too large to square tells nothing about the height
                self._sums[i] += sums
                self._samples[i] += 1

    def height(self, instrumental: bool) -> float | None:
        """
        Return the best height over the samples so far; None when they carry no information.

        By instrumental variables on a body where the instrument is strong (IV_MIN_STRENGTH),
        else by least squares.
        """
        best, best_residual = None, math.inf
        for seg, samples, (zb, ze, bb, zz, zez, eez) in zip(self._segments, self._samples,
                                                            self._sums):
            if zz <= 1e-12:
                continue
            square = zb * zb / max(zz * bb, 1e-300)  # ρ²
            strong = instrumental and zb > 0 and samples * square >= IV_MIN_STRENGTH * (1 - square)
            h = min(max(ze / zb if strong else zez / zz, seg.low), seg.high)
            residual = eez - 2 * h * zez + h * h * zz
            if residual < best_residual:
                best, best_residual = h, residual
        return best


@dataclass(frozen=True)
class Reconstruction:
    """
    The full state of a sample.

    Configuration (nq,), velocity (nv,), the feet on the ground (bolted, or loaded), the foot the
    base was placed on, and the feet's ground force (3,, world) and generalized force Σ J_cᵀ w
    (nv,).
    """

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
        """
        ``q``, ``v`` (nu,) of the controlled joints.

        ``wrenches`` (n_feet × 6) in contact order.
        """
        robot = self._robot
        names = [c.name for c in robot.contacts]
        phase = frozenset(c.name for c, w in zip(robot.contacts, wrenches)
                          if not c.spec.unilateral or w[2] > self._threshold)
        push_contact = robot.spec.push_contact
        reference = push_contact if push_contact in phase or not phase else next(n for n in names
                                                                                 if n in phase)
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
    general: np.ndarray
    rest: np.ndarray
    momentum: np.ndarray


class _LinearFilter:
    """
    Kalman filter of the linear momentum.

    State m·c (com, kg·m), p = m·ċ (N·s) and the push force F (N), 3 axes each (9,); F is a random
    walk of intensity ``drift``. Over a period m·c and p move under the feet's force and gravity
    (their quadrature, given as the period's impulse and the double integral ∫(dt − t) f dt) and F;
    the readings are m·c(q) and p(q, v) with the covariance of the joint noise through the com
    Jacobian.
    """

    def __init__(self, drift: float) -> None:
        self._drift = drift
        self.restart()

    def restart(self) -> None:
        """Forget the history: :meth:`start` begins anew."""
        self.state: np.ndarray | None = None
        self._covariance = np.zeros((9, 9))

    def start(self, reading: np.ndarray, noise: tuple[np.ndarray, np.ndarray]) -> None:
        """
        Start at a ``reading`` (6,: m·c, p) of covariance ``noise`` (3 × 3 each).

        With no push.
        """
        self.state = np.concatenate([reading, np.zeros(3)])
        self._covariance = np.zeros((9, 9))
        self._covariance[:3, :3], self._covariance[3:6, 3:6] = noise

    def update(self, dt: float, impulse: np.ndarray, moment: np.ndarray, reading: np.ndarray,
               noise: tuple[np.ndarray, np.ndarray]) -> None:
        """
        Advance by ``dt`` with the known impulse (3,) and double integral (3,).

        Of the feet's force and gravity, then take a ``reading`` (6,: m·c, p) of covariance
        ``noise`` (3 × 3 each).
        """
        measured = np.zeros((6, 6))
        measured[:3, :3], measured[3:, 3:] = noise
        eye = np.eye(3)
        transition = np.block([[eye, dt * eye, 0.5 * dt * dt * eye], [0 * eye, eye, dt * eye],
                               [0 * eye, 0 * eye, eye]])
        walk = self._drift**2 * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                                          [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                                          [dt**3 / 6, dt**2 / 2, dt]])
        state = transition @ self.state + np.concatenate([moment, impulse, np.zeros(3)])
        predicted = transition @ self._covariance @ transition.T + np.kron(walk, eye)
        # exact positions say nothing the momentum does not (and their quadrature is the coarser
        # one)
        rows = slice(0 if np.any(noise[0]) else 3, 6)
        gain = np.linalg.solve(predicted[rows, rows] + measured[rows, rows], predicted[rows]).T
        self.state = state + gain @ (reading[rows] - state[rows])
        updated = predicted - gain @ predicted[rows]
        self._covariance = 0.5 * (updated + updated.T)


def joint_noise(robot: ContactRobot, settings: EstimatorSettings) -> tuple[np.ndarray, np.ndarray]:
    """Variances (nu,) of each joint's position and velocity reading, as ``settings`` give them."""
    return tuple(
        np.where(robot.prismatic, getattr(settings, f'{figure}_prismatic'),
                 getattr(settings, f'{figure}_revolute'))**2
        for figure in ('position_noise', 'velocity_noise'))


def momentum_reading_noise(robot: ContactRobot, dynamics: ContactDynamics,
                           variances: tuple[np.ndarray, np.ndarray],
                           reference: str) -> tuple[np.ndarray, np.ndarray]:
    """
    Covariances (3 × 3 each) of the readings m·c(q) and p(q, v) from the joint readings' noise.

    ``variances`` (nu,: position, velocity; :func:`joint_noise`) through the com Jacobian, the base
    placed on the ``reference`` foot; taken at the upright posture (the robot stands near it).
    """
    upright = dynamics.standing_state().q
    joint_rates = np.column_stack(
        [dynamics.velocity_on(upright, unit, reference) for unit in np.eye(robot.nu)])
    com = robot.total_mass * pin.jacobianCenterOfMass(
        robot.pin_model, robot.pin_model.createData(), upright) @ joint_rates
    return tuple(com @ np.diag(variance) @ com.T for variance in variances)


class _Observers:
    """
    The linear momentum filter.

    And the generalized momentum observer (see the module docstring).
    """

    def __init__(self, robot: ContactRobot, settings: EstimatorSettings) -> None:
        self._robot = robot
        self._dynamics = ContactDynamics(robot)
        self._data = robot.pin_model.createData()
        self._gain = settings.observer_gain
        self._window = settings.wrench_window
        self._gravity = np.array([0.0, 0.0, -robot.total_mass * GRAVITY])
        self._linear = _LinearFilter(settings.force_drift)
        self._joint_noise = joint_noise(robot, settings)
        self._covariances: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.restart()

    def restart(self) -> None:
        """Forget the history: the next sample starts the observers at zero residual."""
        self._previous: _Previous | None = None
        self._linear.restart()
        self.impulse = np.zeros(3)
        """Unexplained linear momentum change since the start (N·s): the pushes' impulse so far."""
        self.lagged_force = np.zeros(3)
        """The impulse's rate through the generalized observer's lag (N, world; 3,): the height
        fit's instrument."""
        self.reading_force = np.zeros(3)
        """The momentum reading's unexplained rate through the generalized observer's lag (N,
        world; 3,): the push force with the dynamics and noise of ``tau_ext``."""
        self.tau_ext = np.zeros(self._robot.nv)
        """Generalized momentum residual: the push's generalized force (nv,, base included)."""

    @property
    def push_force(self) -> np.ndarray:
        """Return the linear momentum filter's push force (N, world; 3,)."""
        return np.zeros(3) if self._linear.state is None else self._linear.state[6:]

    def _mass(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q) (armatures included), symmetric."""
        mass = pin.crba(self._robot.pin_model, self._data, q)
        return np.triu(mass) + np.triu(mass, 1).T

    def _terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        m·c and the linear momentum (6,).

        Generalized momentum and C(q, v)ᵀ v − g(q) + the springs' and dampers' forces.
        """
        robot, pm, data = self._robot, self._robot.pin_model, self._data
        pin.centerOfMass(pm, data, q, v)
        linear = robot.total_mass * np.concatenate([data.com[0], data.vcom[0]])
        coriolis = pin.computeCoriolisMatrix(pm, data, q, v)
        rest = coriolis.T @ v - pin.computeGeneralizedGravity(pm, data, q) + robot.actuation(
            robot.passive_efforts(q, v))
        return linear, self._mass(q) @ v, rest

    def _reading_noise(self, reference: str) -> tuple[np.ndarray, np.ndarray]:
        """Covariances (3 × 3 each) of m·c and p, the base on ``reference`` (computed once)."""
        if reference not in self._covariances:
            self._covariances[reference] = momentum_reading_noise(
                self._robot, self._dynamics, self._joint_noise, reference)
        return self._covariances[reference]

    def _jump(self, state: Reconstruction,
              effort_change: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Change of the feet's ground force (3,) and generalized force (nv,) when the efforts change.

        By ``effort_change`` at a fixed state (the push unchanged): the constrained response.
        """
        robot = self._robot
        mass = self._mass(state.q)
        tau = robot.actuation(effort_change)
        basis = motion_basis(self._dynamics, ContactState(state.q, state.v, state.phase, ()))
        acceleration = basis @ np.linalg.solve(basis.T @ mass @ basis, basis.T @ tau)
        jcom = pin.jacobianCenterOfMass(robot.pin_model, self._data, state.q)
        return robot.total_mass * jcom @ acceleration, mass @ acceleration - tau

    def update(self, t: float, state: Reconstruction, effort: np.ndarray) -> None:
        """
        Advance to a sample.

        ``effort`` is held since the previous one; the wrenches are measured under it.
        """
        linear, general, rest = self._terms(state.q, state.v)
        noise = self._reading_noise(state.reference)
        prev = self._previous
        if prev is None:
            self._linear.start(linear, noise)
        else:
            dt = t - prev.stamp
            # the feet's forces jump with the efforts at the period start: the previous sample's
            # readings were measured under the previous efforts
            ground_jump, contact_jump = self._jump(prev.state, effort - prev.effort)
            # the last `window` of the period is the reading itself, the rest runs from the start
            # (the previous reading and the jump) to it
            window = min(self._window, dt)
            ramp, start = dt - window, prev.state.ground_force + ground_jump
            last = window / dt
            ground = last * state.ground_force + (1.0 - last) * 0.5 * (start + state.ground_force)
            # ∫(dt − t) f dt of the ramp and the held reading
            moment = (start * (dt * ramp - ramp**2 / 2) + (state.ground_force - start) *
                      (dt * ramp / 2 - ramp**2 / 3) + state.ground_force * window**2 / 2 +
                      self._gravity * dt * dt / 2)
            contact = (last * state.contact_force + (1.0 - last) * 0.5 *
                       (prev.state.contact_force + contact_jump + state.contact_force))
            known = dt * (ground + self._gravity)
            momentum = self._linear.state[3:6]
            self._linear.update(dt, known, moment, linear, noise)
            force_rate = (self._linear.state[3:6] - momentum - known) / dt
            self.impulse = self.impulse + dt * force_rate
            torque_rate = ((general - prev.general) / dt - self._robot.actuation(effort) - contact
                           - 0.5 * (prev.rest + rest))
            alpha = 1.0 - math.exp(-self._gain * dt)
            reading_rate = (linear[3:] - prev.momentum - known) / dt
            self.lagged_force = self.lagged_force + alpha * (force_rate - self.lagged_force)
            self.reading_force = self.reading_force + alpha * (reading_rate - self.reading_force)
            self.tau_ext = self.tau_ext + alpha * (torque_rate - self.tau_ext)
        self._previous = _Previous(t, state, effort, general, rest, linear[3:])


def _size_direction(vector: np.ndarray) -> tuple[float, float]:
    """Horizontal magnitude and push direction (0 forward, clockwise from above positive)."""
    return float(math.hypot(vector[0], vector[1])), vector_direction(vector)


class _Offset:
    """
    What a residual reads while no push runs (the sensors' bias, the model's error).

    The mean of the samples learnt so far while they span less than ``time`` s, then a first-order
    lag of that time constant.
    """

    def __init__(self, time: float, size: int) -> None:
        self._time = time
        self._count = 0
        self.value = np.zeros(size)

    def learn(self, sample: np.ndarray, dt: float) -> None:
        """Take a sample ``dt`` after the previous one (0 for the first)."""
        self._count += 1
        weight = max(1.0 / self._count, 1.0 - math.exp(-dt / self._time))
        self.value = self.value + weight * (sample - self.value)


@dataclass(frozen=True)
class _Impulse:
    """A detected impulse that has ended: kept as "the last detected push" until the next onset."""

    onset: float
    size: float
    height: float
    direction: float

    def estimate(self, stamp: float) -> PushEstimate:
        """Return the estimate that reports this impulse at ``stamp`` (s), after it."""
        return PushEstimate(stamp, PushKind.IMPULSE, self.size, self.height, self.direction, 0.0,
                            self.size, stamp - self.onset)


class PushEstimator:
    """
    Push force, height, kind and size from joint states and the feet's wrenches.

    Between pushes the estimate is kind None with size and force 0 (height and direction of the
    last push), or the last detected impulse (force 0, impulse = size, elapsed counting on from its
    onset) until the next onset. During a push ``force`` is the current force: the kind is IMPULSE
    up to ``impulse_max_duration``, then CONSTANT.  A running impulse's size is the larger of the
    standard impulse's at the current force (force × IMPULSE_DURATION) and the impulse so far: the
    force estimate lags the push, and as it decays after the push has ended, force ×
    IMPULSE_DURATION alone fell to a small impulse's gains just when the robot needed the largest
    torques (the suite lost 12.8 → 9.7 N·s forward).  Its direction is that of the same vector:
    the decaying force's direction is mostly noise (18.5° off on the 3-D bag under the realistic
    profile, against 1.0° for the impulse so far).
    """

    def __init__(self, model: ContactRobot, settings: EstimatorSettings) -> None:
        self.model = model
        self.settings = settings
        self._reconstruct = _Reconstructor(model, settings.contact_threshold)
        self._observers = _Observers(model, settings)
        self._fit = _HeightFit(model)
        self._force_offset = _Offset(settings.tare_time, 3)
        self._torque_offset = _Offset(settings.tare_time, model.nv)
        self._noise = _Offset(settings.tare_time, 1)
        """Mean square of the tared horizontal force's fast part while no push runs (N²)."""
        self._slow_force = _Offset(NOISE_HIGHPASS, 2)
        """The tared horizontal force's slow part while no push runs (N, world; 2,)."""
        self.state: Reconstruction | None = None
        """The full state of the last sample used."""
        self._stamp: float | None = None
        self.restarted = False
        """Whether the last update restarted the observers (a jump of more than max_gap)."""
        self._forget_push()

    def _forget_push(self) -> None:
        self._onset: float | None = None
        self._quiet_since: float | None = None  # since when the running push has been quiet
        self._ending: _Impulse | None = None  # the impulse a quiet push is, within its dwell
        self._start_impulse = np.zeros(3)  # impulse integral at the last quiet sample
        self._start_stamp = 0.0  # and its stamp
        self._last_impulse: _Impulse | None = None
        self._height = 0.0
        self._direction = 0.0

    def update(self, stamp: float, q: Any, v: Any, effort: Any, wrenches: Any) -> PushEstimate:
        """
        Process one sample and return the current estimate.

        q, v, effort (nu,) are in model joint order (the actuator efforts); ``wrenches`` (n_feet ×
        6: force, moment) are each foot's ground reaction in its sensor frame about the sole
        centre, in the model file's contact order.  Raises ConfigError on non-finite or wrongly
        sized input, values beyond ±MAX_MAGNITUDE, a stamp that is no time
        (``interfaces.check_time``) or one not after the previous one (at most ``max_gap`` before
        it); the sample is then ignored.  A jump of more than ``max_gap`` either way (a gap, a
        clock reset) restarts the observers and forgets the last push.
        """
        n, feet = self.model.nu, len(self.model.contacts)
        check_time(stamp, 'stamp')
        q, v, tau = (finite_vector(name, x, n)
                     for name, x in (('q', q), ('v', v), ('effort', effort)))
        wrenches = finite_vector('foot wrenches', wrenches,
                                 feet * WRENCH_SIZE).reshape(feet, WRENCH_SIZE)
        if self._stamp is not None and 0 <= self._stamp - stamp <= self.settings.max_gap:
            raise ConfigError(
                f'stamp {stamp:.6f} s is not after the previous one ({self._stamp:.6f} s)')
        restarted = self._stamp is not None and abs(stamp - self._stamp) > self.settings.max_gap
        if restarted:
            self._observers.restart()
            self._forget_push()
        state = self._reconstruct(q, v, wrenches)
        self._observers.update(stamp, state, tau)
        dt = 0.0 if self._stamp is None or restarted else stamp - self._stamp
        self.restarted, self.state, self._stamp = restarted, state, stamp
        return self._classify(stamp, dt, self.state.q)

    def _classify(self, stamp: float, dt: float, q: np.ndarray) -> PushEstimate:
        st, obs = self.settings, self._observers
        force_vector = obs.push_force - self._force_offset.value
        force, direction = _size_direction(force_vector)
        scale = max(1.0, st.onset_sigmas * math.sqrt(self._noise.value[0]) / st.onset_threshold)
        if self._onset is None:
            if force < scale * st.release_threshold:
                self._start_impulse, self._start_stamp = obs.impulse, stamp
            elif force >= scale * st.onset_threshold:
                self._onset, self._last_impulse = stamp, None
                self._fit.reset()
        elif force < scale * (st.onset_threshold if self._ending is not None
                              else st.release_threshold):
            if self._quiet_since is None:
                self._quiet_since = stamp
                if stamp - self._onset <= st.impulse_max_duration + STAMP_RESOLUTION:
                    size, direction = _size_direction(self._push_impulse(stamp))
                    self._ending = _Impulse(self._onset, size, self._height, direction)
            if stamp - self._quiet_since >= st.release_dwell - STAMP_RESOLUTION:
                if self._ending is not None:
                    self._last_impulse, self._direction = self._ending, self._ending.direction
                self._onset, self._start_impulse, self._start_stamp = None, obs.impulse, stamp
                self._quiet_since = self._ending = None
        else:
            self._quiet_since = self._ending = None
        if self._ending is not None:
            return self._ending.estimate(stamp)
        if self._onset is None:
            self._force_offset.learn(obs.push_force, dt)
            self._torque_offset.learn(obs.tau_ext, dt)
            fast = force_vector[:2] - self._slow_force.value
            self._noise.learn(np.array([fast @ fast]), dt)
            self._slow_force.learn(force_vector[:2], dt)
            kept = self._last_impulse
            if kept is None:
                return PushEstimate(stamp, None, 0.0, self._height, self._direction, 0.0, 0.0, 0.0)
            return kept.estimate(stamp)
        self._fit.add(q, obs.reading_force - self._force_offset.value,
                      obs.lagged_force - self._force_offset.value,
                      obs.tau_ext - self._torque_offset.value)
        elapsed = stamp - self._onset
        may_be_impulse = elapsed <= st.impulse_max_duration + STAMP_RESOLUTION
        height = self._fit.height(instrumental=may_be_impulse)
        if height is not None:
            self._height = height
        impulse, impulse_direction = _size_direction(self._push_impulse(stamp))
        if may_be_impulse:
            kind, size = PushKind.IMPULSE, max(force * IMPULSE_DURATION, impulse)
            if impulse > force * IMPULSE_DURATION:
                direction = impulse_direction
        else:
            kind, size = PushKind.CONSTANT, force
        self._direction = direction
        return PushEstimate(stamp, kind, size, self._height, direction, force, impulse, elapsed)

    def _push_impulse(self, stamp: float) -> np.ndarray:
        """
        Return the tared impulse (N·s, 3,) of the running push from its last quiet sample.

        To ``stamp``.
        """
        return (self._observers.impulse - self._start_impulse
                - (stamp - self._start_stamp) * self._force_offset.value)


class StampPairer:
    """
    Matches message streams (a joint state and every foot's wrench) by equal stamps.

    Items wait in a small buffer per stream; when a stamp is complete on every stream, its items
    are returned and everything older still waiting is dropped (a partner of it was lost).
    """

    def __init__(self, streams: int = 2, capacity: int = 10) -> None:
        self.capacity = capacity
        self._pending: tuple[dict[int, Any], ...] = tuple({} for _ in range(streams))

    def add(self, side: int, stamp: float,
            item: Any) -> tuple[tuple[Any, ...] | None, list[tuple[int, float]]]:
        """
        Add an item of stream ``side`` (0 … streams − 1).

        At ``stamp`` (s, ``interfaces.stamp_seconds``).

        Returns the completed items (one per stream, in stream order) or None, and the (side,
        stamp) of the items dropped unmatched.
        """
        self._pending[side][stamp] = item
        dropped: list[tuple[int, float]] = []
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
