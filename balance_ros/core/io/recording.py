"""
Recording and replaying the suite's topics (ROS-free).

Recorder topic selection and message types, push scenarios turned into push bags, and a push bag's
schedule replayed against sim time.

Times are integer nanoseconds throughout, so shifted stamps and due times are exact.
A push bag (``docs/nodes.md``) holds ``/push/request`` WrenchStamped messages whose stamps are
seconds from the scenario start; the player shifts them to absolute sim time.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
import math
import os
from pathlib import Path
import re
from typing import Any

from balance_ros.core.errors import BagError, BalanceError, ConfigError
from balance_ros.core.io.bag_io import (
    BagReader, BagWriter, deserialize, message_type, normalize_type_name, QosProfile, serialize,
)
from balance_ros.core.io.interfaces import (
    DESIRED_STATE, foot_wrench_topic, GAINS, PUSH_REQUEST, PushWrench, SUITE_TOPICS,
    WRENCH_STAMPED,
)
from balance_ros.core.model.push import IMPULSE_DURATION, Push, PushKind
from balance_ros.core.settings import NON_NEGATIVE, POSITIVE, Range, require, setting, Settings
import yaml

PUSH_FRAME = 'world'
"""Frame of every push request (forces in the world frame, moments about the sole origin)."""
NS = 1_000_000_000

SUITE_QOS = QosProfile(reliability='reliable', durability='volatile', history='keep_last',
                       depth=1000)
"""What the suite's publishers offer (``nodes.common.RELIABLE``): a reliable history of 1 s at
1 kHz, so a subscriber (the recorder flushing its bag, a process starved of CPU) may stall that
long without losing a message (a history of 100 lost estimates in a loaded CI run)."""
LATCHED_QOS = QosProfile(reliability='reliable', durability='transient_local', history='keep_last',
                         depth=SUITE_QOS.depth)
"""What the gains and desired-state publishers offer (``nodes.common.LATCHED``): a late subscriber
gets the newest (as many as its own depth; the controller pairs them by stamp), and the history of
the other topics, 1 s at 1 kHz, lets the recorder stall as long without losing one (a history of
one lost 25 of 3819 desired states in a CI run, one of 100 lost 90 of 2929 at 1 kHz)."""
LATCHED_TOPICS = frozenset({GAINS, DESIRED_STATE})


def to_ns(seconds: float) -> int:
    """Seconds as integer nanoseconds (rounded)."""
    return round(seconds * NS)


def stamp_to_ns(sec: int, nanosec: int) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return sec * NS + nanosec


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """Integer nanoseconds as (sec, nanosec) of a builtin_interfaces/Time."""
    return ns // NS, ns % NS


# --------------------------------------------------------------------------- recorder


def offered_qos(topic: str) -> QosProfile:
    """Return the QoS the suite's publisher of a topic offers, as recorded in the bag metadata."""
    return LATCHED_QOS if topic in LATCHED_TOPICS else SUITE_QOS


def parse_topics(entries: tuple[str, ...] | None) -> dict[str, str]:
    """
    Topic name -> type from the recorder's ``topics`` parameter; empty or None.

    Every suite topic but the feet's wrenches (their names depend on the model: give them with
    their type).

    An entry is a suite topic (``/joint_states``) or any topic with its type
    (``/my/topic:std_msgs/msg/Float64``, ``/left_foot/wrench:geometry_msgs/msg/WrenchStamped``).
    """
    if not entries:
        return dict(SUITE_TOPICS)
    require(isinstance(entries, tuple) and all(isinstance(e, str) for e in entries),
            'topics', entries, 'must be a list of topic names')
    topics: dict[str, str] = {}
    for entry in entries:
        name, _, type_name = entry.partition(':')
        require(name.startswith('/') and len(name) > 1, 'topics', entry,
                "each entry must be an absolute topic name, optionally ':pkg/msg/Type'")
        require(name not in topics, 'topics', entry, 'lists a topic twice')
        if type_name:
            try:
                topics[name] = normalize_type_name(type_name)
            except BagError as exc:
                raise ConfigError(f"parameter 'topics' entry {entry!r}: {exc}") from exc
        else:
            require(name in SUITE_TOPICS, 'topics', entry,
                    f"is not a suite topic ({', '.join(SUITE_TOPICS)}); give its type as "
                    "'/name:pkg/msg/Type'")
            topics[name] = SUITE_TOPICS[name]
    return topics


