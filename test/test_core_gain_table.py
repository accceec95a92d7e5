"""Gain tables: JSON round trip, validation errors, and lookup interpolation, on synthetic tables."""
import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from balance_ros.core.errors import TableError
from balance_ros.core.control.gain_table import GainTable, TableEntry, load_table
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.model.push import PushKind

JOINTS = ('ankle', 'hip')
STATES = ('ankle.position', 'hip.position', 'ankle.velocity', 'hip.velocity')
SIZES = (0.0, 2.0, 6.0)
HEIGHTS = (0.5, 1.5)
PLANAR = (0.0, math.pi)
FOUR = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)


def _gains(i: int, j: int, k: int) -> np.ndarray:
    """Distinct, non-linear-in-the-index gains for grid point (i, j, k), so averages are not trivial."""
    base = np.arange(1.0, 9.0).reshape(2, 4)
    return base * (1 + i ** 2) + 100.0 * (j + 1) ** 2 - 7.0 * k ** 3


def _desired(i: int, j: int, k: int) -> np.ndarray:
    """Distinct desired states per grid point."""
    return np.array([0.01 * i * (j + 1), -0.02 * i + k * 0.003, 0.0, 0.0])


def _table(directions: tuple[float, ...] = PLANAR, sha: str = 'not-a-real-sha', joints: tuple[str, ...] = JOINTS,
           unrecovered: tuple[tuple[int, int, int], ...] = ()) -> GainTable:
    """A 3 sizes × 2 heights × len(directions) impulse table built from TableEntry objects."""
    entries = []
    for j, h in enumerate(HEIGHTS):
        for k, d in enumerate(directions):
            for i, s in enumerate(SIZES):
                ok = (i, j, k) not in unrecovered
                entries.append(TableEntry(s, h, d, _gains(i, j, k), _desired(i, j, k), float(i + j + k), True, ok, ok,
                                          f'entry {i},{j},{k}'))
    return GainTable(
        kind=PushKind.IMPULSE, model_name='sagittal', urdf='sagittal.urdf', urdf_sha256=sha, joints=joints,
        states=STATES, sizes=np.array(SIZES), heights=np.array(HEIGHTS), directions=np.array(directions),
        control_period=0.01, state_weight=(1.0, 1.0, 1.0, 1.0), torque_weight=(0.02, 0.02),
        provenance={'note': 'synthetic', 'gain_bounds': [[1e4] * 4] * 2}, entries=tuple(entries),
    )


def test_round_trip(tmp_path: Path) -> None:
    """save then load_table gives back every field and entry."""
    table = _table()
    path = tmp_path / 'table.json'
    table.save(path)
    loaded = load_table(path)
    assert loaded.path == path
    assert loaded.kind is PushKind.IMPULSE
    for name in ('model_name', 'urdf', 'urdf_sha256', 'joints', 'states', 'control_period', 'state_weight',
                 'torque_weight', 'provenance'):
        assert getattr(loaded, name) == getattr(table, name), name
    for name in ('sizes', 'heights', 'directions'):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(table, name))
    assert len(loaded.entries) == len(table.entries) == 12
    for ours, theirs in zip(table.entries, loaded.entries):
        np.testing.assert_array_equal(theirs.gains, ours.gains)
        np.testing.assert_array_equal(theirs.desired, ours.desired)
        assert (theirs.size, theirs.height, theirs.direction, theirs.cost, theirs.converged, theirs.recovered_paper,
                theirs.recovered_physical, theirs.note) == (ours.size, ours.height, ours.direction, ours.cost,
                                                            ours.converged, ours.recovered_paper,
                                                            ours.recovered_physical, ours.note)
    doc = json.loads(path.read_text())
    assert doc['format'] == 'balance_ros.gain_table' and doc['version'] == 1 and doc['size_unit'] == 'N*s'
    assert not list(tmp_path.glob('*.tmp'))  # the atomic write left no temporary behind


# --- validation ---------------------------------------------------------------------------------

def _del(*keys: Any) -> Callable[[dict], None]:
    """An edit deleting doc[keys[0]][keys[1]]..."""
    def edit(doc: dict) -> None:
        target = doc
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
    return edit


def _set(value: Any, *keys: Any) -> Callable[[dict], None]:
    """An edit setting doc[keys[0]][keys[1]]... = value."""
    def edit(doc: dict) -> None:
        target = doc
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
    return edit


def _append_duplicate(doc: dict) -> None:
    doc['entries'].append(copy.deepcopy(doc['entries'][3]))


def _drop_last_entry(doc: dict) -> None:
    doc['entries'].pop()


def _nan_gain(doc: dict) -> None:
    doc['entries'][2]['K'][1][3] = float('nan')


def _inf_desired(doc: dict) -> None:
    doc['entries'][2]['x_desired'][0] = float('inf')


