"""
The suite's topic names and how values are packed into standard messages (ROS-free).

Pushes travel as wrenches: a horizontal force F (world frame) acting on the body at height h
has, about the sole origin, the moment p × F with p = (0, 0, h), so (F, M) encodes size,
direction and height in a plain ``geometry_msgs/WrenchStamped``.  Gain matrices travel as
``std_msgs/Float64MultiArray`` whose two layout dimensions are labelled with the effort and
state names; the push estimate is a ``Float64MultiArray`` whose one dimension is labelled
with its field names.  Nodes only convert these to and from messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import direction_vector, PushKind, vector_direction
import numpy as np

CLOCK = '/clock'
JOINT_STATES = '/joint_states'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
PUSH_REQUEST = '/push/request'
PUSH_APPLIED = '/push/applied'
PUSH_ESTIMATE = '/push/estimate'
PUSH_ESTIMATE_WRENCH = '/push/estimate/wrench'
GAINS = '/gain_scheduler/gains'
DESIRED_STATE = '/gain_scheduler/desired_state'
EFFORT_COMMANDS = '/effort_controller/commands'
DIAGNOSTICS = '/diagnostics'
RESET_SERVICE = '/simulator/reset'

SUITE_TOPICS: dict[str, str] = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    PUSH_REQUEST: WRENCH_STAMPED,
    PUSH_APPLIED: WRENCH_STAMPED,
    PUSH_ESTIMATE: 'std_msgs/msg/Float64MultiArray',
    PUSH_ESTIMATE_WRENCH: WRENCH_STAMPED,
    GAINS: 'std_msgs/msg/Float64MultiArray',
    DESIRED_STATE: 'sensor_msgs/msg/JointState',
    EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}
"""Every topic of the suite but the feet's, and its type (:func:`suite_topics` adds the feet)."""


def foot_wrench_topic(contact: str) -> str:
    """
    Return the default wrench topic of a foot.

    ``/<contact name>/wrench`` (``/foot/wrench`` for the sagittal foot).
    """
    return f'/{contact}/wrench'


def suite_topics(foot_topics: Sequence[str]) -> dict[str, str]:
    """Every topic of a suite whose feet publish on ``foot_topics``, and its type."""
    topics = dict(SUITE_TOPICS)
    topics.update((topic, WRENCH_STAMPED) for topic in foot_topics)
    return topics


@dataclass(frozen=True)
class PushWrench:
    """A horizontal push as size (N), height (m) and direction (rad), or no push."""

    force: float
    height: float
    direction: float

    def to_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """Force (world) and moment about the sole origin."""
        f = self.force * direction_vector(self.direction)
        return f, np.cross(np.array([0.0, 0.0, self.height]), f)

    @staticmethod
    def from_wrench(force: np.ndarray, moment: np.ndarray, min_force: float = 1e-9) -> PushWrench:
        """Invert :meth:`to_wrench`; below ``min_force`` the push is zero (height 0)."""
        f = np.asarray(force, dtype=float)
        m = np.asarray(moment, dtype=float)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(m))):
            raise ConfigError(f'push wrench is not finite: force {f}, moment {m}')
        size = float(math.hypot(f[0], f[1]))
        if not math.isfinite(size):
            raise ConfigError(f'push force {f.tolist()} N is too large: its size overflows')
        if size < min_force:
            return PushWrench(0.0, 0.0, 0.0)
        # M = h ez × F = h (-Fy, Fx, 0)  =>  h = M · (ez × u) / |F| with u = F / |F| (no |F|²,
        # which overflows)
        unit = f / size
        height = float((-m[0] * unit[1] + m[1] * unit[0]) / size)
        if not math.isfinite(height):
            raise ConfigError(
                f'push moment {m.tolist()} N*m is too large for force {f.tolist()} N: the height '
                'overflows'
            )
        return PushWrench(size, height, vector_direction(f))


def gain_labels(joints: tuple[str, ...], states: tuple[str, ...]) -> tuple[str, str]:
    """Layout labels of a gains message: ``efforts=a,b`` and ``states=a.position,…``."""
    return 'efforts=' + ','.join(joints), 'states=' + ','.join(states)


STAMP_LABEL = 'stamp_ns='
MAX_STAMP_DIGITS = 19
"""Digits of the longest stamp label: builtin_interfaces/Time spans less than 10¹⁹ ns."""
"""Label prefix of a gains message's optional third layout dimension (size 1): the stamp, in
whole nanoseconds, of the schedule the gains belong to (the desired state stamped the same)."""


