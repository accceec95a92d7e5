"""
Push estimation from simulated joint states and foot wrenches (core.estimation, no DDS).

The sagittal robot is simulated with the fixed-base core.dynamics at 1 ms under an LQR controller
(upright LQR, or the LQR at a constant push's lean while it acts) with the torque held over each
10 ms period; the estimator (on the model file's contact robot, the bolted foot's frame being the
world's) sees what the simulator publishes at each period boundary t_k: the state, the torque held
up to t_k and the ground reaction at t_k under that torque (an instantaneous reading:
wrench_window 0), or, as the simulator engine core.simulation does, the reaction of the last 1 ms
step (wrench_window 1 ms), which is checked on the engine itself too, for both models (the lateral
one's two feet, sideways pushes, feet that lift and land).  Accuracy targets: constant push size
error < 5 %, height error < 5 cm, impulse error < 5 %, detection within 20 ms.

Under the realistic robot profile (config/profiles/realistic.yaml, less its actuation delay) the
shipped sagittal bags and a minute of standing go through the offline chain
(core.control.closed_loop) with the estimator set for the profile's sensors
(observer.sensor_settings), scored by run_analysis.push_episodes: constant pushes keep the
targets and no push is seen at rest; detection (70 ms, not 20), impulse size (12 %, not 10 %) and
impulse height (32 cm, not 5) fall short of issue 9's targets (PROFILED_* below).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path

from balance_ros.core.control.closed_loop import ClosedLoopRun, replay_bag, run_closed_loop
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.law import control_torque, effort_bounds, foot_bounds
from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.dynamics.profile import load_profile, NOMINAL, RobotProfile
from balance_ros.core.dynamics.rigid import Dynamics
from balance_ros.core.dynamics.simulation import Simulation as SimulationEngine
from balance_ros.core.dynamics.simulation import SimulatorSettings
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.detectability import DetectionBound
from balance_ros.core.estimation.observer import (
    _HeightFit, EstimatorSettings, finite_vector, joint_state_arrays, NOISY_FORCE_DRIFT,
    NOISY_IMPULSE_MAX_DURATION, NOISY_OBSERVER_GAIN, NOISY_RELEASE_DWELL, PushEstimator,
    sensor_settings, StampPairer,
)
from balance_ros.core.io.interfaces import ESTIMATE_FIELDS, KIND_CODES, PushEstimate, PushWrench
from balance_ros.core.io.recording import PushRequest
from balance_ros.core.io.run_analysis import direction_difference, push_episodes, PushEpisode
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import direction_vector, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.constrained_lqr import lqr_gains as manifold_lqr_gains
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.parameters import node_settings, sensor_node_settings
from factory import CASES, ModelCase, REPO, robot
import numpy as np
import pytest

PERIOD, PHYSICS_DT = 0.01, 0.001
HEAD = 1.4918
FORWARD, BACKWARD = 0.0, math.pi
SIZE_TOLERANCE, HEIGHT_TOLERANCE, DETECTION_DELAY = 0.05, 0.05, 0.020


@dataclass(frozen=True)
class Sample:
    """What the simulator publishes at t_k (model joint order)."""

    stamp: float
    q: np.ndarray
    v: np.ndarray
    effort: np.ndarray
    force: np.ndarray
    moment: np.ndarray


class Simulation:
    """The sagittal robot under LQR control and scripted pushes."""

    def __init__(self, model: RobotModel, config_path: Path) -> None:
        self.model = model
        self.rollout = load_optimize_config(config_path).rollout
        self.factory = RolloutFactory(model, self.rollout)
        self.dynamics = Dynamics(model)
        self.upright = lqr_gains(self.factory, np.zeros(model.nx), np.zeros(3),
                                 model.push_point(HEAD))

    def _controller(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        """(K, x_d) while ``push`` acts: the LQR at the lean for a constant push, else upright."""
        if push.kind is PushKind.IMPULSE:
            return self.upright, np.zeros(self.model.nx)
        point = self.model.push_point(push.height)
        lean = np.concatenate(
            [equilibrium(self.model, push.world_force(), point),
             np.zeros(self.model.nq)])
        return lqr_gains(self.factory, lean, push.world_force(), point), lean

    def run(self, pushes: list[Push], horizon: float,
            last_step_wrench: bool = False) -> list[Sample]:
        """
        Return samples every PERIOD over ``horizon`` seconds; pushes must not overlap.

        The wrench is the ground reaction at t_k under the held torque, or with
        ``last_step_wrench`` the reaction during the last 1 ms physics step before t_k.
        """
        model, n, dyn = self.model, self.model.nq, self.dynamics
        controllers = [self._controller(p) for p in pushes]
        points = [model.push_point(p.height) for p in pushes]

        def acting(t: float) -> int | None:
            return next(
                (i for i, p in enumerate(pushes) if p.start <= t + 1e-12 < p.start + p.length),
                None)

        def push_at(t: float) -> tuple[np.ndarray, object]:
            i = acting(t)
            return (np.zeros(3), None) if i is None else (pushes[i].world_force(), points[i])

        x, tau, samples = np.zeros(model.nx), np.zeros(n), []
        last_step = dyn.ground_reaction(x[:n], x[n:], np.zeros(n), np.zeros(3), None)
        for k in range(round(horizon / PERIOD)):
            t = k * PERIOD
            force, point = push_at(t)
            ground = last_step if last_step_wrench else dyn.ground_reaction(
                x[:n], x[n:], dyn.acceleration(x[:n], x[n:], tau, force, point), force, point)
            samples.append(
                Sample(t, x[:n].copy(), x[n:].copy(), tau.copy(), ground.force, ground.moment))
            i = acting(t)
            gains, desired = (self.upright, np.zeros(model.nx)) if i is None else controllers[i]
            bounds = effort_bounds(model.effort_limit, model.foot_joint_mask,
                                   ground.normal / model.weight, self.rollout.cop_margin)
            tau = control_torque(gains, x, desired, bounds)
            for j in range(round(PERIOD / PHYSICS_DT)):
                force, point = push_at(t + j * PHYSICS_DT)
                x_next, accel = dyn.step(x, tau, force, point, PHYSICS_DT)
                if last_step_wrench:
                    last_step = dyn.ground_reaction(x[:n], x[n:], accel, force, point)
                x = x_next
        return samples


INSTANT = EstimatorSettings(wrench_window=0.0)
"""The estimator's settings for this file's instantaneous wrench readings."""


def wrenches(sample: Sample) -> list[np.ndarray]:
    """
    Return the sagittal foot's wrench.

    (world frame = the bolted foot's, about the sole centre).
    """
    return [np.concatenate([sample.force, sample.moment])]


def estimate_all(samples: list[Sample],
                 settings: EstimatorSettings = INSTANT) -> list[PushEstimate]:
    """Feed every (sagittal) sample to a fresh estimator."""
    estimator = PushEstimator(robot('sagittal'), settings)
    return [estimator.update(s.stamp, s.q, s.v, s.effort, wrenches(s)) for s in samples]


@pytest.fixture(scope='module')
def simulation(sagittal_model: RobotModel, optimize_config_path: Path) -> Simulation:
    """Return the simulated robot (LQR gains computed once)."""
    return Simulation(sagittal_model, optimize_config_path)


def _detection_delay(estimates: list[PushEstimate], push: Push) -> float:
    detected = next(e for e in estimates if e.kind is not None)
    return detected.stamp - push.start


# size N·s, height m (legs below 0.661 m, torso above), direction, start s (on or off the sample
# grid)
IMPULSES = [
    (2.0, 0.5, FORWARD, 0.5043), (6.0, 0.3, BACKWARD, 0.5), (10.0, 0.5, FORWARD, 0.5071),
    (3.0, 0.9, BACKWARD, 0.5019), (6.0, 1.1, FORWARD, 0.5043), (10.0, 1.1, BACKWARD, 0.5),
    (2.0, HEAD, BACKWARD, 0.5), (6.0, HEAD, FORWARD, 0.5088), (9.0, 1.3, FORWARD, 0.5043),
]


@pytest.mark.parametrize('size, height, direction, start', IMPULSES)
def test_impulse_accuracy(simulation: Simulation, size: float, height: float, direction: float,
                          start: float) -> None:
    """
    An impulse is detected within 20 ms, never taken for a constant push.

    And once it ended is kept as IMPULSE with its integrated size (< 5 %), height (< 5 cm) and
    direction.
    """
    push = Push(PushKind.IMPULSE, size, height, direction, start=start)
    estimates = estimate_all(simulation.run([push], 1.5))
    assert _detection_delay(estimates, push) <= DETECTION_DELAY
    assert all(e.kind is not PushKind.CONSTANT for e in estimates)
    running = [e for e in estimates if e.kind is PushKind.IMPULSE and e.force > 0]
    assert running and all(e.size == pytest.approx(max(e.force * 0.1, e.impulse)) for e in running)
    final = estimates[-1]
    assert final.kind is PushKind.IMPULSE and final.force == 0.0
    assert abs(final.size - size) < SIZE_TOLERANCE * size
    assert abs(final.height - height) < HEIGHT_TOLERANCE
    assert abs(math.remainder(final.direction - direction, 2 * math.pi)) < 1e-6
    assert final.elapsed == pytest.approx(final.stamp -
                                          (start + _detection_delay(estimates, push)))


CONSTANTS = [  # size N, height m, direction; each acts from 0.5043 s for 1.5 s
    (20.0, 0.4, FORWARD), (40.0, 0.6, BACKWARD), (30.0, 1.0, FORWARD), (25.0, HEAD, BACKWARD),
    (50.0, 0.9, FORWARD),
]


@pytest.mark.parametrize('size, height, direction', CONSTANTS)
def test_constant_accuracy(simulation: Simulation, size: float, height: float,
                           direction: float) -> None:
    """
    A constant push is an IMPULSE prediction (force × 0.1 s) for its first 0.15 s.

    Then CONSTANT sized by its force (< 5 %) at its height (< 5 cm); after it ends the estimate is
    no push.
    """
    push = Push(PushKind.CONSTANT, size, height, direction, start=0.5043, duration=1.5)
    estimates = estimate_all(simulation.run([push], 2.6))
    assert _detection_delay(estimates, push) <= DETECTION_DELAY
    during = [e for e in estimates if push.start + 0.2 <= e.stamp < push.start + push.duration]
    assert during and all(e.kind is PushKind.CONSTANT for e in during)
    for e in during:
        assert abs(e.size - size) < SIZE_TOLERANCE * size and e.size == e.force
        assert abs(e.height - height) < HEIGHT_TOLERANCE
        assert abs(math.remainder(e.direction - direction, 2 * math.pi)) < 1e-6
    onset = [e for e in estimates if e.kind is not None and e.elapsed <= 0.15]
    assert onset and all(e.kind is PushKind.IMPULSE for e in onset)
    after = [e for e in estimates if e.stamp >= push.start + push.duration + 0.05]
    assert after and all(e.kind is None and e.size == 0.0 and e.force == 0.0 for e in after)


def test_short_push_is_impulse_and_longer_one_constant(simulation: Simulation) -> None:
    """
    A 0.12 s push (within impulse_max_duration) ends as an impulse.

    A 0.3 s one is constant and leaves no push behind.
    """
    short = Push(PushKind.CONSTANT, 40.0, 1.1, FORWARD, start=0.5043, duration=0.12)
    final = estimate_all(simulation.run([short], 1.2))[-1]
    assert final.kind is PushKind.IMPULSE and final.size == pytest.approx(
        40.0 * 0.12, rel=SIZE_TOLERANCE)
    longer = replace(short, duration=0.3)
    estimates = estimate_all(simulation.run([longer], 1.2))
    assert any(e.kind is PushKind.CONSTANT for e in estimates)
    assert estimates[-1].kind is None


def test_last_impulse_kept_until_next_onset(simulation: Simulation) -> None:
    """The ended impulse stays the estimate until the next push starts, which then replaces it."""
    first = Push(PushKind.IMPULSE, 4.0, 1.1, FORWARD, start=0.3043)
    second = Push(PushKind.IMPULSE, 8.0, 0.5, BACKWARD, start=1.5071)
    estimates = estimate_all(simulation.run([first, second], 2.5))
    between = [e for e in estimates if 0.5 <= e.stamp < second.start]
    assert between and all(e.kind is PushKind.IMPULSE and e.force == 0.0 for e in between)
    assert all(e.size == pytest.approx(4.0, rel=SIZE_TOLERANCE) and e.impulse == e.size
               for e in between)
    elapsed = [e.elapsed for e in between]
    assert np.allclose(np.diff(elapsed), PERIOD)
    second_onset = next(e for e in estimates if e.stamp > second.start and e.force > 0)
    assert second_onset.elapsed == 0.0
    final = estimates[-1]
    assert final.size == pytest.approx(8.0, rel=SIZE_TOLERANCE) and final.height == pytest.approx(
        0.5, abs=0.05)


@pytest.mark.parametrize('kind, size', [(PushKind.IMPULSE, 6.0), (PushKind.CONSTANT, 30.0)])
def test_wrench_of_last_physics_step_is_fine_too(simulation: Simulation, kind: PushKind,
                                                 size: float) -> None:
    """A simulator that reports the reaction of its last 1 ms step still meets the targets."""
    push = Push(kind, size, HEAD, BACKWARD, start=0.5043, duration=1.0)
    final = estimate_all(simulation.run([push], 1.4, last_step_wrench=True),
                         EstimatorSettings(wrench_window=0.001))[-1]
    assert final.kind is kind
    assert abs(final.size - size) < SIZE_TOLERANCE * size and abs(final.height -
                                                                  HEAD) < HEIGHT_TOLERANCE


@pytest.mark.parametrize('kind, size, height', [(PushKind.IMPULSE, 6.0, 1.1),
                                                (PushKind.IMPULSE, 4.0, 0.5),
                                                (PushKind.CONSTANT, 20.0, 1.2)])
def test_on_the_simulator_engine(simulation: Simulation, kind: PushKind, size: float,
                                 height: float) -> None:
    """
    The simulator's own engine.

    (core.simulation: push applied at its stamp, effort and foot wrench of the last physics step)
    under the upright LQR: the targets hold, and more.
    """
    model = robot('sagittal')
    estimates, _ = engine_run(model, simulation.upright,
                              Push(kind, size, height, FORWARD, start=0.5043), 1.5)
    final = estimates[-1]
    assert _detection_delay(estimates, Push(kind, size, height, FORWARD,
                                            start=0.5043)) <= DETECTION_DELAY
    assert final.kind is kind
    assert abs(final.size - size) < 0.002 * size and abs(final.height - height) < 0.002


def engine_run(model: ContactRobot, gains: np.ndarray, push: Push, horizon: float,
               cop_margin: float = 0.95) -> tuple[list[PushEstimate], list[frozenset[str]]]:
    """
    Return the engine under the fixed gains (u = clip(u_d − K x), per-foot clip) and a push held.

    From its start for its length; every sample estimated (default settings: the engine's
    readings). Returns the estimates and the samples' phases.
    """
    spec = model.spec
    settings = {
        'model': str(spec.path), 'joints': model.joint_names, 'control_period': spec.control_period
    }
    engine = SimulationEngine(model, SimulatorSettings(**settings, physics_dt=spec.physics_dt))
    force, moment = PushWrench(push.force, push.height, push.direction).to_wrench()
    engine.request(push.start, force, moment)
    if math.isfinite(push.length):
        engine.request(push.start + push.length, np.zeros(3), np.zeros(3))
    estimator, estimates, phases = PushEstimator(model, EstimatorSettings(**settings)), [], []
    efforts, levers = Statics(model).upright.efforts, model.foot_levers()
    sample = engine.sample()
    while sample.time < horizon - 1e-9:
        phases.append(sample.phase)
        readings = [
            np.concatenate([sample.reactions[c.name].force, sample.reactions[c.name].moment])
            for c in model.contacts
        ]
        estimates.append(
            estimator.update(sample.time, sample.position, sample.velocity, sample.effort,
                             readings))
        bounds = foot_bounds(model.effort_limit, levers,
                             [sample.reactions[c.name].normal for c in model.contacts], cop_margin)
        engine.command(control_torque(gains, np.concatenate([sample.position, sample.velocity]),
                                      np.zeros(model.nx), bounds, desired_effort=efforts))
        sample = engine.step_period()
    assert sample.fall is None, sample.fall
    return estimates, phases


def test_quiet_robot_gives_no_push(simulation: Simulation) -> None:
    """Standing still: no push, zero force."""
    estimates = estimate_all(simulation.run([], 0.5))
    assert all(e.kind is None and e.force == 0.0 and e.size == 0.0 for e in estimates)


def _still(model: ContactRobot, stamp: float) -> tuple:
    """
    Return a standing-still sample.

    upright, the upright efforts, the feet carrying the weight.
    """
    upright = Statics(model).upright
    zero = np.zeros(model.nu)
    return stamp, zero, zero, upright.efforts, [upright.wrenches[c.name] for c in model.contacts]


@pytest.mark.parametrize('name', ['sagittal', 'lateral'])
def test_bad_samples_are_rejected_and_ignored(name: str) -> None:
    """
    Bad input raises ConfigError and leaves the estimator working.

    Non-finite or wrongly sized input and stamps not after the previous one raise ConfigError
    and leave the estimator working.
    """
    model = robot(name)
    estimator = PushEstimator(model, EstimatorSettings(joints=model.joint_names))
    estimator.update(*_still(model, 1.0))
    stamp, q, v, tau, feet = _still(model, 1.01)
    with pytest.raises(ConfigError, match='q'):
        estimator.update(stamp, [math.nan, *q[1:]], v, tau, feet)
    with pytest.raises(ConfigError, match='effort'):
        estimator.update(stamp, q, v, [0.0], feet)
    with pytest.raises(ConfigError, match='foot wrenches is not finite'):
        estimator.update(stamp, q, v, tau,
                         [np.array([0.0, math.inf, 480.0, 0.0, 0.0, 0.0])] * len(feet))
    with pytest.raises(ConfigError, match=f'foot wrenches has {6 * len(feet) - 1} values'):
        estimator.update(stamp, q, v, tau, np.concatenate(feet)[:-1])
    with pytest.raises(ConfigError, match='not after'):
        estimator.update(*_still(model, 1.0 - EstimatorSettings().max_gap))
    with pytest.raises(ConfigError, match='not after'):
        estimator.update(*_still(model, 1.0))
    with pytest.raises(ConfigError, match='stamp'):
        estimator.update(*_still(model, math.nan))
    estimate = estimator.update(stamp, q, v, tau, feet)
    assert estimate.stamp == stamp and estimate.kind is None and not estimator.restarted
    assert estimate.force < 1e-6 and estimator.state.phase == model.all_contacts


def test_gap_or_jump_back_restarts_the_observers(simulation: Simulation) -> None:
    """
    After a gap longer than max_gap, or a jump back in time by more (a clock reset).

    The observers restart instead of differencing across it, and forget the last push.
    """
    push = Push(PushKind.IMPULSE, 6.0, 1.1, FORWARD, start=0.3043)
    samples = simulation.run([push], 1.0)
    for jump in (samples[-1], replace(samples[-1], stamp=0.1)):  # 0.19 s later; back to 0.1 s
        estimator = PushEstimator(robot('sagittal'), INSTANT)
        for s in samples[:80]:
            last = estimator.update(s.stamp, s.q, s.v, s.effort, wrenches(s))
        assert last.kind is PushKind.IMPULSE and not estimator.restarted
        after = estimator.update(jump.stamp, jump.q, jump.v, jump.effort, wrenches(jump))
        assert estimator.restarted and after.kind is None and after.force == 0.0
        s = samples[-1]
        assert estimator.update(jump.stamp + PERIOD, s.q, s.v, s.effort, wrenches(s)).kind is None
        assert not estimator.restarted


@pytest.mark.parametrize('field, value, message',
                         [('observer_gain', 0.0, 'observer_gain'),
                          ('onset_threshold', -1.0, 'onset_threshold'),
                          ('release_threshold', 20.0, 'release_threshold'),
                          ('impulse_max_duration', math.nan, 'impulse_max_duration'),
                          ('max_gap', 0.001, 'max_gap'),
                          ('control_period', 0.0, 'control_period'), ])
def test_settings_validation_names_the_parameter(field: str, value: float, message: str) -> None:
    """Bad settings raise ConfigError naming the parameter."""
    with pytest.raises(ConfigError, match=f"'{message}'"):
        EstimatorSettings(**{field: value})


def test_joint_state_arrays_match_by_name() -> None:
    """
    Values come back in the requested joint order.

    missing, unknown or repeated joints, wrong sizes and non-finite values raise ConfigError.
    """
    q, v, tau = joint_state_arrays(['hip', 'ankle'], [1, 2], [3, 4], [5, 6], ('ankle', 'hip'))
    assert q.tolist() == [2, 1] and v.tolist() == [4, 3] and tau.tolist() == [6, 5]
    for names, values, message in [
        (['hip'], [1], 'missing'), (['hip', 'ankle', 'wrist'], [1, 2, 3], 'unknown'),
        (['hip', 'hip', 'ankle'], [1, 2, 3], 'duplicate'), (['hip', 'ankle'], [1], 'positions'),
        (['hip', 'ankle'], [1, math.nan], 'positions'),
    ]:
        with pytest.raises(ConfigError, match=message):
            joint_state_arrays(names, values, [0] * len(names), [0] * len(names), ('ankle', 'hip'))
    for effort in ([], [0.0, math.inf], [[0.0], [1.0, 2.0]]):
        with pytest.raises(ConfigError, match='effort'):
            joint_state_arrays(['hip', 'ankle'], [0, 0], [0, 0], effort, ('ankle', 'hip'))
    assert finite_vector('x', [[1, 2]], 2).tolist() == [1.0, 2.0]


@pytest.mark.parametrize(('impulsive', 'size', 'force'), [(True, 3.0, 30.0), (False, 8.0, 8.0)])
def test_an_episode_force_is_an_impulse_over_its_duration(impulsive: bool, size: float,
                                                          force: float) -> None:
    """An impulse's mean force is its N·s over its 0.1 s; a constant push's is its size."""
    episode = PushEpisode(1.0, 1.1, impulsive, size, 1.0, size, 1.0, 0.0, 0.0, 0.0)
    assert episode.force == pytest.approx(force)


def test_stamp_pairer() -> None:
    """
    Pairs by equal stamps in either arrival order.

    An item whose partner never comes is dropped when a newer pair completes, or when its buffer
    overflows.
    """
    pairer = StampPairer(capacity=3)
    assert pairer.add(1, 10, 'w10') == (None, [])
    assert pairer.add(0, 10, 's10') == (('s10', 'w10'), [])
    assert pairer.add(0, 20, 's20') == (None, [])
    assert pairer.add(1, 20, 'w20') == (('s20', 'w20'), [])
    assert pairer.add(0, 30, 's30') == (None, [])  # its wrench is lost
    assert pairer.add(1, 35, 'w35') == (None, [])  # its joint state is lost
    assert pairer.add(1, 40, 'w40') == (None, [])
    assert pairer.add(0, 40, 's40') == (('s40', 'w40'), [(0, 30), (1, 35)])
    for stamp in (50, 60, 70):
        assert pairer.add(0, stamp, stamp) == (None, [])
    assert pairer.add(0, 80, 80) == (None, [(0, 50)])


# kind, size, height (legs 0.5 m, torso 1.0 m, head), direction (±π/2: towards ∓y)
LATERAL_PUSHES = [
    (PushKind.IMPULSE, 3.0, 0.5, -math.pi / 2), (PushKind.IMPULSE, 6.0, 1.0, math.pi / 2),
    (PushKind.IMPULSE, 5.0, 'head', -math.pi / 2), (PushKind.CONSTANT, 15.0, 0.5, math.pi / 2),
    (PushKind.CONSTANT, 12.0, 'head', -math.pi / 2),
]


@pytest.fixture(scope='module')
def lateral_gains() -> np.ndarray:
    """Return the lateral model's upright LQR (on the constraint manifold)."""
    statics = Statics(robot('lateral'))
    return manifold_lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)


