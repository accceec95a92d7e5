"""ROS-free rosbag2 (MCAP storage) bag I/O.

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata version 9, the ROS 2
Jazzy format) and one ``<dirname>_0.mcap`` file laid out like rosbag2's MCAP storage
plugin writes it (profile ``ros2``, ``cdr`` messages, ``ros2msg`` schemas, channel
metadata ``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record).
``ros2 bag info/play``, the ``rosbags`` reader and Foxglove open these bags.

The writer and reader only move CDR bytes; :func:`serialize` / :func:`deserialize` convert
between bytes and ``rosbags`` message dataclasses for offline tools and tests.
This module must never import rclpy.
"""

from __future__ import annotations

import contextlib
import functools
import heapq
import json
import os
import re
import shutil
import struct
import sys
import threading
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Literal

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter

from balance_ros.core.errors import BagError

__all__ = [
    'BagMessage',
    'BagReader',
    'BagWriter',
    'QosProfile',
    'deserialize',
    'message_definition',
    'message_type',
    'normalize_type_name',
    'serialize',
]

METADATA_VERSION = 9
"""rosbag2 metadata version written (the ROS 2 Jazzy format)."""
SUPPORTED_VERSIONS = range(5, 10)
"""rosbag2 metadata versions :class:`BagReader` accepts."""
ROS_DISTRO = 'jazzy'

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_SEPARATOR = '=' * 80
# rmw_time_t RMW_DURATION_INFINITE, as rosbag2 records it for default (infinite) policies.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration',
})
_ROS_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_RE = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')


# --------------------------------------------------------------------------- type names


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``; raise BagError otherwise."""
    match = _TYPE_RE.match(type_name) if isinstance(type_name, str) else None
    if match is None or match.group(2) not in (None, 'msg'):
        raise BagError(
            f'invalid message type name {type_name!r}: expected pkg/msg/Type or pkg/Type')
    return f'{match.group(1)}/msg/{match.group(3)}'


def _split_type(type_name: str) -> tuple[str, str]:
    pkg, _, name = normalize_type_name(type_name).split('/')
    return pkg, name


# --------------------------------------------------------------------------- .msg lookup


def _share_dirs() -> tuple[Path, ...]:
    """Share directories searched for ``<pkg>/msg/<Type>.msg``, in priority order."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in dirs:
            dirs.append(share)
    return tuple(dirs)


def _find_interface_file(pkg: str, name: str, suffix: str, dirs: tuple[Path, ...]) -> Path | None:
    for share in dirs:
        candidate = share / pkg / 'msg' / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=None)
def _load_msg(pkg: str, name: str, dirs: tuple[Path, ...]) -> tuple[str, tuple[str, ...]]:
    """Return the .msg text of pkg/Type and its sorted ``pkg/Type`` dependencies."""
    path = _find_interface_file(pkg, name, '.msg', dirs)
    if path is None:
        searched = ', '.join(str(d / pkg / 'msg') for d in dirs) or '(no directories)'
        raise BagError(
            f'no .msg definition for {pkg}/msg/{name}: {name}.msg not found in {searched} '
            '(set AMENT_PREFIX_PATH or install the message package)')
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f'cannot read message definition {path}: {exc}') from exc
    return text, tuple(sorted(_msg_dependencies(text, pkg)))


def _msg_dependencies(text: str, pkg: str) -> set[str]:
    """Non-primitive field types of a .msg text, as ``pkg/Type`` names."""
    deps: set[str] = set()
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        base = token.split('[', 1)[0].split('<=', 1)[0]
        if base in _PRIMITIVES:
            continue
        parts = base.split('/')
        if len(parts) == 1:
            deps.add(f'{pkg}/{parts[0]}')
        elif len(parts) == 2:
            deps.add(base)
        elif len(parts) == 3 and parts[1] == 'msg':
            deps.add(f'{parts[0]}/{parts[2]}')
        else:
            raise BagError(f'unsupported field type {token!r} in definition of a {pkg} message')
    return deps


