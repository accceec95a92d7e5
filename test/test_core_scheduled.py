"""
The shipped sagittal gain tables, used as a gain-scheduled controller (paper section III).

Every rollout starts upright at rest; impulses are 0.1 s pushes from t = 0, constant pushes act
from t = 0 on.  Rollouts use the shipped config's settings with the horizon extended to 6 s, so
the settle check of evaluation.judge looks at 5-6 s, beyond the optimisation horizon (4 s).
"""
import dataclasses
from dataclasses import replace
import json
from pathlib import Path

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.optimization.evaluation import judge, Verdict
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.optimization.optimize import gain_bounds
from balance_ros.core.optimization.rollout import RolloutFactory
import numpy as np
import pytest

FORWARD, BACKWARD = 0.0, np.pi
KINDS = (PushKind.IMPULSE, PushKind.CONSTANT)


@pytest.fixture(scope='module')
def factory(sagittal_model: RobotModel, optimize_config_path: Path) -> RolloutFactory:
    """Rollouts with the config's settings over 6 s."""
    settings = load_optimize_config(optimize_config_path).rollout
    return RolloutFactory(sagittal_model, replace(settings, horizon=6.0))


@pytest.fixture(scope='module')
def tables(repo_root: Path, sagittal_model: RobotModel) -> dict[PushKind, GainTable]:
    """Return the shipped tables, checked against the model on load."""
    return {
        kind: load_table(repo_root / 'gain_tables' / f'sagittal_{kind.value}.json', sagittal_model)
        for kind in KINDS
    }


def _rollout(model: RobotModel, factory: RolloutFactory, push: Push, gains: np.ndarray,
             desired: np.ndarray) -> Verdict:
    """Judge τ = clip(−K(x − x_d)) under a push, from upright rest."""
    st = factory.settings
    profile = force_profile([push], st.control_period, st.periods)
    trajectory = factory.simulate(gains, desired, np.zeros(model.nx), profile,
                                  model.push_point(push.height))
    return judge(model, trajectory)


def _scheduled(model: RobotModel, factory: RolloutFactory, table: GainTable,
               push: Push) -> Verdict:
    """Return the table controller: gains and desired state looked up for the true push."""
    found = table.lookup(push.size, push.height, push.direction)
    assert 'size' not in found.clamped and 'height' not in found.clamped
    return _rollout(model, factory, push, found.gains, found.desired)


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_tables_match_the_model(tables: dict[PushKind, GainTable], sagittal_model: RobotModel,
                                kind: PushKind) -> None:
    """
    (a) Each table loads against the URDF and describes the sagittal model's joints.

    And states.
    """
    table = tables[kind]
    table.check_model(sagittal_model)
    assert table.kind is kind
    assert table.joints == sagittal_model.joint_names
    assert table.states == sagittal_model.state_names
    assert np.isclose(table.heights, sagittal_model.head_height()).any()
    np.testing.assert_allclose(table.directions, [FORWARD, BACKWARD])
    assert len(table.entries) == table.sizes.size * table.heights.size * table.directions.size


RECOVERY_CASES = [(PushKind.IMPULSE, 11.0), (PushKind.CONSTANT, 40.0)]


@pytest.mark.parametrize(('kind', 'size'), RECOVERY_CASES, ids=['impulse-11Ns', 'constant-40N'])
def test_scheduled_controller_recovers(tables: dict[PushKind, GainTable],
                                       sagittal_model: RobotModel, factory: RolloutFactory,
                                       kind: PushKind, size: float) -> None:
    """
    (b) The table controller recovers an 11 N·s impulse and a 40 N constant push.

    Forward at the head.
    """
    push = Push(kind, size, sagittal_model.head_height(), FORWARD)
    verdict = _scheduled(sagittal_model, factory, tables[kind], push)
    assert verdict.recovered, (f'scheduled controller fails {size:g} {kind.value} at the head: '
                               f'{verdict.reason}')


@pytest.mark.parametrize(('kind', 'size'), RECOVERY_CASES, ids=['impulse-11Ns', 'constant-40N'])
def test_upright_lqr_does_not_recover(sagittal_model: RobotModel, factory: RolloutFactory,
                                      kind: PushKind, size: float) -> None:
    """
    (b) The fixed upright LQR falls.

    Under the same pushes (x_d: upright, or the push's equilibrium).
    """
    head = sagittal_model.push_point(sagittal_model.head_height())
    gains = lqr_gains(factory, np.zeros(sagittal_model.nx), np.zeros(3), head)
    push = Push(kind, size, head.height, FORWARD)
    desired = np.zeros(sagittal_model.nx)
    if kind is PushKind.CONSTANT:
        desired[:sagittal_model.nq] = equilibrium(sagittal_model, push.world_force(), head)
    verdict = _rollout(sagittal_model, factory, push, gains, desired)
    assert not verdict.recovered, f'the upright LQR already recovers {size:g} {kind.value}'