@pytest.mark.parametrize('kind, size, height, direction', LATERAL_PUSHES)
def test_lateral_pushes_on_both_feet(lateral_gains: np.ndarray, kind: PushKind, size: float,
                                     height: float | str, direction: float) -> None:
    """
    The lateral model on the engine, both feet sensed.

    Sideways pushes at the legs, torso and head are detected within 20 ms, sized within 0.5 %,
    placed within 1 cm, with their ±π/2 direction (from the horizontal force vector).
    """
    model = robot('lateral')
    height = model.head_height() if height == 'head' else height
    duration = 1.0 if kind is PushKind.CONSTANT else math.inf
    push = Push(kind, size, height, direction, start=0.3043, duration=duration)
    estimates, phases = engine_run(model, lateral_gains, push, 1.0)
    assert all(p == model.all_contacts for p in phases)
    final = estimates[-1]
    assert _detection_delay(estimates, push) <= DETECTION_DELAY
    assert final.kind is kind
    assert abs(final.size - size) < 0.005 * size and abs(final.height - height) < 0.01
    assert abs(math.remainder(final.direction - direction, 2 * math.pi)) < 1e-6
    assert all(e.kind is None for e in estimates if e.stamp < push.start)


@pytest.mark.parametrize('kind, size', [(PushKind.IMPULSE, 8.0), (PushKind.CONSTANT, 20.0)])
def test_lateral_push_that_lifts_a_foot(lateral_gains: np.ndarray, kind: PushKind,
                                        size: float) -> None:
    """
    A head push that lifts the right foot.

    (it rocks off and lands again and again, each landing a rigid impact): the base is placed on
    the left foot meanwhile and the estimate stays right.
    """
    model = robot('lateral')
    duration = 2.0 if kind is PushKind.CONSTANT else math.inf
    push = Push(kind, size, model.head_height(), -math.pi / 2, start=0.3043, duration=duration)
    estimates, phases = engine_run(model, lateral_gains, push,
                                   2.2 if kind is PushKind.CONSTANT else 1.5)
    assert frozenset({'left_foot'}) in phases and phases[-1] == model.all_contacts
    final = estimates[-1]
    assert final.kind is kind and abs(final.size - size) < 0.005 * size
    assert abs(final.height - model.head_height()) < 0.01
    if kind is PushKind.CONSTANT:
        during = [e for e in estimates if push.start + 0.2 <= e.stamp]
        assert during and all(e.kind is PushKind.CONSTANT and abs(e.size - size) < 0.02 * size
                              for e in during)
    else:
        assert all(e.kind is not PushKind.CONSTANT for e in estimates)