@functools.lru_cache(maxsize=None)
def _full_definition(pkg: str, name: str, dirs: tuple[Path, ...]) -> str:
    seen: set[str] = set()

    def append(dep_pkg: str, dep_name: str, depth: int) -> str:
        if depth > 64:
            raise BagError(f'message definition of {pkg}/msg/{name} nests too deeply')
        try:
            text, deps = _load_msg(dep_pkg, dep_name, dirs)
        except BagError as exc:
            if (dep_pkg, dep_name) == (pkg, name):
                raise
            raise BagError(f'{exc} (needed by {pkg}/msg/{name})') from exc
        out = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                dpkg, dname = dep.split('/')
                out.append(f'\n{_SEPARATOR}\nMSG: {dep}\n')
                out.append(append(dpkg, dname, depth + 1))
        return ''.join(out)

    return append(pkg, name, 0)


def message_definition(type_name: str) -> str:
    """Full ros2msg text of a message type with all its dependencies, as rosbag2 stores it.

    The type's own .msg text comes first, then each dependency once (depth first, sorted),
    each preceded by a line of 80 ``=`` and a ``MSG: pkg/Type`` header.
    ``.msg`` files are looked up in ``share/<pkg>/msg/`` of every ``AMENT_PREFIX_PATH``
    entry and of ``sys.prefix``. Raises BagError naming the type and directories searched.
    """
    pkg, name = _split_type(type_name)
    return _full_definition(pkg, name, _share_dirs())


@functools.lru_cache(maxsize=None)
def _type_hash(type_name: str, dirs: tuple[Path, ...]) -> str:
    """RIHS01 type description hash: from rosidl's ``<Type>.json``, else the rosbags store."""
    pkg, name = _split_type(type_name)
    path = _find_interface_file(pkg, name, '.json', dirs)
    if path is not None:
        try:
            for entry in json.loads(path.read_text(encoding='utf-8')).get('type_hashes', []):
                if entry.get('type_name') == type_name:
                    return str(entry['hash_string'])
        except (OSError, ValueError, KeyError, AttributeError):
            pass
    try:
        return str(_ensure_type(type_name)[0].hash_rihs01(type_name))
    except Exception:  # noqa: BLE001 - the hash is optional metadata; '' means unknown
        return ''


