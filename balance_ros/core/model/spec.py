"""
Model files (``config/models/*.yaml``): a URDF plus the data that makes it a balancing robot.

A model file names the URDF, the unactuated base joints that carry its root link, the feet
(contacts: a frame, its sole rectangle, friction, whether it can lift), the controlled joints
in effort and state order, passive spring-dampers, the push chain and table heights, the
control period and the cost weights.  Paths are relative to the file.  Every field is
validated on load; errors name the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from balance_ros.core.errors import ConfigError
import numpy as np
import yaml

BASE_JOINT_TYPES = ('prismatic', 'revolute')
UPRIGHT_EFFORTS, LEAST_EFFORT_CHANGE = 'upright_efforts', 'least_effort_change'
LEAN_RULES = (UPRIGHT_EFFORTS, LEAST_EFFORT_CHANGE)
"""How a constant push's lean is found (the model file's ``lean``, core.optimization.statics):
holding the upright efforts, or the statically feasible posture whose efforts differ least from
them."""


@dataclass(frozen=True)
class BaseJoint:
    """One unactuated base joint: a prismatic or revolute joint about a world axis (3,)."""

    name: str
    kind: str
    axis: tuple[float, float, float]


@dataclass(frozen=True)
class ContactSpec:
    """
    A foot: its frame (the sole centre, sole plane z = 0 at rest).

    Sole half-extents along the frame's x and y (m), friction coefficient, and whether it can lift
    off.
    """

    name: str
    frame: str
    half_length: float
    half_width: float
    friction: float
    unilateral: bool


@dataclass(frozen=True)
class SpringSpec:
    """A passive spring-damper on a joint: generalised force −stiffness·q − damping·q̇."""

    joint: str
    stiffness: float
    damping: float


@dataclass(frozen=True)
class ModelSpec:
    """A validated model file."""

    path: Path
    name: str
    urdf: Path
    base_origin: tuple[float, float, float]
    base_joints: tuple[BaseJoint, ...]
    base_armature: float
    contacts: tuple[ContactSpec, ...]
    joints: tuple[str, ...]
    springs: tuple[SpringSpec, ...]
    push_frame: str
    push_contact: str
    push_heights: tuple[float | str, ...]
    control_period: float
    physics_dt: float
    state_weight: tuple[float, ...]
    effort_weight: tuple[float, ...]
    mirror: tuple[tuple[str, str, float], ...] = ()
    """The model's mirror image across the x–z plane: (joint, its mirror joint, sign), one per
    controlled joint; empty when the model is not mirror-symmetric."""
    lean: str = UPRIGHT_EFFORTS
    """The lean rule, one of LEAN_RULES."""

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.physics_dt))


def read_yaml(path: str | Path, kind: str) -> Any:
    """
    Return the parsed YAML of a ``kind`` file (e.g. "model").

    ConfigError naming the file when it is missing or not YAML.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'{path}: {kind} file not found')
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML ({exc})') from exc


def checked_mapping(raw: Any, where: str, required: tuple[str, ...],
                    optional: tuple[str, ...] = ()) -> dict:
    """
    ``raw`` if it is a mapping.

    With every required key and no key beyond the optional ones (ConfigError naming ``where`` and
    the keys otherwise).
    """
    if not isinstance(raw, dict):
        raise ConfigError(f'{where}: must be a mapping')
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f'{where}: missing field(s) {missing}')
    unknown = sorted(set(raw) - set(required) - set(optional))
    if unknown:
        raise ConfigError(
            f'{where}: unknown field(s) {unknown}; known: {sorted(required + optional)}')
    return raw


