"""Push estimation from simulated joint states and foot wrenches (core.estimation, no DDS).

The robot is simulated with core.dynamics at 1 ms under an LQR controller (upright LQR, or the
LQR at a constant push's lean while it acts) with the torque held over each 10 ms period; the
estimator sees what the simulator publishes at each period boundary t_k: the state, the torque
held up to t_k and the ground reaction at t_k under that torque (or, as the simulator engine
core.simulation does, the reaction of the last 1 ms step, which is checked on the engine itself
too).  Accuracy targets: constant push size error < 5 %, height error < 5 cm, impulse error < 5 %,
detection within 20 ms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from factory import robot
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.control.law import control_torque, effort_bounds
from balance_ros.core.dynamics.rigid import Dynamics
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.observer import (EstimatorSettings, PushEstimator, StampPairer, finite_vector,
                                         joint_state_arrays)
from balance_ros.core.io.interfaces import PushEstimate, PushWrench
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.model.robot import RobotModel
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


def estimate_all(model: RobotModel, samples: list[Sample], settings: EstimatorSettings | None = None,
                 ) -> list[PushEstimate]:
    """Feed every sample to a fresh estimator."""
    estimator = PushEstimator(model, settings or EstimatorSettings())
    return [estimator.update(s.stamp, s.q, s.v, s.effort, s.force, s.moment) for s in samples]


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
def test_impulse_accuracy(simulation: Simulation, sagittal_model: RobotModel,
                          size: float, height: float, direction: float, start: float) -> None:
    """An impulse is detected within 20 ms, never taken for a constant push, and once it ended
    is kept as IMPULSE with its integrated size (< 5 %), height (< 5 cm) and direction."""
    push = Push(PushKind.IMPULSE, size, height, direction, start=start)
    estimates = estimate_all(sagittal_model, simulation.run([push], 1.5))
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
def test_constant_accuracy(simulation: Simulation, sagittal_model: RobotModel,
                           size: float, height: float, direction: float) -> None:
    """A constant push is an IMPULSE prediction (force × 0.1 s) for its first 0.15 s, then CONSTANT
    sized by its force (< 5 %) at its height (< 5 cm); after it ends the estimate is no push."""
    push = Push(PushKind.CONSTANT, size, height, direction, start=0.5043, duration=1.5)
    estimates = estimate_all(sagittal_model, simulation.run([push], 2.6))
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


def test_short_push_is_impulse_and_longer_one_constant(simulation: Simulation, sagittal_model: RobotModel) -> None:
    """A 0.12 s push (within impulse_max_duration) ends as an impulse; a 0.3 s one is constant and
    leaves no push behind."""
    short = Push(PushKind.CONSTANT, 40.0, 1.1, FORWARD, start=0.5043, duration=0.12)
    final = estimate_all(sagittal_model, simulation.run([short], 1.2))[-1]
    assert final.kind is PushKind.IMPULSE and final.size == pytest.approx(40.0 * 0.12, rel=SIZE_TOLERANCE)
    longer = replace(short, duration=0.3)
    estimates = estimate_all(sagittal_model, simulation.run([longer], 1.2))
    assert any(e.kind is PushKind.CONSTANT for e in estimates)
    assert estimates[-1].kind is None


def test_last_impulse_kept_until_next_onset(simulation: Simulation, sagittal_model: RobotModel) -> None:
    """The ended impulse stays the estimate until the next push starts, which then replaces it."""
    first = Push(PushKind.IMPULSE, 4.0, 1.1, FORWARD, start=0.3043)
    second = Push(PushKind.IMPULSE, 8.0, 0.5, BACKWARD, start=1.5071)
    estimates = estimate_all(sagittal_model, simulation.run([first, second], 2.5))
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
def test_wrench_of_last_physics_step_is_fine_too(simulation: Simulation, sagittal_model: RobotModel,
                                                 kind: PushKind, size: float) -> None:
    """A simulator that reports the reaction of its last 1 ms step still meets the targets."""
    push = Push(kind, size, HEAD, BACKWARD, start=0.5043, duration=1.0)
    final = estimate_all(sagittal_model, simulation.run([push], 1.4, last_step_wrench=True))[-1]
    assert final.kind is kind
    assert abs(final.size - size) < SIZE_TOLERANCE * size and abs(final.height - HEAD) < HEIGHT_TOLERANCE


@pytest.mark.parametrize('kind, size, height', [(PushKind.IMPULSE, 6.0, 1.1), (PushKind.IMPULSE, 4.0, 0.5),
                                                  (PushKind.CONSTANT, 20.0, 1.2)])
def test_on_the_simulator_engine(simulation: Simulation, sagittal_model: RobotModel,
                                 kind: PushKind, size: float, height: float) -> None:
    """The simulator's own engine (core.simulation: push applied at its stamp, effort and foot
    wrench of the last physics step) under the upright LQR: the targets hold too."""
    model = sagittal_model
    engine = SimulationEngine(robot('sagittal'), SimulatorSettings())
    push = Push(kind, size, height, FORWARD, start=0.5043, duration=math.inf)
    force, moment = PushWrench(push.force, height, FORWARD).to_wrench()
    engine.request(push.start, force, moment)
    if kind is PushKind.IMPULSE:
        engine.request(push.start + push.length, np.zeros(3), np.zeros(3))
    estimator, estimates = PushEstimator(model, EstimatorSettings()), []
    sample = engine.sample()
    for _ in range(150):
        ground = sample.reactions['foot']  # the bolted foot's frame is the world's, at the sole origin
        estimates.append(estimator.update(sample.time, sample.position, sample.velocity, sample.effort,
                                          ground.force, ground.moment))
        bounds = effort_bounds(model.effort_limit, model.foot_joint_mask, ground.normal / model.weight,
                               simulation.rollout.cop_margin)
        engine.command(control_torque(simulation.upright, np.concatenate([sample.position, sample.velocity]),
                                      np.zeros(model.nx), bounds))
        sample = engine.step_period()
    assert sample.fall is None and _detection_delay(estimates, push) <= DETECTION_DELAY
    final = estimates[-1]
    assert final.kind is kind
    assert abs(final.size - size) < SIZE_TOLERANCE * size and abs(final.height - height) < HEIGHT_TOLERANCE


def test_quiet_robot_gives_no_push(simulation: Simulation, sagittal_model: RobotModel) -> None:
    """Standing still: no push, zero force."""
    estimates = estimate_all(sagittal_model, simulation.run([], 0.5))
    assert all(e.kind is None and e.force == 0.0 and e.size == 0.0 for e in estimates)


def _still(model: RobotModel, stamp: float) -> tuple:
    """A standing-still sample: upright, zero torque, the ground carrying the weight."""
    zero = np.zeros(model.nq)
    return stamp, zero, zero, zero, np.array([0.0, 0.0, model.weight]), np.zeros(3)


def test_bad_samples_are_rejected_and_ignored(sagittal_model: RobotModel) -> None:
    """Non-finite or wrongly sized input and stamps not after the previous one raise ConfigError
    and leave the estimator working."""
    estimator = PushEstimator(sagittal_model, EstimatorSettings())
    estimator.update(*_still(sagittal_model, 1.0))
    stamp, q, v, tau, force, moment = _still(sagittal_model, 1.01)
    with pytest.raises(ConfigError, match='q'):
        estimator.update(stamp, [math.nan, 0.0], v, tau, force, moment)
    with pytest.raises(ConfigError, match='effort'):
        estimator.update(stamp, q, v, [0.0], force, moment)
    with pytest.raises(ConfigError, match='foot force'):
        estimator.update(stamp, q, v, tau, [0.0, math.inf, 480.0], moment)
    with pytest.raises(ConfigError, match='foot moment'):
        estimator.update(stamp, q, v, tau, force, [0.0, 0.0])
    with pytest.raises(ConfigError, match='not after'):
        estimator.update(*_still(sagittal_model, 1.0 - EstimatorSettings().max_gap))
    with pytest.raises(ConfigError, match='not after'):
        estimator.update(*_still(sagittal_model, 1.0))
    with pytest.raises(ConfigError, match='stamp'):
        estimator.update(*_still(sagittal_model, math.nan))
    estimate = estimator.update(stamp, q, v, tau, force, moment)
    assert estimate.stamp == stamp and estimate.kind is None and not estimator.restarted


def test_gap_or_jump_back_restarts_the_observers(simulation: Simulation, sagittal_model: RobotModel) -> None:
    """After a gap longer than max_gap, or a jump back in time by more (a clock reset), the
    observers restart instead of differencing across it, and forget the last push."""
    push = Push(PushKind.IMPULSE, 6.0, 1.1, FORWARD, start=0.3043)
    samples = simulation.run([push], 1.0)
    for jump in (samples[-1], replace(samples[-1], stamp=0.1)):  # 0.19 s later; back to 0.1 s
        estimator = PushEstimator(sagittal_model, EstimatorSettings())
        for s in samples[:80]:
            last = estimator.update(s.stamp, s.q, s.v, s.effort, s.force, s.moment)
        assert last.kind is PushKind.IMPULSE and not estimator.restarted
        after = estimator.update(jump.stamp, jump.q, jump.v, jump.effort, jump.force, jump.moment)
        assert estimator.restarted and after.kind is None and after.force == 0.0
        s = samples[-1]
        assert estimator.update(jump.stamp + PERIOD, s.q, s.v, s.effort, s.force, s.moment).kind is None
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