# --------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosProfile:
    """The offered QoS of a recorded topic (what ``ros2 bag play`` will offer)."""

    reliability: Literal['reliable', 'best_effort'] = 'reliable'
    durability: Literal['volatile', 'transient_local'] = 'volatile'
    history: Literal['keep_last', 'keep_all'] = 'keep_last'
    depth: int = 10

    def __post_init__(self) -> None:
        """Validate the policies."""
        if self.reliability not in ('reliable', 'best_effort'):
            raise BagError(f'invalid QoS reliability {self.reliability!r}')
        if self.durability not in ('volatile', 'transient_local'):
            raise BagError(f'invalid QoS durability {self.durability!r}')
        if self.history not in ('keep_last', 'keep_all'):
            raise BagError(f'invalid QoS history {self.history!r}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise BagError(f'invalid QoS depth {self.depth!r}: expected an int >= 0')

    def to_rosbag2(self) -> dict[str, Any]:
        """This profile as one entry of rosbag2's (version 9) ``offered_qos_profiles`` list."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dict(_INFINITE),
            'lifespan': dict(_INFINITE),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE),
            'avoid_ros_namespace_conventions': False,
        }


class _Dumper(yaml.SafeDumper):
    """Block-style YAML with indented sequences, like yaml-cpp (rosbag2) emits."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=1 << 16)


# --------------------------------------------------------------------------- writer


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: QosProfile
    type_hash: str
    channel_id: int
    count: int = 0


def _prepare_directory(directory: Path, overwrite: bool) -> None:
    if directory.exists() and not directory.is_dir():
        raise BagError(f'cannot write bag {directory}: it exists and is not a directory')
    if directory.is_dir() and any(directory.iterdir()):
        if not overwrite:
            raise BagError(
                f'cannot write bag {directory}: directory exists and is not empty '
                '(pass overwrite=True to replace it)')
        foreign = [p.name for p in directory.iterdir()
                   if not (p.is_file() and (p.name == 'metadata.yaml'
                                            or p.suffix in ('.mcap', '.tmp')))]
        if foreign:
            raise BagError(
                f'refusing to overwrite {directory}: it does not look like a bag '
                f'(contains {", ".join(sorted(foreign)[:5])})')
        shutil.rmtree(directory)
    directory.mkdir(parents=True, exist_ok=True)


def _check_time(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << 64:
        raise BagError(f'{what} must be an int of nanoseconds in [0, 2**64), got {value!r}')
    return value


class BagWriter:
    """Write a rosbag2 (metadata v9, MCAP storage) bag of CDR-serialized messages.

    ``close()`` (or leaving the ``with`` block) finalizes the MCAP file and writes
    ``metadata.yaml`` atomically; it is idempotent, thread-safe and may be called from a
    signal handler (if it interrupts :meth:`write` or :meth:`add_topic`, closing happens as
    soon as that call returns).
    Nothing relies on ``__del__``: a bag that is never closed lacks ``metadata.yaml``.
    """

    def __init__(self, directory: Path, *, overwrite: bool = False,
                 custom_data: Mapping[str, str] | None = None) -> None:
        """Create the bag directory (refusing a non-empty one unless overwrite) and MCAP file."""
        self._directory = Path(directory)
        if not self._directory.name:
            raise BagError(f'invalid bag directory {directory!s}')
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        _prepare_directory(self._directory, overwrite)
        self._mcap_path = self._directory / f'{self._directory.name}_0.mcap'
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._closed = False
        self._busy = False
        self._close_pending = False
        self._t_min = 0
        self._t_max = 0
        self._total = 0
        try:
            self._file = open(self._mcap_path, 'wb')  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise BagError(f'cannot create {self._mcap_path}: {exc}') from exc
        self._mcap = _McapWriter(self._file, compression=CompressionType.NONE,
                                 chunk_size=1 << 20)
        self._mcap.start(profile='ros2', library=_library_id())

    @property
    def directory(self) -> Path:
        """The bag directory."""
        return self._directory

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return {name: t.count for name, t in self._topics.items()}

    @property
    def closed(self) -> bool:
        """Whether close() has run."""
        return self._closed

    def add_topic(self, name: str, type_name: str, qos: QosProfile | None = None) -> None:
        """Declare a topic (absolute name, ``pkg/msg/Type``); re-adding it identically is a no-op."""
        if not isinstance(name, str) or not name.startswith('/') or len(name) < 2:
            raise BagError(f'invalid topic name {name!r}: expected an absolute name like /foo')
        type_name = normalize_type_name(type_name)
        qos = QosProfile() if qos is None else qos
        if not isinstance(qos, QosProfile):
            raise BagError(f'qos for {name} must be a QosProfile, got {type(qos).__name__}')
        with self._mutating():
            existing = self._topics.get(name)
            if existing is not None:
                if (existing.type_name, existing.qos) != (type_name, qos):
                    raise BagError(
                        f'topic {name} already added to bag {self._directory} as '
                        f'{existing.type_name} with {existing.qos}')
                return
            dirs = _share_dirs()
            schema_id = self._schema_ids.get(type_name)
            if schema_id is None:
                text = message_definition(type_name)
                schema_id = self._mcap.register_schema(type_name, 'ros2msg', text.encode())
                self._schema_ids[type_name] = schema_id
            type_hash = _type_hash(type_name, dirs)
            channel_id = self._mcap.register_channel(
                topic=name, message_encoding='cdr', schema_id=schema_id,
                metadata={'offered_qos_profiles': _dump_yaml([qos.to_rosbag2()]).rstrip('\n'),
                          'topic_type_hash': type_hash})
            self._topics[name] = _Topic(name, type_name, qos, type_hash, channel_id)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialized message (e.g. from rclpy's serialize_message)."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(
                f'write({topic!r}) takes CDR bytes, got {type(data).__name__} '
                '(serialize the message first)')
        data = bytes(data)
        if len(data) < 4 or data[0] != 0:
            raise BagError(f'write({topic!r}): data is not CDR (no encapsulation header)')
        log_time_ns = _check_time(log_time_ns, 'log_time_ns')
        publish_time_ns = log_time_ns if publish_time_ns is None else _check_time(
            publish_time_ns, 'publish_time_ns')
        with self._mutating():
            entry = self._topics.get(topic)
            if entry is None:
                raise BagError(
                    f'bag {self._directory} has no topic {topic} (add_topic() it first; '
                    f'topics: {", ".join(self._topics) or "none"})')
            try:
                self._mcap.add_message(channel_id=entry.channel_id, log_time=log_time_ns,
                                       data=data, publish_time=publish_time_ns)
                entry.count += 1
                if self._total == 0:
                    self._t_min = self._t_max = log_time_ns
                else:
                    self._t_min = min(self._t_min, log_time_ns)
                    self._t_max = max(self._t_max, log_time_ns)
                self._total += 1
            except (OSError, McapError) as exc:
                raise BagError(f'cannot write to {self._mcap_path}: {exc}') from exc

    def close(self) -> None:
        """Finalize the MCAP file and write metadata.yaml atomically; idempotent."""
        with self._lock:
            if self._closed:
                return
            if self._busy:  # re-entered from a signal handler interrupting add_topic/write
                self._close_pending = True
                return
            self._closed = True
            info = self._metadata()
            try:
                try:
                    self._mcap.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(info)})
                    self._mcap.finish()
                    self._file.flush()
                    os.fsync(self._file.fileno())
                finally:
                    self._file.close()
                _atomic_write(self._directory / 'metadata.yaml',
                              _dump_yaml({'rosbag2_bagfile_information': info}))
            except (OSError, McapError) as exc:
                raise BagError(f'cannot finalize bag {self._directory}: {exc}') from exc

    @contextlib.contextmanager
    def _mutating(self) -> Iterator[None]:
        """Hold the lock for a change; a close() arriving meanwhile runs when it is done."""
        with self._lock:
            if self._closed:
                raise BagError(f'bag {self._directory} is closed')
            self._busy = True
            try:
                yield
            finally:
                self._busy = False
                if self._close_pending:
                    self.close()

    def _metadata(self) -> dict[str, Any]:
        start = self._t_min if self._total else 0
        duration = self._t_max - self._t_min if self._total else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._total,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': [t.qos.to_rosbag2()],
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': t.count,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self._mcap_path.name],
            'files': [{
                'path': self._mcap_path.name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._total,
            }],
            'custom_data': dict(self._custom_data) or None,
            'ros_distro': ROS_DISTRO,
        }

    def __enter__(self) -> BagWriter:
        """Return self; the bag is already open."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close (finalize) the bag, also when the block raised."""
        self.close()


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)


