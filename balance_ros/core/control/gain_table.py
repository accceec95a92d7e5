"""Gain tables: optimised K and desired states over a grid of push size, height and direction.

A table is one JSON file (format ``balance_ros.gain_table``, version 1), self-describing:
the model (name, URDF path and SHA-256), joint, effort and state order, the grid axes, the
cost weights and control period, how it was made, and one entry per grid point with K,
x_d, cost and flags.  See ``gain_tables/README.md`` for the field-by-field description.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from balance_ros.core.errors import TableError
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.model.push import PushKind

FORMAT = "balance_ros.gain_table"
VERSION = 1
SIZE_UNITS = {PushKind.IMPULSE: "N*s", PushKind.CONSTANT: "N"}


@dataclass(frozen=True)
class TableEntry:
    """One grid point: the push it was optimised for, its gains, desired state and flags."""

    size: float
    height: float
    direction: float
    gains: np.ndarray
    desired: np.ndarray
    cost: float
    converged: bool
    recovered_paper: bool
    recovered_physical: bool
    note: str = ""
    blend_above_recovers: bool = True

    def to_json(self) -> dict[str, Any]:
        """The entry as a JSON object."""
        return {
            "size": self.size, "height": self.height, "direction": self.direction,
            "K": self.gains.tolist(), "x_desired": self.desired.tolist(), "cost": self.cost,
            "converged": self.converged, "recovered_paper": self.recovered_paper,
            "recovered_physical": self.recovered_physical, "note": self.note,
            "blend_above_recovers": self.blend_above_recovers,
        }


@dataclass(frozen=True)
class Lookup:
    """Gains and desired state for a push, and how the lookup got them."""

    gains: np.ndarray
    desired: np.ndarray
    clamped: tuple[str, ...]
    recovered_paper: bool
    recovered_physical: bool


@dataclass(frozen=True, eq=False)
class GainTable:
    """A validated gain table."""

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
    _grid: dict[tuple[int, int, int], TableEntry] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        name = str(self.path) if self.path else "<gain table>"
        for axis_name, axis in (("size", self.sizes), ("height", self.heights), ("direction", self.directions)):
            if axis.ndim != 1 or axis.size == 0 or not np.all(np.isfinite(axis)):
                raise TableError(f"{name}: axis '{axis_name}' must be a non-empty list of finite numbers")
            if np.any(np.diff(axis) <= 0):
                raise TableError(f"{name}: axis '{axis_name}' must be strictly increasing")
        if self.sizes[0] < 0:
            raise TableError(f"{name}: push sizes must be >= 0")
        n, nx = len(self.joints), len(self.states)
        if nx != 2 * n:
            raise TableError(f"{name}: {nx} states for {n} joints (expected {2 * n})")
        grid: dict[tuple[int, int, int], TableEntry] = {}
        for i, entry in enumerate(self.entries):
            where = f"{name}: entry {i}"
            if entry.gains.shape != (n, nx):
                raise TableError(f"{where}: K has shape {entry.gains.shape}, expected {(n, nx)}")
            if entry.desired.shape != (nx,):
                raise TableError(f"{where}: x_desired has {entry.desired.size} values, expected {nx}")
            if not (np.all(np.isfinite(entry.gains)) and np.all(np.isfinite(entry.desired))):
                raise TableError(f"{where}: K or x_desired is not finite")
            key = (_index(self.sizes, entry.size, where, "size"), _index(self.heights, entry.height, where, "height"),
                   _index(self.directions, entry.direction, where, "direction"))
            if key in grid:
                raise TableError(f"{where}: duplicate grid point {key}")
            grid[key] = entry
        expected = self.sizes.size * self.heights.size * self.directions.size
        if len(grid) != expected:
            raise TableError(f"{name}: {len(grid)} entries, but the axes need {expected}")
        object.__setattr__(self, "_grid", grid)

    def entry(self, size_index: int, height_index: int, direction_index: int) -> TableEntry:
        """The entry at grid indices."""
        return self._grid[(size_index, height_index, direction_index)]

    def check_model(self, model: RobotModel) -> None:
        """Raise TableError unless the table was made for this model and joint order."""
        name = str(self.path) if self.path else "<gain table>"
        if self.urdf_sha256 != model.checksum:
            raise TableError(
                f"{name}: made for URDF sha256 {self.urdf_sha256[:12]}…, but {model.urdf_path} has "
                f"{model.checksum[:12]}… (regenerate the table with balance-optimize)"
            )
        if self.joints != model.joint_names:
            raise TableError(f"{name}: joint order {self.joints} differs from the model's {model.joint_names}")

    def lookup(self, size: float, height: float, direction: float) -> Lookup:
        """Gains for a push: multilinear in size and height, clamped to the grid edges.

        Directions interpolate linearly around the circle when the axis has three or more
        directions; a planar table (e.g. forward and backward only) uses the nearest one.
        Between two rows the result only counts as recovering where the table verified that
        the blend of those rows recovers (``blend_above_recovers`` of the lower row's entries).
        """
        clamped: list[str] = []
        size_pairs = _bracket(self.sizes, size, "size", clamped)
        height_pairs = _bracket(self.heights, height, "height", clamped)
        direction_pairs = self._direction_weights(direction, clamped)
        gains = np.zeros_like(self.entries[0].gains)
        desired = np.zeros_like(self.entries[0].desired)
        paper = physical = True
        blended = len([w for _, w in height_pairs if w > 0]) == 2
        for i, wi in size_pairs:
            for j, wj in height_pairs:
                for k, wk in direction_pairs:
                    weight = wi * wj * wk
                    if weight == 0.0:
                        continue
                    entry = self._grid[(i, j, k)]
                    gains += weight * entry.gains
                    desired += weight * entry.desired
                    verified = entry.blend_above_recovers or not blended or j != height_pairs[0][0]
                    paper &= entry.recovered_paper and verified
                    physical &= entry.recovered_physical and verified
        return Lookup(gains, desired, tuple(clamped), paper, physical)

    def _direction_weights(self, direction: float, clamped: list[str]) -> list[tuple[int, float]]:
        axis = self.directions
        wrapped = math.remainder(direction, 2 * math.pi)
        if axis.size >= 3:
            return _bracket_periodic(axis, wrapped)
        distances = [abs(math.remainder(wrapped - a, 2 * math.pi)) for a in axis]
        nearest = int(np.argmin(distances))
        if distances[nearest] > 1e-6:
            clamped.append("direction")
        return [(nearest, 1.0)]

    def to_json(self) -> dict[str, Any]:
        """The table as a JSON object."""
        return {
            "format": FORMAT, "version": VERSION, "kind": self.kind.value,
            "model": {"name": self.model_name, "urdf": self.urdf, "sha256": self.urdf_sha256},
            "joints": list(self.joints), "efforts": list(self.joints), "states": list(self.states),
            "size_unit": SIZE_UNITS[self.kind],
            "axes": {"size": self.sizes.tolist(), "height": self.heights.tolist(),
                     "direction": self.directions.tolist()},
            "cost": {"control_period": self.control_period, "state_weight": list(self.state_weight),
                     "torque_weight": list(self.torque_weight)},
            "provenance": self.provenance,
            "entries": [e.to_json() for e in self.entries],
        }

    def save(self, path: Path) -> None:
        """Write the table as JSON (atomically)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        tmp.replace(path)


def _index(axis: np.ndarray, value: float, where: str, name: str) -> int:
    matches = np.flatnonzero(np.isclose(axis, value, rtol=0, atol=1e-9))
    if matches.size != 1:
        raise TableError(f"{where}: {name} {value} is not on the table's {name} axis")
    return int(matches[0])


def _bracket(axis: np.ndarray, value: float, name: str, clamped: list[str]) -> list[tuple[int, float]]:
    if not math.isfinite(value):
        raise TableError(f"cannot look up a non-finite {name} ({value})")
    if value < axis[0] or value > axis[-1]:
        clamped.append(name)
    value = min(max(value, axis[0]), axis[-1])
    if axis.size == 1:
        return [(0, 1.0)]
    upper = int(min(max(np.searchsorted(axis, value, side="right"), 1), axis.size - 1))
    lower = upper - 1
    t = (value - axis[lower]) / (axis[upper] - axis[lower])
    return [(lower, 1.0 - t), (upper, t)]


def _bracket_periodic(axis: np.ndarray, value: float) -> list[tuple[int, float]]:
    angles = np.mod(axis, 2 * math.pi)
    order = np.argsort(angles)
    angles = angles[order]
    value = value % (2 * math.pi)
    upper = int(np.searchsorted(angles, value, side="right")) % angles.size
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


def table_from_json(doc: Any, name: str, path: Path | None = None) -> GainTable:
    """Build and validate a table from its JSON object; errors name the file and the field."""
    if not isinstance(doc, dict):
        raise TableError(f"{name}: not a JSON object")
    if doc.get("format") != FORMAT:
        raise TableError(f"{name}: format is {doc.get('format')!r}, expected {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise TableError(f"{name}: version {doc.get('version')!r} is not supported (expected {VERSION})")
    try:
        kind = PushKind(_require(doc, "kind", str, name))
    except ValueError as exc:
        raise TableError(f"{name}: kind must be 'impulse' or 'constant'") from exc
    model = _require(doc, "model", dict, name)
    axes = _require(doc, "axes", dict, name)
    cost = _require(doc, "cost", dict, name)
    entries = []
    for i, raw in enumerate(_require(doc, "entries", list, name)):
        where = f"{name}: entry {i}"
        if not isinstance(raw, dict):
            raise TableError(f"{where}: not a JSON object")
        try:
            entries.append(
                TableEntry(
                    size=float(raw["size"]), height=float(raw["height"]), direction=float(raw["direction"]),
                    gains=np.array(raw["K"], dtype=float), desired=np.array(raw["x_desired"], dtype=float),
                    cost=float(raw["cost"]), converged=bool(raw["converged"]),
                    recovered_paper=bool(raw["recovered_paper"]),
                    recovered_physical=bool(raw["recovered_physical"]), note=str(raw.get("note", "")),
                    blend_above_recovers=_flag(raw, "blend_above_recovers", where),
                )
            )
        except KeyError as exc:
            raise TableError(f"{where}: missing field {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise TableError(f"{where}: malformed value ({exc})") from exc
    try:
        return GainTable(
            kind=kind,
            model_name=str(_require(model, "name", str, name + ": model")),
            urdf=str(_require(model, "urdf", str, name + ": model")),
            urdf_sha256=str(_require(model, "sha256", str, name + ": model")),
            joints=tuple(_require(doc, "joints", list, name)),
            states=tuple(_require(doc, "states", list, name)),
            sizes=np.array(_require(axes, "size", list, name + ": axes"), dtype=float),
            heights=np.array(_require(axes, "height", list, name + ": axes"), dtype=float),
            directions=np.array(_require(axes, "direction", list, name + ": axes"), dtype=float),
            control_period=float(_require(cost, "control_period", (int, float), name + ": cost")),
            state_weight=tuple(float(w) for w in _require(cost, "state_weight", list, name + ": cost")),
            torque_weight=tuple(float(w) for w in _require(cost, "torque_weight", list, name + ": cost")),
            provenance=dict(_require(doc, "provenance", dict, name)),
            entries=tuple(entries),
            path=path,
        )
    except (TypeError, ValueError) as exc:
        raise TableError(f"{name}: malformed axes or cost ({exc})") from exc


def load_table(path: str | Path, model: RobotModel | None = None) -> GainTable:
    """Load and validate a table file; with ``model``, also check it was made for that model."""
    path = Path(path)
    if not path.is_file():
        raise TableError(f"{path}: gain table file not found")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TableError(f"{path}: not valid JSON ({exc})") from exc
    table = table_from_json(doc, str(path), path)
    if model is not None:
        table.check_model(model)
    return table
