"""
Gain tables: format v2 round trips, v1 loading and migration, validation errors.

Lookup interpolation (on synthetic tables), the shipped tables, and the balance-table tool.
"""
from collections.abc import Callable
import copy
from dataclasses import replace
import json
import math
from pathlib import Path
import re
from typing import Any

from balance_ros.core.control.gain_table import (
    GainTable, load_table, Lookup, ModelSpecFile, TableEntry,
)
from balance_ros.core.errors import TableError
from balance_ros.core.model.push import PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.tools.table import main as table_main
import numpy as np
import pytest

JOINTS = ('ankle', 'hip')
STATES = ('ankle.position', 'hip.position', 'ankle.velocity', 'hip.velocity')
SIZES = (0.0, 2.0, 6.0)
HEIGHTS = (0.5, 1.5)
PLANAR = (0.0, math.pi)
FOUR = (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
ENTRY_FIELDS = ('size', 'height', 'direction', 'cost', 'converged', 'recovered_paper',
                'recovered_physical', 'note', 'blend_above_recovers')
TABLE_FIELDS = ('kind', 'model_name', 'urdf', 'urdf_sha256', 'model_spec', 'joints', 'efforts',
                'states', 'control_period', 'state_weight', 'torque_weight', 'provenance')


def _gains(i: int, j: int, k: int) -> np.ndarray:
    """
    Distinct, non-linear-in-the-index gains for grid point (i, j, k).

    So averages are not trivial.
    """
    base = np.arange(1.0, 9.0).reshape(2, 4)
    return base * (1 + i ** 2) + 100.0 * (j + 1) ** 2 - 7.0 * k ** 3


def _desired(i: int, j: int, k: int) -> np.ndarray:
    """Distinct desired states per grid point."""
    return np.array([0.01 * i * (j + 1), -0.02 * i + k * 0.003, 0.0, 0.0])


def _u_desired(i: int, j: int, k: int) -> np.ndarray:
    """Distinct, non-zero desired efforts per grid point."""
    return np.array([0.5 * i ** 2 - j, 3.0 * (k + 1) + 0.1 * i * j])


def _table(
    directions: tuple[float,
                      ...] = PLANAR, sha: str = 'not-a-real-sha', joints: tuple[str, ...] = JOINTS,
    unrecovered: tuple[tuple[int, int, int], ...] = (), unphysical: tuple[tuple[int, int, int],
                                                                          ...] = ()
) -> GainTable:
    """
    Return a 3 sizes × 2 heights × len(directions) impulse table built.

    From TableEntry objects.
    """
    entries = []
    for j, h in enumerate(HEIGHTS):
        for k, d in enumerate(directions):
            for i, s in enumerate(SIZES):
                paper = (i, j, k) not in unrecovered
                entries.append(
                    TableEntry(s, h, d, _gains(i, j, k), _desired(i, j, k), float(i + j + k), True,
                               paper, paper and (i, j, k) not in unphysical, f'entry {i},{j},{k}',
                               u_desired=_u_desired(i, j, k)))
    return GainTable(kind=PushKind.IMPULSE, model_name='sagittal', urdf='sagittal.urdf',
                     urdf_sha256=sha, joints=joints, states=STATES, sizes=np.array(SIZES),
                     heights=np.array(HEIGHTS), directions=np.array(directions),
                     control_period=0.01, state_weight=(1.0, 1.0, 1.0, 1.0), torque_weight=(0.02,
                                                                                            0.02),
                     provenance={'note': 'synthetic', 'gain_bounds':
                                 [[1e4] * 4] * 2}, entries=tuple(entries),
                     )


def _wide_table(nu: int, nx: int, sizes: tuple[float, ...], heights: tuple[float, ...],
                directions: tuple[float, ...]) -> GainTable:
    """
    Return a constant-push table of nu efforts and nx states with pseudo-random numbers.

    Made for a model spec.
    """
    rng = np.random.default_rng(nu * 100 + nx)
    efforts = tuple(f'joint_{n}' for n in range(nu))
    states = tuple(f'state_{n}' for n in range(nx))
    entries = [
        TableEntry(s, h, d, rng.normal(0, 300, (nu, nx)), rng.normal(0, 0.1, nx),
                   float(rng.uniform(1, 9)), bool(rng.integers(2)), bool(rng.integers(2)),
                   bool(rng.integers(2)), f'{s} {h} {d} ünï', bool(rng.integers(2)),
                   rng.normal(0, 50, nu), bool(rng.integers(2))) for h in heights
        for d in directions for s in sizes
    ]
    return GainTable(kind=PushKind.CONSTANT, model_name='lateral', urdf='lateral.urdf',
                     urdf_sha256='f' * 64, joints=efforts, states=states, sizes=np.array(sizes),
                     heights=np.array(heights), directions=np.array(directions),
                     control_period=0.01, state_weight=(1.0, ) * nx, torque_weight=(0.02, ) * nu,
                     provenance={'note': 'synthetic'}, entries=tuple(entries), efforts=efforts,
                     model_spec=ModelSpecFile('config/models/lateral.yaml', 'e' * 64),
                     )


def _v1_doc(table: GainTable) -> dict[str, Any]:
    """
    Return the table as a version-1 document (a list of entries, no u_desired).

    As the v1 writer wrote it.
    """
    doc = table.to_json()
    del doc['grid']
    doc['version'] = 1
    doc['entries'] = [{
        'size': e.size, 'height': e.height, 'direction': e.direction, 'K': e.gains.tolist(),
        'x_desired': e.desired.tolist(), 'cost': e.cost, 'converged': e.converged,
        'recovered_paper': e.recovered_paper, 'recovered_physical': e.recovered_physical, 'note':
        e.note, 'blend_above_recovers': e.blend_above_recovers
    } for e in table.entries]
    return doc


def _assert_same_table(loaded: GainTable, table: GainTable) -> None:
    """Every field, axis, array and entry identical (bit for bit)."""
    for name in TABLE_FIELDS:
        assert getattr(loaded, name) == getattr(table, name), name
    for name in ('sizes', 'heights', 'directions', 'gains', 'desired', 'u_desired'):
        theirs, ours = getattr(loaded, name), getattr(table, name)
        assert theirs.shape == ours.shape and theirs.tobytes() == ours.tobytes(), name
    assert len(loaded.entries) == len(table.entries)
    for ours, theirs in zip(table.entries, loaded.entries):
        for name in ('gains', 'desired', 'u_desired'):
            assert getattr(theirs, name).tobytes() == getattr(ours, name).tobytes(), name
        assert [getattr(theirs, n)
                for n in ENTRY_FIELDS] == [getattr(ours, n) for n in ENTRY_FIELDS]


# --- format version 2 ----------------------------------------------------------------------------

def test_round_trip(tmp_path: Path) -> None:
    """
    Saving then load_table gives back every field, array and entry.

    The file is version 2, arrays by grid.
    """
    table = _table()
    path = tmp_path / 'table.json'
    table.save(path)
    loaded = load_table(path)
    assert loaded.path == path
    assert loaded.kind is PushKind.IMPULSE
    _assert_same_table(loaded, table)
    doc = json.loads(path.read_text())
    assert doc['format'] == 'balance_ros.gain_table' and doc['version'] == 2 and doc[
        'size_unit'] == 'N*s'
    assert doc['efforts'] == doc['joints'] == list(
        JOINTS) and 'spec' not in doc['model'] and 'entries' not in doc
    grid = doc['grid']
    assert np.shape(grid['K']) == (3, 2, 2, 2, 4) and np.shape(grid['x_desired']) == (3, 2, 2, 4)
    assert np.shape(grid['u_desired']) == (3, 2, 2, 2) and np.shape(grid['note']) == (3, 2, 2)
    assert grid['K'][2][1][0] == _gains(
        2, 1, 0).tolist() and grid['u_desired'][1][0][1] == _u_desired(1, 0, 1).tolist()
    assert grid['note'][2][1][0] == 'entry 2,1,0' and grid['cost'][2][1][1] == 4.0
    assert not list(tmp_path.glob('*.tmp'))  # the atomic write left no temporary behind


def test_arrays_are_indexed_by_the_grid() -> None:
    """
    gains, desired and u_desired (n_s, n_h, n_d, ...) hold each entry's numbers.

    And cannot be written.
    """
    table = _table(FOUR)
    assert table.shape == (3, 2, 4) and table.gains.shape == (3, 2, 4, 2, 4)
    for i, j, k in np.ndindex(table.shape):
        np.testing.assert_array_equal(table.gains[i, j, k], _gains(i, j, k))
        np.testing.assert_array_equal(table.desired[i, j, k], _desired(i, j, k))
        np.testing.assert_array_equal(table.u_desired[i, j, k], _u_desired(i, j, k))
        assert table.entry(i, j, k).note == f'entry {i},{j},{k}'
    with pytest.raises(ValueError):
        table.gains[0, 0, 0, 0, 0] = 1.0


def test_entries_kept_in_row_order(tmp_path: Path) -> None:
    """Entries given in any order are kept by height, direction, then size, and round-trip so."""
    table = _table()
    shuffled = replace(table, entries=tuple(reversed(table.entries)))
    assert [(e.height, e.direction, e.size) for e in shuffled.entries] == \
        [(e.height, e.direction, e.size) for e in table.entries]
    assert [(e.height, e.direction, e.size) for e in table.entries] == \
        sorted((e.height, e.direction, e.size) for e in table.entries)
    shuffled.save(tmp_path / 'shuffled.json')
    _assert_same_table(load_table(tmp_path / 'shuffled.json'), table)


@pytest.mark.parametrize(('nu', 'nx', 'heights', 'directions'), [
    (7, 14, (0.8, 1.2), (math.pi / 2, 3 * math.pi / 2)),
    (3, 5, (1.0,), (0.0, 2.0, 4.0)),
], ids=['lateral', 'states-not-twice-efforts'])
def test_wide_table_round_trip(tmp_path: Path, nu: int, nx: int, heights: tuple[float, ...],
                               directions: tuple[float, ...]) -> None:
    """
    A lateral-shaped table round-trips.

    It has 7 efforts, 14 states, 2 heights, 2 directions and a model spec; so does one whose
    state count is not twice its effort count.
    """
    table = _wide_table(nu, nx, (0.0, 5.0, 12.5), heights, directions)
    assert table.gains.shape == (3, len(heights), len(directions), nu, nx)
    path = tmp_path / 'wide.json'
    table.save(path)
    loaded = load_table(path)
    _assert_same_table(loaded, table)
    assert loaded.model_spec == ModelSpecFile('config/models/lateral.yaml', 'e' * 64)
    assert json.loads(path.read_text())['model']['spec'] == {
        'path': 'config/models/lateral.yaml', 'sha256': 'e' * 64
    }
    middle = loaded.lookup(2.5, heights[0], directions[0])
    np.testing.assert_allclose(middle.u_desired,
                               (table.u_desired[0, 0, 0] + table.u_desired[1, 0, 0]) / 2,
                               rtol=1e-12)


def test_lookup_interpolates_u_desired() -> None:
    """u_desired is blended with the same weights as the gains and desired state."""
    table = _table()
    result = table.lookup(1.0, 1.0, 0.0)
    corners = _u_desired(0, 0, 0) + _u_desired(1, 0, 0) + _u_desired(0, 1, 0) + _u_desired(1, 1, 0)
    np.testing.assert_allclose(result.u_desired, corners / 4, rtol=1e-12)
    np.testing.assert_array_equal(table.lookup(6.0, 1.5, math.pi).u_desired, _u_desired(2, 1, 1))


def test_u_desired_defaults_to_zero() -> None:
    """
    Callers that build entries or lookups without desired efforts get zeros.

    One per effort row.
    """
    entry = TableEntry(1.0, 0.5, 0.0, np.ones((3, 6)), np.zeros(6), 0.0, True, True, True)
    np.testing.assert_array_equal(entry.u_desired, np.zeros(3))
    assert Lookup(np.ones((2, 4)), np.zeros(4), (), True, True).u_desired.shape == (2,)
    assert not np.any(Lookup(np.ones((2, 4)), np.zeros(4), (), True, True).u_desired)


def test_a_file_without_size_blend_flags_reads_them_as_unverified(tmp_path: Path) -> None:
    """
    A version-2 file written before blend_larger_recovers existed loads with it false everywhere.

    Its blends between sizes were never checked.
    """
    path = tmp_path / 'table.json'
    _table().save(path)
    doc = json.loads(path.read_text())
    assert np.all(doc['grid'].pop('blend_larger_recovers'))
    path.write_text(json.dumps(doc))
    table = load_table(path)
    assert not any(e.blend_larger_recovers for e in table.entries)
    assert table.lookup(2.0, 0.5,
                        0.0).recovered_paper and not table.lookup(4.0, 0.5, 0.0).recovered_paper


# --- version 1 -----------------------------------------------------------------------------------

AWKWARD = [0.1 + 0.2, 1 / 3, 5e-324,
           -1.7976931348623157e308]  # numbers a sloppy writer would not keep


def _awkward_v1(tmp_path: Path) -> tuple[Path, dict[str, Any]]:
    """
    Return a version-1 file with hard-to-preserve numbers.

    One entry without the optional blend flag.
    """
    doc = _v1_doc(_table(unrecovered=((2, 1, 0),)))
    doc['entries'][4]['K'][1] = AWKWARD
    doc['entries'][7]['x_desired'] = [1e-17, -2.5e-300, 7, math.e]
    doc['entries'][9]['blend_above_recovers'] = False
    del doc['entries'][3]['blend_above_recovers']
    path = tmp_path / 'v1.json'
    path.write_text(json.dumps(doc, indent=1))
    return path, doc


def _assert_v1_numbers(table: GainTable, doc: dict[str, Any]) -> None:
    """Every number and flag of the v1 entries is in the table, exactly; u_desired is zero."""
    for raw in doc['entries']:
        key = (SIZES.index(raw['size']), HEIGHTS.index(raw['height']),
               PLANAR.index(raw['direction']))
        entry = table.entry(*key)
        assert entry.gains.tolist() == raw['K'] and table.gains[key].tolist() == raw['K']
        assert entry.desired.tolist() == raw['x_desired'] and table.desired[key].tolist(
        ) == raw['x_desired']
        assert entry.u_desired.tolist() == [0.0, 0.0
                                            ] and table.u_desired[key].tolist() == [0.0, 0.0]
        assert [getattr(entry, n)
                for n in ENTRY_FIELDS] == [raw.get(n, True) for n in ENTRY_FIELDS]


def test_v1_loads_migrated(tmp_path: Path) -> None:
    """A version-1 file loads with u_desired = 0, efforts = joints and a provenance note."""
    path, doc = _awkward_v1(tmp_path)
    table = load_table(path)
    _assert_v1_numbers(table, doc)
    assert table.entry(1, 0,
                       1).gains[1].tolist() == AWKWARD and table.efforts == table.joints == JOINTS
    assert table.provenance == {**doc['provenance'], 'migrated_from_version': 1}
    assert table.lookup(3.0, 0.7, 0.0).u_desired.tolist() == [0.0, 0.0]


def test_migrate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """
    balance-table migrate rewrites a v1 file as v2 in place, numbers and provenance kept.

    A second run leaves it byte for byte.
    """
    path, doc = _awkward_v1(tmp_path)
    assert table_main(['migrate', str(path)]) == 0
    assert capsys.readouterr().out == f'{path}: version 1 -> 2, 12 entries\n'
    written = json.loads(path.read_text())
    assert written['version'] == 2 and 'entries' not in written
    assert written['provenance'] == {**doc['provenance'], 'migrated_from_version': 1}
    assert written['grid']['K'][1][0][1][1] == AWKWARD
    _assert_v1_numbers(load_table(path), doc)
    assert not list(tmp_path.glob('*.tmp'))
    text = path.read_text()
    assert table_main(['migrate', str(path)]) == 0
    assert capsys.readouterr().out == f'{path}: already version 2, left unchanged\n'
    assert path.read_text() == text


def test_info_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """balance-table info prints kind, model, efforts, states, axes, entry count and recoveries."""
    path = tmp_path / 'table.json'
    _table(unrecovered=((2, 0, 0),), unphysical=((1, 1, 1), (2, 1, 1))).save(path)
    assert table_main(['info', str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        f'{path}: gain table, format version 2',
        '  kind: impulse',
        '  model: sagittal (sagittal.urdf, sha256 not-a-real-s…)',
        '  efforts (2): ankle, hip',
        '  states (4): ankle.position, hip.position, ankle.velocity, hip.velocity',
        '  axis size (3, N*s): 0, 2, 6',
        '  axis height (2, m): 0.5, 1.5',
        '  axis direction (2, rad): 0, 3.14159',
        '  entries: 12 (3 sizes × 2 heights × 2 directions)',
        '  recover (paper criterion): 11 of 12',
        '  recover (physical criterion): 9 of 12',
    ]


def test_info_command_on_v1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On a version-1 file info says so and points to migrate."""
    path, _ = _awkward_v1(tmp_path)
    assert table_main(['info', str(path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == (f'{path}: gain table, format version 1 (loads migrated; '
                     '`balance-table migrate` rewrites it as version 2)')


@pytest.mark.parametrize(('content', 'problem'), [
    (None, 'gain table file not found'),
    ('{"format": ', 'not valid JSON'),
    ('{"format": "balance_ros.gain_table", "version": 7}', 'version 7 is not supported'),
], ids=['missing', 'not-json', 'bad-version'])
@pytest.mark.parametrize('command', ['info', 'migrate'])
def test_tool_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str,
                       content: str | None, problem: str) -> None:
    """
    A bad file is one line on stderr naming it and the problem, exit code 2.

    Other files are still done.
    """
    bad = tmp_path / 'bad.json'
    if content is not None:
        bad.write_text(content)
    good, _ = _awkward_v1(tmp_path)
    files = [str(bad)] if command == 'info' else [str(bad), str(good)]
    assert table_main([command, *files]) == 2
    out, err = capsys.readouterr()
    assert err.endswith('\n') and err.count('\n') == 1
    assert err.startswith(f'balance-table: {bad}: ') and problem in err
    if command == 'migrate':
        assert out == f'{good}: version 1 -> 2, 12 entries\n'
        assert content is None or bad.read_text() == content
    else:
        assert out == ''


# --- validation ----------------------------------------------------------------------------------

def _del(*keys: Any) -> Callable[[dict], None]:
    """Return an edit deleting doc[keys[0]][keys[1]]..."""
    def edit(doc: dict) -> None:
        target = doc
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]
    return edit


def _set(value: Any, *keys: Any) -> Callable[[dict], None]:
    """Return an edit setting doc[keys[0]][keys[1]]... = value."""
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


V1_EDITS: dict[str, Callable[[dict], None]] = {
    'wrong-format': _set('balance_ros.something_else', 'format'),
    'no-format': _del('format'),
    'wrong-version': _set(3, 'version'),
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
    'states-vs-K': _set(list(STATES[:3]), 'states'),
    'entries-not-list': _set({'a': 1}, 'entries'),
    'blend-flag-not-boolean': _set('yes', 'entries', 3, 'blend_above_recovers'),
    'empty-object': lambda doc: doc.clear(),
}


def _load_edited(tmp_path: Path, doc: dict, edit: Callable[[dict], None], name: str) -> TableError:
    """Return the TableError of loading ``doc`` after ``edit``; it must name the file."""
    edit(doc)
    path = tmp_path / f'{name}.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(TableError) as info:
        load_table(path)
    assert str(path) in str(info.value)
    return info.value


@pytest.mark.parametrize('edit', sorted(V1_EDITS))
def test_invalid_v1_table(tmp_path: Path, edit: str) -> None:
    """Each defect of a version-1 file is a TableError naming the file."""
    _load_edited(tmp_path, _v1_doc(_table()), V1_EDITS[edit], edit)


def test_v1_blend_flag_names_the_entry(tmp_path: Path) -> None:
    """A version-1 entry's blend_above_recovers, when present, must be true or false."""
    error = _load_edited(tmp_path, _v1_doc(_table()), V1_EDITS['blend-flag-not-boolean'], 'bad')
    assert re.search(r"bad\.json: entry 3: field 'blend_above_recovers' must be true or false",
                     str(error))


def _grid_set(key: str, index: tuple[int, ...], value: Any) -> Callable[[dict], None]:
    """Return an edit setting doc['grid'][key][index[0]][index[1]]... = value."""
    return _set(value, 'grid', key, *index)


V2_EDITS: dict[str, tuple[Callable[[dict], None], str]] = {
    'bad-version': (_set(3, 'version'), 'version 3 is not supported (expected 1 or 2)'),
    'boolean-version': (_set(True, 'version'), 'version True is not supported'), 'missing-grid':
    (_del('grid'), "missing field 'grid'"), 'missing-u_desired':
    (_del('grid', 'u_desired'), "grid: missing field 'u_desired'"), 'unknown-grid-field':
    (_set([], 'grid', 'Q'), "grid: unknown field(s) 'Q'"), 'K-wrong-shape':
    (_grid_set('K', (1, 0, 0), [[1.0] * 4] * 3),
     "'K' must have shape (3, 2, 2, 2, 4) (size × height × direction × efforts × states), "
     "but K[1][0][0] has 3 item(s), expected 2 (one per name in 'efforts')"), 'K-missing-size':
    (lambda doc: doc['grid']['K'].pop(),
     "but K has 2 item(s), expected 3 (one per size on axis 'size')"), 'K-too-deep':
    (_grid_set('K', (0, 1, 1, 0, 2),
               [1.0]), "every element of 'K' must be a number"), 'x_desired-not-list':
    (_grid_set('x_desired', (2, 0), 0.0),
     "x_desired[2][0] has a float, expected 2 (one per direction on axis 'direction')"),
    'u_desired-nan':
    (_grid_set('u_desired', (1, 0, 1, 1), float('nan')),
     'u_desired is not finite at size 2, height 0.5, direction 3.14159 (grid index [1][0][1])'),
    'u_desired-string': (_grid_set('u_desired', (1, 0, 1, 1), '1.0'),
                         "every element of 'u_desired' must be a number"), 'x_desired-inf':
    (_grid_set('x_desired', (2, 1, 0, 0), float('inf')),
     'x_desired is not finite at size 6, height 1.5, direction 0 (grid index [2][1][0])'), 'K-nan':
    (_grid_set('K', (0, 0, 0, 1, 3),
               float('-inf')), 'K is not finite at size 0, height 0.5'), 'efforts-length': (_set(
                   ['ankle', 'hip', 'knee'],
                   'efforts'), "K[0][0][0] has 2 item(s), expected 3 (one per name in 'efforts')"),
    'efforts-repeated': (_set(['ankle', 'ankle'], 'efforts'),
                         "field 'efforts' must be a list of distinct names"), 'states-length':
    (_set(list(STATES[:3]), 'states'),
     "K[0][0][0][0] has 4 item(s), expected 3 (one per name in 'states')"), 'flag-not-boolean':
    (_grid_set('recovered_physical', (0, 1, 0), 1),
     "every element of 'recovered_physical' must be a boolean"), 'blend-flag-not-boolean':
    (_grid_set('blend_above_recovers', (0, 1, 0), 'yes'),
     "every element of 'blend_above_recovers' must be a boolean"), 'note-not-string': (_grid_set(
         'note', (2, 1, 1),
         None), "every element of 'note' must be a string"), 'cost-boolean': (_grid_set(
             'cost', (2, 1, 1),
             True), "every element of 'cost' must be a number"), 'cost-shape': (_grid_set(
                 'cost', (2, 1),
                 [1.0]), 'cost[2][1] has 1 item(s), expected 2'), 'non-increasing-sizes': (_set(
                     [0.0, 6.0, 2.0], 'axes',
                     'size'), "axis 'size' must be strictly increasing"), 'negative-size':
    (_set([-2.0, 2.0, 6.0], 'axes', 'size'), 'push sizes must be >= 0'), 'axis-not-numbers': (_set(
        ['low', 'high'], 'axes',
        'height'), "axes: field 'height' must be a list of numbers"), 'wrong-size-unit': (_set(
            'N', 'size_unit'), "size_unit of a impulse table must be 'N*s'"), 'bad-spec': (_set(
                {'path': 'x.yaml'}, 'model',
                'spec'), "model: field 'spec' must be an object"), 'missing-model-sha': (_del(
                    'model', 'sha256'), "model: missing field 'sha256'"),
}


@pytest.mark.parametrize('edit', sorted(V2_EDITS))
def test_invalid_v2_table(tmp_path: Path, edit: str) -> None:
    """Each defect of a version-2 file is a TableError naming the file and the problem."""
    change, problem = V2_EDITS[edit]
    error = _load_edited(tmp_path, _table().to_json(), change, edit)
    assert problem in str(error)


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


# --- the shipped tables --------------------------------------------------------------------------

@pytest.mark.parametrize('kind', ['impulse', 'constant'])
def test_shipped_tables_are_v2(repo_root: Path, sagittal_model: RobotModel, kind: str,
                               tmp_path: Path) -> None:
    """
    The shipped tables are version 2 files of the sagittal model, 2 efforts × 4 states.

    Zero u_desired, exactly as save writes them.
    """
    path = repo_root / 'gain_tables' / f'sagittal_{kind}.json'
    assert json.loads(path.read_text())['version'] == 2
    table = load_table(path, sagittal_model)
    assert table.efforts == table.joints == sagittal_model.joint_names == JOINTS
    assert table.states == sagittal_model.state_names == STATES
    assert table.gains.shape == (*table.shape, 2, 4) and table.desired.shape == (*table.shape, 4)
    assert table.u_desired.shape == (*table.shape, 2) and not np.any(table.u_desired)
    assert len(table.entries) == math.prod(table.shape)
    table.save(tmp_path / path.name)
    assert (tmp_path / path.name).read_text() == path.read_text()


# --- lookup --------------------------------------------------------------------------------------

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
    np.testing.assert_allclose(result.desired, (_desired(1, 0, 0) + _desired(2, 0, 0)) / 2,
                               atol=1e-15)
    result = table.lookup(0.5, 1.5, math.pi)
    np.testing.assert_allclose(result.gains, 0.75 * _gains(0, 1, 1) + 0.25 * _gains(1, 1, 1),
                               rtol=1e-12)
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
def test_lookup_clamps_to_edges(size: float, height: float, i: int, j: int,
                                clamped: tuple[str, ...]) -> None:
    """Outside the grid the edge entry is used and the clamped axes are reported."""
    result = _table().lookup(size, height, 0.0)
    assert result.clamped == clamped
    np.testing.assert_allclose(result.gains, _gains(i, j, 0), rtol=1e-12)


@pytest.mark.parametrize(('direction', 'k', 'off_axis'), [(0.0, 0, False), (math.pi, 1, False),
                                                          (-math.pi, 1, False),
                                                          (2 * math.pi, 0, False), (0.3, 0, True),
                                                          (-0.3, 0, True),
                                                          (math.pi - 0.2, 1, True),
                                                          (math.pi + 0.4, 1, True), (1.4, 0, True),
                                                          (1.8, 1, True), ])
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


def test_lookup_between_sizes_is_only_as_recovered_as_their_blend() -> None:
    """
    Halfway between two sizes whose blend the table could not verify.

    The lookup says "not recovering"; at the sizes themselves, and between other sizes, it does
    not.
    """
    table = _table()
    entries = tuple(
        replace(e, blend_larger_recovers=False) if (e.size, e.height, e.direction) == (2.0, 0.5,
                                                                                       0.0) else e
        for e in table.entries)
    table = replace(table, entries=entries)
    assert table.lookup(2.0, 0.5, 0.0).recovered_paper and table.lookup(6.0, 0.5,
                                                                        0.0).recovered_paper
    assert not table.lookup(4.0, 0.5, 0.0).recovered_paper and not table.lookup(
        4.0, 1.0, 0.0).recovered_physical
    assert table.lookup(1.0, 0.5, 0.0).recovered_paper and table.lookup(4.0, 1.5,
                                                                        0.0).recovered_paper
    assert table.lookup(4.0, 0.5, math.pi).recovered_paper


def test_lookup_non_finite() -> None:
    """A NaN push size is refused."""
    with pytest.raises(TableError):
        _table().lookup(float('nan'), 0.5, 0.0)
