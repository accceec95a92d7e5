"""
Reference limits of the lateral model (core.optimization.reference_limit) and the shipped figures.

The trajectory NLPs here are coarse (50 ms nodes over 1.5 s) so that each solve takes seconds;
the shipped figures use the settings recorded in config/reference_limits_lateral.json.
"""
import json
import math
from pathlib import Path

from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.errors import ConfigError, EquilibriumError
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.model.push import direction_vector, PushKind
from balance_ros.core.optimization import reference_limit as rl
from balance_ros.core.optimization.statics import Statics
from balance_ros.tools import reference_limits as tool
import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
MODEL = REPO / 'config' / 'models' / 'lateral.yaml'
SHIPPED = REPO / 'config' / 'reference_limits_lateral.json'
LEFT, RIGHT = -math.pi / 2, math.pi / 2
FAST = rl.ReferenceSettings(step=0.05, horizon=1.5)


@pytest.fixture(scope='module')
def robot():
    return load_robot(MODEL)


@pytest.fixture(scope='module')
def limits(robot):
    return rl.ReferenceLimits(robot, FAST)


@pytest.fixture(scope='module')
def recovered(limits):
    """
    Return a 3 N·s head impulse to the left.

    Which the upright LQR recovers from with both feet down.
    """
    return limits.problem(PushKind.IMPULSE).solve(3.0, LEFT, 'physical')


def test_welded_residuals_are_zero_on_the_factory_accelerations(robot, limits):
    welded = limits.problem(PushKind.IMPULSE).welded
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = robot.full_configuration(
            rng.uniform(0.5 * robot.position_lower, 0.5 * robot.position_upper))
        q[robot.base_index] += rng.uniform(-0.01, 0.01, robot.base_index.size)
        v, u, force = rng.normal(size=robot.nv), rng.uniform(
            -1, 1, robot.nu) * robot.effort_limit, rng.normal(size=3) * 100
        a, lam = welded.accelerations(q, v, u, force)
        residual = np.array(welded.residual(q, v, a, lam, u,
                                            force)).ravel() / welded.residual_scale
        assert np.max(np.abs(residual)) < 1e-9


def test_a_push_the_upright_lqr_recovers_from_is_feasible(robot, recovered):
    assert recovered.feasible, recovered.status
    assert recovered.violation <= rl.FEASIBILITY_TOLERANCE
    assert np.all(recovered.margins
                  <= 1e-6 * robot.weight)  # both feet down, no slip, CoP on the soles
    joints = recovered.q[robot.q_index]
    assert np.all(joints >= robot.position_lower[:, None] -
                  1e-9) and np.all(joints <= robot.position_upper[:, None] + 1e-9)
    assert np.all(np.abs(recovered.u) <= robot.effort_limit[:, None] * (1 + 1e-9))
    assert np.max(np.abs(recovered.v[:, -1])) < 1e-9
    assert np.max(np.abs(joints[:, -1])) < 1e-9  # back upright


def test_the_trajectory_satisfies_pinocchio_dynamics_at_the_nodes(robot, limits, recovered):
    """
    Accelerations and foot wrenches at every evaluation point.

    Against Pinocchio's constrained dynamics.
    """
    problem = limits.problem(PushKind.IMPULSE)
    dynamics = ContactDynamics(robot)
    standing = dynamics.standing_state()
    accelerations, forces = problem.accelerations(recovered), problem.forces(recovered)
    worst_a = worst_w = 0.0
    for e, node in enumerate(recovered.eval_nodes):
        q, v, u = recovered.q[:, node], recovered.v[:, node], recovered.u[:, node]
        tau = dynamics.generalized_force(q, v, u, forces[:, e], problem.point)
        state = type(standing)(q, v, standing.phase, standing.anchors)
        a, solved, wrenches = dynamics.solve(state, tau)
        assert solved.phase == robot.all_contacts  # no foot would lift
        worst_a = max(worst_a, float(np.max(np.abs(a - accelerations[:, e]))))
        for c, contact in enumerate(robot.contacts):
            worst_w = max(
                worst_w,
                float(np.max(np.abs(wrenches[contact.name] - recovered.wrenches[c, :, e]))))
    assert worst_a < 1e-4 and worst_w < 1e-3
    assert np.max(np.abs(problem.equality_residuals(recovered))) <= rl.FEASIBILITY_TOLERANCE


def test_a_constant_push_ends_in_the_papers_zero_torque_lean(robot, limits):
    solve = limits.problem(PushKind.CONSTANT).solve(20.0, LEFT, 'physical')
    assert solve.feasible, solve.status
    statics = Statics(robot)
    assert np.allclose(solve.u[:, -1], statics.upright.efforts, atol=1e-9)
    lean = statics.lean(direction_vector(LEFT) * 20.0, robot.push_point(robot.head_height()))
    assert np.allclose(solve.q[:, -1], lean.state.q, atol=1e-4)


def test_a_push_far_above_the_bolted_bound_is_infeasible(limits):
    solve = limits.problem(PushKind.IMPULSE).solve(300.0, LEFT, 'paper_bound')
    assert not solve.feasible


