"""
Gain tables: optimised K, desired states and efforts over a grid of push size.

Height and direction.

A table is one JSON file (format ``balance_ros.gain_table``, version 2), self-describing:
the model (name, URDF path and SHA-256, optionally the model description file), joint,
effort and state order, the grid axes, the cost weights and control period, how it was
made, and, under ``grid``, one array per quantity shaped by the grid: K is
(n_s, n_h, n_d, nu, nx), x_d (n_s, n_h, n_d, nx), u_d (n_s, n_h, n_d, nu), and each per-entry
cost, flag and note (n_s, n_h, n_d).  Version-1 files (a list of entries) still load,
migrated in memory; ``save`` always writes version 2.  See ``gain_tables/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any

from balance_ros.core.errors import TableError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.model.robot import RobotModel
import numpy as np

FORMAT = 'balance_ros.gain_table'
VERSION = 2
SIZE_UNITS = {PushKind.IMPULSE: 'N*s', PushKind.CONSTANT: 'N'}
AXES = ('size', 'height', 'direction')
"""The grid dimensions, in the order of the leading indices of every ``grid`` array."""

GRID_FIELDS: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    ('K', 'gains', ('efforts', 'states'), 'number'),
    ('x_desired', 'desired', ('states',), 'number'),
    ('u_desired', 'u_desired', ('efforts',), 'number'),
    ('cost', 'cost', (), 'number'),
    ('converged', 'converged', (), 'boolean'),
    ('recovered_paper', 'recovered_paper', (), 'boolean'),
    ('recovered_physical', 'recovered_physical', (), 'boolean'),
    ('blend_above_recovers', 'blend_above_recovers', (), 'boolean'),
    ('blend_larger_recovers', 'blend_larger_recovers', (), 'boolean'),
    ('note', 'note', (), 'string'),
)
"""Each ``grid`` array of a version-2 file: key, TableEntry attribute, dimensions after the
grid's (size, height, direction), and the type of its elements."""
OPTIONAL_GRID_FIELDS = {'blend_larger_recovers': False}
"""Grid arrays that files written before they existed lack, and the value read in their place
(blends between sizes were not checked then: not verified)."""
VECTOR_FIELDS = tuple((key, attr, dims) for key, attr, dims, _ in GRID_FIELDS if dims)
"""The grid fields with a vector or matrix per entry (K, x_d, u_d), which must be finite:
key, TableEntry attribute, dimensions."""

_DIMENSION_NAMES = {'size': "size on axis 'size'", 'height': "height on axis 'height'",
                    'direction': "direction on axis 'direction'", 'efforts': "name in 'efforts'",
                    'states': "name in 'states'"}


@dataclass(frozen=True)
class TableEntry:
    """
    One grid point: the push it was optimised for, gains K (nu, nx), desired state x_d (nx,).

    Desired efforts u_d (nu,; zeros when omitted) and flags.
    """

    size: float
    height: float
    direction: float
    gains: np.ndarray
    desired: np.ndarray
    cost: float
    converged: bool
    recovered_paper: bool
    recovered_physical: bool
    note: str = ''
    blend_above_recovers: bool = True
    """Whether the gains halfway between this entry and the next height up recover the halfway
    push."""
    u_desired: np.ndarray | None = None
    blend_larger_recovers: bool = True
    """Whether the gains halfway between this entry and the next size up recover the halfway
    push."""

    def __post_init__(self) -> None:
        if self.u_desired is None:
            object.__setattr__(self, 'u_desired', np.zeros(np.shape(self.gains)[0]))


@dataclass(frozen=True)
class Lookup:
    """
    Gains K (nu, nx), desired state x_d (nx,) and efforts u_d (nu,; zeros when omitted) for a push.

    And how the lookup got them.
    """

    gains: np.ndarray
    desired: np.ndarray
    clamped: tuple[str, ...]
    recovered_paper: bool
    recovered_physical: bool
    u_desired: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.u_desired is None:
            object.__setattr__(self, 'u_desired', np.zeros(self.gains.shape[0]))


@dataclass(frozen=True)
class ModelSpecFile:
    """The model description file a table was made from: its path (as given) and SHA-256."""

    path: str
    sha256: str