def _number(raw: Any, where: str, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise ConfigError(f'{where}: {raw!r} is not a finite number')
    if positive and raw <= 0:
        raise ConfigError(f'{where}: {raw!r} must be > 0')
    if nonnegative and raw < 0:
        raise ConfigError(f'{where}: {raw!r} must be >= 0')
    return float(raw)


def _vector(raw: Any, where: str, size: int | None = None,
            nonnegative: bool = False) -> tuple[float, ...]:
    if not isinstance(raw, list) or (size is not None and len(raw) != size):
        raise ConfigError(
            f"{where}: must be a list of {size if size is not None else 'some'} numbers")
    return tuple(_number(v, f'{where}[{i}]', nonnegative=nonnegative) for i, v in enumerate(raw))


def _names(raw: Any, where: str) -> tuple[str, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(n, str) and n for n in raw):
        raise ConfigError(f'{where}: must be a non-empty list of names')
    if len(set(raw)) != len(raw):
        raise ConfigError(f'{where}: names must be distinct, got {raw}')
    return tuple(raw)


def _base(raw: Any, where: str) -> tuple[tuple[float, float, float], tuple[BaseJoint, ...], float]:
    raw = checked_mapping(raw, where, ('origin', 'joints'), ('armature',))
    origin = _vector(raw['origin'], f'{where}.origin', 3)
    if not isinstance(raw['joints'], list):
        raise ConfigError(f'{where}.joints: must be a list')
    joints = []
    for i, joint in enumerate(raw['joints']):
        at = f'{where}.joints[{i}]'
        joint = checked_mapping(joint, at, ('name', 'type', 'axis'))
        if joint['type'] not in BASE_JOINT_TYPES:
            raise ConfigError(f"{at}.type: {joint['type']!r} is not one of {BASE_JOINT_TYPES}")
        axis = np.array(_vector(joint['axis'], f'{at}.axis', 3))
        if abs(np.linalg.norm(axis) - 1.0) > 1e-9:
            raise ConfigError(f'{at}.axis: {axis.tolist()} must be a unit vector')
        joints.append(BaseJoint(str(joint['name']), joint['type'], tuple(float(a) for a in axis)))
    return origin, tuple(joints), _number(raw.get('armature', 0.0), f'{where}.armature',
                                          nonnegative=True)


def _contacts(raw: Any, where: str) -> tuple[ContactSpec, ...]:
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f'{where}: must be a non-empty list of feet')
    contacts = []
    for i, c in enumerate(raw):
        at = f'{where}[{i}]'
        c = checked_mapping(
            c, at, ('name', 'frame', 'half_length', 'half_width', 'friction', 'unilateral'))
        if not isinstance(c['unilateral'], bool):
            raise ConfigError(f'{at}.unilateral: must be true or false')
        contacts.append(
            ContactSpec(str(c['name']), str(c['frame']),
                        _number(c['half_length'], f'{at}.half_length', positive=True),
                        _number(c['half_width'], f'{at}.half_width', positive=True),
                        _number(c['friction'], f'{at}.friction', positive=True), c['unilateral']))
    names = [c.name for c in contacts]
    if len(set(names)) != len(names):
        raise ConfigError(f'{where}: contact names must be distinct, got {names}')
    return tuple(contacts)


def _springs(raw: Any, where: str, joints: tuple[str, ...]) -> tuple[SpringSpec, ...]:
    if not isinstance(raw, dict):
        raise ConfigError(f'{where}: must be a mapping joint -> {{stiffness, damping}}')
    springs = []
    for joint, values in raw.items():
        at = f'{where}.{joint}'
        if joint not in joints:
            raise ConfigError(f'{at}: not a controlled joint {list(joints)}')
        values = checked_mapping(values, at, ('stiffness', 'damping'))
        springs.append(
            SpringSpec(joint, _number(values['stiffness'], f'{at}.stiffness', nonnegative=True),
                       _number(values['damping'], f'{at}.damping', nonnegative=True)))
    return tuple(springs)


def _heights(raw: Any, where: str) -> tuple[float | str, ...]:
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{where}: must be a non-empty list of heights (m) or 'head'")
    return tuple(h if h == 'head' else _number(h, f'{where}[{i}]', positive=True)
                 for i, h in enumerate(raw))