def test_the_base_is_placed_on_a_loaded_foot() -> None:
    """
    With the right foot unloaded the full configuration puts the left foot (the push contact).

    On its upright anchor; with only the right foot loaded, the right foot; the velocity keeps that
    foot still.
    """
    model = robot('lateral')
    estimator = PushEstimator(model, EstimatorSettings(joints=model.joint_names))
    upright = Statics(model).upright
    joints = np.zeros(model.nu)
    joints[model.joint_names.index('left_ankle')] = 0.05
    joints[model.joint_names.index('left_hip')] = -0.05
    velocity = np.full(model.nu, 0.1)
    left, right = (upright.wrenches[c.name] for c in model.contacts)
    dynamics = ContactDynamics(model)
    for stamp, feet, expected in ((1.0, [left,
                                         0 * right], 'left_foot'), (1.2, [0 * left,
                                                                          right], 'right_foot')):
        estimator.update(stamp, joints, velocity, upright.efforts, feet)
        state = estimator.state
        assert state.reference == expected and state.phase == frozenset({expected})
        anchor = dynamics.standing_state().anchor(expected)
        placement = dynamics.foot_placement(state.q, expected)
        np.testing.assert_allclose(placement.homogeneous, anchor.homogeneous, atol=1e-10)
        jacobian = dynamics.contact_jacobian(state.q, frozenset({expected}))
        assert np.max(np.abs(jacobian @ state.v)) < 1e-10
        np.testing.assert_allclose(state.q[model.q_index], joints)
        np.testing.assert_allclose(state.v[model.v_index], velocity)