def message_class(type_name: str) -> type:
    """
    Return the generated Python class.

    Of a message type (``pkg/msg/Type`` -> ``pkg.msg.Type``).
    """
    pkg, _, name = normalize_type_name(type_name).split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f'message type {type_name}: no class {name} in Python package '
                          f'{pkg}.msg ({exc})') from exc


@dataclass(frozen=True)
class RecorderSettings(Settings):
    """Parameters of the recorder node."""

    output: str = setting('out/run_bag', 'bag directory to write; a relative path is relative to '
                                         'the current directory')
    overwrite: bool = setting(
        False, 'replace an existing bag at output (anything else there is refused)')
    topics: tuple[str, ...] | None = setting(
        (*SUITE_TOPICS, f"{foot_wrench_topic('foot')}:{WRENCH_STAMPED}"),
        "topics to record: suite topic names, or '/name:pkg/msg/Type' for others (the feet's "
        "wrenches); an empty list records every suite topic but the feet's wrenches")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.output, str) and self.output.strip() != '', 'output', self.output,
                'must name a bag directory')
        require(isinstance(self.overwrite, bool), 'overwrite', self.overwrite,
                'must be true or false')
        parse_topics(self.topics)

    def topic_types(self) -> dict[str, str]:
        """Return the topics to record and their types."""
        return parse_topics(self.topics)

    def output_path(self) -> Path:
        """Return the bag directory, made absolute against the current directory."""
        return Path(os.path.abspath(os.path.expanduser(self.output)))


# --------------------------------------------------------------------------- push requests


@dataclass(frozen=True)
class PushRequest:
    """One push request: the wrench to apply from ``stamp_ns`` on (held until the next request)."""

    stamp_ns: int
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    frame_id: str = PUSH_FRAME

    @staticmethod
    def of(stamp_ns: int, push: PushWrench) -> PushRequest:
        """Return a request applying a push (a zero PushWrench ends one)."""
        force, torque = push.to_wrench()
        return PushRequest(stamp_ns, _vector(force), _vector(torque))

    def shifted(self, offset_ns: int) -> PushRequest:
        """Return the same request stamped ``offset_ns`` later."""
        return PushRequest(self.stamp_ns + offset_ns, self.force, self.torque, self.frame_id)

    def to_message(self) -> Any:
        """Return the request as a rosbags WrenchStamped (for writing bags)."""
        sec, nanosec = ns_to_stamp(self.stamp_ns)
        stamp = message_type('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec)
        vector = message_type('geometry_msgs/msg/Vector3')
        wrench = message_type('geometry_msgs/msg/Wrench')(force=vector(*self.force),
                                                          torque=vector(*self.torque))
        header = message_type('std_msgs/msg/Header')(stamp=stamp, frame_id=self.frame_id)
        return message_type(WRENCH_STAMPED)(header=header, wrench=wrench)


def _vector(values: Any) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return x, y, z


def load_push_schedule(bag: Path, topic: str = PUSH_REQUEST) -> tuple[PushRequest, ...]:
    """
    Return the requests of a push bag's ``topic``, in order.

    BagError if missing, mistyped or empty.
    """
    reader = BagReader(bag)
    reader.require_topic(topic, WRENCH_STAMPED)
    requests = []
    for i, record in enumerate(reader.messages([topic])):
        msg = deserialize(record.data, record.type_name)
        request = PushRequest(
            stamp_to_ns(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)),
            _vector((msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)),
            _vector((msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z)),
            str(msg.header.frame_id))
        if not all(math.isfinite(v) for v in request.force + request.torque):
            raise BagError(f'bag {bag}: {topic} message {i} has a non-finite wrench')
        if requests and request.stamp_ns < requests[-1].stamp_ns:
            raise BagError(
                f'bag {bag}: {topic} message {i} is stamped before the one preceding it')
        requests.append(request)
    if not requests:
        raise BagError(f'bag {bag} has no messages on {topic}')
    return tuple(requests)


# --------------------------------------------------------------------------- push player


