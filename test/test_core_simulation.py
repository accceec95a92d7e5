"""
The simulator's engine: settings, joint order, push schedule, falls, reset, speed.

Contact phases and events, and equivalence with the compiled rollouts the sagittal gain tables are
optimised with. The engine runs every model (factory.CASES) through ContactDynamics.
"""
from dataclasses import replace
import math
from pathlib import Path
import time

from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.dynamics.contact import ContactDynamics, ContactState, StepResult
from balance_ros.core.dynamics.rigid import GroundReaction
from balance_ros.core.dynamics.simulation import (
    LoopStatistics, RequestOutcome, Sample, Simulation, SimulatorSettings,
)
from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.joints import JointOrder
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.constrained_lqr import lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory
from balance_ros.core.optimization.statics import Statics
from factory import CASES, ModelCase, robot
import numpy as np
import pinocchio as pin
import pytest

HEAD = 1.4918
UPRIGHT_K = np.array([[691.0, 156.0, 207.0, 53.0], [119.0, 140.0, 43.0, 28.0]])
"""models.md's upright LQR: a stabilising feedback for the closed-loop traces."""


def wrench(size: float, height: float, direction: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Force and moment of a push request."""
    return PushWrench(size, height, direction).to_wrench()


@pytest.fixture(scope='module')
def sagittal() -> ContactRobot:
    """Return the sagittal model file's robot (the bolted foot on the planar base)."""
    return robot('sagittal')


@pytest.fixture(params=CASES, ids=[c.name for c in CASES])
def case(request: pytest.FixtureRequest) -> ModelCase:
    return request.param


def engine(model: ContactRobot, **settings: object) -> Simulation:
    """
    Return an engine with the model's own joints, period and physics step.

    And the given settings.
    """
    defaults = {'joints': model.joint_names, 'control_period': model.spec.control_period,
                'physics_dt': model.spec.physics_dt}
    return Simulation(model, SimulatorSettings(**{**defaults, **settings}))


def full_state(model: ContactRobot, sample: Sample) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the full configuration and velocity (base included) of a sample.

    Its push contact on its upright anchor.
    """
    dynamics = ContactDynamics(model)
    contact = model.spec.push_contact
    q = dynamics.configuration_on(sample.position, contact,
                                  dynamics.standing_state().anchor(contact))
    return q, dynamics.velocity_on(q, sample.velocity, contact)


def run_to(sim: Simulation, seconds: float) -> list[Sample]:
    """Step periods until ``seconds``; the samples at each boundary."""
    samples = []
    while sim.time < seconds - 1e-9:
        samples.append(sim.step_period())
    return samples


# ---- settings and joint order

@pytest.mark.parametrize(('values', 'parameter'), [
    ({'mode': 'fast'}, 'mode'),
    ({'physics_dt': 0.0}, 'physics_dt'),
    ({'physics_dt': -0.001}, 'physics_dt'),
    ({'physics_dt': 0.003}, 'control_period'),
    ({'physics_dt': 0.02}, 'control_period'),
    ({'lockstep_timeout': 0.0}, 'lockstep_timeout'),
    ({'joints': ('ankle', 'hip'), 'initial_positions': (0.1,)}, 'initial_positions'),
    ({'initial_positions': (0.1, math.nan)}, 'initial_positions'),
    ({'duration': -1.0}, 'duration'),
    ({'duration': math.inf}, 'duration'),
    ({'latency_window': 0}, 'latency_window'),
    ({'latency_window': 10.5}, 'latency_window'),
    ({'joints': ('ankle', 'ankle')}, 'joints'),
])
def test_settings_name_the_bad_parameter(values: dict, parameter: str) -> None:
    """Every invalid value raises ConfigError naming its parameter."""
    with pytest.raises(ConfigError, match=f"parameter '{parameter}'"):
        SimulatorSettings(**values)


def test_settings_defaults() -> None:
    """The defaults are valid: lockstep, 1 ms physics, ten physics steps per 10 ms period."""
    st = SimulatorSettings()
    assert (st.mode, st.physics_dt, st.substeps, st.initial_positions) == ('lockstep', 0.001, 10,
                                                                           ())


@pytest.mark.parametrize('joints', [('ankle', 'knee'), ('ankle',), ('ankle', 'hip', 'knee')])
def test_engine_requires_the_models_joints(sagittal: ContactRobot, joints: tuple) -> None:
    """The `joints` parameter must name each model joint once (checked against the model)."""
    with pytest.raises(ConfigError, match="parameter 'joints'"):
        engine(sagittal, joints=joints)


@pytest.mark.parametrize('name', ['sagittal', 'lateral', '3d'])
def test_empty_joints_are_the_model_files_order(name: str) -> None:
    """By default (`joints` empty) the command order is the model file's; a reversal is kept."""
    model = robot(name)
    assert SimulatorSettings().joints == ()
    assert engine(model, joints=()).order.names == model.joint_names
    reverse = tuple(reversed(model.joint_names))
    assert engine(model, joints=reverse).order.names == reverse
    with pytest.raises(ConfigError, match="parameter 'initial_positions'.*one per joint"):
        engine(model, joints=(), initial_positions=(0.0,) * (model.nu + 1))


def test_initial_positions_inside_limits(sagittal: ContactRobot) -> None:
    """A start posture outside the URDF limits is refused."""
    with pytest.raises(ConfigError, match="parameter 'initial_positions'"):
        engine(sagittal, initial_positions=(0.0, 0.6))


def test_initial_positions_must_stand_on_every_foot() -> None:
    """With two feet, a posture that lifts one off the ground is no rest posture."""
    lateral = robot('lateral')
    bent = np.zeros(lateral.nu)
    bent[lateral.joint_names.index('left_hip')] = 0.1
    with pytest.raises(ConfigError,
                       match="parameter 'initial_positions'.*'right_foot' is not flat"):
        engine(lateral, initial_positions=tuple(bent))


def test_joint_order_maps_both_ways() -> None:
    """to_model / from_model re-order by name, and invert each other."""
    order = JointOrder(('ankle', 'hip', 'waist'), ('hip', 'waist', 'ankle'))
    np.testing.assert_array_equal(order.to_model([2.0, 3.0, 1.0]), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(order.from_model(np.array([1.0, 2.0, 3.0])), [2.0, 3.0, 1.0])
    assert order.names == ('hip', 'waist', 'ankle')
    identity = JointOrder(('a', 'b'), ('a', 'b'))
    np.testing.assert_array_equal(identity.to_model([5.0, 6.0]), [5.0, 6.0])


@pytest.mark.parametrize(('names', 'message'), [
    (('ankle', 'knee'), r"unknown names \['knee'\]"),
    (('ankle',), r"missing names \['hip'\]"),
    (('hip', 'hip'), r"duplicate names \['hip'\]"),
    (('ankle', 'hip', 'hip'), 'duplicate names'),
])
def test_joint_order_rejects_other_joint_sets(names: tuple, message: str) -> None:
    """Unknown, missing or repeated joint names are a ConfigError saying which."""
    with pytest.raises(ConfigError, match=message):
        JointOrder(('ankle', 'hip'), names, 'joint_states names')


def test_joint_order_rejects_wrong_value_count() -> None:
    """A value list of the wrong length is a ConfigError, not an IndexError."""
    order = JointOrder(('ankle', 'hip'), ('hip', 'ankle'))
    for values in ([1.0], [1.0, 2.0, 3.0], []):
        with pytest.raises(ConfigError, match='expected 2 values'):
            order.to_model(values)


# ---- equivalence with the compiled rollout

@pytest.fixture(scope='module')
def one_second_factory(sagittal_model: RobotModel, optimize_config_path: Path) -> RolloutFactory:
    """Rollouts with the shipped config's settings over a 1 s horizon."""
    settings = load_optimize_config(optimize_config_path).rollout
    return RolloutFactory(sagittal_model, replace(settings, horizon=1.0))


def test_engine_reproduces_the_compiled_rollout(sagittal: ContactRobot, sagittal_model: RobotModel,
                                                one_second_factory: RolloutFactory) -> None:
    """
    Fed the rollout's per-period torques and its push.

    The engine (the contact model's bolted foot) follows the fixed-base rollout's trajectory and
    foot load to 1e-6 over 1 s (the same physics: the contact solver's proximal damping changes the
    14th digit).
    """
    st = one_second_factory.settings
    start = np.array([0.05, -0.08, 0.0, 0.0])
    push = Push(PushKind.IMPULSE, 8.0, HEAD, 0.0, start=0.2)
    profile = force_profile([push], st.control_period, st.periods)
    trace = one_second_factory.simulate(UPRIGHT_K, np.zeros(4), start, profile,
                                        sagittal_model.push_point(HEAD))
    sim = engine(sagittal, initial_positions=tuple(start[:2]))
    assert sim.request(0.2, *wrench(push.force, HEAD)).accepted
    assert sim.request(0.3, np.zeros(3), np.zeros(3)).accepted
    states, loads = [], []
    for k in range(st.periods):
        sim.command(trace.torques[:, k])
        sample = sim.step_period()
        states.append(np.concatenate([sample.position, sample.velocity]))
        loads.append(sample.reactions['foot'].normal / sagittal.weight)
    assert sim.time == pytest.approx(1.0)
    assert np.max(np.abs(trace.states)) > 0.05  # a real motion, pushed and recovering
    assert np.ptp(trace.torques[0]) > 50.0
    np.testing.assert_allclose(np.array(states).T, trace.states[:, 1:], atol=1e-6, rtol=0)
    np.testing.assert_allclose(loads, trace.foot_load[1:], atol=1e-6, rtol=0)


# ---- physics sanity

def energy(model: ContactRobot, sample: Sample) -> float:
    """Kinetic plus potential energy of a sample."""
    return ContactDynamics(model).energy(*full_state(model, sample))


def test_zero_torque_conserves_energy_until_the_fall(sagittal: ContactRobot) -> None:
    """
    Without torque or push the (symplectic) integration keeps the energy within 0.2 J.

    While the robot falls from a small lean, gaining ~40 J of kinetic energy.
    """
    sim = engine(sagittal, initial_positions=(0.02, 0.0))
    e0 = energy(sagittal, sim.sample())
    samples = []
    while sim.fall is None and sim.time < 3.0:
        samples.append(sim.step_period())
    standing = samples[:-1]
    assert sim.fall is not None
    assert max(abs(energy(sagittal, s) - e0) for s in standing) < 0.2
    kinetic = max(pin.computeKineticEnergy(sagittal.pin_model, sagittal.pin_model.createData(),
                                           *full_state(sagittal, s)) for s in standing)
    assert kinetic > 20.0


@pytest.mark.parametrize('low', [True, False], ids=['low', 'high'])
def test_constant_push_does_work_at_its_point(case: ModelCase, low: bool) -> None:
    """
    With a constant push and the held upright efforts.

    The energy gained (springs included) is the push's work F · Δp at the point it acts on, plus
    the efforts' work, less what the knee dampers dissipate: the push acts where it should (on the
    lateral model's left leg at 0.5 m, its torso at 1.1 m: the case's body heights).
    """
    height = case.body_heights[0 if low else 1]
    model = robot(case.name)
    force = 30.0
    sim = engine(model)
    f, m = wrench(force, height, case.push_direction)
    assert sim.request(0.0, f, m).accepted
    point = model.push_point(height)
    data = model.pin_model.createData()
    efforts = Statics(model).upright.efforts

    def where(sample: Sample) -> np.ndarray:
        pin.forwardKinematics(model.pin_model, data, full_state(model, sample)[0])
        return data.oMi[point.joint_id].act(point.local_point)

    first = sim.sample()
    trace = [first, *run_to(sim, 0.3)]
    assert sim.fall is None and trace[-1].phase == model.all_contacts
    work = float(f @ (where(trace[-1]) - where(first)))
    assert work > 0.5  # a real motion (the lateral knees' springs keep it under 1 J in 0.3 s)
    effort_work = float(efforts @ (trace[-1].position - first.position))
    period = model.spec.control_period
    dissipated = sum(period * float(model.damping @ s.velocity ** 2) for s in trace[1:])
    gained = energy(model, trace[-1]) - energy(model, first)
    assert gained == pytest.approx(work + effort_work - dissipated, rel=0.02)


def test_foot_wrench_is_the_last_physics_steps_ground_reaction(sagittal: ContactRobot) -> None:
    """At rest the ground carries the weight; the ankle torque shows as the ground's moment."""
    sim = engine(sagittal)
    assert sim.sample().reactions['foot'].normal == pytest.approx(sagittal.weight, rel=1e-12)
    sim.command(np.array([5.0, -3.0]))
    sample = sim.step_period()
    np.testing.assert_array_equal(sample.effort, [5.0, -3.0])
    assert sample.reactions['foot'].moment[1] == pytest.approx(-5.0, abs=1e-9)  # ankle axis is -y


def test_rest_holds_every_model_still_on_all_its_feet(case: ModelCase) -> None:
    """
    Rest is every foot down at the upright efforts.

    (the lateral knees carry their share of the weight): it stays still, the feet share the weight,
    and no contact event happens.
    """
    model = robot(case.name)
    sim = engine(model)
    upright = Statics(model).upright.efforts
    first = sim.sample()
    np.testing.assert_array_equal(first.effort, upright)
    assert list(first.reactions) == [c.name for c in model.contacts]
    samples = run_to(sim, 0.5)
    for sample in samples:
        assert sample.phase == model.all_contacts and sample.events == ()
        assert np.max(np.abs(sample.position)) < 1e-9 and np.max(np.abs(sample.velocity)) < 1e-9
        normals = [sample.reactions[c.name].normal for c in model.contacts]
        np.testing.assert_allclose(normals, model.weight / len(model.contacts), rtol=1e-6)
    if np.any(model.stiffness):
        assert np.max(np.abs(upright)) > 100.0  # the lateral knees: ~192 N each


def test_foot_lift_and_touchdown_are_sampled_events() -> None:
    """
    A sideways head impulse under the upright LQR.

    (per-foot clip) lifts the lateral model's far foot: the samples carry the phase without it,
    each period's events (lift-off then touchdown, stamped inside the period that ends at the
    sample) and a zero wrench for the foot in the air.
    """
    lateral = robot('lateral')
    statics = Statics(lateral)
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    sim = engine(lateral)
    head = lateral.head_height()
    sim.request(0.1, *wrench(70.0, head, -math.pi / 2))  # 7 N·s towards +y (the left)
    sim.request(0.2, np.zeros(3), np.zeros(3))
    events, airborne = [], []
    while sim.time < 3.0:
        now = sim.sample()
        normals = [now.reactions[c.name].normal for c in lateral.contacts]
        bounds = foot_bounds(lateral.effort_limit, lateral.foot_levers(), normals, 0.95)
        sim.command(
            control_torque(gains, np.concatenate([now.position, now.velocity]),
                           np.zeros(lateral.nx), bounds, desired_effort=statics.upright.efforts))
        sample = sim.step_period()
        for when, event in sample.events:
            assert sample.time - lateral.spec.control_period < when <= sample.time + 1e-12
            events.append(event)
        if sample.phase != lateral.all_contacts:
            airborne.append(sample)
    assert sim.fall is None
    assert events[:2] == ['lift_off:right_foot', 'touchdown:right_foot']
    assert airborne and all(s.phase == frozenset({'left_foot'}) for s in airborne)
    for sample in airborne:
        assert not np.any(sample.reactions['right_foot'].force)
        assert sample.reactions['left_foot'].normal > 0.9 * lateral.weight
    assert sim.sample().phase == lateral.all_contacts


def test_commands_are_clipped_to_the_effort_limits(sagittal: ContactRobot) -> None:
    """The applied effort is the command saturated at the URDF limits; bad commands raise."""
    sim = engine(sagittal)
    sim.command(np.array([-500.0, 500.0]))
    np.testing.assert_array_equal(sim.step_period().effort, [-50.0, 157.0])
    for bad in ([math.nan, 0.0], [0.0, math.inf], [1.0], [1.0, 2.0, 3.0]):
        with pytest.raises(ConfigError, match='finite torques'):
            sim.command(np.array(bad))
    np.testing.assert_array_equal(sim.step_period().effort, [-50.0, 157.0])  # last good one held


def test_physics_step_is_fast_enough_for_1khz(case: ModelCase) -> None:
    """A physics step under push and torque costs well under the 1 ms of 1 kHz real time."""
    model = robot(case.name)
    sim = engine(model)
    sim.request(0.0, *wrench(20.0, model.head_height(), case.push_direction))
    sim.command(Statics(model).upright.efforts + 1.0)
    best = math.inf
    for _ in range(3):
        begin = time.perf_counter()
        for _ in range(50):
            sim.step_period()
        best = min(best, (time.perf_counter() - begin) / (50 * sim.settings.substeps))
        sim.reset()
    print(f'physics step: {best * 1e6:.1f} us')
    assert best < 0.5e-3


# ---- push requests

def test_future_requests_apply_exactly_at_their_stamps(sagittal: ContactRobot) -> None:
    """
    Queued requests start at the first physics step at or after their stamp, even inside a period.

    The trajectory equals stepping the dynamics by hand with the push on steps 53..80.
    """
    f, m = wrench(60.0, HEAD)
    sim = engine(sagittal)
    assert sim.request(0.053, f, m).accepted
    assert sim.request(0.081, np.zeros(3), np.zeros(3)).accepted
    samples = run_to(sim, 0.12)
    dynamics, point = ContactDynamics(sagittal), sagittal.push_point(HEAD)
    state = dynamics.standing_state()
    for step in range(120):
        state = dynamics.step(state, np.zeros(2), f if 53 <= step < 81 else np.zeros(3), point,
                              0.001).state
        if (step + 1) % 10 == 0:
            sample = samples[(step + 1) // 10 - 1]
            np.testing.assert_allclose(np.concatenate([sample.position, sample.velocity]),
                                       sagittal.controller_state(state.q, state.v), atol=1e-12,
                                       rtol=0)
    applied = {round(s.time, 3): s.push_force[0] for s in samples}
    assert [applied[t] for t in (0.05, 0.06, 0.08, 0.09)] == [0.0, 60.0, 60.0, 0.0]
    assert np.max(np.abs(state.q[sagittal.q_index])) > 1e-4


def test_request_at_a_boundary_shows_at_that_stamp(sagittal: ContactRobot) -> None:
    """
    /push/applied is the push in force from the sample's time on.

    A request stamped t_k appears in the sample at t_k, with its moment about the sole origin.
    """
    f, m = wrench(40.0, 1.1, math.pi)
    sim = engine(sagittal)
    sim.request(0.05, f, m)
    sim.request(0.15, np.zeros(3), np.zeros(3))
    by_time = {round(s.time, 3): s for s in run_to(sim, 0.2)}
    assert not np.any(by_time[0.04].push_force)
    np.testing.assert_allclose(by_time[0.05].push_force, f)
    np.testing.assert_allclose(by_time[0.14].push_moment, m)
    assert not np.any(by_time[0.15].push_force) and not np.any(by_time[0.15].push_moment)


def test_zero_stamp_means_now_and_holds(sagittal: ContactRobot) -> None:
    """A zero stamp applies at the current time and holds until the next request."""
    sim = engine(sagittal)
    run_to(sim, 0.1)
    f, m = wrench(25.0, HEAD)
    for _ in range(2):  # the second at the same time too
        assert sim.request(0.0, f, m) == RequestOutcome(True)
    np.testing.assert_allclose(sim.sample().push_force, f)
    np.testing.assert_allclose(run_to(sim, 0.5)[-1].push_force, f)


def test_requests_are_applied_in_stamp_order(sagittal: ContactRobot) -> None:
    """
    Future requests arriving out of order are sorted.

    A second one at a queued stamp replaces it.
    """
    sim = engine(sagittal)
    sim.request(0.04, *wrench(30.0, HEAD))
    sim.request(0.02, *wrench(10.0, HEAD))
    sim.request(0.03, *wrench(20.0, HEAD))
    sim.request(0.03, *wrench(21.0, HEAD))
    forces = {round(s.time, 3): round(s.push_force[0], 9) for s in run_to(sim, 0.05)}
    assert [forces[t] for t in (0.01, 0.02, 0.03, 0.04)] == [0.0, 10.0, 21.0, 30.0]


def test_stale_requests_are_rejected_late_ones_applied_now(sagittal: ContactRobot) -> None:
    """
    A stamp before the last applied push is rejected.

    One in the past but after it is applied at once and reported late.
    """
    sim = engine(sagittal)
    sim.request(0.05, *wrench(30.0, HEAD))
    run_to(sim, 0.1)
    before = sim.sample().push_force
    stale = sim.request(0.04, *wrench(10.0, HEAD))
    assert not stale.accepted and 'earlier than the last applied' in stale.problem
    np.testing.assert_array_equal(sim.sample().push_force, before)
    late = sim.request(0.07, *wrench(15.0, HEAD))
    assert late.accepted and 'late' in late.problem
    assert sim.sample().push_force[0] == pytest.approx(15.0)
    assert not sim.request(0.06, *wrench(15.0,
                                         HEAD)).accepted  # now before the last applied (0.07)


@pytest.mark.parametrize(('force', 'moment', 'message'), [
    (*wrench(10.0, 3.0), 'outside the body'),
    (*wrench(10.0, -0.2), 'outside the body'),
    ([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0], 'not finite'),
    ([10.0, 0.0, 0.0], [0.0, math.inf, 0.0], 'not finite'),
    ([10.0, 0.0, 5.0], [0.0, 10.0, 0.0], 'not a horizontal force'),
    ([10.0, 0.0, 0.0], [0.0, 10.0, 3.0], 'not a horizontal force'),
    ([0.0, 0.0, 0.0], [0.0, 5.0, 0.0], 'not a horizontal force'),
    ([1.0, 2.0], [0.0, 0.0, 0.0], '3 components'),
])
def test_bad_wrenches_are_rejected_with_a_reason(
    sagittal: ContactRobot, force: list, moment: list, message: str,
) -> None:
    """A wrench that is no horizontal push on the body is rejected, the current push kept."""
    sim = engine(sagittal)
    f, m = wrench(12.0, HEAD)
    sim.request(0.0, f, m)
    outcome = sim.request(0.0, force, moment)
    assert not outcome.accepted and message in outcome.problem
    np.testing.assert_allclose(sim.step_period().push_force, f)


def test_pushes_in_the_lateral_plane_apply_at_every_height() -> None:
    """
    The lateral model takes sideways pushes (±π/2) at its legs and torso.

    A forward push at the left leg, whose line of action misses the body (the leg is 0.0889 m to
    the side), is refused.
    """
    lateral = robot('lateral')
    sim = engine(lateral)
    for height in (0.3, 0.5, 1.0, lateral.head_height()):
        for direction in (math.pi / 2, -math.pi / 2):
            f, m = wrench(20.0, height, direction)
            assert sim.request(0.0, f, m).accepted, (height, direction)
            np.testing.assert_allclose(sim.step_period().push_force, f)
    outcome = sim.request(0.0, *wrench(20.0, 0.5, 0.0))
    assert not outcome.accepted and 'misses the body by 0.0889 m' in outcome.problem
    assert sim.request(0.0, *wrench(20.0, 1.0, 0.0)).accepted  # the torso is on the centre line


# ---- falls and reset

def test_fall_freezes_the_robot_where_it_fell(sagittal: ContactRobot) -> None:
    """
    Leaving a joint limit sets the fall reason.

    Positions then stay, velocities read zero, while time and the push schedule go on.
    """
    sim = engine(sagittal)
    sim.command(np.array([0.0, -157.0]))  # full hip torque bends the trunk forward past -2.18 rad
    while sim.fall is None and sim.time < 2.0:
        sim.step_period()
    assert sim.fall is not None and "joint 'hip'" in sim.fall and 'left its limits' in sim.fall
    fallen = sim.sample()
    assert fallen.position[1] < sagittal.position_lower[1]
    sim.request(sim.time + 0.02, *wrench(10.0, HEAD))
    later = run_to(sim, sim.time + 0.05)
    np.testing.assert_array_equal(later[-1].position, fallen.position)
    np.testing.assert_array_equal(later[-1].velocity, [0.0, 0.0])
    assert later[-1].time == pytest.approx(fallen.time + 0.05)
    assert later[-1].push_force[0] == pytest.approx(10.0)
    assert later[-1].fall == fallen.fall


def test_non_finite_state_is_a_fall_keeping_the_last_finite_state(
    sagittal: ContactRobot, monkeypatch: pytest.MonkeyPatch,
) -> None:
    """
    If the integration ever produced NaN.

    The engine reports it and keeps the last finite state.
    """
    sim = engine(sagittal, initial_positions=(0.1, -0.1))
    sim.step_period()
    good = sim.sample()

    def blow_up(self: ContactDynamics, state: ContactState, *args: object) -> StepResult:
        nan = np.full(sagittal.nv, math.nan)
        return StepResult(ContactState(nan, nan, state.phase, state.anchors), nan,
                          {'foot': GroundReaction(nan[:3], nan[:3])}, ())

    monkeypatch.setattr(ContactDynamics, 'step', blow_up)
    sample = sim.step_period()
    assert 'non-finite state' in sample.fall
    np.testing.assert_array_equal(sample.position, good.position)
    np.testing.assert_array_equal(sample.velocity, [0.0, 0.0])
    assert np.all(np.isfinite(sample.reactions['foot'].force))


def test_reset_returns_to_rest(sagittal: ContactRobot) -> None:
    """
    reset(): rest posture, zero velocity and torque, pushes (also queued) and fall cleared.

    Time goes on, earlier stamps are stale; upright rest with zero torque stays exactly still.
    """
    sim = engine(sagittal)
    sim.request(0.0, *wrench(50.0, HEAD))
    sim.request(0.5, *wrench(5.0, HEAD))
    sim.command(np.array([0.0, -157.0]))
    while sim.fall is None:
        sim.step_period()
    stopped = sim.time
    sim.reset()
    rest = sim.sample()
    assert rest.fall is None and sim.fall is None
    assert rest.time == pytest.approx(stopped)
    for values in (rest.position, rest.velocity, rest.effort, rest.push_force, rest.push_moment):
        np.testing.assert_array_equal(values, 0.0)
    assert rest.reactions['foot'].normal == pytest.approx(sagittal.weight)
    assert not sim.request(stopped - 0.01, *wrench(5.0, HEAD)).accepted
    for sample in run_to(sim, 0.6):
        np.testing.assert_array_equal(sample.position, 0.0)  # the queued 0.5 s push is gone
        np.testing.assert_array_equal(sample.push_force, 0.0)


def test_reset_goes_to_the_configured_initial_posture(sagittal: ContactRobot) -> None:
    """With initial_positions (in `joints` order) the rest posture is that posture."""
    sim = engine(sagittal, joints=('hip', 'ankle'), initial_positions=(-0.2, 0.1))
    np.testing.assert_array_equal(sim.sample().position, [0.1, -0.2])
    run_to(sim, 0.1)
    sim.reset()
    np.testing.assert_array_equal(sim.sample().position, [0.1, -0.2])


# ---- loop statistics

def test_loop_statistics_window() -> None:
    """
    Percentiles and maximum over the last `window` latencies.

    real-time factor over the window.
    """
    stats = LoopStatistics(window=100)
    assert math.isnan(stats.summary()['latency_p50_ms']) and math.isnan(
        stats.summary()['real_time_factor'])
    for ms in [500.0] * 50 + list(range(1, 101)):
        stats.latency(ms / 1e3)
    for k in range(200):
        stats.period(sim_time=0.01 * k, wall_time=0.02 * min(k, 99) + 0.005 * max(k - 99, 0))
    stats.missed()
    summary = stats.summary()
    assert summary['latency_p50_ms'] == pytest.approx(50.5)
    assert summary['latency_p99_ms'] == pytest.approx(99.01)
    assert summary['latency_max_ms'] == pytest.approx(100.0)
    assert summary['real_time_factor'] == pytest.approx(2.0)
    assert (summary['periods'], summary['late_periods'], summary['latency_samples']) == (200, 1,
                                                                                         100)
