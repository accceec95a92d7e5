"""
The optimiser's compiled contact rollouts against the Pinocchio contact dynamics.

Their exact gradients, the mirror symmetry of the lateral model and the lateral optimisation
config.
"""
from __future__ import annotations

from dataclasses import replace

from balance_ros.core.control.contact_loop import run_contact_loop
from balance_ros.core.errors import ConfigError
from balance_ros.core.model.mirror import mirror_gains, mirror_matrix
from balance_ros.core.model.push import direction_vector, force_profile, Push, PushKind
from balance_ros.core.optimization.constrained_lqr import lqr_gains, motion_basis
from balance_ros.core.optimization.contact_rollout import (
    ContactProblems, ContactRolloutFactory, ContactRolloutSettings,
)
from balance_ros.core.optimization.statics import Statics
from factory import CASES, ModelCase, REPO, robot
import numpy as np
import pytest


@pytest.fixture(params=CASES, ids=[c.name for c in CASES])
def case(request: pytest.FixtureRequest) -> ModelCase:
    return request.param


def test_transcription_matches_pinocchio(case: ModelCase) -> None:
    """
    Accelerations and foot wrenches of the CasADi transcription equal ContactDynamics'.

    On states the feet allow (leans under pushes, velocities the welds permit, random efforts).
    """
    r = robot(case.name)
    statics = Statics(r)
    dynamics = statics.dynamics
    factory = ContactRolloutFactory(r, ContactRolloutSettings())
    point = r.push_point(1.0)
    function = factory.acceleration_function(point.joint_id)
    rng = np.random.default_rng(4)
    for size in (0.0, 12.0, 25.0):
        state = statics.lean(size * direction_vector(case.push_direction),
                             r.push_point(r.head_height())).state
        basis = motion_basis(dynamics, state)
        state = replace(state, v=basis @ rng.normal(scale=0.02, size=basis.shape[1]))
        efforts = statics.upright.efforts + rng.normal(scale=1.0, size=r.nu)
        force = 20.0 * direction_vector(case.push_direction)
        tau = dynamics.generalized_force(state.q, state.v, efforts, force, point)
        expected, solved, wrenches = dynamics.solve(state, tau)
        assert solved.phase == r.all_contacts
        acceleration, transcribed = (
            np.array(v) for v in function(state.q, state.v, efforts, force, point.local_point))
        np.testing.assert_allclose(acceleration.ravel(), expected, atol=1e-9)
        for i, contact in enumerate(r.contacts):
            np.testing.assert_allclose(transcribed[:, i], wrenches[contact.name], atol=1e-7)


@pytest.fixture(scope='module')
def short_lateral() -> ContactProblems:
    """Return the lateral model's optimiser rollouts over 0.4 s (compiled once for the module)."""
    return ContactProblems(robot('lateral'),
                           ContactRolloutSettings(horizon=0.4, foot_penalty=1e3, foot_margin=0.9))


def test_compiled_rollout_is_the_simulation_while_feet_stay_down(
        short_lateral: ContactProblems) -> None:
    """The compiled rollout gives the states and cost of run_contact_loop when no foot lifts."""
    r, statics = short_lateral.model, short_lateral.statics
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    push = Push(PushKind.IMPULSE, 3.0, r.head_height(), np.pi / 2)
    profile = force_profile([push], r.spec.control_period, short_lateral.periods)
    point = r.push_point(push.height)
    start = short_lateral.starts(push, np.zeros(r.nx), 1, None)[:, 0]
    states, _, _, costs = (np.array(v) for v in short_lateral.factory.simulator(point.joint_id)(
        gains, np.zeros(r.nx), statics.upright.efforts, start, profile, point.local_point))
    run = run_contact_loop(statics.dynamics, gains, np.zeros(r.nx), statics.upright.efforts,
                           profile, point, statics.upright.state,
                           short_lateral.settings.cop_margin)
    assert run.events == ()
    joint_states = np.vstack([states[r.q_index], states[r.nv + r.v_index]])
    np.testing.assert_allclose(joint_states, run.states, atol=1e-9)
    assert costs.sum() == pytest.approx(run.cost, rel=1e-9)


def test_objective_gradient_is_exact(short_lateral: ContactProblems) -> None:
    """dJ/dK of the compiled objective equals central differences of J."""
    r, statics = short_lateral.model, short_lateral.statics
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    push = Push(PushKind.IMPULSE, 3.0, r.head_height(), np.pi / 2)
    point = r.push_point(push.height)
    args = (np.zeros(r.nx), statics.upright.efforts,
            short_lateral.starts(push, np.zeros(r.nx), 1, None),
            force_profile([push], r.spec.control_period, short_lateral.periods), point.local_point)
    objective = short_lateral.objective(point.joint_id, 1)
    value, gradient = (np.array(v) for v in objective(gains, *args)[:2])
    rng = np.random.default_rng(5)
    for _ in range(3):
        i, j = rng.integers(r.nu), rng.integers(r.nx)
        step = 1e-4 * max(1.0, abs(gains[i, j]))
        plus, minus = gains.copy(), gains.copy()
        plus[i, j] += step
        minus[i, j] -= step
        numeric = (float(objective(plus, *args)[0]) - float(objective(minus, *args)[0])) / (2 *
                                                                                            step)
        assert gradient[i, j] == pytest.approx(numeric, rel=1e-4, abs=1e-9)
    assert value.item() > 0


def test_mirrored_gains_answer_the_mirrored_push() -> None:
    """The lateral model is its own mirror image: mirrored gains give the mirrored run, exactly."""
    r = robot('lateral')
    statics = Statics(r)
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    gains = gains * (1 + 0.2 * np.random.default_rng(6).normal(size=gains.shape))  # not symmetric
    mirrored, desired, effort = mirror_gains(r, gains, np.zeros(r.nx), statics.upright.efforts)
    assert np.max(np.abs(mirrored - gains)) > 1.0
    runs = []
    for k, x_d, u_d, direction in ((gains, np.zeros(r.nx), statics.upright.efforts, np.pi / 2),
                                   (mirrored, desired, effort, -np.pi / 2)):
        profile = force_profile([Push(PushKind.IMPULSE, 4.0, r.head_height(), direction)],
                                r.spec.control_period, 800)
        runs.append(
            run_contact_loop(statics.dynamics, k, x_d, u_d, profile, r.push_point(r.head_height()),
                             statics.upright.state, 0.95))
    flip = np.kron(np.eye(2), mirror_matrix(r))
    np.testing.assert_allclose(flip @ runs[0].states, runs[1].states, atol=1e-9)
    assert runs[0].cost == pytest.approx(runs[1].cost, rel=1e-9)


def test_a_model_without_a_mirror_says_so() -> None:
    with pytest.raises(ConfigError, match='no mirror section'):
        mirror_matrix(robot('sagittal'))


def test_lateral_optimisation_config_loads() -> None:
    from balance_ros.core.optimization.config import load_optimize_config
    config = load_optimize_config(REPO / 'config' / 'optimize_lateral.yaml')
    assert isinstance(config.problems(), ContactProblems)
    assert config.model_file == REPO / 'config' / 'models' / 'lateral.yaml'
    heights = config.table(PushKind.IMPULSE).heights
    assert heights[-1] == pytest.approx(robot('lateral').head_height())