@dataclass(frozen=True)
class PlayerSettings(Settings):
    """Parameters of the push_player node."""

    bag: str = setting(
        'bags/impulse_series', 'push bag directory: absolute, or relative to the '
        'current directory, else to the package share directory')
    topic: str = setting(PUSH_REQUEST, 'topic of the requests, in the bag and published')
    start_delay: float = setting(
        1.0, 'sim seconds from the start (the first /clock seen with a '
        "subscriber present) to the scenario's time zero", NON_NEGATIVE)
    lead_time: float = setting(0.5, 'publish each request this many sim seconds before its stamp',
                               NON_NEGATIVE)
    exit_when_done: bool = setting(
        True, "exit (code 0) once the last request's stamp plus tail has passed", dynamic=True)
    tail: float = setting(0.0, "sim seconds to keep running after the last request's stamp",
                          NON_NEGATIVE)
    wait_timeout: float = setting(
        5.0, 'wall seconds of waiting for the subscribers and /clock before '
        'reporting it (the player keeps waiting)', POSITIVE, dynamic=True)
    min_subscribers: int = setting(
        1, 'the playback starts once the topic has this many matched subscribers: 2 for the '
        'simulator and a recorder, so the bag of the run holds every request', Range(1),
        dynamic=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.bag, str) and self.bag.strip() != '', 'bag', self.bag,
                'must name a push bag directory')
        require(isinstance(self.topic, str) and self.topic.startswith('/') and len(self.topic) > 1,
                'topic', self.topic, 'must be an absolute topic name')
        require(isinstance(self.exit_when_done, bool), 'exit_when_done', self.exit_when_done,
                'must be true or false')


@dataclass(frozen=True)
class Tick:
    """What one clock reading means for the playback."""

    due: tuple[PushRequest, ...]
    """Requests to publish now, in order (stamped in absolute sim time)."""
    late: int
    """How many of them are already at or past their stamp (the simulator applies them at once)."""
    backwards: bool
    """The clock went back since the previous tick (e.g. a simulator reset)."""
    done: bool
    """Every request is published and the last stamp plus the tail has passed."""


class PushPlayback:
    """
    When to publish each request of a push schedule, against sim time in nanoseconds.

    ``start(now)`` anchors the scenario's time zero at ``now + start_delay``; afterwards each
    ``tick(now)`` returns the requests whose stamp minus ``lead_time`` has been reached.
    """

    def __init__(self, requests: tuple[PushRequest, ...], settings: PlayerSettings) -> None:
        """Play ``requests`` (stamps from the scenario start) with the player's timing settings."""
        if not requests:
            raise BagError('a push schedule needs at least one request')
        self._requests = requests
        self._start_delay_ns = to_ns(settings.start_delay)
        self._lead_ns = to_ns(settings.lead_time)
        self._tail_ns = to_ns(settings.tail)
        self._shifted: tuple[PushRequest, ...] = ()
        self._next = 0
        self._last_ns = 0

    @property
    def started(self) -> bool:
        """Whether start() has anchored the schedule."""
        return bool(self._shifted)

    @property
    def remaining(self) -> int:
        """Return requests not yet due."""
        return len(self._requests) - self._next

    def start(self, now_ns: int) -> tuple[PushRequest, ...]:
        """Anchor the scenario start at ``now_ns + start_delay``; returns the shifted schedule."""
        if self.started:
            raise RuntimeError('push playback already started')
        offset = now_ns + self._start_delay_ns
        self._shifted = tuple(r.shifted(offset) for r in self._requests)
        self._last_ns = now_ns
        return self._shifted

    def tick(self, now_ns: int) -> Tick:
        """Return the requests due at sim time ``now_ns`` (each returned once)."""
        if not self.started:
            raise RuntimeError('push playback ticked before start()')
        backwards = now_ns < self._last_ns
        self._last_ns = now_ns
        first = self._next
        shifted = self._shifted
        while self._next < len(shifted) and shifted[self._next].stamp_ns - self._lead_ns <= now_ns:
            self._next += 1
        due = shifted[first:self._next]
        done = self._next == len(shifted) and now_ns >= shifted[-1].stamp_ns + self._tail_ns
        return Tick(due, sum(r.stamp_ns <= now_ns for r in due), backwards, done)


# --------------------------------------------------------------------------- scenarios