def _library_id() -> str:
    try:
        return f'balance_ros bag_io (mcap {version("mcap")})'
    except PackageNotFoundError:  # pragma: no cover
        return 'balance_ros bag_io'


# --------------------------------------------------------------------------- reader


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes plus where and when it was recorded."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


class BagReader:
    """Read a rosbag2 bag with MCAP storage (metadata versions 5 to 9)."""

    def __init__(self, directory: Path) -> None:
        """Validate the bag: directory, metadata.yaml, version, storage and MCAP files."""
        self._directory = d = Path(directory)
        if not d.exists():
            raise BagError(f'bag {d} does not exist')
        if not d.is_dir():
            raise BagError(f'bag {d} is not a directory (a rosbag2 bag is a directory '
                           'with metadata.yaml)')
        meta_path = d / 'metadata.yaml'
        if not meta_path.is_file():
            raise BagError(f'bag {d} has no metadata.yaml (unfinished recording? '
                           '`ros2 bag reindex` can rebuild it)')
        try:
            doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise BagError(f'cannot parse {meta_path}: {exc}') from exc
        info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise BagError(f'{meta_path} has no rosbag2_bagfile_information mapping')
        ver = info.get('version')
        if isinstance(ver, bool) or not isinstance(ver, int) or ver not in SUPPORTED_VERSIONS:
            raise BagError(f'{meta_path} has unsupported rosbag2 metadata version {ver!r} '
                           f'(supported: {SUPPORTED_VERSIONS.start}..{SUPPORTED_VERSIONS.stop - 1})')
        storage = info.get('storage_identifier')
        if storage != 'mcap':
            raise BagError(f'{meta_path} has storage_identifier {storage!r}; only mcap is supported')
        if info.get('compression_mode') not in (None, ''):
            raise BagError(f'{meta_path}: compression_mode {info["compression_mode"]!r} '
                           'is not supported (use MCAP chunk compression instead)')
        self._version: int = ver
        self._info = info
        try:
            self._start = int(info['starting_time']['nanoseconds_since_epoch'])
            self._duration = int(info['duration']['nanoseconds'])
            rel = info['relative_file_paths']
            if not isinstance(rel, list) or not rel or not all(isinstance(p, str) for p in rel):
                raise TypeError('relative_file_paths must be a non-empty list of strings')
            self._topics: dict[str, str] = {}
            self._counts: dict[str, int] = {}
            for entry in info.get('topics_with_message_count') or []:
                meta = entry['topic_metadata']
                name, type_name = str(meta['name']), str(meta['type'])
                self._topics[name] = type_name
                self._counts[name] = self._counts.get(name, 0) + int(entry['message_count'])
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f'{meta_path} is malformed: {exc!r}') from exc
        self._files: list[Path] = []
        for rel_path in rel:
            path = d / rel_path
            if not path.is_file():
                raise BagError(f'bag {d}: storage file {rel_path} listed in metadata.yaml '
                               'does not exist')
            try:
                with open(path, 'rb') as stream:
                    magic = stream.read(len(_MCAP_MAGIC))
            except OSError as exc:
                raise BagError(f'bag {d}: cannot read {rel_path}: {exc}') from exc
            if magic != _MCAP_MAGIC:
                raise BagError(f'bag {d}: {rel_path} is not an MCAP file')
            self._files.append(path)

    @property
    def directory(self) -> Path:
        """The bag directory."""
        return self._directory

    @property
    def version(self) -> int:
        """The rosbag2 metadata version."""
        return self._version

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type (``pkg/msg/Type``)."""
        return dict(self._topics)

    @property
    def start_time_ns(self) -> int:
        """Log time of the first message (ns)."""
        return self._start

    @property
    def duration_ns(self) -> int:
        """Log time span between first and last message (ns)."""
        return self._duration

    @property
    def message_total(self) -> int:
        """Number of messages in the bag (all topics)."""
        return sum(self._counts.values())

    def message_count(self, topic: str) -> int:
        """Number of messages recorded on a topic."""
        self._check_topic(topic)
        return self._counts[topic]

    def require_topic(self, name: str, type_name: str) -> None:
        """Raise BagError unless the bag has topic ``name`` of type ``type_name``."""
        self._check_topic(name)
        actual = self._topics[name]
        if _same_type(actual, type_name):
            return
        raise BagError(f'topic {name} in bag {self._directory} has type {actual}, '
                       f'expected {type_name}')

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Yield messages (of the given topics, default all) in log-time order."""
        selected: list[str] | None = None
        if topics is not None:
            selected = [topics] if isinstance(topics, str) else list(topics)
            for topic in selected:
                self._check_topic(topic)
        streams = [self._iter_file(path, selected) for path in self._files]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def _iter_file(self, path: Path, topics: list[str] | None) -> Iterator[BagMessage]:
        try:
            with open(path, 'rb') as stream:
                reader = make_reader(stream)
                for schema, channel, message in reader.iter_messages(
                        topics=topics, log_time_order=True):
                    type_name = self._topics.get(channel.topic) or (
                        schema.name if schema is not None else '')
                    yield BagMessage(channel.topic, type_name, message.log_time,
                                     bytes(message.data))
        except (OSError, McapError, struct.error, ValueError, EOFError) as exc:
            raise BagError(f'bag {self._directory}: cannot read {path.name}: {exc}') from exc

    def _check_topic(self, topic: str) -> None:
        if topic not in self._topics:
            raise BagError(f'bag {self._directory} has no topic {topic} '
                           f'(topics: {", ".join(sorted(self._topics)) or "none"})')


