"""Push estimation from simulated joint states and foot wrenches (core.estimation, no DDS).

The sagittal robot is simulated with the fixed-base core.dynamics at 1 ms under an LQR controller
(upright LQR, or the LQR at a constant push's lean while it acts) with the torque held over each
10 ms period; the estimator (on the model file's contact robot, the bolted foot's frame being the
world's) sees what the simulator publishes at each period boundary t_k: the state, the torque held
up to t_k and the ground reaction at t_k under that torque (an instantaneous reading:
wrench_window 0), or, as the simulator engine core.simulation does, the reaction of the last 1 ms
step (wrench_window 1 ms), which is checked on the engine itself too, for both models (the lateral
one's two feet, sideways pushes, feet that lift and land).  Accuracy targets: constant push size
error < 5 %, height error < 5 cm, impulse error < 5 %, detection within 20 ms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from factory import robot
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.control.law import control_torque, effort_bounds, foot_bounds
from balance_ros.core.dynamics.rigid import Dynamics
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.observer import (EstimatorSettings, PushEstimator, StampPairer, finite_vector,
                                         joint_state_arrays)
from balance_ros.core.io.interfaces import PushEstimate, PushWrench
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.constrained_lqr import lqr_gains as manifold_lqr_gains
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.rollout import RolloutFactory
from balance_ros.core.dynamics.simulation import Simulation as SimulationEngine
from balance_ros.core.dynamics.simulation import SimulatorSettings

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
        self.upright = lqr_gains(self.factory, np.zeros(model.nx), np.zeros(3), model.push_point(HEAD))

    def _controller(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        """(K, x_d) while ``push`` acts: the LQR at the lean for a constant push, else upright."""
        if push.kind is PushKind.IMPULSE:
            return self.upright, np.zeros(self.model.nx)
        point = self.model.push_point(push.height)
        lean = np.concatenate([equilibrium(self.model, push.world_force(), point), np.zeros(self.model.nq)])
        return lqr_gains(self.factory, lean, push.world_force(), point), lean

    def run(self, pushes: list[Push], horizon: float, last_step_wrench: bool = False) -> list[Sample]:
        """Samples every PERIOD over ``horizon`` seconds; pushes must not overlap.

        The wrench is the ground reaction at t_k under the held torque, or with
        ``last_step_wrench`` the reaction during the last 1 ms physics step before t_k.
        """
        model, n, dyn = self.model, self.model.nq, self.dynamics
        controllers = [self._controller(p) for p in pushes]
        points = [model.push_point(p.height) for p in pushes]

        def acting(t: float) -> int | None:
            return next((i for i, p in enumerate(pushes) if p.start <= t + 1e-12 < p.start + p.length), None)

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
            samples.append(Sample(t, x[:n].copy(), x[n:].copy(), tau.copy(), ground.force, ground.moment))
            i = acting(t)
            gains, desired = (self.upright, np.zeros(model.nx)) if i is None else controllers[i]
            bounds = effort_bounds(model.effort_limit, model.foot_joint_mask, ground.normal / model.weight,
                                   self.rollout.cop_margin)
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
    """The sagittal foot's wrench (world frame = the bolted foot's, about the sole centre)."""
    return [np.concatenate([sample.force, sample.moment])]


def estimate_all(samples: list[Sample], settings: EstimatorSettings = INSTANT) -> list[PushEstimate]:
    """Feed every (sagittal) sample to a fresh estimator."""
    estimator = PushEstimator(robot('sagittal'), settings)
    return [estimator.update(s.stamp, s.q, s.v, s.effort, wrenches(s)) for s in samples]


@pytest.fixture(scope='module')
def simulation(sagittal_model: RobotModel, optimize_config_path: Path) -> Simulation:
    """The simulated robot (LQR gains computed once)."""
    return Simulation(sagittal_model, optimize_config_path)


def _detection_delay(estimates: list[PushEstimate], push: Push) -> float:
    detected = next(e for e in estimates if e.kind is not None)
    return detected.stamp - push.start


IMPULSES = [  # size N·s, height m (legs below 0.661 m, torso above), direction, start s (on or off the sample grid)
    (2.0, 0.5, FORWARD, 0.5043), (6.0, 0.3, BACKWARD, 0.5), (10.0, 0.5, FORWARD, 0.5071),
    (3.0, 0.9, BACKWARD, 0.5019), (6.0, 1.1, FORWARD, 0.5043), (10.0, 1.1, BACKWARD, 0.5),
    (2.0, HEAD, BACKWARD, 0.5), (6.0, HEAD, FORWARD, 0.5088), (9.0, 1.3, FORWARD, 0.5043),
]


@pytest.mark.parametrize('size, height, direction, start', IMPULSES)
def test_impulse_accuracy(simulation: Simulation, size: float, height: float, direction: float, start: float) -> None:
    """An impulse is detected within 20 ms, never taken for a constant push, and once it ended
    is kept as IMPULSE with its integrated size (< 5 %), height (< 5 cm) and direction."""
    push = Push(PushKind.IMPULSE, size, height, direction, start=start)
    estimates = estimate_all(simulation.run([push], 1.5))
    assert _detection_delay(estimates, push) <= DETECTION_DELAY
    assert all(e.kind is not PushKind.CONSTANT for e in estimates)
    running = [e for e in estimates if e.kind is PushKind.IMPULSE and e.force > 0]
    assert running and all(e.size == pytest.approx(e.force * 0.1) for e in running)
    final = estimates[-1]
    assert final.kind is PushKind.IMPULSE and final.force == 0.0
    assert abs(final.size - size) < SIZE_TOLERANCE * size
    assert abs(final.height - height) < HEIGHT_TOLERANCE
    assert abs(math.remainder(final.direction - direction, 2 * math.pi)) < 1e-6
    assert final.elapsed == pytest.approx(final.stamp - (start + _detection_delay(estimates, push)))


CONSTANTS = [  # size N, height m, direction; each acts from 0.5043 s for 1.5 s
    (20.0, 0.4, FORWARD), (40.0, 0.6, BACKWARD), (30.0, 1.0, FORWARD), (25.0, HEAD, BACKWARD), (50.0, 0.9, FORWARD),
]


@pytest.mark.parametrize('size, height, direction', CONSTANTS)
def test_constant_accuracy(simulation: Simulation, size: float, height: float, direction: float) -> None:
    """A constant push is an IMPULSE prediction (force × 0.1 s) for its first 0.15 s, then CONSTANT
    sized by its force (< 5 %) at its height (< 5 cm); after it ends the estimate is no push."""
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
    """A 0.12 s push (within impulse_max_duration) ends as an impulse; a 0.3 s one is constant and
    leaves no push behind."""
    short = Push(PushKind.CONSTANT, 40.0, 1.1, FORWARD, start=0.5043, duration=0.12)
    final = estimate_all(simulation.run([short], 1.2))[-1]
    assert final.kind is PushKind.IMPULSE and final.size == pytest.approx(40.0 * 0.12, rel=SIZE_TOLERANCE)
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
    assert all(e.size == pytest.approx(4.0, rel=SIZE_TOLERANCE) and e.impulse == e.size for e in between)
    elapsed = [e.elapsed for e in between]
    assert np.allclose(np.diff(elapsed), PERIOD)
    second_onset = next(e for e in estimates if e.stamp > second.start and e.force > 0)
    assert second_onset.elapsed == 0.0
    final = estimates[-1]
    assert final.size == pytest.approx(8.0, rel=SIZE_TOLERANCE) and final.height == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize('kind, size', [(PushKind.IMPULSE, 6.0), (PushKind.CONSTANT, 30.0)])
def test_wrench_of_last_physics_step_is_fine_too(simulation: Simulation, kind: PushKind, size: float) -> None:
    """A simulator that reports the reaction of its last 1 ms step still meets the targets."""
    push = Push(kind, size, HEAD, BACKWARD, start=0.5043, duration=1.0)
    final = estimate_all(simulation.run([push], 1.4, last_step_wrench=True), EstimatorSettings(wrench_window=0.001))[-1]
    assert final.kind is kind
    assert abs(final.size - size) < SIZE_TOLERANCE * size and abs(final.height - HEAD) < HEIGHT_TOLERANCE


@pytest.mark.parametrize('kind, size, height', [(PushKind.IMPULSE, 6.0, 1.1), (PushKind.IMPULSE, 4.0, 0.5),
                                                  (PushKind.CONSTANT, 20.0, 1.2)])
def test_on_the_simulator_engine(simulation: Simulation, kind: PushKind, size: float, height: float) -> None:
    """The simulator's own engine (core.simulation: push applied at its stamp, effort and foot
    wrench of the last physics step) under the upright LQR: the targets hold, and more."""
    model = robot('sagittal')
    estimates, _ = engine_run(model, simulation.upright, Push(kind, size, height, FORWARD, start=0.5043), 1.5)
    final = estimates[-1]
    assert _detection_delay(estimates, Push(kind, size, height, FORWARD, start=0.5043)) <= DETECTION_DELAY
    assert final.kind is kind
    assert abs(final.size - size) < 0.002 * size and abs(final.height - height) < 0.002


def engine_run(model: ContactRobot, gains: np.ndarray, push: Push, horizon: float,
               cop_margin: float = 0.95) -> tuple[list[PushEstimate], list[frozenset[str]]]:
    """The engine under the fixed gains (u = clip(u_d − K x), per-foot clip) and a push held from its
    start for its length; every sample estimated (default settings: the engine's readings).
    Returns the estimates and the samples' phases."""
    spec = model.spec
    settings = {'model': str(spec.path), 'joints': model.joint_names, 'control_period': spec.control_period}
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
        readings = [np.concatenate([sample.reactions[c.name].force, sample.reactions[c.name].moment])
                    for c in model.contacts]
        estimates.append(estimator.update(sample.time, sample.position, sample.velocity, sample.effort, readings))
        bounds = foot_bounds(model.effort_limit, levers, [sample.reactions[c.name].normal for c in model.contacts],
                             cop_margin)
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
    """A standing-still sample: upright, the upright efforts, the feet carrying the weight."""
    upright = Statics(model).upright
    zero = np.zeros(model.nu)
    return stamp, zero, zero, upright.efforts, [upright.wrenches[c.name] for c in model.contacts]


@pytest.mark.parametrize('name', ['sagittal', 'lateral'])
def test_bad_samples_are_rejected_and_ignored(name: str) -> None:
    """Non-finite or wrongly sized input and stamps not after the previous one raise ConfigError
    and leave the estimator working."""
    model = robot(name)
    estimator = PushEstimator(model, EstimatorSettings(joints=model.joint_names))
    estimator.update(*_still(model, 1.0))
    stamp, q, v, tau, feet = _still(model, 1.01)
    with pytest.raises(ConfigError, match='q'):
        estimator.update(stamp, [math.nan, *q[1:]], v, tau, feet)
    with pytest.raises(ConfigError, match='effort'):
        estimator.update(stamp, q, v, [0.0], feet)
    with pytest.raises(ConfigError, match='foot wrenches is not finite'):
        estimator.update(stamp, q, v, tau, [np.array([0.0, math.inf, 480.0, 0.0, 0.0, 0.0])] * len(feet))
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
    """After a gap longer than max_gap, or a jump back in time by more (a clock reset), the
    observers restart instead of differencing across it, and forget the last push."""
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


@pytest.mark.parametrize('field, value, message', [
    ('observer_gain', 0.0, 'observer_gain'), ('onset_threshold', -1.0, 'onset_threshold'),
    ('release_threshold', 20.0, 'release_threshold'), ('impulse_max_duration', math.nan, 'impulse_max_duration'),
    ('max_gap', 0.001, 'max_gap'), ('control_period', 0.0, 'control_period'),
])
def test_settings_validation_names_the_parameter(field: str, value: float, message: str) -> None:
    """Bad settings raise ConfigError naming the parameter."""
    with pytest.raises(ConfigError, match=f"'{message}'"):
        EstimatorSettings(**{field: value})


def test_joint_state_arrays_match_by_name() -> None:
    """Values come back in the requested joint order; missing, unknown or repeated joints, wrong
    sizes and non-finite values raise ConfigError."""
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


def test_stamp_pairer() -> None:
    """Pairs by equal stamps in either arrival order; an item whose partner never comes is dropped
    when a newer pair completes, or when its buffer overflows."""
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


LATERAL_PUSHES = [  # kind, size, height (legs 0.5 m, torso 1.0 m, head), direction (±π/2: towards ∓y)
    (PushKind.IMPULSE, 3.0, 0.5, -math.pi / 2), (PushKind.IMPULSE, 6.0, 1.0, math.pi / 2),
    (PushKind.IMPULSE, 5.0, 'head', -math.pi / 2), (PushKind.CONSTANT, 15.0, 0.5, math.pi / 2),
    (PushKind.CONSTANT, 12.0, 'head', -math.pi / 2),
]


@pytest.fixture(scope='module')
def lateral_gains() -> np.ndarray:
    """The lateral model's upright LQR (on the constraint manifold)."""
    statics = Statics(robot('lateral'))
    return manifold_lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)