DIRECTIONS = {'forward': 0.0, 'backward': math.pi, 'left': -math.pi / 2, 'right': math.pi / 2}
"""Push directions by name: forward +x, backward −x, left +y, right −y (0 forward, clockwise
from above positive)."""
_PUSH_FIELDS = frozenset({'kind', 'size', 'height', 'direction', 'start', 'duration'})
_NAME = re.compile(r'^[A-Za-z0-9_][A-Za-z0-9_.-]*$')


@dataclass(frozen=True)
class Scenario:
    """
    A named sequence of pushes followed by recovery time.

    Pushes are in time order and do not overlap; a push starting exactly when the previous
    one ends replaces it without a zero request in between.
    """

    name: str
    description: str
    pushes: tuple[Push, ...]
    recovery: float

    @property
    def duration(self) -> float:
        """Seconds from the scenario start to the end of the recovery time."""
        last = self.pushes[-1]
        return last.start + last.length + self.recovery

    def requests(self) -> tuple[PushRequest, ...]:
        """Start and end requests of every push, then a zero request at the scenario's end."""
        zero = PushWrench(0.0, 0.0, 0.0)
        requests: list[PushRequest] = []
        for push in self.pushes:
            start = to_ns(push.start)
            if requests and requests[-1].stamp_ns == start:
                requests.pop()  # the previous push's end: this push replaces it at once
            requests.append(
                PushRequest.of(start, PushWrench(push.force, push.height, push.direction)))
            requests.append(PushRequest.of(start + to_ns(push.length), zero))
        end = to_ns(self.duration)
        if end > requests[-1].stamp_ns:
            requests.append(PushRequest.of(end, zero))
        return tuple(requests)

    def custom_data(self, source: str) -> dict[str, str]:
        """Return the bag metadata's custom_data: what the bag holds and where it came from."""
        pushes = [{
            'kind': p.kind.value, 'size': p.size, 'height': round(p.height, 6), 'direction':
            round(p.direction, 6), 'start': p.start, 'duration': round(p.length, 6)
        } for p in self.pushes]
        return {
            'scenario':
            self.name, 'description':
            self.description, 'pushes':
            yaml.safe_dump(pushes, default_flow_style=True, sort_keys=False,
                           width=1 << 16).strip(), 'recovery':
            repr(self.recovery), 'duration':
            repr(round(self.duration, 9)), 'stamps':
            'seconds from the scenario start (push_player shifts them to sim time)', 'generator':
            f'balance-make-bags from {source}',
        }


def write_scenario_bag(scenario: Scenario, directory: Path, source: str,
                       overwrite: bool = False) -> Path:
    """Write a scenario as a push bag (log time = stamp); returns the bag directory."""
    with BagWriter(directory, overwrite=overwrite,
                   custom_data=scenario.custom_data(source)) as writer:
        writer.add_topic(PUSH_REQUEST, WRENCH_STAMPED, SUITE_QOS)
        for request in scenario.requests():
            writer.write(PUSH_REQUEST, serialize(request.to_message(), WRENCH_STAMPED),
                         request.stamp_ns)
    return directory


def load_scenarios(path: str | Path) -> tuple[Scenario, ...]:
    """Read and validate a push scenario file; errors name the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'{path}: scenario file not found')
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f'{path}: not valid YAML ({exc})') from exc
    if not isinstance(
            doc, dict) or not {'model', 'scenarios'} <= set(doc) <= {'model', 'demo', 'scenarios'}:
        raise ConfigError(
            f"{path}: must be a mapping with 'model', 'scenarios' and optionally 'demo'")
    head = _head_height(path, doc['model'])
    scenarios = doc['scenarios']
    if not isinstance(scenarios, dict) or not scenarios:
        raise ConfigError(f'{path}: scenarios must be a non-empty mapping of name -> scenario')
    loaded = tuple(
        _scenario(str(name), raw, f'{path}: scenarios.{name}', head)
        for name, raw in scenarios.items())
    demo = doc.get('demo')
    if demo is not None and demo not in scenarios:
        raise ConfigError(f'{path}: demo: {demo!r} is not one of its scenarios')
    return loaded


def scenario_header(path: str | Path) -> tuple[Path, str | None]:
    """
    Return a scenario file's model file (resolved) and its demo scenario (or None).

    Without loading the model.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f'{path}: cannot read the scenario file ({exc})') from exc
    if not isinstance(doc, dict) or not isinstance(doc.get('model'), str):
        raise ConfigError(f'{path}: model must name a model file (relative to the file)')
    return (path.parent / doc['model']).resolve(), doc.get('demo')