def test_the_zero_torque_static_bound_is_where_the_lean_leaves_the_limits(robot, limits):
    """
    The static bound (zero joint torques) against Statics.lean.

    An independent least-squares continuation: the lean exists just below the bound and leaves the
    joint limits just above.
    """
    left, right = limits.static('constant_left',
                                'physical'), limits.static('constant_right', 'physical')
    assert left.feasible and right.feasible
    assert abs(left.size - right.size) < rl.RESOLUTION[PushKind.CONSTANT]
    assert np.all(rl.foot_margins(robot, left.wrenches[:, :, None]) <= 1e-6 * robot.weight)
    assert np.allclose(left.u, Statics(robot).upright.efforts)
    point = robot.push_point(robot.head_height())
    below = Statics(robot).lean(direction_vector(LEFT) * (left.size - 0.5), point)
    assert np.allclose(below.state.q, left.q, atol=0.05)
    with pytest.raises(EquilibriumError, match='limits'):
        Statics(robot).lean(direction_vector(LEFT) * (left.size + 0.5), point)


def test_with_any_efforts_the_robot_folds_to_the_friction_bound(robot, limits):
    """
    Without the zero-torque end the static push is bounded by friction alone.

    |Σ f_t| = F ≤ μ Σ f_z = μ W, reached by folding the head down near the ground: why it is not
    the reference.
    """
    folded = limits.static('constant_left', 'physical', zero_torque=False)
    mu = min(c.spec.friction for c in robot.contacts)
    assert folded.feasible and folded.size == pytest.approx(mu * robot.weight, rel=1e-4)
    assert rl.head_height(robot, folded.q,
                          robot.push_point(robot.head_height())) < 0.5 * robot.head_height()


def test_settings_that_do_not_divide_the_impulse_are_rejected(robot):
    with pytest.raises(ConfigError):
        rl.ReferenceSettings(step=0.03, horizon=3.0).validate()


def test_the_tool_reports_bad_input_in_one_line(tmp_path, capsys):
    assert tool.main([str(tmp_path / 'missing.yaml')]) == 2
    assert tool.main([str(MODEL), '--step', '0.03', '--output', str(tmp_path / 'x.json')]) == 2
    assert tool.main([str(MODEL), '--cases', 'impulse_up', '--output',
                      str(tmp_path / 'x.json')]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(
        line.startswith('balance-reference-limits: ') for line in errors)


# --- the shipped figures -----------------------------------------------------------------------
@pytest.fixture(scope='module')
def shipped(robot):
    return rl.load_reference_limits(SHIPPED, robot)


def test_shipped_figures_match_the_shipped_model(robot, shipped):
    model = shipped['model']
    assert model['sha256'] == robot.spec_checksum and model['urdf_sha256'] == robot.checksum
    assert (REPO / model['file']).resolve() == MODEL.resolve()
    assert shipped['command'].startswith('balance-reference-limits config/models/lateral.yaml')
    assert set(shipped['limits']) == set(rl.CASES)
    for key in ('step', 'horizon', 'resolution', 'feasibility_tolerance'):
        assert key in shipped['method']
    assert shipped['seconds'] > 0


def test_shipped_figures_are_consistent(shipped):
    limits, static = shipped['limits'], shipped['static_bound']
    for case, entry in limits.items():
        kind = PushKind(entry['kind'])
        resolution = rl.RESOLUTION[kind]
        assert 0 < entry['physical'] <= entry[
            'paper_bound']  # the foot conditions only remove trajectories
        assert entry['infeasible_above']['physical'] == pytest.approx(entry['physical'] +
                                                                      resolution)
        if kind is PushKind.CONSTANT:  # the trajectories end in a zero-torque equilibrium
            assert entry['physical'] <= static[case]['physical'] + resolution
            assert entry['paper_bound'] <= static[case]['paper_bound'] + resolution
            assert shipped['static_any_posture'][case]['physical'] > static[case]['physical']
    for kind in PushKind:  # the model is mirror-symmetric
        left, right = limits[f'{kind.value}_left'], limits[f'{kind.value}_right']
        for criterion in rl.CRITERIA:
            assert abs(left[criterion] - right[criterion]) <= rl.RESOLUTION[kind] + 1e-9
    assert shipped['symmetry']['within_resolution']
    refinement = shipped['refinement']
    assert refinement['step'] < shipped['method']['step']
    for case, entry in refinement['cases'].items():
        for criterion in rl.CRITERIA:
            assert abs(entry[criterion] - limits[case][criterion]) == pytest.approx(
                abs(entry['change'][criterion]), abs=1e-9)


def test_the_recovered_push_lies_below_the_shipped_physical_limit(shipped):
    assert shipped['limits']['impulse_left']['physical'] > 3.0


def test_stale_figures_are_refused(tmp_path, robot):
    document = json.loads(SHIPPED.read_text())
    document['model']['urdf_sha256'] = '0' * 64
    stale = tmp_path / 'stale.json'
    stale.write_text(json.dumps(document))
    with pytest.raises(ConfigError, match='regenerate'):
        rl.load_reference_limits(stale, robot)
    assert rl.percent_of_reference(
        rl.load_reference_limits(SHIPPED), 'impulse_left', 'physical',
        document['limits']['impulse_left']['physical']) == pytest.approx(100.0)