@pytest.mark.parametrize('kind, size, height, direction', LATERAL_PUSHES)
def test_lateral_pushes_on_both_feet(lateral_gains: np.ndarray, kind: PushKind, size: float,
                                     height: float | str, direction: float) -> None:
    """The lateral model on the engine, both feet sensed: sideways pushes at the legs, torso and
    head are detected within 20 ms, sized within 0.5 %, placed within 1 cm, with their ±π/2
    direction (from the horizontal force vector)."""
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
def test_lateral_push_that_lifts_a_foot(lateral_gains: np.ndarray, kind: PushKind, size: float) -> None:
    """A head push that lifts the right foot (it rocks off and lands again and again, each landing
    a rigid impact): the base is placed on the left foot meanwhile and the estimate stays right."""
    model = robot('lateral')
    duration = 2.0 if kind is PushKind.CONSTANT else math.inf
    push = Push(kind, size, model.head_height(), -math.pi / 2, start=0.3043, duration=duration)
    estimates, phases = engine_run(model, lateral_gains, push, 2.2 if kind is PushKind.CONSTANT else 1.5)
    assert frozenset({'left_foot'}) in phases and phases[-1] == model.all_contacts
    final = estimates[-1]
    assert final.kind is kind and abs(final.size - size) < 0.005 * size
    assert abs(final.height - model.head_height()) < 0.01
    if kind is PushKind.CONSTANT:
        during = [e for e in estimates if push.start + 0.2 <= e.stamp]
        assert during and all(e.kind is PushKind.CONSTANT and abs(e.size - size) < 0.02 * size for e in during)
    else:
        assert all(e.kind is not PushKind.CONSTANT for e in estimates)