def test_stamp_pairer_with_several_feet() -> None:
    """
    Three streams (a joint state and two feet).

    A stamp completes only with every foot's wrench.
    """
    pairer = StampPairer(streams=3)
    assert pairer.add(0, 10, 's10') == (None, [])
    assert pairer.add(2, 10, 'r10') == (None, [])
    assert pairer.add(1, 10, 'l10') == (('s10', 'l10', 'r10'), [])
    assert pairer.add(1, 20, 'l20') == (None, [])  # its right foot and joint state are lost
    assert pairer.add(0, 30, 's30') == (None, [])
    assert pairer.add(2, 30, 'r30') == (None, [])
    assert pairer.add(1, 30, 'l30') == (('s30', 'l30', 'r30'), [(1, 20)])


@pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])
def test_height_fit_is_not_biased_by_the_force_noise(case: ModelCase) -> None:
    """
    The instrumental-variables height stands where least squares on a noisy force falls low.

    Synthetic samples at the standing posture: τ_ext = J_pᵀ F (2 N·m of noise) of 200 pulses of
    50 N at 0.8 of the head height in the case's direction; the force read with 10 N of horizontal
    white noise, the instrument the pulses 30 ms late.  Instrumental variables: within 2 cm
    (measured 0.3 cm).  Least squares on the noisy force (its own instrument): over 4 cm low,
    errors in variables (measured 4.6–11.9 cm).  Least squares on the late instrument
    (``instrumental=False``): off by over 4 cm (5.4–13.3 cm).
    """
    model = robot(case.name)
    dynamics = ContactDynamics(model)
    q = dynamics.standing_state().q
    height = 0.8 * model.head_height()
    point = model.push_point(height)
    unit = PushWrench(1.0, height, case.push_direction).to_wrench()[0]
    steps = np.arange(20)
    pulse = 50.0 * np.where(steps < 10, 1 - np.exp(-steps / 4), 0.0)
    pulse[10:] = pulse[9] * np.exp(-(steps[10:] - 9) / 4)
    pulses = np.tile(pulse, 200)
    rng = np.random.default_rng(1)
    instrumental, noisy, late = (_HeightFit(model) for _ in range(3))
    for k, size in enumerate(pulses):
        force, instrument = size * unit, pulses[max(k - 3, 0)] * unit
        reading = force + np.append(rng.normal(0.0, 10.0, 2), 0.0)
        tau = dynamics.push_torque(q, force, point) + rng.normal(0.0, 2.0, model.nv)
        instrumental.add(q, reading, instrument, tau)
        noisy.add(q, reading, reading, tau)
        late.add(q, instrument, instrument, tau)
    assert abs(instrumental.height(instrumental=True) - height) < 0.02
    assert noisy.height(instrumental=True) < height - 0.04
    assert abs(late.height(instrumental=False) - height) > 0.04