def stamp_seconds(sec: int, nanosec: int) -> float:
    """
    Return a builtin_interfaces/Time (sec, nanosec) in seconds: the one conversion every node uses.

    Total over what the message can hold (int32 sec, uint32 nanosec): a negative ``sec`` gives a
    time before 0 and ``nanosec`` ≥ 10⁹ carries into the seconds, as rclpy's ``Time.from_msg``
    does (which refuses negative times); consumers that need a time in :data:`TIME_RANGE` check it
    with :func:`check_time`.  The whole nanoseconds are scaled once, so the value is rclpy's
    ``Time.from_msg(stamp).nanoseconds * 1e-9`` to the bit.
    """
    return (sec * 1_000_000_000 + nanosec) * 1e-9


TIME_RANGE = (0.0, 2.0**31)
"""The stamps (s) that are times: from 0 to the end of builtin_interfaces/Time's int32 seconds."""


def check_time(seconds: float, what: str) -> float:
    """``seconds`` if it is a time in :data:`TIME_RANGE`, else ConfigError naming ``what``."""
    if not TIME_RANGE[0] <= seconds < TIME_RANGE[1]:
        raise ConfigError(f'{what} {seconds} s is not a time between 0 and 2^31 s')
    return seconds


def stamp_label(nanoseconds: int) -> str:
    """Return the gains layout label of a schedule stamp (whole nanoseconds)."""
    return f'{STAMP_LABEL}{int(nanoseconds)}'


def parse_stamp_label(label: str) -> float:
    """Return the stamp (s, as :func:`stamp_seconds` gives it) of a ``stamp_ns=<int>`` label."""
    text = label[len(STAMP_LABEL):] if label.startswith(STAMP_LABEL) else ''
    # ASCII digits only (str.isdigit takes '²', which int() refuses), and few enough for a float
    if not (text.isascii() and text.isdigit() and len(text) <= MAX_STAMP_DIGITS):
        raise ConfigError(f'gains layout label {label[:80]!r} is not {STAMP_LABEL}<nanoseconds> '
                          f'(at most {MAX_STAMP_DIGITS} digits)')
    nanoseconds = int(text)
    return stamp_seconds(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def parse_gain_labels(labels: tuple[str, str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Effort and state names from a gains message's layout labels."""
    names = []
    for label, prefix in zip(labels, ('efforts=', 'states=')):
        if not label.startswith(prefix):
            raise ConfigError(f'gains layout label {label!r} does not start with {prefix!r}')
        names.append(tuple(label[len(prefix):].split(',')))
    return names[0], names[1]


ESTIMATE_FIELDS = ('stamp', 'kind', 'size', 'height', 'direction', 'force', 'impulse', 'elapsed')
"""Fields of the push estimate, in order: source stamp (s), kind (0 none, 1 impulse,
2 constant), size (N·s for impulses, N for constant pushes), height (m), direction (rad),
current force (N), impulse so far (N·s), time since onset (s)."""
ESTIMATE_LABEL = 'push=' + ','.join(ESTIMATE_FIELDS)
KIND_CODES = {None: 0.0, PushKind.IMPULSE: 1.0, PushKind.CONSTANT: 2.0}


@dataclass(frozen=True)
class PushEstimate:
    """What the estimator believes about the current (or last) push."""

    stamp: float
    kind: PushKind | None
    size: float
    height: float
    direction: float
    force: float
    impulse: float
    elapsed: float

    def to_array(self) -> list[float]:
        """Values in ESTIMATE_FIELDS order."""
        return [self.stamp, KIND_CODES[self.kind], self.size, self.height, self.direction,
                self.force, self.impulse, self.elapsed]

    @staticmethod
    def from_array(label: str, values: list[float]) -> PushEstimate:
        """Decode by the layout label, so field order is never assumed."""
        if not label.startswith('push='):
            raise ConfigError(f"push estimate label {label!r} does not start with 'push='")
        names = label[len('push='):].split(',')
        if len(names) != len(values) or len(
                set(names)) != len(names) or set(ESTIMATE_FIELDS) - set(names):
            raise ConfigError(
                f'push estimate has fields {names[:20]} and {len(values)} values (each of '
                f'{list(ESTIMATE_FIELDS)} once)')
        field = dict(zip(names, values))
        if not all(math.isfinite(v) for v in field.values()):
            raise ConfigError(f'push estimate has non-finite values: {field}')
        kinds = {code: kind for kind, code in KIND_CODES.items()}
        if field['kind'] not in kinds:
            raise ConfigError(f"push estimate kind {field['kind']} is not 0, 1 or 2")
        return PushEstimate(field['stamp'], kinds[field['kind']], field['size'], field['height'],
                            field['direction'], field['force'], field['impulse'], field['elapsed'])