EDITS: dict[str, Callable[[dict], None]] = {
    'wrong-format': _set('balance_ros.something_else', 'format'),
    'no-format': _del('format'),
    'wrong-version': _set(2, 'version'),
    'wrong-kind': _set('gentle', 'kind'),
    'missing-axes': _del('axes'),
    'missing-entries': _del('entries'),
    'missing-model-sha': _del('model', 'sha256'),
    'missing-axis': _del('axes', 'height'),
    'missing-cost-field': _del('cost', 'control_period'),
    'missing-entry-K': _del('entries', 0, 'K'),
    'missing-entry-flag': _del('entries', 5, 'recovered_paper'),
    'K-wrong-shape': _set([[1.0, 2.0, 3.0, 4.0]] * 3, 'entries', 1, 'K'),
    'K-ragged': _set([[1.0, 2.0, 3.0, 4.0], [1.0]], 'entries', 1, 'K'),
    'x_desired-size': _set([0.0, 0.0, 0.0], 'entries', 4, 'x_desired'),
    'K-nan': _nan_gain,
    'x_desired-inf': _inf_desired,
    'off-axis-size': _set(3.0, 'entries', 1, 'size'),
    'off-axis-height': _set(1.0, 'entries', 1, 'height'),
    'off-axis-direction': _set(1.0, 'entries', 1, 'direction'),
    'duplicate-entry': _append_duplicate,
    'incomplete-grid': _drop_last_entry,
    'non-increasing-sizes': _set([0.0, 6.0, 2.0], 'axes', 'size'),
    'repeated-height': _set([0.5, 0.5], 'axes', 'height'),
    'negative-size': _set([-2.0, 2.0, 6.0], 'axes', 'size'),
    'states-vs-joints': _set(list(STATES[:3]), 'states'),
    'entries-not-list': _set({'a': 1}, 'entries'),
    'empty-object': lambda doc: doc.clear(),
}