# --- under the realistic robot profile (issue 9), through the offline chain ----------------------

SAGITTAL_BAGS = ('constant_series', 'impulse_series', 'mixed_sequence')
REST_DURATION = 60.0


@pytest.fixture(scope='module')
def realistic() -> RobotProfile:
    """config/profiles/realistic.yaml."""
    return load_profile(REPO / 'config' / 'profiles' / 'realistic.yaml')


@pytest.fixture(scope='module')
def undelayed(realistic: RobotProfile) -> RobotProfile:
    """
    Return the realistic profile without its actuation delay.

    With one period of delay the shipped tables' rest gains do not hold the sagittal robot, the
    estimator raising no push (it falls 4.0 s into standing still; on each bag 3.2–3.5 s in), which
    is the controller's matter; every other option is on.
    """
    return replace(realistic, actuation_delay=0)


@pytest.fixture(scope='module')
def chain() -> tuple[ContactRobot, GainTable, GainTable]:
    """Return the sagittal contact robot and its shipped impulse and constant tables."""
    model = robot('sagittal')
    return model, *(load_table(REPO / 'gain_tables' / f'sagittal_{k}.json', model)
                    for k in ('impulse', 'constant'))


def _profiled_settings(model: ContactRobot, profile: RobotProfile) -> EstimatorSettings:
    """Return the model's estimator set for ``profile``'s sensors (sensor_node_settings)."""
    return sensor_node_settings(EstimatorSettings, 'push_estimator', model, str(model.spec.path),
                                profile)


