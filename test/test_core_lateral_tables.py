"""
The shipped gain tables of every model (generic path), and what the lateral tables must do.

Be mirror images left to right, and beat the upright LQR where it fails.
"""
from __future__ import annotations

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.control.gain_table import load_table
from balance_ros.core.model.mirror import mirror_matrix
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.optimization.constrained_lqr import lqr_gains
from balance_ros.core.optimization.statics import Statics
from factory import CASES, REPO, robot
import numpy as np
import pytest
import scipy.linalg


@pytest.fixture(params=[(c, k) for c in CASES if c.has_tables for k in PushKind],
                ids=[f'{c.name}-{k.value}' for c in CASES if c.has_tables for k in PushKind])
def shipped(request: pytest.FixtureRequest):
    case, kind = request.param
    return case, kind, load_table(REPO / 'gain_tables' / f'{case.name}_{kind.value}.json',
                                  robot(case.name))


def test_shipped_tables_fit_their_model(shipped) -> None:
    """
    Each table is made for its model (URDF and joint order checked on load).

    K is nu × nx in the model's effort and state order, and a lookup inside the grid recovers by
    the paper's criterion.
    """
    case, kind, table = shipped
    r = robot(case.name)
    assert table.efforts == r.joint_names and table.states == r.state_names
    assert table.gains.shape[-2:] == (r.nu, r.nx)
    found = table.lookup(float(table.sizes[1]), r.head_height(), case.push_direction)
    assert found.gains.shape == (r.nu, r.nx) and found.u_desired.shape == (r.nu,)
    assert found.recovered_paper and not found.clamped


def _lateral(kind: PushKind):
    return load_table(REPO / 'gain_tables' / f'lateral_{kind.value}.json', robot('lateral'))


@pytest.mark.parametrize('kind', list(PushKind))
def test_lateral_rows_are_mirror_images(kind: PushKind) -> None:
    """A push to the left gets the mirror image of the gains for the same push to the right."""
    r = robot('lateral')
    table = _lateral(kind)
    p = mirror_matrix(r)
    px = scipy.linalg.block_diag(p, p)
    left, right = (int(np.argmin(np.abs(table.directions - d))) for d in (-np.pi / 2, np.pi / 2))
    np.testing.assert_allclose(table.gains[:, :, left], p @ table.gains[:, :, right] @ px.T,
                               atol=1e-12)
    np.testing.assert_allclose(table.desired[:, :, left], table.desired[:, :, right] @ px.T,
                               atol=1e-12)


def test_lateral_scheduled_beats_the_upright_lqr_where_it_fails() -> None:
    """
    Under a 6 N·s head impulse.

    To the left the upright LQR tips the right foot (its centre of pressure leaves the sole: the
    physical criterion fails); the scheduled gains keep both feet flat and recover.
    """
    r = robot('lateral')
    statics = Statics(r)
    push = Push(PushKind.IMPULSE, 6.0, r.head_height(), -np.pi / 2)
    profile = force_profile([push], r.spec.control_period, 4000)
    point = r.push_point(push.height)
    upright = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    found = _lateral(PushKind.IMPULSE).lookup(push.size, push.height, push.direction)
    verdicts = {}
    controllers = {'lqr': (upright, np.zeros(r.nx), statics.upright.efforts),
                   'scheduled': (found.gains, found.desired, found.u_desired)}
    for name, (k, x_d, u_d) in controllers.items():
        run = run_contact_loop(statics.dynamics, k, x_d, u_d, profile, point,
                               statics.upright.state, 0.95)
        verdicts[name] = judge_contact_run(r, run)
    assert not verdicts['lqr'].physical
    assert verdicts['scheduled'].physical, verdicts['scheduled'].reason


@pytest.mark.parametrize('kind', list(PushKind))
def test_lateral_recovering_entries_are_stable(kind: PushKind) -> None:
    """
    Every entry the table says recovers makes the loop linearised at its equilibrium stable.

    A finite rollout cannot see a slow divergence, so the optimiser checks it and this holds it.
    """
    from balance_ros.core.optimization.config import load_optimize_config
    problems = load_optimize_config(REPO / 'config' / 'optimize_lateral.yaml').problems()
    table = _lateral(kind)
    checked = 0
    for entry in table.entries:
        if entry.recovered_paper and entry.direction > 0:
            radius = problems.closed_loop_radius(
                Push(kind, entry.size, entry.height, entry.direction), entry.gains)
            assert radius < 1.0, (entry.size, entry.height, radius)
            checked += 1
    assert checked >= 10


@pytest.mark.parametrize('kind', list(PushKind))
def test_lateral_tables_come_from_the_shipped_config(kind: PushKind) -> None:
    """
    The shipped lateral tables were built.

    From the shipped config and model file (regenerate with balance-optimize
    config/optimize_lateral.yaml after changing either).
    """
    from balance_ros.core.model.robot import file_checksum
    table = _lateral(kind)
    assert table.provenance['config_sha256'] == file_checksum(REPO / 'config' /
                                                              'optimize_lateral.yaml')
    assert table.model_spec is not None
    assert table.model_spec.sha256 == robot('lateral').spec_checksum


@pytest.mark.parametrize('kind', list(PushKind))
def test_lateral_size_blends_are_as_the_table_marks_them(kind: PushKind) -> None:
    """
    Between two neighbouring sizes that both recover.

    The lookup halfway counts as recovering exactly where the table marks the blend verified; there
    the halfway push recovers in the simulation where feet lift and land (by the paper's criterion,
    and the physical one where both entries meet it). Checked on every row of the optimised
    direction.
    """
    from balance_ros.core.optimization.contact_benchmark import load_contact_bench, recovers
    bench = load_contact_bench(REPO / 'config' / 'optimize_lateral.yaml')
    table, scheduled = bench.tables[kind], bench.controllers['scheduled']
    k = int(np.argmax(table.directions))
    pairs = marked = 0
    for j in range(table.heights.size):
        for i in range(table.sizes.size - 1):
            a, b = table.entry(i, j, k), table.entry(i + 1, j, k)
            if not (a.recovered_paper and b.recovered_paper):
                continue
            pairs += 1
            push = Push(kind, 0.5 * (a.size + b.size), a.height, a.direction)
            found = table.lookup(push.size, push.height, push.direction)
            assert found.recovered_paper == a.blend_larger_recovers, (push, a.note)
            if not a.blend_larger_recovers:
                marked += 1
                continue
            assert recovers(bench, scheduled, push, 'paper'), push
            if a.recovered_physical and b.recovered_physical:
                assert recovers(bench, scheduled, push, 'physical'), push
    assert pairs >= 10 and marked <= 0.25 * pairs, f'{marked} of {pairs} size blends unverified'