@pytest.mark.parametrize('edit', sorted(EDITS))
def test_invalid_table(tmp_path: Path, edit: str) -> None:
    """Each defect is a TableError naming the file."""
    doc = _table().to_json()
    EDITS[edit](doc)
    path = tmp_path / f'{edit}.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(TableError) as info:
        load_table(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    """A table path that does not exist."""
    path = tmp_path / 'absent.json'
    with pytest.raises(TableError, match='not found') as info:
        load_table(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize('text', ['{"format": ', 'not json', '', '\xff\xfe'])
def test_invalid_json(tmp_path: Path, text: str) -> None:
    """Unparseable files."""
    path = tmp_path / 'broken.json'
    path.write_bytes(text.encode('latin-1'))
    with pytest.raises(TableError) as info:
        load_table(path)
    assert str(path) in str(info.value)


def test_json_array_instead_of_object(tmp_path: Path) -> None:
    """Valid JSON that is not a table object."""
    path = tmp_path / 'list.json'
    path.write_text('[1, 2, 3]')
    with pytest.raises(TableError, match='not a JSON object') as info:
        load_table(path)
    assert str(path) in str(info.value)


def test_model_checksum_mismatch(tmp_path: Path, sagittal_model: RobotModel) -> None:
    """A table made for another URDF is refused by check_model and by load_table(path, model)."""
    path = tmp_path / 'other_model.json'
    _table(sha='0' * 64).save(path)
    table = load_table(path)
    with pytest.raises(TableError, match='sha256') as info:
        table.check_model(sagittal_model)
    assert str(path) in str(info.value)
    with pytest.raises(TableError) as info:
        load_table(path, sagittal_model)
    assert str(path) in str(info.value)


def test_joint_order_mismatch(tmp_path: Path, sagittal_model: RobotModel) -> None:
    """Right URDF, but joints listed hip first: refused."""
    path = tmp_path / 'swapped.json'
    _table(sha=sagittal_model.checksum, joints=('hip', 'ankle')).save(path)
    with pytest.raises(TableError, match='joint order') as info:
        load_table(path, sagittal_model)
    assert str(path) in str(info.value)


def test_matching_model_passes(tmp_path: Path, sagittal_model: RobotModel) -> None:
    """The control case of the two tests above: right checksum and joint order load fine."""
    path = tmp_path / 'good.json'
    _table(sha=sagittal_model.checksum).save(path)
    load_table(path, sagittal_model).check_model(sagittal_model)


# --- lookup ---------------------------------------------------------------------------------------

@pytest.mark.parametrize('directions', [PLANAR, FOUR], ids=['planar', 'four'])
def test_lookup_exact_at_grid_points(directions: tuple[float, ...]) -> None:
    """At every grid point the lookup returns that entry, unclamped."""
    table = _table(directions)
    for i, s in enumerate(SIZES):
        for j, h in enumerate(HEIGHTS):
            for k, d in enumerate(directions):
                result = table.lookup(s, h, d)
                np.testing.assert_allclose(result.gains, _gains(i, j, k), rtol=0, atol=1e-9)
                np.testing.assert_allclose(result.desired, _desired(i, j, k), rtol=0, atol=1e-12)
                assert result.clamped == ()


def test_lookup_halfway_in_size() -> None:
    """Halfway between sizes 2 and 6 (and at a quarter of 0..2): linear in size."""
    table = _table()
    result = table.lookup(4.0, 0.5, 0.0)
    np.testing.assert_allclose(result.gains, (_gains(1, 0, 0) + _gains(2, 0, 0)) / 2, rtol=1e-12)
    np.testing.assert_allclose(result.desired, (_desired(1, 0, 0) + _desired(2, 0, 0)) / 2, atol=1e-15)
    result = table.lookup(0.5, 1.5, math.pi)
    np.testing.assert_allclose(result.gains, 0.75 * _gains(0, 1, 1) + 0.25 * _gains(1, 1, 1), rtol=1e-12)
    assert result.clamped == ()


def test_lookup_halfway_in_height() -> None:
    """Halfway between heights 0.5 and 1.5: the average of the two rows."""
    table = _table()
    result = table.lookup(2.0, 1.0, math.pi)
    np.testing.assert_allclose(result.gains, (_gains(1, 0, 1) + _gains(1, 1, 1)) / 2, rtol=1e-12)
    assert result.clamped == ()


def test_lookup_bilinear() -> None:
    """Halfway in both size and height: the average of the four corners."""
    table = _table()
    result = table.lookup(1.0, 1.0, 0.0)
    corners = _gains(0, 0, 0) + _gains(1, 0, 0) + _gains(0, 1, 0) + _gains(1, 1, 0)
    np.testing.assert_allclose(result.gains, corners / 4, rtol=1e-12)


@pytest.mark.parametrize(('size', 'height', 'i', 'j', 'clamped'), [
    (10.0, 0.5, 2, 0, ('size',)),
    (-1.0, 1.5, 0, 1, ('size',)),
    (2.0, 3.0, 1, 1, ('height',)),
    (2.0, 0.1, 1, 0, ('height',)),
    (50.0, 9.0, 2, 1, ('size', 'height')),
])
def test_lookup_clamps_to_edges(size: float, height: float, i: int, j: int, clamped: tuple[str, ...]) -> None:
    """Outside the grid the edge entry is used and the clamped axes are reported."""
    result = _table().lookup(size, height, 0.0)
    assert result.clamped == clamped
    np.testing.assert_allclose(result.gains, _gains(i, j, 0), rtol=1e-12)


@pytest.mark.parametrize(('direction', 'k', 'off_axis'), [
    (0.0, 0, False), (math.pi, 1, False), (-math.pi, 1, False), (2 * math.pi, 0, False),
    (0.3, 0, True), (-0.3, 0, True), (math.pi - 0.2, 1, True), (math.pi + 0.4, 1, True), (1.4, 0, True),
    (1.8, 1, True),
])
def test_planar_direction_nearest(direction: float, k: int, off_axis: bool) -> None:
    """A forward/backward table takes the nearest direction and flags any other direction."""
    result = _table(PLANAR).lookup(2.0, 0.5, direction)
    np.testing.assert_allclose(result.gains, _gains(1, 0, k), rtol=1e-12)
    assert ('direction' in result.clamped) is off_axis


@pytest.mark.parametrize(('direction', 'weights'), [
    (math.pi / 4, {0: 0.5, 1: 0.5}),
    (3 * math.pi / 4, {1: 0.5, 2: 0.5}),
    (7 * math.pi / 4, {3: 0.5, 0: 0.5}),        # wraps from 3π/2 to 2π ≡ 0
    (-math.pi / 4, {3: 0.5, 0: 0.5}),
    (3 * math.pi / 2 + math.pi / 8, {3: 0.75, 0: 0.25}),
    (-math.pi / 8, {3: 0.25, 0: 0.75}),
    (2 * math.pi + math.pi / 8, {0: 0.75, 1: 0.25}),
])
def test_periodic_direction_interpolation(direction: float, weights: dict[int, float]) -> None:
    """With four directions the lookup interpolates around the circle."""
    result = _table(FOUR).lookup(6.0, 1.5, direction)
    expected = sum(w * _gains(2, 1, k) for k, w in weights.items())
    np.testing.assert_allclose(result.gains, expected, rtol=1e-12)
    assert result.clamped == ()


def test_lookup_reports_unrecovered_neighbours() -> None:
    """An interpolated lookup is only as recovered as every entry it blends."""
    table = _table(unrecovered=((2, 0, 0),))
    assert table.lookup(2.0, 0.5, 0.0).recovered_paper
    assert not table.lookup(4.0, 0.5, 0.0).recovered_paper
    assert not table.lookup(4.0, 0.5, 0.0).recovered_physical
    assert table.lookup(4.0, 0.5, math.pi).recovered_paper


def test_lookup_non_finite() -> None:
    """A NaN push size is refused."""
    with pytest.raises(TableError):
        _table().lookup(float('nan'), 0.5, 0.0)


def test_blend_flag_must_be_boolean(tmp_path: Path) -> None:
    """An entry's blend_above_recovers, when present, must be true or false."""
    import json

    from balance_ros.core.errors import TableError
    from balance_ros.core.control.gain_table import load_table

    shipped = Path(__file__).resolve().parent.parent / 'gain_tables' / 'sagittal_impulse.json'
    doc = json.loads(shipped.read_text())
    doc['entries'][3]['blend_above_recovers'] = 'yes'
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(TableError, match=r"bad\.json: entry 3: field 'blend_above_recovers'"):
        load_table(path)