def _profiled_run(chain: tuple, profile: RobotProfile, bag: str | None,
                  duration: float = 0.0) -> ClosedLoopRun:
    """
    Return a shipped bag replayed (or, without one, ``duration`` s of standing).

    On ``profile``'s robot, the estimator set for its sensors (observer.sensor_settings).
    """
    settings = _profiled_settings(chain[0], profile)
    if bag is None:
        return run_closed_loop(*chain, (), duration, estimator=settings, profile=profile)
    return replay_bag(*chain, REPO / 'bags' / bag, profile=profile, estimator=settings)


@pytest.fixture(scope='module', params=SAGITTAL_BAGS)
def profiled_bag(request: pytest.FixtureRequest, chain: tuple,
                 undelayed: RobotProfile) -> tuple[str, ClosedLoopRun, list[PushEpisode]]:
    """Each shipped sagittal bag under the profile, scored by run_analysis.push_episodes."""
    run = _profiled_run(chain, undelayed, request.param)
    return request.param, run, push_episodes(run.record(chain[0].joint_names))


PROFILED_PUSHES = {'constant_series': 5, 'impulse_series': 5, 'mixed_sequence': 6}
"""The pushes of each bag that the profiled run reaches: the mixed bag is recovered; the impulse
series topples the robot 1.3 s after its fifth and last impulse (11 N·s at the head; fall at
20.81 s), the constant series 1.7 s after its fifth push (25 N at the head) ended (fall at
39.20 s).  The nominal chain recovers both bags to their ends (11 N·s, 30 N).  Before the noisy
running gate (config/tuning/sagittal.yaml) the impulse series fell 1.6 s after its fourth impulse
(10 N·s, at 16.57 s) and the constant series 1.5 s into its fifth push (at 35.05 s)."""
PROFILED_FALLS = ('impulse_series', 'constant_series')
"""The bags whose profiled run falls (PROFILED_PUSHES)."""
PROFILED_DETECTION_DELAY = 0.070
"""Shortfall: the detection delay reached instead of issue 9's 20 ms (DETECTION_DELAY).  The
filtered force has to rise above the 5 N onset: measured 20–30 ms for the impulses (25–100 N over
0.1 s; 20 ms for those of 8 N·s and more), 30–50 ms for the 15–30 N pushes, 50–70 ms for 6–10 N."""
PROFILED_IMPULSE_TOLERANCE = 0.10
"""Issue 9's size target for a released impulse, met: measured 3.3–9.2 % (3.4–8.5 % before the
noisy running gate, 4.9–11.6 % before the height fit was an instrumental-variables one, its lower
heights drawing other gains)."""
PROFILED_RUNNING_IMPULSE_TOLERANCE = 0.30
"""Shortfall: run_analysis scores an impulse 50 ms after it ended, while it still runs (it is
released 90–100 ms after it ended): its size max(force × 0.1 s, impulse so far) is then 20–28 % too
large."""
PROFILED_IMPULSE_HEIGHT_ERROR = 0.08
"""Shortfall: a released impulse's height error (m) reached instead of HEIGHT_TOLERANCE: measured
0–7.3 cm (observer._HeightFit; a least-squares fit to the filter's force, which outlasts the
push, was 21–31 cm off)."""


def _profiled_bag_checks(bag: str, run: ClosedLoopRun, episodes: list[PushEpisode]) -> None:
    """Check that the pushes of ``bag`` that the profiled ``run`` reaches are each detected."""
    assert run.fall is None or bag in PROFILED_FALLS, run.fall
    assert len(episodes) == PROFILED_PUSHES[bag]
    assert all(math.isfinite(e.detection_delay) for e in episodes), episodes


def _stood_through(run: ClosedLoopRun, episodes: list[PushEpisode]) -> list[PushEpisode]:
    """Return the episodes that ended before the run did (not the push a fall cuts short)."""
    return [e for e in episodes if e.end < run.time[-1]]


def test_profiled_constant_pushes_meet_the_targets(
        profiled_bag: tuple[str, ClosedLoopRun, list[PushEpisode]]) -> None:
    """
    Under the realistic profile a constant push of the shipped bags is sized within 5 % and placed.

    Within 5 cm (issue 9's targets; measured at most 2.8 % and 4.8 cm), each push the robot stands
    through (the 25 N push of constant_series, which topples it, was read 7.1 % and 7.6 cm off as
    the robot fell).
    """
    bag, run, episodes = profiled_bag
    _profiled_bag_checks(bag, run, episodes)
    for e in (e for e in _stood_through(run, episodes) if not e.impulsive):
        assert e.size_error < SIZE_TOLERANCE and e.height_error < HEIGHT_TOLERANCE, e