def _same_type(a: str, b: str) -> bool:
    try:
        return normalize_type_name(a) == normalize_type_name(b)
    except BagError:
        return a == b


# --------------------------------------------------------------------------- (de)serialization

_store_lock = threading.Lock()
_store: Any = None


def _ensure_type(type_name: str) -> tuple[Any, str]:
    """Jazzy typestore knowing ``type_name`` (registered from on-disk .msg if needed)."""
    global _store
    name = normalize_type_name(type_name)
    with _store_lock:
        if _store is None:
            from rosbags.typesys import Stores, get_typestore
            _store = get_typestore(Stores.ROS2_JAZZY)
        if name not in _store.types:
            from rosbags.typesys import TypesysError, get_types_from_msg
            text = message_definition(name)
            try:
                _store.register(get_types_from_msg(text, name))
            except TypesysError as exc:
                raise BagError(f'cannot register message type {name}: {exc}') from exc
        return _store, name


def message_type(type_name: str) -> type:
    """The rosbags dataclass for a message type, for building messages offline."""
    store, name = _ensure_type(type_name)
    return store.types[name]


def serialize(msg: Any, type_name: str) -> bytes:
    """CDR-serialize a rosbags message dataclass (same wire format as rclpy)."""
    from rosbags.serde import SerdeError
    store, name = _ensure_type(type_name)
    try:
        return bytes(store.serialize_cdr(msg, name))
    except (SerdeError, AttributeError, TypeError, ValueError, struct.error) as exc:
        raise BagError(f'cannot serialize {type(msg).__name__} as {name}: {exc}') from exc


def deserialize(data: bytes, type_name: str) -> Any:
    """Decode CDR bytes (e.g. a BagMessage's data) into a rosbags message dataclass.

    Trailing bytes after the message are ignored, as rclpy does: rmw_fastrtps (Jazzy)
    over-reports the serialized length when a message has empty sequences (e.g. a
    JointState without efforts) and pads with junk, which rosbags' own
    ``deserialize_cdr`` rejects as a size mismatch.
    """
    from rosbags.serde import SerdeError
    store, name = _ensure_type(type_name)
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise BagError(f'deserialize() takes bytes, got {type(data).__name__}')
    raw = bytes(data)
    if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
        raise BagError(f'cannot deserialize {name}: not CDR (bad encapsulation header)')
    try:
        return store.deserialize_cdr(raw, name)
    except SerdeError as exc:
        if 'size mismatch' not in str(exc):
            raise BagError(f'cannot deserialize {name}: {exc}') from exc
    msgdef = store.get_msgdef(name)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        message, _ = func(memoryview(raw)[4:], 0, msgdef.cls, store)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as exc:
        raise BagError(f'cannot deserialize {name}: {exc}') from exc
    return message