def _halfway_pushes(table: GainTable, head_index: int) -> list[tuple[Push, str]]:
    """
    Pushes halfway between neighbouring recovering entries of the head row.

    In size and in height.
    """
    pushes = []
    for k, direction in enumerate(table.directions):
        for i in range(table.sizes.size - 1):
            a, b = table.entry(i, head_index, k), table.entry(i + 1, head_index, k)
            if a.recovered_paper and b.recovered_paper:
                size = 0.5 * (a.size + b.size)
                pushes.append((Push(table.kind, size, a.height,
                                    direction), f'size {a.size:g}|{b.size:g}'))
        for i in range(table.sizes.size):
            a, b = table.entry(i, head_index - 1, k), table.entry(i, head_index, k)
            if a.recovered_paper and b.recovered_paper and a.blend_above_recovers:
                height = 0.5 * (a.height + b.height)
                pushes.append((Push(table.kind, a.size, height,
                                    direction), f'height {a.height:g}|{b.height:g}'))
    return pushes


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_unverified_blends_are_rare_and_reported(tables: dict[PushKind, GainTable],
                                                 kind: PushKind) -> None:
    """
    Row pairs whose blend the table could not make recover are marked.

    Lookups between them say "not recovering" (the scheduler reports it), and they are few.
    """
    table = tables[kind]
    pairs = marked = 0
    for k, direction in enumerate(table.directions):
        for j in range(table.heights.size - 1):
            for i in range(table.sizes.size):
                a, b = table.entry(i, j, k), table.entry(i, j + 1, k)
                if not (a.recovered_paper and b.recovered_paper):
                    continue
                pairs += 1
                found = table.lookup(a.size, 0.5 * (a.height + b.height), direction)
                assert found.recovered_paper == a.blend_above_recovers
                marked += not a.blend_above_recovers
    assert pairs > 0 and marked <= 0.1 * pairs, f'{marked} of {pairs} row blends unverified'


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_interpolated_gains_recover_halfway(
        tables: dict[PushKind, GainTable], sagittal_model: RobotModel, factory: RolloutFactory,
        kind: PushKind) -> None:
    """(c) Gains interpolated halfway between recovering neighbours recover the halfway push."""
    table = tables[kind]
    head_index = int(np.flatnonzero(np.isclose(table.heights, sagittal_model.head_height()))[0])
    assert head_index > 0
    pushes = _halfway_pushes(table, head_index)
    assert len(pushes) > 0
    failures = []
    for push, pair in pushes:
        verdict = _scheduled(sagittal_model, factory, table, push)
        if not verdict.recovered:
            failures.append(
                f'{push.size:g} at {push.height:.3f} m, direction {push.direction:.2f} ({pair}): '
                f'{verdict.reason}')
    assert not failures, f'{len(failures)} of {len(pushes)} halfway pushes fall:\n' + '\n'.join(
        failures)


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_gains_within_bounds(tables: dict[PushKind, GainTable], kind: PushKind) -> None:
    """(d) Every |K| is within the elementwise gain bounds recorded in the provenance."""
    table = tables[kind]
    bounds = np.array(table.provenance['gain_bounds'], dtype=float)
    assert bounds.shape == table.entries[0].gains.shape and np.all(bounds > 0)
    for entry in table.entries:
        excess = np.abs(entry.gains) - bounds * (1 + 1e-9)
        assert np.all(
            excess <=
            0), f'entry size {entry.size} at {entry.height} m, {entry.direction}: {excess.max()}'


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_recorded_bounds_follow_from_upright_lqr(tables: dict[PushKind, GainTable],
                                                 sagittal_model: RobotModel,
                                                 factory: RolloutFactory, kind: PushKind) -> None:
    """(d) The recorded bounds are gain_bound_factor × the upright LQR's row/block maxima."""
    table = tables[kind]
    head = sagittal_model.push_point(sagittal_model.head_height())
    lqr = lqr_gains(factory, np.zeros(sagittal_model.nx), np.zeros(3), head)
    factor = table.provenance['optimizer']['gain_bound_factor']
    np.testing.assert_allclose(np.array(table.provenance['gain_bounds']), gain_bounds(lqr, factor),
                               rtol=1e-6)


@pytest.mark.parametrize('kind', KINDS, ids=lambda k: k.value)
def test_size_zero_entry_copies_first_size(tables: dict[PushKind, GainTable],
                                           kind: PushKind) -> None:
    """(e) The size-0 entry of every row has the row's first positive size's gains."""
    table = tables[kind]
    assert table.sizes[0] == 0.0 and table.sizes[1] > 0.0
    for j in range(table.heights.size):
        for k in range(table.directions.size):
            zero, first = table.entry(0, j, k), table.entry(1, j, k)
            np.testing.assert_array_equal(zero.gains, first.gains)
            np.testing.assert_array_equal(zero.desired, np.zeros(4))


@pytest.mark.parametrize('config_name, prefix', [('optimize_sagittal', 'sagittal'),
                                                 ('optimize_sagittal_delay1', 'sagittal_delay1')])
def test_shipped_tables_come_from_the_shipped_config(repo_root: Path, config_name: str,
                                                     prefix: str) -> None:
    """
    The tables record the checksum of the config.

    That made them (regenerate after editing it) and its rollout settings (the actuation delay
    among them), and the constant table the checksum of the impulse table it starts from (if it
    does).
    """
    from balance_ros.core.model.robot import file_checksum

    config = repo_root / 'config' / f'{config_name}.yaml'
    impulse = repo_root / 'gain_tables' / f'{prefix}_impulse.json'
    constant = repo_root / 'gain_tables' / f'{prefix}_constant.json'
    rollout = json.loads(json.dumps(dataclasses.asdict(
        load_optimize_config(config).rollout)))  # as JSON holds it
    for path in (impulse, constant):
        provenance = json.loads(path.read_text())['provenance']
        assert provenance['config_sha256'] == file_checksum(config), path
        # tables built before the actuation delay was an option record none: they are for delay 0
        assert {'actuation_delay': 0, **provenance['rollout']} == rollout, path
    provenance = json.loads(constant.read_text())['provenance']
    if provenance['optimizer']['onset_prefix'] > 0:
        assert provenance['onset_table'] == {
            'file': impulse.name, 'sha256': file_checksum(impulse)
        }
    else:
        assert provenance['onset_table'] is None