def test_profiled_detection_delay(profiled_bag: tuple[str, ClosedLoopRun, list[PushEpisode]],
                                  chain: tuple, undelayed: RobotProfile) -> None:
    """
    Every push is seen within PROFILED_DETECTION_DELAY (70 ms), not issue 9's 20 ms.

    The price of filtering the joint readings' noise (exact readings: one 10 ms period). Only
    impulses of 8 N·s and more are seen within the 20 ms.  None is seen sooner than the matched
    filter's bound allows (detectability.DetectionBound: 12–44 ms for these pushes, measured
    20–70 ms; 20 ms is out of its reach below 37 N at the 10 ms sampling).
    """
    bag, run, episodes = profiled_bag
    _profiled_bag_checks(bag, run, episodes)
    assert all(e.detection_delay <= PROFILED_DETECTION_DELAY + 1e-9 for e in episodes), episodes
    bound = DetectionBound(chain[0], _profiled_settings(chain[0], undelayed))
    for e in episodes:
        earliest = bound.earliest_detection(e.force * direction_vector(e.true_direction),
                                            e.end - e.start if e.impulsive else math.inf)
        assert earliest <= e.detection_delay, (e, earliest)
    strong = [e for e in episodes if e.impulsive and e.true_size >= 8.0]
    assert all(e.detection_delay <= DETECTION_DELAY + 1e-9 for e in strong), strong


def _released(run: ClosedLoopRun, episode: PushEpisode) -> np.ndarray:
    """
    Return the first estimate (ESTIMATE_FIELDS,) after ``episode`` ended in.

    Which no push runs.
    """
    force = run.estimates[:, ESTIMATE_FIELDS.index('force')]
    return run.estimates[np.flatnonzero((run.time >= episode.end) & (force == 0.0))[0]]


def test_profiled_impulses(profiled_bag: tuple[str, ClosedLoopRun, list[PushEpisode]]) -> None:
    """
    Every impulse is released as an impulse and kept.

    Sized within PROFILED_IMPULSE_TOLERANCE (issue 9's 10 %) at a height within
    PROFILED_IMPULSE_HEIGHT_ERROR (8 cm, the target is 5 cm); 50 ms after it ended (run_analysis's
    score) its size is within PROFILED_RUNNING_IMPULSE_TOLERANCE (30 %).
    """
    bag, run, episodes = profiled_bag
    _profiled_bag_checks(bag, run, episodes)
    field = ESTIMATE_FIELDS.index
    for e in (e for e in _stood_through(run, episodes) if e.impulsive):
        released = _released(run, e)
        assert released[field('kind')] == 1, (e, released)
        assert abs(released[field('size')] -
                   e.true_size) < PROFILED_IMPULSE_TOLERANCE * e.true_size, (e, released)
        assert abs(released[field('height')] -
                   e.true_height) < PROFILED_IMPULSE_HEIGHT_ERROR, (e, released)
        assert e.size_error < PROFILED_RUNNING_IMPULSE_TOLERANCE, e


def test_profiled_quiet_robot_gives_no_push(chain: tuple, realistic: RobotProfile,
                                            undelayed: RobotProfile) -> None:
    """
    Standing undisturbed for a minute under the realistic profile.

    Never a push (the F/T bias and the model error are tared, the noise stays below the onset: the
    tared force peaks at 4.6 N, rms 1.0 N). With the profile's actuation delay the robot falls
    after 4.0 s, the estimator having raised no push.
    """
    run = _profiled_run(chain, undelayed, None, REST_DURATION)
    assert run.fall is None and run.time[-1] >= REST_DURATION - 0.02
    assert not np.any(run.estimates[:, ESTIMATE_FIELDS.index('kind')]), 'a false push'
    delayed = _profiled_run(chain, realistic, None, REST_DURATION)
    assert not np.any(delayed.estimates[:, ESTIMATE_FIELDS.index('kind')]), 'a false push'


def test_profiled_estimator_stays_awake_after_a_tared_push(realistic: RobotProfile) -> None:
    """
    Under the whole realistic profile, on the delay tables, every push of constant_series is seen.

    The noise rms that scales the thresholds is learnt from the force's fast part
    (observer.NOISE_HIGHPASS): with the whole force's rms, a 6 N push taken for impulses and tared
    away while it lasted raised the thresholds, and the 10, 15 and 20 N pushes after it were
    missed.  Now the pushes are seen after 110, 60, 50, 40 and 40 ms.  (The robot falls 1.8 s into
    the 25 N push; before the noisy running gate, 1.6 s into the 20 N one.)
    """
    model = robot('sagittal')
    chain = (model, *(load_table(REPO / 'gain_tables' / f'sagittal_delay1_{k}.json', model)
                      for k in ('impulse', 'constant')))
    run = _profiled_run(chain, realistic, 'constant_series')
    episodes = push_episodes(run.record(model.joint_names))
    assert [e.true_size for e in episodes] == pytest.approx([6.0, 10.0, 15.0, 20.0, 25.0])
    assert all(e.detection_delay < 0.2 for e in episodes), episodes


def test_a_constant_push_ends_after_the_release_dwell(chain: tuple) -> None:
    """
    Exact readings: a 20 N push of 1 s is released ``release_dwell`` later than at once.

    Constant until then, nothing after.
    """
    model = chain[0]
    exact = node_settings(EstimatorSettings, 'push_estimator', model, str(model.spec.path))
    head = model.head_height()
    requests = (PushRequest.of(int(1e9), PushWrench(20.0, head, 0.0)),
                PushRequest.of(int(2e9), PushWrench(0.0, 0.0, 0.0)))
    last = []
    for dwell in (0.0, 0.1):
        run = run_closed_loop(*chain, requests, 3.0,
                              estimator=replace(exact, release_dwell=dwell))
        kind = run.estimates[:, ESTIMATE_FIELDS.index('kind')]
        constant = np.flatnonzero(kind == KIND_CODES[PushKind.CONSTANT])
        assert run.time[constant[0]] < 1.2 and np.all(kind[constant[0]:constant[-1] + 1] == 2)
        assert not np.any(kind[constant[-1] + 1:])
        last.append(run.time[constant[-1]])
    assert 2.0 <= last[0] < 2.05
    assert last[1] - last[0] == pytest.approx(0.1, abs=1e-6)