@dataclass(frozen=True, eq=False)
class GainTable:
    """
    A validated gain table.

    ``entries`` are kept in row order (by height, then direction, then size ascending);
    ``gains`` (n_s, n_h, n_d, nu, nx), ``desired`` (n_s, n_h, n_d, nx) and ``u_desired``
    (n_s, n_h, n_d, nu) hold the same numbers as read-only arrays indexed by the grid.
    ``efforts`` (the rows of K) default to ``joints``; ``model_spec`` is the model description
    file the table was made from, where recorded.
    """

    kind: PushKind
    model_name: str
    urdf: str
    urdf_sha256: str
    joints: tuple[str, ...]
    states: tuple[str, ...]
    sizes: np.ndarray
    heights: np.ndarray
    directions: np.ndarray
    control_period: float
    state_weight: tuple[float, ...]
    torque_weight: tuple[float, ...]
    provenance: dict[str, Any]
    entries: tuple[TableEntry, ...]
    path: Path | None = None
    efforts: tuple[str, ...] | None = None
    model_spec: ModelSpecFile | None = None
    gains: np.ndarray = field(init=False, repr=False)
    desired: np.ndarray = field(init=False, repr=False)
    u_desired: np.ndarray = field(init=False, repr=False)
    _grid: dict[tuple[int, int, int], TableEntry] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        name = self._name
        if self.efforts is None:
            object.__setattr__(self, 'efforts', self.joints)
        for axis_name, axis in zip(AXES, self._axes):
            if axis.ndim != 1 or axis.size == 0 or not np.all(np.isfinite(axis)):
                raise TableError(
                    f"{name}: axis '{axis_name}' must be a non-empty list of finite numbers")
            if np.any(np.diff(axis) <= 0):
                raise TableError(f"{name}: axis '{axis_name}' must be strictly increasing")
        if self.sizes[0] < 0:
            raise TableError(f'{name}: push sizes must be >= 0')
        counts = {'efforts': len(self.efforts), 'states': len(self.states)}
        shapes = {attr: tuple(counts[d] for d in dims) for _, attr, dims in VECTOR_FIELDS}
        grid: dict[tuple[int, int, int], TableEntry] = {}
        for i, entry in enumerate(self.entries):
            where = f'{name}: entry {i}'
            for label, attr, _ in VECTOR_FIELDS:
                if np.shape(getattr(entry, attr)) != shapes[attr]:
                    raise TableError(
                        f'{where}: {label} has shape {np.shape(getattr(entry, attr))}, expected '
                        f"{shapes[attr]} ({counts['efforts']} efforts, {counts['states']} states)")
            key = tuple(_index(axis, value, where, axis_name) for axis_name, axis, value
                        in zip(AXES, self._axes, (entry.size, entry.height, entry.direction)))
            if key in grid:
                raise TableError(f'{where}: duplicate grid point {key}')
            grid[key] = entry
        if len(grid) != math.prod(self.shape):
            raise TableError(
                f'{name}: {len(grid)} entries, but the axes need {math.prod(self.shape)}')
        points = [grid[key] for key in np.ndindex(self.shape)]
        for label, attr, _ in VECTOR_FIELDS:
            values = np.array([getattr(e, attr) for e in points],
                              dtype=float).reshape(self.shape + shapes[attr])
            bad = np.argwhere(~np.isfinite(values))
            if bad.size:
                raise TableError(
                    f'{name}: {label} is not finite at {self._describe(tuple(bad[0][:3]))}')
            values.flags.writeable = False
            object.__setattr__(self, attr, values)
        n_s, n_h, n_d = self.shape
        rows = tuple(grid[(i, j, k)] for j in range(n_h) for k in range(n_d) for i in range(n_s))
        object.__setattr__(self, 'entries', rows)
        object.__setattr__(self, '_grid', grid)

    @property
    def _name(self) -> str:
        return str(self.path) if self.path else '<gain table>'

    @property
    def _axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.sizes, self.heights, self.directions

    @property
    def shape(self) -> tuple[int, int, int]:
        """Return the grid's shape, (n_s, n_h, n_d)."""
        return self.sizes.size, self.heights.size, self.directions.size

    def _describe(self, key: tuple[int, int, int]) -> str:
        i, j, k = key
        return (
            f'size {self.sizes[i]:g}, height {self.heights[j]:g}, direction '
            f'{self.directions[k]:g} (grid index [{i}][{j}][{k}])')

    def entry(self, size_index: int, height_index: int, direction_index: int) -> TableEntry:
        """Return the entry at grid indices."""
        return self._grid[(size_index, height_index, direction_index)]

    def check_model(self, model: RobotModel | ContactRobot) -> None:
        """
        Raise TableError unless the table was made.

        For this model (its URDF, and the model file where the table records one) and joint order.
        """
        name = self._name
        urdf = model.spec.urdf if isinstance(model, ContactRobot) else model.urdf_path
        if self.urdf_sha256 != model.checksum:
            raise TableError(
                f'{name}: made for URDF sha256 {self.urdf_sha256[:12]}…, but {urdf} has '
                f'{model.checksum[:12]}… (regenerate the table with balance-optimize)'
            )
        if isinstance(model, ContactRobot) and self.model_spec is not None \
                and self.model_spec.sha256 != model.spec_checksum:
            raise TableError(
                f'{name}: made for model file sha256 {self.model_spec.sha256[:12]}…, but '
                f'{model.spec.path} has {model.spec_checksum[:12]}… (regenerate the table with '
                'balance-optimize)')
        if self.joints != model.joint_names:
            raise TableError(
                f"{name}: joint order {self.joints} differs from the model's {model.joint_names}")

    def lookup(self, size: float, height: float, direction: float) -> Lookup:
        """
        Gains, desired state and desired efforts for a push.

        Multilinear in size and height, clamped to the grid edges.

        Directions interpolate linearly around the circle when the axis has three or more
        directions; a planar table (e.g. forward and backward only) uses the nearest one.
        Between two rows (sizes) the result only counts as recovering where the table verified
        that the blend recovers (``blend_above_recovers`` (``blend_larger_recovers``) of the
        lower height's (size's) entries).
        """
        clamped: list[str] = []
        size_pairs = _bracket(self.sizes, size, 'size', clamped)
        height_pairs = _bracket(self.heights, height, 'height', clamped)
        direction_pairs = self._direction_weights(direction, clamped)
        gains = np.zeros(self.gains.shape[3:])
        desired = np.zeros(self.desired.shape[3:])
        u_desired = np.zeros(self.u_desired.shape[3:])
        paper = physical = True
        blended = len([w for _, w in height_pairs if w > 0]) == 2
        size_blended = len([w for _, w in size_pairs if w > 0]) == 2
        for i, wi in size_pairs:
            for j, wj in height_pairs:
                for k, wk in direction_pairs:
                    weight = wi * wj * wk
                    if weight == 0.0:
                        continue
                    gains += weight * self.gains[i, j, k]
                    desired += weight * self.desired[i, j, k]
                    u_desired += weight * self.u_desired[i, j, k]
                    entry = self._grid[(i, j, k)]
                    verified = (
                        (entry.blend_above_recovers or not blended or j != height_pairs[0][0]) and
                        (entry.blend_larger_recovers or not size_blended or i != size_pairs[0][0]))
                    paper &= entry.recovered_paper and verified
                    physical &= entry.recovered_physical and verified
        return Lookup(gains, desired, tuple(clamped), paper, physical, u_desired)

    def _direction_weights(self, direction: float, clamped: list[str]) -> list[tuple[int, float]]:
        axis = self.directions
        wrapped = math.remainder(direction, 2 * math.pi)
        if axis.size >= 3:
            return periodic_weights(axis, wrapped)
        distances = [abs(math.remainder(wrapped - a, 2 * math.pi)) for a in axis]
        nearest = int(np.argmin(distances))
        if distances[nearest] > 1e-6:
            clamped.append('direction')
        return [(nearest, 1.0)]

    def to_json(self) -> dict[str, Any]:
        """Return the table as a version-2 JSON object."""
        model: dict[str, Any] = {
            'name': self.model_name, 'urdf': self.urdf, 'sha256': self.urdf_sha256
        }
        if self.model_spec is not None:
            model['spec'] = {'path': self.model_spec.path, 'sha256': self.model_spec.sha256}
        points = [self._grid[key] for key in np.ndindex(self.shape)]
        return {
            'format': FORMAT, 'version': VERSION, 'kind': self.kind.value, 'model': model,
            'joints': list(self.joints), 'efforts': list(self.efforts), 'states':
            list(self.states), 'size_unit': SIZE_UNITS[self.kind], 'axes': {
                'size': self.sizes.tolist(), 'height': self.heights.tolist(), 'direction':
                self.directions.tolist()
            }, 'cost': {
                'control_period': self.control_period, 'state_weight': list(self.state_weight),
                'torque_weight': list(self.torque_weight)
            }, 'provenance': self.provenance, 'grid': {
                key:
                np.array([getattr(e, attr) for e in points], dtype=object if leaf == 'string' else
                         None).reshape(self.shape + np.shape(getattr(points[0], attr))).tolist()
                for key, attr, _, leaf in GRID_FIELDS
            },
        }

    def save(self, path: Path) -> None:
        """Write the table as version-2 JSON (atomically)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + '.tmp')
        tmp.write_text(_dumps(self.to_json()) + '\n')
        tmp.replace(path)


def _dumps(value: Any, indent: int = 0) -> str:
    """
    JSON text, one item per line.

    Except that lists of scalars (the rows of K, x_d, ...) stay on one line.
    """
    pad, end = ' ' * (indent + 1), '\n' + ' ' * indent
    if isinstance(value, dict) and value:
        items = [f'{pad}{json.dumps(k)}: {_dumps(v, indent + 1)}' for k, v in value.items()]
        return '{\n' + ',\n'.join(items) + end + '}'
    if isinstance(value, (list, tuple)) and any(isinstance(v, (list, tuple, dict)) for v in value):
        return '[\n' + ',\n'.join(pad + _dumps(v, indent + 1) for v in value) + end + ']'
    return json.dumps(value)


def _index(axis: np.ndarray, value: float, where: str, name: str) -> int:
    matches = np.flatnonzero(np.isclose(axis, value, rtol=0, atol=1e-9))
    if matches.size != 1:
        raise TableError(f"{where}: {name} {value} is not on the table's {name} axis")
    return int(matches[0])


def _bracket(axis: np.ndarray, value: float, name: str,
             clamped: list[str]) -> list[tuple[int, float]]:
    if not math.isfinite(value):
        raise TableError(f'cannot look up a non-finite {name} ({value})')
    if value < axis[0] or value > axis[-1]:
        clamped.append(name)
    value = min(max(value, axis[0]), axis[-1])
    if axis.size == 1:
        return [(0, 1.0)]
    upper = int(min(max(np.searchsorted(axis, value, side='right'), 1), axis.size - 1))
    lower = upper - 1
    t = (value - axis[lower]) / (axis[upper] - axis[lower])
    return [(lower, 1.0 - t), (upper, t)]


def periodic_weights(axis: np.ndarray, value: float) -> list[tuple[int, float]]:
    """
    Return linear interpolation weights around the circle: the angles of ``axis`` about ``value``.

    ``axis``: (n,) angles (rad, any order, n >= 1); pairs (index into ``axis``, weight).
    """
    angles = np.mod(axis, 2 * math.pi)
    order = np.argsort(angles)
    angles = angles[order]
    value = value % (2 * math.pi)
    upper = int(np.searchsorted(angles, value, side='right')) % angles.size
    lower = (upper - 1) % angles.size
    span = (angles[upper] - angles[lower]) % (2 * math.pi) or 2 * math.pi
    t = ((value - angles[lower]) % (2 * math.pi)) / span
    return [(int(order[lower]), 1.0 - t), (int(order[upper]), t)]


def _flag(raw: dict[str, Any], key: str, where: str) -> bool:
    value = raw.get(key, True)
    if not isinstance(value, bool):
        raise TableError(f"{where}: field '{key}' must be true or false")
    return value


def _require(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], name: str) -> Any:
    if key not in doc:
        raise TableError(f"{name}: missing field '{key}'")
    if not isinstance(doc[key], kind):
        raise TableError(f"{name}: field '{key}' has the wrong type ({type(doc[key]).__name__})")
    return doc[key]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_LEAF_TYPES = {
    'number': _is_number, 'boolean': lambda v: isinstance(v, bool), 'string':
    lambda v: isinstance(v, str)
}


def _numbers(doc: dict[str, Any], key: str, name: str) -> list[float]:
    """Return a list of numbers (JSON integers or reals)."""
    values = _require(doc, key, list, name)
    if not all(_is_number(v) for v in values):
        raise TableError(f"{name}: field '{key}' must be a list of numbers")
    return [float(v) for v in values]


def _names(doc: dict[str, Any], key: str, name: str) -> tuple[str, ...]:
    """Return a list of distinct names."""
    values = _require(doc, key, list, name)
    if not all(isinstance(v, str) for v in values) or len(set(values)) != len(values):
        raise TableError(f"{name}: field '{key}' must be a list of distinct names")
    return tuple(values)


def _leaves(value: Any, shape: tuple[int, ...], dims: tuple[str, ...], at: str) -> list[Any]:
    """
    Return the elements of a nested list of ``shape`` (one dimension per name in ``dims``).

    In C order.
    """
    if not shape:
        return [value]
    if not isinstance(value, list) or len(value) != shape[0]:
        got = f'{len(value)} item(s)' if isinstance(value, list) else f'a {type(value).__name__}'
        raise ValueError(
            f'{at} has {got}, expected {shape[0]} (one per {_DIMENSION_NAMES[dims[0]]})')
    return [
        leaf for n, item in enumerate(value)
        for leaf in _leaves(item, shape[1:], dims[1:], f'{at}[{n}]')
    ]


def _grid_values(grid: dict[str, Any], key: str, dims: tuple[str, ...], leaf: str,
                 sizes: dict[str, int], name: str) -> list[Any]:
    """
    Return the values of one ``grid`` array.

    One per grid point in C order (arrays for K, x_d, u_d).
    """
    dims = AXES + dims
    shape = tuple(sizes[d] for d in dims)
    try:
        leaves = _leaves(_require(grid, key, list, name), shape, dims, key)
    except ValueError as exc:
        raise TableError(
            f"{name}: '{key}' must have shape {shape} ({' × '.join(dims)}), but {exc}") from exc
    if not all(map(_LEAF_TYPES[leaf], leaves)):
        raise TableError(f"{name}: every element of '{key}' must be a {leaf}")
    if leaf != 'number':
        return leaves
    values = np.array(leaves, dtype=float)
    return list(values.reshape((math.prod(shape[:3]), ) +
                               shape[3:])) if len(dims) > 3 else values.tolist()


def _model_spec(model: dict[str, Any], name: str) -> ModelSpecFile | None:
    """Return the optional ``model.spec`` {path, sha256}."""
    spec = model.get('spec')
    if spec is None:
        return None
    if not (isinstance(spec, dict) and isinstance(spec.get('path'), str)
            and isinstance(spec.get('sha256'), str)):
        raise TableError(
            f"{name}: model: field 'spec' must be an object with the strings 'path' and 'sha256'")
    return ModelSpecFile(spec['path'], spec['sha256'])


def _header(doc: dict[str, Any], name: str, version: int) -> dict[str, Any]:
    """Return the GainTable fields other than the entries, from either version."""
    try:
        kind = PushKind(_require(doc, 'kind', str, name))
    except ValueError as exc:
        raise TableError(f"{name}: kind must be 'impulse' or 'constant'") from exc
    if _require(doc, 'size_unit', str, name) != SIZE_UNITS[kind]:
        raise TableError(f'{name}: size_unit of a {kind.value} table must be {SIZE_UNITS[kind]!r}')
    model = _require(doc, 'model', dict, name)
    axes = _require(doc, 'axes', dict, name)
    cost = _require(doc, 'cost', dict, name)
    joints = _names(doc, 'joints', name)
    provenance = dict(_require(doc, 'provenance', dict, name))
    if version == 1:
        provenance['migrated_from_version'] = 1
    return {
        'kind': kind,
        'model_name': _require(model, 'name', str, name + ': model'),
        'urdf': _require(model, 'urdf', str, name + ': model'),
        'urdf_sha256': _require(model, 'sha256', str, name + ': model'),
        'model_spec': _model_spec(model, name) if version > 1 else None,
        'joints': joints,
        'efforts': joints if version == 1 else _names(doc, 'efforts', name),
        'states': _names(doc, 'states', name),
        'sizes': np.array(_numbers(axes, 'size', name + ': axes')),
        'heights': np.array(_numbers(axes, 'height', name + ': axes')),
        'directions': np.array(_numbers(axes, 'direction', name + ': axes')),
        'control_period': float(_require(cost, 'control_period', (int, float), name + ': cost')),
        'state_weight': tuple(_numbers(cost, 'state_weight', name + ': cost')),
        'torque_weight': tuple(_numbers(cost, 'torque_weight', name + ': cost')),
        'provenance': provenance,
    }


def _v1_entries(doc: dict[str, Any], name: str) -> tuple[TableEntry, ...]:
    """Return the entries of a version-1 file (a list of objects), with u_d = 0."""
    entries = []
    for i, raw in enumerate(_require(doc, 'entries', list, name)):
        where = f'{name}: entry {i}'
        if not isinstance(raw, dict):
            raise TableError(f'{where}: not a JSON object')
        try:
            entries.append(
                TableEntry(
                    size=float(raw['size']),
                    height=float(raw['height']),
                    direction=float(raw['direction']),
                    gains=np.array(raw['K'], dtype=float),
                    desired=np.array(raw['x_desired'], dtype=float),
                    cost=float(raw['cost']),
                    converged=bool(raw['converged']),
                    recovered_paper=bool(raw['recovered_paper']),
                    recovered_physical=bool(raw['recovered_physical']),
                    note=str(raw.get('note', '')),
                    blend_above_recovers=_flag(raw, 'blend_above_recovers', where),
                    blend_larger_recovers=False,  # version 1 never checked blends between sizes
                ))
        except KeyError as exc:
            raise TableError(f'{where}: missing field {exc}') from exc
        except (TypeError, ValueError) as exc:
            raise TableError(f'{where}: malformed value ({exc})') from exc
    return tuple(entries)


def _v2_entries(doc: dict[str, Any], name: str, header: dict[str, Any]) -> tuple[TableEntry, ...]:
    """Return the entries of a version-2 file, from its ``grid`` arrays."""
    where = name + ': grid'
    grid = _require(doc, 'grid', dict, name)
    unknown = sorted(set(grid) - {key for key, *_ in GRID_FIELDS})
    if unknown:
        raise TableError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
    axes = header['sizes'], header['heights'], header['directions']
    sizes = {**{d: axis.size for d, axis in zip(AXES, axes)},
             'efforts': len(header['efforts']), 'states': len(header['states'])}
    count = math.prod(sizes[d] for d in AXES)
    values = {
        attr: (_grid_values(grid, key, dims, leaf, sizes, where) if key in grid
               or key not in OPTIONAL_GRID_FIELDS else [OPTIONAL_GRID_FIELDS[key]] * count)
        for key, attr, dims, leaf in GRID_FIELDS
    }
    return tuple(
        TableEntry(size=float(axes[0][i]), height=float(axes[1][j]), direction=float(axes[2][k]),
                   **{attr: column[n] for attr, column in values.items()})
        for n, (i, j, k) in enumerate(np.ndindex(tuple(sizes[d] for d in AXES)))
    )


def table_from_json(doc: Any, name: str, path: Path | None = None) -> GainTable:
    """
    Build and validate a table from its JSON object (version 1 or 2).

    Errors name the file and the field.
    """
    if not isinstance(doc, dict):
        raise TableError(f'{name}: not a JSON object')
    if doc.get('format') != FORMAT:
        raise TableError(f"{name}: format is {doc.get('format')!r}, expected {FORMAT!r}")
    version = doc.get('version')
    if version not in (1, VERSION) or isinstance(version, bool):
        raise TableError(f'{name}: version {version!r} is not supported (expected 1 or {VERSION})')
    header = _header(doc, name, version)
    entries = _v1_entries(doc, name) if version == 1 else _v2_entries(doc, name, header)
    return GainTable(**header, entries=entries, path=path)


def read_document(path: str | Path) -> Any:
    """Return the parsed JSON of a table file (not yet validated)."""
    path = Path(path)
    if not path.is_file():
        raise TableError(f'{path}: gain table file not found')
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TableError(f'{path}: not valid JSON ({exc})') from exc


def load_table(path: str | Path, model: RobotModel | ContactRobot | None = None) -> GainTable:
    """
    Load and validate a table file (version 1 is migrated in memory: u_d = 0, efforts = joints).

    With ``model``, also check it was made for that model.
    """
    path = Path(path)
    table = table_from_json(read_document(path), str(path), path)
    if model is not None:
        table.check_model(model)
    return table