def test_the_base_is_placed_on_a_loaded_foot() -> None:
    """With the right foot unloaded the full configuration puts the left foot (the push contact)
    on its upright anchor; with only the right foot loaded, the right foot; the velocity keeps that
    foot still."""
    model = robot('lateral')
    estimator = PushEstimator(model, EstimatorSettings(joints=model.joint_names))
    upright = Statics(model).upright
    joints = np.zeros(model.nu)
    joints[model.joint_names.index('left_ankle')] = 0.05
    joints[model.joint_names.index('left_hip')] = -0.05
    velocity = np.full(model.nu, 0.1)
    left, right = (upright.wrenches[c.name] for c in model.contacts)
    dynamics = ContactDynamics(model)
    for stamp, feet, expected in ((1.0, [left, 0 * right], 'left_foot'), (1.2, [0 * left, right], 'right_foot')):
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
    """Three streams (a joint state and two feet): a stamp completes only with every foot's wrench."""
    pairer = StampPairer(streams=3)
    assert pairer.add(0, 10, 's10') == (None, [])
    assert pairer.add(2, 10, 'r10') == (None, [])
    assert pairer.add(1, 10, 'l10') == (('s10', 'l10', 'r10'), [])
    assert pairer.add(1, 20, 'l20') == (None, [])  # its right foot and joint state are lost
    assert pairer.add(0, 30, 's30') == (None, [])
    assert pairer.add(2, 30, 'r30') == (None, [])
    assert pairer.add(1, 30, 'l30') == (('s30', 'l30', 'r30'), [(1, 20)])