def _mirror(raw: Any, where: str, joints: tuple[str, ...]) -> tuple[tuple[str, str, float], ...]:
    if raw is None:
        return ()
    raw = checked_mapping(raw, where, ('pairs', 'flip'))
    if not isinstance(raw['pairs'], dict) or not isinstance(raw['flip'], list):
        raise ConfigError(
            f'{where}: pairs must map joint -> mirror joint and flip must list joints')
    pairs = {}
    for a, b in raw['pairs'].items():
        for name in (a, b):
            if name not in joints:
                raise ConfigError(
                    f'{where}.pairs: {name!r} is not a controlled joint {list(joints)}')
        pairs[a], pairs[b] = b, a
    missing = [j for j in joints if j not in pairs]
    if missing:
        raise ConfigError(
            f'{where}.pairs: joint(s) {missing} have no mirror (a joint may mirror itself)')
    unknown = [j for j in raw['flip'] if j not in joints]
    if unknown:
        raise ConfigError(f'{where}.flip: {unknown} are not controlled joints')
    return tuple((j, pairs[j], -1.0 if j in raw['flip'] else 1.0) for j in joints)


def load_spec(path: str | Path) -> ModelSpec:
    """Read and validate a model file (ConfigError naming the file and field)."""
    path = Path(path)
    doc = checked_mapping(
        read_yaml(path, 'model'), str(path),
        ('name', 'urdf', 'base', 'contacts', 'joints', 'springs', 'push', 'control', 'cost'),
        ('mirror', 'lean'))
    origin, base_joints, armature = _base(doc['base'], f'{path}: base')
    joints = _names(doc['joints'], f'{path}: joints')
    contacts = _contacts(doc['contacts'], f'{path}: contacts')
    push = checked_mapping(doc['push'], f'{path}: push', ('frame', 'contact', 'heights'))
    if push['contact'] not in [c.name for c in contacts]:
        raise ConfigError(f"{path}: push.contact {push['contact']!r} is not one of the contacts")
    control = checked_mapping(doc['control'], f'{path}: control', ('period', 'physics_dt'))
    period = _number(control['period'], f'{path}: control.period', positive=True)
    physics_dt = _number(control['physics_dt'], f'{path}: control.physics_dt', positive=True)
    ratio = period / physics_dt
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(
            f'{path}: control.period {period} must be an integer multiple of physics_dt '
            f'{physics_dt}'
        )
    cost = checked_mapping(doc['cost'], f'{path}: cost', ('state_weight', 'effort_weight'))
    state_weight = _vector(cost['state_weight'], f'{path}: cost.state_weight', 2 * len(joints),
                           nonnegative=True)
    effort_weight = _vector(cost['effort_weight'], f'{path}: cost.effort_weight', len(joints),
                            nonnegative=True)
    lean = doc.get('lean', UPRIGHT_EFFORTS)
    if lean not in LEAN_RULES:
        raise ConfigError(f'{path}: lean {lean!r} is not one of {LEAN_RULES}')
    if min(effort_weight) <= 0:
        raise ConfigError(
            f'{path}: cost.effort_weight must be > 0 for every effort (LQR needs R > 0)')
    return ModelSpec(path=path, name=str(doc['name']),
                     urdf=(path.parent / str(doc['urdf'])).resolve(), base_origin=origin,
                     base_joints=base_joints, base_armature=armature, contacts=contacts,
                     joints=joints, springs=_springs(doc['springs'] or {}, f'{path}: springs',
                                                     joints), push_frame=str(push['frame']),
                     push_contact=str(push['contact']),
                     push_heights=_heights(push['heights'], f'{path}: push.heights'),
                     control_period=period, physics_dt=physics_dt, state_weight=state_weight,
                     effort_weight=effort_weight, mirror=_mirror(doc.get('mirror'),
                                                                 f'{path}: mirror', joints),
                     lean=lean)
