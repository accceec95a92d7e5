"""
Offline configuration: the file that says how gain tables are made (``config/optimize_*.yaml``).

Paths in the file are relative to the file itself.  Every field is validated on load and
errors name the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import os
from pathlib import Path
from typing import Any

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.push import PushKind
from balance_ros.core.model.robot import load_model, RobotModel
from balance_ros.core.model.spec import read_yaml
from balance_ros.core.optimization.contact_rollout import ContactProblems, ContactRolloutSettings
from balance_ros.core.optimization.optimize import (
    FixedBaseProblems, GainProblems, OptimizerSettings,
)
from balance_ros.core.optimization.rollout import RolloutFactory, RolloutSettings
import numpy as np


@dataclass(frozen=True)
class TableSpec:
    """One table to build: push kind, output file and grid axes."""

    kind: PushKind
    output: Path
    sizes: tuple[float, ...]
    heights: tuple[float, ...]
    directions: tuple[float, ...]


@dataclass(frozen=True)
class OptimizeConfig:
    """
    Everything ``balance-optimize`` needs.

    The robot is either a fixed-base URDF (``urdf``, ``push_frame``: the sagittal model's fast
    rollouts, :class:`RolloutSettings`) or a contact model file (``model_file``: any model,
    :class:`ContactRolloutSettings`, timing and cost weights from the model file).
    """

    path: Path
    urdf: Path
    push_frame: str
    rollout: RolloutSettings | ContactRolloutSettings
    optimizer: OptimizerSettings
    tables: tuple[TableSpec, ...]
    workers: int
    model_file: Path | None = None

    def load_model(self) -> RobotModel | ContactRobot:
        """Return the robot model named by the config."""
        if self.model_file is not None:
            return load_robot(self.model_file)
        return load_model(self.urdf, self.push_frame)

    def problems(self) -> GainProblems:
        """Return the optimiser's rollouts of the config's robot."""
        if self.model_file is not None:
            return ContactProblems(self.load_model(), self.rollout)
        return FixedBaseProblems(RolloutFactory(self.load_model(), self.rollout))

    def table(self, kind: PushKind) -> TableSpec:
        """Return the spec of the table of a push kind."""
        for spec in self.tables:
            if spec.kind is kind:
                return spec
        raise ConfigError(f'{self.path}: no {kind.value} table configured')


def _settings(cls: type, raw: Any, where: str) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f'{where}: must be a mapping')
    known = {f.name: f for f in fields(cls)}
    unknown = set(raw) - set(known)
    if unknown:
        raise ConfigError(f'{where}: unknown field(s) {sorted(unknown)}; known: {sorted(known)}')
    values = {}
    for name, value in raw.items():
        optional = 'None' in str(known[name].type)
        values[name] = None if value is None and optional else _coerce(
            known[name].default, value, f'{where}.{name}')
    try:
        return cls(**values)
    except (TypeError, ConfigError) as exc:
        raise ConfigError(f'{where}: {exc}') from exc


def _coerce(default: Any, value: Any, where: str) -> Any:
    """Convert a YAML value to the type of the field's default (floats, ints, nested tuples)."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or float(value) != int(float(value)):
                raise TypeError
            return int(float(value))
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        if isinstance(default, tuple):
            if not isinstance(value, list):
                raise TypeError
            return tuple(
                _coerce((), v, where) if isinstance(v, list) else _coerce(0.0, v, where)
                for v in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f'{where}: {value!r} is not a valid {type(default).__name__}') from exc
    return value


def _axis(raw: Any, where: str, head: float) -> tuple[float, ...]:
    """
    Return a list of numbers, or {start, stop, step}.

    The word 'head' stands for the head height.
    """
    if isinstance(raw, dict):
        try:
            start, stop, step = float(raw['start']), float(raw['stop']), float(raw['step'])
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f'{where}: a range needs numeric start, stop and step') from exc
        if step <= 0 or stop < start:
            raise ConfigError(f'{where}: range needs step > 0 and stop >= start')
        return tuple(float(v) for v in np.round(np.arange(start, stop + step / 2, step), 9))
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f'{where}: must be a non-empty list or a {{start, stop, step}} range')
    values = []
    for v in raw:
        if v == 'head':
            values.append(head)
        elif isinstance(v, (int, float)):
            values.append(float(v))
        else:
            raise ConfigError(f'{where}: {v!r} is not a number')
    if any(b <= a for a, b in zip(values, values[1:])):
        raise ConfigError(f'{where}: values must be strictly increasing')
    return tuple(values)


def load_optimize_config(path: str | Path) -> OptimizeConfig:
    """Read and validate an optimisation config file."""
    path = Path(path)
    doc = read_yaml(path, 'config')
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: must be a mapping')
    for key in ('model', 'rollout', 'optimizer', 'tables'):
        if key not in doc:
            raise ConfigError(f"{path}: missing section '{key}'")
    base = path.parent
    model_doc = doc['model']
    if not isinstance(model_doc, dict) or ('urdf' in model_doc) == ('file' in model_doc):
        raise ConfigError(
            f"{path}: model needs either 'urdf' (fixed base) or 'file' (a model file)")
    model_file = None
    if 'file' in model_doc:
        model_file = (base / model_doc['file']).resolve()
        model = load_robot(model_file)
        urdf, push_frame = model.spec.urdf, model.spec.push_frame
        rollout = _settings(ContactRolloutSettings, doc['rollout'], f'{path}: rollout')
    else:
        urdf = (base / model_doc['urdf']).resolve()
        push_frame = str(model_doc.get('push_frame', 'head'))
        model = load_model(urdf, push_frame)
        rollout = _settings(RolloutSettings, doc['rollout'], f'{path}: rollout')
        if len(rollout.state_weight) != model.nx or len(rollout.torque_weight) != model.nq:
            raise ConfigError(
                f'{path}: rollout weights need {model.nx} state and {model.nq} torque entries for '
                f'{model.name}'
            )
    optimizer = _settings(OptimizerSettings, doc['optimizer'], f'{path}: optimizer')
    if not isinstance(doc['tables'], list) or not doc['tables']:
        raise ConfigError(f'{path}: tables must be a non-empty list')
    tables = []
    head = model.head_height()
    for i, raw in enumerate(doc['tables']):
        where = f'{path}: tables[{i}]'
        if not isinstance(raw, dict):
            raise ConfigError(f'{where}: must be a mapping')
        try:
            kind = PushKind(raw.get('kind'))
        except ValueError as exc:
            raise ConfigError(f"{where}: kind must be 'impulse' or 'constant'") from exc
        if 'output' not in raw:
            raise ConfigError(f"{where}: missing 'output'")
        sizes = _axis(raw.get('sizes'), f'{where}.sizes', head)
        if sizes[0] < 0:
            raise ConfigError(f'{where}.sizes: sizes must be >= 0 (directions give the sign)')
        tables.append(TableSpec(
            kind, (base / raw['output']).resolve(), sizes,
            _axis(raw.get('heights'), f'{where}.heights', head),
            _axis(raw.get('directions'), f'{where}.directions', head),
        ))
    workers = doc.get('workers', os.cpu_count() or 1)
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f'{path}: workers must be a positive integer')
    return OptimizeConfig(path, urdf, push_frame, rollout, optimizer, tuple(tables), workers,
                          model_file)