def test_profiled_weak_constant_push_stays_one_push(realistic: RobotProfile) -> None:
    """
    Under the whole realistic profile, on the delay tables, a 5 N push backward is one push.

    Constant from 0.26 s after its onset to the end of the run (the robot recovers).  Released at
    once (``release_dwell`` 0), a dip of its force below the release ended it 0.5 s in, and the
    rest was taken for an impulse, whose gains did not settle the robot.
    """
    model = robot('sagittal')
    chain = (model, *(load_table(REPO / 'gain_tables' / f'sagittal_delay1_{k}.json', model)
                      for k in ('impulse', 'constant')))
    requests = (PushRequest.of(int(1e9), PushWrench(5.0, model.head_height(), math.pi)),)
    settings = _profiled_settings(model, realistic)
    for dwell, recovers in ((NOISY_RELEASE_DWELL, True), (0.0, False)):
        run = run_closed_loop(*chain, requests, 5.0, profile=realistic,
                              estimator=replace(settings, release_dwell=dwell))
        kind = run.estimates[:, ESTIMATE_FIELDS.index('kind')]
        steady = kind[run.time >= 1.5]
        assert run.recovered == recovers
        assert np.all(steady == KIND_CODES[PushKind.CONSTANT]) == recovers, dwell


def test_profiled_weak_push_on_the_running_gate_is_one_push(realistic: RobotProfile) -> None:
    """
    Under the whole realistic profile, on the delay tables, a 6 N head push forward is one push.

    With the model's running gate for noisy readings (config/tuning/sagittal.yaml) it runs on its
    constant gains from its onset, and its filtered force dips below the release 0.22 s in.  It is
    constant from 0.5 s after its onset to the end of the run, which recovers, and read within
    10 % on average.  Ended as an impulse at that dip (before an impulse's end waited for
    ``release_dwell``), it was taken for two impulses and the rest tared away (read 0.02 N).
    """
    model = robot('sagittal')
    chain = (model, *(load_table(REPO / 'gain_tables' / f'sagittal_delay1_{k}.json', model)
                      for k in ('impulse', 'constant')))
    onset, size = 1.5, 6.0
    requests = (PushRequest.of(int(onset * 1e9), PushWrench(size, model.head_height(), 0.0)),)
    run = run_closed_loop(*chain, requests, onset + 4.0, profile=realistic)
    steady = run.time >= onset + 0.5
    assert run.recovered
    assert np.all(run.estimates[steady, ESTIMATE_FIELDS.index('kind')]
                  == KIND_CODES[PushKind.CONSTANT])
    force = run.estimates[steady, ESTIMATE_FIELDS.index('force')].mean()
    assert force == pytest.approx(size, rel=0.1)


def test_the_profile_fails_the_nominal_estimator(chain: tuple, undelayed: RobotProfile) -> None:
    """
    The check can fail: the estimator set for exact readings sees pushes in the noise.

    At rest.
    """
    model = chain[0]
    exact = node_settings(EstimatorSettings, 'push_estimator', model, str(model.spec.path))
    run = run_closed_loop(*chain, (), 2.0, estimator=exact, profile=undelayed)
    assert np.any(run.estimates[:, ESTIMATE_FIELDS.index('kind')])


def test_profiled_runs_are_fixed_by_the_seed(chain: tuple, undelayed: RobotProfile) -> None:
    """
    The profile is seeded.

    The same run twice reads the same joint states and gives the same estimates; another seed
    reads others.
    """
    def run(profile: RobotProfile) -> np.ndarray:
        result = _profiled_run(chain, profile, None, 1.0)
        return np.hstack([result.positions, result.velocities, result.estimates])

    first = run(undelayed)
    assert np.array_equal(first, run(undelayed))
    assert not np.array_equal(first, run(replace(undelayed, seed=undelayed.seed + 1)))


def test_sensor_settings_follow_the_profile(undelayed: RobotProfile) -> None:
    """The joint noise is the profile's (quantisation included); exact readings change nothing."""
    base = EstimatorSettings()
    noisy = sensor_settings(base, undelayed)
    assert noisy.velocity_noise_revolute == undelayed.velocity_noise_revolute
    assert (noisy.observer_gain, noisy.force_drift, noisy.impulse_max_duration,
            noisy.release_dwell) == (NOISY_OBSERVER_GAIN, NOISY_FORCE_DRIFT,
                                     NOISY_IMPULSE_MAX_DURATION, NOISY_RELEASE_DWELL)
    assert noisy.position_noise_revolute == pytest.approx(math.hypot(
        undelayed.position_noise_revolute, undelayed.encoder_resolution_revolute / math.sqrt(12)))
    assert sensor_settings(base, NOMINAL) is base


DIRECTION_FORCE = 20.0
"""Issue 10's direction target applies to pushes above this force (N)."""
DIRECTION_TOLERANCE = math.radians(5.0)
"""Issue 10's direction target (rad) for pushes above DIRECTION_FORCE."""


def test_profiled_3d_pushes_keep_their_direction(realistic: RobotProfile) -> None:
    """
    Under the full realistic profile the 3-D pushes above 20 N are aimed within 5°.

    bags/3d_mixed_sequence on the shipped 3-D tables: run_analysis scores an impulse 50 ms after it
    ended, while it still runs; its direction is then the impulse's so far, which gives its size
    (measured ≤ 1.8° over seeds 1, 2, 3 and 9; the filtered force's direction gave 18.5°).  The
    released impulses keep a direction within 5° as well.
    """
    model = robot('3d')
    tables = [load_table(REPO / 'gain_tables' / f'3d_{k}.json', model)
              for k in ('impulse', 'constant')]
    run = _profiled_run((model, *tables), realistic, '3d_mixed_sequence')
    assert run.fall is None, run.fall
    strong = [e for e in push_episodes(run.record(model.joint_names))
              if e.force > DIRECTION_FORCE]
    assert len(strong) == 3 and all(e.impulsive for e in strong), strong
    direction = ESTIMATE_FIELDS.index('direction')
    for e in strong:
        assert e.direction_error < DIRECTION_TOLERANCE, e
        released = _released(run, e)[direction]
        assert abs(direction_difference(released, e.true_direction)) < DIRECTION_TOLERANCE, e