def _head_height(path: Path, raw: Any) -> float:
    """Upright height of the model's push frame: what 'head' stands for."""
    if not isinstance(raw, str):
        raise ConfigError(
            f'{path}: model must name a model file (relative to the file), e.g. '
            'models/sagittal.yaml'
        )
    # Imported here: the model needs Pinocchio, which the nodes using this module never do.
    from balance_ros.core.model.contact_robot import load_robot

    try:
        robot = load_robot((path.parent / raw).resolve())
    except BalanceError as exc:
        raise ConfigError(f'{path}: model: {exc}') from exc
    return robot.head_height()


def _scenario(name: str, raw: Any, where: str, head: float) -> Scenario:
    if not _NAME.match(name):
        raise ConfigError(f'{where}: a scenario name must be a plain directory name')
    if not isinstance(raw, dict) or set(raw) - {'description', 'pushes', 'recovery'}:
        raise ConfigError(f'{where}: must be a mapping of description, pushes and recovery')
    pushes_raw = raw.get('pushes')
    if not isinstance(pushes_raw, list) or not pushes_raw:
        raise ConfigError(f'{where}.pushes: must be a non-empty list')
    pushes: list[Push] = []
    for i, push_raw in enumerate(pushes_raw):
        push = _push(push_raw, f'{where}.pushes[{i}]', head)
        if pushes and to_ns(push.start) < to_ns(pushes[-1].start + pushes[-1].length):
            raise ConfigError(f'{where}.pushes[{i}].start: {push.start} s is before the previous '
                              f'push ends ({pushes[-1].start + pushes[-1].length:g} s)')
        pushes.append(push)
    recovery = _number(raw.get('recovery'), f'{where}.recovery', minimum=0.0)
    description = raw.get('description', '')
    if not isinstance(description, str):
        raise ConfigError(f'{where}.description: must be text')
    return Scenario(name, description.strip(), tuple(pushes), recovery)


def _push(raw: Any, where: str, head: float) -> Push:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: must be a mapping of {', '.join(sorted(_PUSH_FIELDS))}")
    unknown = set(raw) - _PUSH_FIELDS
    if unknown:
        raise ConfigError(
            f'{where}: unknown field(s) {sorted(unknown)}; known: {sorted(_PUSH_FIELDS)}')
    try:
        kind = PushKind(raw.get('kind'))
    except ValueError as exc:
        raise ConfigError(
            f"{where}.kind: must be 'impulse' or 'constant', got {raw.get('kind')!r}") from exc
    if kind is PushKind.IMPULSE:
        if 'duration' in raw:
            raise ConfigError(
                f'{where}.duration: an impulse lasts {IMPULSE_DURATION} s; give no duration')
        duration = math.inf
    else:
        duration = _number(raw.get('duration'), f'{where}.duration', minimum=0.0, strict=True)
    height = head if raw.get('height') == 'head' else _number(
        raw.get('height'), f'{where}.height', minimum=0.0, strict=True, word="'head'")
    direction_raw = raw.get('direction', 'forward')
    direction = DIRECTIONS[direction_raw] if direction_raw in DIRECTIONS else _number(
        direction_raw, f'{where}.direction', word=', '.join(f"'{name}'" for name in DIRECTIONS))
    return Push(kind, _number(raw.get('size'), f'{where}.size', minimum=0.0, strict=True), height,
                direction, _number(raw.get('start'), f'{where}.start', minimum=0.0), duration)


def _number(value: Any, where: str, minimum: float = -math.inf, strict: bool = False,
            word: str = '') -> float:
    """
    Return a finite number (> minimum if strict, else >= minimum).

    ``word`` names accepted words.
    """
    alternatives = f' or {word}' if word else ''
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{where}: must be a finite number{alternatives}, got {value!r}')
    if value < minimum or (strict and value == minimum):
        raise ConfigError(f"{where}: must be {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return float(value)
