"""
The shipped gain tables of every model (generic path), and what the lateral tables must do.

Be mirror images left to right, and beat the upright LQR where it fails.
"""
from __future__ import annotations

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.control.gain_table import load_table
from balance_ros.core.model.mirror import mirror_matrix, mirror_sources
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


MIRRORED = [(c.name, k) for c in CASES if c.has_tables and robot(c.name).spec.mirror
            for k in PushKind]


@pytest.mark.parametrize('name, kind', MIRRORED, ids=[f'{n}-{k.value}' for n, k in MIRRORED])
def test_rows_are_mirror_images(name: str, kind: PushKind) -> None:
    """A push with a leftward component gets the mirror image of the gains of its twin."""
    r = robot(name)
    table = load_table(REPO / 'gain_tables' / f'{name}_{kind.value}.json', r)
    p = mirror_matrix(r)
    px = scipy.linalg.block_diag(p, p)
    pairs = mirror_sources(r, r.head_height(), table.directions)
    assert pairs, 'no mirrored directions'
    index = {float(d): i for i, d in enumerate(table.directions)}
    for left, right in pairs.items():
        i, j = index[left], index[right]
        np.testing.assert_allclose(table.gains[:, :, i], p @ table.gains[:, :, j] @ px.T,
                                   atol=1e-12)
        np.testing.assert_allclose(table.desired[:, :, i], table.desired[:, :, j] @ px.T,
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


TABLED = [(c.name, k) for c in CASES if c.has_tables for k in PushKind]


@pytest.mark.parametrize('name, kind', TABLED, ids=[f'{n}-{k.value}' for n, k in TABLED])
def test_tables_come_from_the_shipped_config(name: str, kind: PushKind) -> None:
    """
    The shipped contact tables were built.

    From the shipped config and model file (regenerate with balance-optimize
    config/optimize_<model>.yaml after changing either).
    """
    from balance_ros.core.model.robot import file_checksum
    from balance_ros.core.optimization.config import load_optimize_config
    config = REPO / 'config' / f'optimize_{name}.yaml'
    table = load_table(REPO / 'gain_tables' / f'{name}_{kind.value}.json', robot(name))
    assert table.provenance['config_sha256'] == file_checksum(config)
    if load_optimize_config(config).model_file is not None:
        assert table.model_spec is not None
        assert table.model_spec.sha256 == robot(name).spec_checksum
