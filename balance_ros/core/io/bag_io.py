"""
ROS-free rosbag2 bags (metadata version 9, MCAP storage), a thin layer over ``rosbags``.

``rosbags.rosbag2.Writer`` / ``Reader`` write and read the bags, its Jazzy typestore does CDR.
What is ours: the file name (rosbag2's ``<dirname>_0.mcap``; rosbags names it
``<dirname>.mcap``, so the file is renamed once opened), the overwrite rules, the validation
and :class:`BagError` messages naming the bag or file, ``ros_distro: jazzy`` in
``metadata.yaml`` (rosbags writes ``rosbags``; the file is then rewritten atomically and
fsynced), schemas from the ``.msg`` files on disk (rosbag2's text, comments included, where
rosbags would regenerate a normalized one) and :func:`reindex`.

Two things rosbags 0.11.9 cannot do, kept here as small as possible:

* Flushing. rosbags' MCAP writer keeps the open chunk (schemas and channels included) in memory
  until it reaches 1 MiB, so a SIGKILL would lose everything up to then. :meth:`BagWriter.flush`
  closes that chunk through the storage writer (``McapWriter.close_chunk``) and flushes its file
  handle (``McapWriter.bio``); these are not public rosbags API, hence the exact pin.
* Reindexing a cut file. rosbags reads only complete MCAP files (it needs the footer), so
  :func:`reindex` reads the complete records of a cut one with ``mcap``'s stream reader and
  writes them out again with rosbags' writer. rosbags writes chunks without a CRC, so a flipped
  byte inside a message goes unnoticed; a damaged record structure does not.

The writer and reader only move CDR bytes; :func:`serialize` / :func:`deserialize` convert
between bytes and ``rosbags`` message dataclasses for offline tools and tests.
This module must never import rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
import contextlib
import copy
import dataclasses
from dataclasses import dataclass, field
import functools
import heapq
import io
import os
from pathlib import Path
import re
import shutil
import struct
import sys
import threading
import time
from typing import Any, cast, Literal

from balance_ros.core.errors import BagError
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
from rosbags.interfaces import (
    Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

__all__ = [
    'BagMessage',
    'BagReader',
    'BagWriter',
    'QosProfile',
    'ReindexResult',
    'bag_info',
    'deserialize',
    'message_definition',
    'message_type',
    'normalize_type_name',
    'reindex',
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
_INFINITE = QosTime(9223372036, 854775807)
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration',
})
_ROS_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_RE = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')
_READ_ERRORS = (ReaderError, OSError, struct.error, TypeError, ValueError)
"""What rosbags' reader raises on a damaged MCAP file."""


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


@functools.lru_cache(maxsize=None)
def _load_msg(pkg: str, name: str, dirs: tuple[Path, ...]) -> tuple[str, tuple[str, ...]]:
    """Return the .msg text of pkg/Type and its sorted ``pkg/Type`` dependencies."""
    path = next((c for d in dirs if (c := d / pkg / 'msg' / f'{name}.msg').is_file()), None)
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
    """
    Full ros2msg text of a message type with all its dependencies, as rosbag2 stores it.

    The type's own .msg text comes first, then each dependency once (depth first, sorted),
    each preceded by a line of 80 ``=`` and a ``MSG: pkg/Type`` header.
    ``.msg`` files are looked up in ``share/<pkg>/msg/`` of every ``AMENT_PREFIX_PATH``
    entry and of ``sys.prefix``. Raises BagError naming the type and directories searched.
    """
    pkg, name = _split_type(type_name)
    return _full_definition(pkg, name, _share_dirs())


# --------------------------------------------------------------------------- typestore, CDR

_store_lock = threading.Lock()


@functools.lru_cache(maxsize=1)
def _jazzy_store() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


def _ensure_type(type_name: str, definition: str | None = None) -> tuple[Typestore, str]:
    """
    Return the Jazzy typestore knowing ``type_name``.

    Registered from ``definition`` (ros2msg text, default the .msg files on disk) if it does not
    yet.
    """
    name = normalize_type_name(type_name)
    store = _jazzy_store()
    with _store_lock:
        if name not in store.types:
            text = message_definition(name) if definition is None else definition
            try:
                store.register(get_types_from_msg(text, name))
            except TypesysError as exc:
                raise BagError(f'cannot register message type {name}: {exc}') from exc
        return store, name


def _type_hash(type_name: str, definition: str | None = None) -> str:
    """Return the RIHS01 type description hash of a message type (see :func:`_ensure_type`)."""
    store, name = _ensure_type(type_name, definition)
    try:
        return store.hash_rihs01(name)
    except TypesysError as exc:
        raise BagError(f'cannot hash message type {name}: {exc}') from exc


def message_type(type_name: str) -> type:
    """Return the rosbags dataclass for a message type, for building messages offline."""
    store, name = _ensure_type(type_name)
    return store.types[name]


def serialize(msg: Any, type_name: str) -> bytes:
    """CDR-serialize a rosbags message dataclass (same wire format as rclpy)."""
    store, name = _ensure_type(type_name)
    try:
        return bytes(store.serialize_cdr(msg, name))
    except (SerdeError, AttributeError, TypeError, ValueError, struct.error) as exc:
        raise BagError(f'cannot serialize {type(msg).__name__} as {name}: {exc}') from exc


def deserialize(data: bytes, type_name: str) -> Any:
    """
    Decode CDR bytes (e.g. a BagMessage's data) into a rosbags message dataclass.

    Trailing bytes after the message are ignored, as rclpy does: rmw_fastrtps (Jazzy)
    over-reports the serialized length when a message has empty sequences (e.g. a
    JointState without efforts) and pads with junk, which rosbags' own
    ``deserialize_cdr`` rejects as a size mismatch.
    """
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


# --------------------------------------------------------------------------- QoS, metadata.yaml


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

    def to_rosbags(self) -> Qos:
        """
        Return this profile as rosbags' Qos, with rosbag2's infinite deadline.

        Lifespan and lease.
        """
        return Qos(QosHistory[self.history.upper()], self.depth,
                   QosReliability[self.reliability.upper()],
                   QosDurability[self.durability.upper()], _INFINITE, _INFINITE,
                   QosLiveliness.AUTOMATIC, _INFINITE, False)


def _yaml() -> YAML:
    """
    Return the YAML dialect rosbags reads and writes metadata.

    In (safe, block style, sorted keys).
    """
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    return yaml


def _load_yaml(text: str) -> Any:
    return _yaml().load(text)


def _write_metadata(directory: Path, info: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` holding ``info``, atomically and fsynced."""
    stream = io.StringIO()
    _yaml().dump({'rosbag2_bagfile_information': dict(info)}, stream)
    path = directory / 'metadata.yaml'
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as out:
        out.write(stream.getvalue())
        out.flush()
        os.fsync(out.fileno())
    os.replace(tmp, path)


def _fsync(path: Path) -> None:
    with open(path, 'rb') as stream:
        os.fsync(stream.fileno())


# --------------------------------------------------------------------------- writer


def _prepare_directory(directory: Path, overwrite: bool) -> None:
    """Remove an existing bag directory (empty, or a bag when ``overwrite``); rosbags makes it."""
    if directory.exists() and not directory.is_dir():
        raise BagError(f'cannot write bag {directory}: it exists and is not a directory')
    if not directory.is_dir():
        return
    contents = list(directory.iterdir())
    if contents and not overwrite:
        raise BagError(
            f'cannot write bag {directory}: directory exists and is not empty '
            '(pass overwrite=True to replace it)')
    foreign = [
        p.name for p in contents
        if not (p.is_file() and (p.name == 'metadata.yaml' or p.suffix in ('.mcap', '.tmp')))
    ]
    if foreign:
        raise BagError(
            f'refusing to overwrite {directory}: it does not look like a bag '
            f'(contains {", ".join(sorted(foreign)[:5])})')
    shutil.rmtree(directory)


def _check_time(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << 64:
        raise BagError(f'{what} must be an int of nanoseconds in [0, 2**64), got {value!r}')
    return value


@dataclass
class _Topic:
    type_name: str
    qos: QosProfile
    connection: Connection
    count: int = 0


class BagWriter:
    """
    Write a rosbag2 (metadata v9, MCAP storage) bag of CDR-serialized messages.

    ``close()`` (or leaving the ``with`` block) finalizes the MCAP file and writes
    ``metadata.yaml`` atomically; it is idempotent, thread-safe and may be called from a
    signal handler (if it interrupts :meth:`write` or :meth:`add_topic`, closing happens as
    soon as that call returns).
    Nothing relies on ``__del__``: a bag that is never closed lacks ``metadata.yaml``
    (:func:`reindex` rebuilds it from the complete records on disk).

    With ``flush_interval`` (wall seconds, steady clock), :meth:`write` calls :meth:`flush`
    whenever the last flush is that long ago; call :meth:`flush` yourself when no messages
    come, and every message written is in complete MCAP records the OS holds at most
    ``flush_interval`` after it was written (a killed process loses none of them; a power
    cut can, as nothing is fsynced before close).
    """

    def __init__(self, directory: Path, *, overwrite: bool = False,
                 custom_data: Mapping[str, str] | None = None,
                 flush_interval: float | None = None) -> None:
        """Create the bag directory (refusing a non-empty one unless overwrite) and MCAP file."""
        if flush_interval is not None and (isinstance(flush_interval, bool)
                                           or not isinstance(flush_interval, (int, float))
                                           or not 0 < flush_interval < float('inf')):
            raise BagError(
                f'flush_interval must be a number of seconds > 0, got {flush_interval!r}')
        self._directory = Path(directory)
        if not self._directory.name:
            raise BagError(f'invalid bag directory {directory!s}')
        _prepare_directory(self._directory, overwrite)
        self._mcap_path = self._directory / f'{self._directory.name}_0.mcap'
        self._bag = Writer(self._directory, version=METADATA_VERSION,
                           storage_plugin=StoragePlugin.MCAP)
        try:
            for key, value in (custom_data or {}).items():
                self._bag.set_custom_data(str(key), str(value))
            self._bag.open()
            self._storage = cast(McapWriter, self._bag.storage)
            self._storage.path.rename(self._mcap_path)
            self._storage.path = self._mcap_path
            if flush_interval is not None:
                self._storage.bio.flush()  # the header: a bag killed before a flush is still MCAP
        except (OSError, WriterError) as exc:
            raise BagError(f'cannot create bag {self._directory}: {exc}') from exc
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        self._busy = False
        self._close_pending = False
        self._flush_interval = flush_interval
        self._flushed_at = time.monotonic()

    @property
    def directory(self) -> Path:
        """Return the bag directory."""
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
        """
        Declare a topic (absolute name, ``pkg/msg/Type``).

        re-adding it identically is a no-op.
        """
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
            definition = message_definition(type_name)
            connection = self._bag.add_connection(
                name, type_name, msgdef=definition, rihs01=_type_hash(type_name),
                offered_qos_profiles=[qos.to_rosbags()])
            self._topics[name] = _Topic(type_name, qos, connection)

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """
        Append one CDR-serialized message (e.g. from rclpy's serialize_message).

        rosbags records the log time as the publish time too.
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(
                f'write({topic!r}) takes CDR bytes, got {type(data).__name__} '
                '(serialize the message first)')
        data = bytes(data)
        if len(data) < 4 or data[0] != 0:
            raise BagError(f'write({topic!r}): data is not CDR (no encapsulation header)')
        log_time_ns = _check_time(log_time_ns, 'log_time_ns')
        with self._mutating():
            entry = self._topics.get(topic)
            if entry is None:
                raise BagError(
                    f'bag {self._directory} has no topic {topic} (add_topic() it first; '
                    f'topics: {", ".join(self._topics) or "none"})')
            try:
                self._bag.write(entry.connection, log_time_ns, data)
                entry.count += 1
                if (self._flush_interval is not None
                        and time.monotonic() - self._flushed_at >= self._flush_interval):
                    self._flush()
            except (OSError, WriterError) as exc:
                raise BagError(f'cannot write to {self._mcap_path}: {exc}') from exc

    def flush(self) -> None:
        """Close the open MCAP chunk and hand everything written so far to the OS."""
        with self._mutating():
            try:
                self._flush()
            except OSError as exc:
                raise BagError(f'cannot write to {self._mcap_path}: {exc}') from exc

    def _flush(self) -> None:
        if self._storage.chunk.msgs:  # a chunk without messages would get rosbags' bogus times
            self._storage.close_chunk()
        self._storage.bio.flush()
        self._flushed_at = time.monotonic()

    def close(self) -> None:
        """Finalize the MCAP file and write metadata.yaml atomically; idempotent."""
        with self._lock:
            if self._closed:
                return
            if self._busy:  # re-entered from a signal handler interrupting add_topic/write
                self._close_pending = True
                return
            self._closed = True
            try:
                self._bag.close()
                _fsync(self._mcap_path)
                info = _load_yaml((self._directory / 'metadata.yaml').read_text(encoding='utf-8'))
                _write_metadata(self._directory, {**info['rosbag2_bagfile_information'],
                                                  'ros_distro': ROS_DISTRO})
            except (OSError, WriterError) as exc:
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

    def __enter__(self) -> BagWriter:
        """Return self; the bag is already open."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close (finalize) the bag, also when the block raised."""
        self.close()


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
                           f'`balance-bag reindex {d}` rebuilds it)')
        try:
            doc = _load_yaml(meta_path.read_text(encoding='utf-8'))
        except (OSError, UnicodeDecodeError, YAMLError) as exc:
            raise BagError(f'cannot parse {meta_path}: {exc}') from exc
        info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise BagError(f'{meta_path} has no rosbag2_bagfile_information mapping')
        ver = info.get('version')
        if isinstance(ver, bool) or not isinstance(ver, int) or ver not in SUPPORTED_VERSIONS:
            raise BagError(
                f'{meta_path} has unsupported rosbag2 metadata version {ver!r} '
                f'(supported: {SUPPORTED_VERSIONS.start}..{SUPPORTED_VERSIONS.stop - 1})')
        storage = info.get('storage_identifier')
        if storage != 'mcap':
            raise BagError(
                f'{meta_path} has storage_identifier {storage!r}; only mcap is supported')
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
        """Return the bag directory."""
        return self._directory

    @property
    def metadata(self) -> dict[str, Any]:
        """Return a copy of metadata.yaml's ``rosbag2_bagfile_information``."""
        return copy.deepcopy(self._info)

    @property
    def version(self) -> int:
        """Return the rosbag2 metadata version."""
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
        """Return the number of messages in the bag (all topics)."""
        return sum(self._counts.values())

    def message_count(self, topic: str) -> int:
        """Return the number of messages recorded on a topic."""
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
        """
        Yield the messages of the given topics (default all) in log-time order.

        Each file is read by rosbags on its own and the files are merged (rosbags' directory
        reader yields split files one after another).
        """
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
        """One MCAP file's messages in log-time order, read by rosbags."""
        try:
            with Reader(path) as reader:
                connections = [
                    c for c in reader.connections if topics is None or c.topic in topics
                ]
                if not connections:  # rosbags reads every connection when given none
                    return
                for connection, log_time, data in reader.messages(connections):
                    yield BagMessage(connection.topic,
                                     self._topics.get(connection.topic) or connection.msgtype,
                                     log_time, bytes(data))
        except _READ_ERRORS as exc:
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


# --------------------------------------------------------------------------- reindex


@dataclass(frozen=True)
class ReindexResult:
    """What :func:`reindex` found and did in a bag directory."""

    directory: Path
    message_counts: dict[str, int]
    """Messages recovered per topic."""
    rewritten: tuple[str, ...]
    """MCAP files that lacked their summary or footer and were rewritten complete."""
    dropped_bytes: int
    """Bytes at the ends of the files that hold no complete record (a cut tail), left out."""

    @property
    def message_total(self) -> int:
        """Messages recovered in all."""
        return sum(self.message_counts.values())


@dataclass(frozen=True)
class _ChannelTopic:
    """What rosbags needs to write a channel again, and metadata.yaml to list it."""

    topic: str
    type_name: str
    serialization_format: str
    definition: str
    type_hash: str
    qos: list[Qos]


@dataclass
class _McapScan:
    """What the complete records of one MCAP file hold."""

    path: Path
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, _ChannelTopic] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    """Messages per channel id."""
    t_min: int = 2**63 - 1
    t_max: int = 0
    """First and last log time (ns); rosbags' values for no message."""
    embedded: dict[str, Any] | None = None
    """The bag information of the file's ``rosbag2`` metadata record, if it has one."""
    complete: bool = False
    """The file ends with its footer and magic."""
    end: int = 0
    """Offset just past the last complete record."""
    size: int = 0

    def take(self, record: McapRecord) -> None:
        """Account for one record; BagError if it refers to a schema or channel not seen before."""
        if self.header is None and not isinstance(record, Header):
            raise BagError(f'{self.path}: its first record is not an MCAP header')
        if isinstance(record, Header):
            self.header = record
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel) and record.id not in self.channels:
            self.channels[record.id] = self._channel_topic(record)
        elif isinstance(record, Message):
            if record.channel_id not in self.channels:
                raise BagError(f'{self.path}: a message on channel {record.channel_id} comes '
                               'before that channel is defined')
            self.counts[record.channel_id] = self.counts.get(record.channel_id, 0) + 1
            self.t_min, self.t_max = min(self.t_min,
                                         record.log_time), max(self.t_max, record.log_time)
        elif isinstance(record, Metadata) and record.name == 'rosbag2':
            try:
                doc = _load_yaml(record.metadata.get('serialized_metadata', ''))
            except YAMLError as exc:
                raise BagError(
                    f'{self.path}: its rosbag2 metadata record is not YAML: {exc}') from exc
            self.embedded = doc if isinstance(doc, dict) else {}

    def _channel_topic(self, channel: Channel) -> _ChannelTopic:
        schema = self.schemas.get(channel.schema_id)
        if not channel.schema_id:
            raise BagError(f'{self.path}: channel {channel.topic} has no schema, so its '
                           'message type is unknown')
        if schema is None:
            raise BagError(f'{self.path}: channel {channel.topic} refers to schema '
                           f'{channel.schema_id}, which comes nowhere before it')
        try:
            definition = schema.data.decode()
            qos = parse_qos(channel.metadata.get('offered_qos_profiles', ''))
        except (UnicodeDecodeError, ReaderError, KeyError, TypeError) as exc:
            raise BagError(f'{self.path}: channel {channel.topic}: unreadable schema or '
                           f'offered_qos_profiles ({exc!r})') from exc
        type_hash = channel.metadata.get('topic_type_hash') or _type_hash(schema.name, definition)
        return _ChannelTopic(channel.topic, schema.name, channel.message_encoding, definition,
                             type_hash, qos)


_CUT_ERRORS = (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError)
"""What mcap's stream reader raises on a record it cannot read (cut short or corrupt)."""


def _complete_records(scan: _McapScan) -> Iterator[McapRecord]:
    """
    Yield the records of an MCAP file up to the first incomplete one, records in chunks expanded.

    Sets ``scan.size``, ``scan.end`` and ``scan.complete``. A record that runs past the end of
    the file is a cut tail and ends the iteration (if it is an uncompressed chunk, after the
    complete records in it); one that lies wholly in the file but cannot be read raises
    BagError, since what follows it is lost.
    """
    path = scan.path
    with open(path, 'rb') as stream:
        scan.size = os.fstat(stream.fileno()).st_size
        magic = stream.read(len(_MCAP_MAGIC))
        if not magic:
            raise BagError(f'{path} is empty: no record reached the disk')
        if magic != _MCAP_MAGIC[:len(magic)]:
            raise BagError(f'{path} is not an MCAP file (it does not start with the MCAP magic)')
        if len(magic) < len(_MCAP_MAGIC):
            raise BagError(f'{path} is cut inside its MCAP magic ({scan.size} bytes): '
                           'no record to recover')
        stream.seek(0)
        records = StreamReader(stream, validate_crcs=True).records
        scan.end = len(_MCAP_MAGIC)
        while True:
            try:
                record = next(records)
            except StopIteration:
                scan.complete, scan.end = True, stream.tell()
                return
            except _CUT_ERRORS as exc:
                _check_cut(stream, scan, exc)
                yield from _cut_chunk_records(stream, scan)
                return
            scan.end = stream.tell()
            yield record


def _cut_chunk_records(stream: Any, scan: _McapScan) -> list[McapRecord]:
    """
    Return the complete records inside a cut.

    Uncompressed chunk at ``scan.end`` (none for another record or a compressed chunk), moving
    ``scan.end`` past them.
    """
    stream.seek(scan.end)
    data = ReadDataStream(stream)
    try:
        if data.read1() != Opcode.CHUNK:
            return []
        data.read8()  # the chunk's length, past the end of the file
        chunk = Chunk.read(data)  # its data: what there is of it
    except _CUT_ERRORS:
        return []
    if chunk.compression:
        return []
    complete = 0  # the length of the complete records at the start of the data
    while complete + 9 <= len(chunk.data):
        (length,) = struct.unpack_from('<Q', chunk.data, complete + 1)
        if complete + 9 + length > len(chunk.data):
            break
        complete += 9 + length
    start = scan.end + data.count - len(chunk.data)
    try:
        records = breakup_chunk(dataclasses.replace(chunk, data=chunk.data[:complete]))
    except _CUT_ERRORS as exc:
        raise BagError(
            f'{scan.path}: the chunk at byte {scan.end}, cut short, is corrupt before the cut '
            f'({str(exc) or type(exc).__name__})') from exc
    scan.end = start + complete
    return records


def _check_cut(stream: Any, scan: _McapScan, exc: Exception) -> None:
    """Raise BagError unless the record at ``scan.end`` runs past the end of the file."""
    stream.seek(scan.end)
    prefix = stream.read(9)
    if len(prefix) < 9:
        return
    _opcode, length = struct.unpack('<BQ', prefix)
    if scan.end + 9 + length > scan.size:
        return
    raise BagError(f'{scan.path}: the record at byte {scan.end} is corrupt '
                   f'({str(exc) or type(exc).__name__}); '
                   f'the {scan.size - scan.end} bytes from there on cannot be recovered')


def _scan_mcap(path: Path) -> _McapScan:
    scan = _McapScan(path)
    for record in _complete_records(scan):
        scan.take(record)
    if scan.header is None:
        raise BagError(f'{path} is cut inside its MCAP header: no record to recover')
    return scan


def _span(t_min: int, t_max: int, count: int) -> dict[str, Any]:
    """Start, duration and count as rosbags' writer records them."""
    return {'starting_time': {'nanoseconds_since_epoch': t_min},
            'duration': {'nanoseconds': max(0, t_max - t_min)}, 'message_count': count}


def _bag_information(scans: list[_McapScan], custom_data: dict[str, str] | None,
                     ros_distro: str) -> dict[str, Any]:
    """metadata.yaml's ``rosbag2_bagfile_information`` for these files, as BagWriter writes it."""
    topics: dict[tuple[str, str], dict[str, Any]] = {}
    for scan in scans:
        for channel_id, channel in scan.channels.items():
            count = scan.counts.get(channel_id, 0)
            entry = topics.setdefault((channel.topic, channel.type_name), {
                'topic_metadata': {'name': channel.topic, 'type': channel.type_name,
                                   'serialization_format': channel.serialization_format,
                                   'offered_qos_profiles': dump_qos_v9(channel.qos),
                                   'type_description_hash': channel.type_hash},
                'message_count': 0})
            entry['message_count'] += count
    files = [{'path': s.path.name, **_span(s.t_min, s.t_max, sum(s.counts.values()))}
             for s in scans]
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'relative_file_paths': [f['path'] for f in files],
        **_span(min(s.t_min for s in scans), max(s.t_max for s in scans),
                sum(f['message_count'] for f in files)),
        'topics_with_message_count': list(topics.values()),
        'compression_format': '',
        'compression_mode': '',
        'files': files,
        'custom_data': custom_data or None,
        'ros_distro': ros_distro,
    }


def _rewrite_mcap(scan: _McapScan, custom_data: dict[str, str] | None) -> None:
    """
    Rewrite a file's complete records as a complete MCAP file (with rosbags), atomically.

    The new file is written in a scratch bag beside the old one, fsynced, and only then
    replaces it. Attachments and metadata records other than ``rosbag2`` are not kept.
    """
    path = scan.path
    scratch = path.with_name(f'.{path.stem}.reindex')
    shutil.rmtree(scratch, ignore_errors=True)
    again = _McapScan(path)
    try:
        with Writer(scratch, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP) as bag:
            for key, value in (custom_data or {}).items():
                bag.set_custom_data(str(key), str(value))
            connections: dict[int, Connection] = {}
            for record in _complete_records(again):
                if isinstance(record, Channel) and record.id not in connections:
                    c = scan.channels[record.id]
                    connections[record.id] = bag.add_connection(
                        c.topic, c.type_name, msgdef=c.definition, rihs01=c.type_hash,
                        serialization_format=c.serialization_format, offered_qos_profiles=c.qos)
                elif isinstance(record, Message):
                    bag.write(connections[record.channel_id], record.log_time, record.data)
        if (again.end, again.size) != (scan.end, scan.size):
            raise BagError(f'{path} changed while it was being reindexed')
        written = scratch / f'{scratch.name}.mcap'
        _fsync(written)
        os.replace(written, path)
    except WriterError as exc:
        raise BagError(f'cannot rewrite {path}: {exc}') from exc
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _file_order(path: Path) -> tuple[int, str]:
    """rosbag2's split files ``<name>_<index>.mcap`` in index order."""
    index = path.stem.rpartition('_')[2]
    return (int(index) if index.isdigit() else -1, path.name)


def reindex(directory: Path) -> ReindexResult:
    """
    Rebuild a bag's ``metadata.yaml`` (and any incomplete MCAP file) from what is on disk.

    Every MCAP file is read up to its first incomplete record (a recording killed mid-write
    leaves a cut last record and no summary or footer), and into it if it is an uncompressed
    chunk, whose complete messages are kept. Topics, types, QoS and type hashes come from the
    files' channels and schemas, counts and times from their messages, custom data and the
    ROS distro from an embedded ``rosbag2`` record if a file still has one (``jazzy`` if it
    names none or rosbags' placeholder ``rosbags``). A file without its footer is rewritten
    complete (atomically; the original stays until the new one is on disk). Raises BagError
    naming the directory or file and the problem.
    """
    d = Path(directory)
    if not d.exists():
        raise BagError(f'bag {d} does not exist')
    if not d.is_dir():
        raise BagError(f'bag {d} is not a directory (a rosbag2 bag is a directory of MCAP files)')
    try:
        files = sorted((p for p in d.iterdir() if p.suffix == '.mcap' and p.is_file()),
                       key=_file_order)
        if not files:
            raise BagError(f'bag {d} has no MCAP file (*.mcap): nothing to reindex')
        scans = [_scan_mcap(path) for path in files]
        embedded = next((s.embedded for s in scans if s.embedded), {})
        custom_data = embedded.get('custom_data') or None
        distro = embedded.get('ros_distro')
        info = _bag_information(scans, custom_data,
                                distro if distro not in (None, '', 'rosbags') else ROS_DISTRO)
        rewritten = [scan for scan in scans if not scan.complete]
        for scan in rewritten:
            _rewrite_mcap(scan, custom_data)
        _write_metadata(d, info)
    except OSError as exc:
        raise BagError(f'cannot reindex bag {d}: {exc}') from exc
    counts: dict[str, int] = {}
    for entry in info['topics_with_message_count']:
        name = entry['topic_metadata']['name']
        counts[name] = counts.get(name, 0) + entry['message_count']
    return ReindexResult(d, counts, tuple(s.path.name for s in rewritten),
                         sum(s.size - s.end for s in rewritten))


# --------------------------------------------------------------------------- info

_INDENT = ' ' * 19
_SERVICE_EVENT_TOPIC = '/_service_event'


def _is_service_event(name: str, type_name: str) -> bool:
    return ('/srv/' in type_name and type_name.endswith('_Event')
            and name.endswith(_SERVICE_EVENT_TOPIC))


def _seconds(ns: int) -> str:
    return f'{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}'


def _time_point(ns: int) -> str:
    local = time.localtime(ns // 1_000_000_000)
    fraction = f'{ns % 1_000_000_000:09d}'
    return (f'{time.strftime("%b %e %Y", local)} {time.strftime("%H:%M:%S", local)}.{fraction} '
            f'({_seconds(ns)})')


def _file_size(size: int) -> str:
    value, unit = float(size), 0
    while value >= 1024 and unit < 4:
        value /= 1024
        unit += 1
    return f'{value:.{0 if unit == 0 else 1}f} {("B", "KiB", "MiB", "GiB", "TiB")[unit]}'


def _lines(entries: list[str], indent: str) -> str:
    """
    Return the first entry after its label, the others indented below it.

    A bare newline if none.
    """
    return ''.join(f'{indent if i else ""}{entry}\n' for i, entry in enumerate(entries)) or '\n'


def bag_info(directory: Path) -> str:
    """
    Return what ``ros2 bag info DIRECTORY`` prints on ROS 2 Jazzy, from the bag's metadata.yaml.

    Bag size is the size of the files in the directory; start and end are local time, as
    rosbag2 prints them. Service event topics are listed as services, as rosbag2 does.
    """
    reader = BagReader(directory)
    info = reader.metadata
    try:
        topics = [(str(t['topic_metadata']['name']), str(t['topic_metadata']['type']),
                   int(t['message_count']), str(t['topic_metadata']['serialization_format']))
                  for t in info.get('topics_with_message_count') or []]
        total = int(info['message_count'])
    except (KeyError, TypeError, ValueError) as exc:
        raise BagError(f'{reader.directory / "metadata.yaml"} is malformed: {exc!r}') from exc
    services = [(name[:-len(_SERVICE_EVENT_TOPIC)], type_name[:-len('_Event')], count, fmt)
                for name, type_name, count, fmt in topics if _is_service_event(name, type_name)]
    plain = [t for t in topics if not _is_service_event(t[0], t[1])]
    size = sum(p.stat().st_size for p in reader.directory.iterdir() if p.is_file())
    files = [str(p) for p in info['relative_file_paths']]
    topic_lines = [f'Topic: {n} | Type: {t} | Count: {c} | Serialization Format: {f}'
                   for n, t, c, f in plain]
    service_lines = [f'Service: {n} | Type: {t} | Event Count: {c} | Serialization Format: {f}'
                     for n, t, c, f in services]
    return (
        '\n'
        f'Files:             {_lines(files, _INDENT)}'
        f'Bag size:          {_file_size(size)}\n'
        f'Storage id:        {info["storage_identifier"]}\n'
        f'ROS Distro:        {info.get("ros_distro") or "unknown"}\n'
        f'Duration:          {_seconds(reader.duration_ns)}s\n'
        f'Start:             {_time_point(reader.start_time_ns)}\n'
        f'End:               {_time_point(reader.start_time_ns + reader.duration_ns)}\n'
        f'Messages:          {total - sum(s[2] for s in services)}\n'
        f'Topic information: {_lines(topic_lines, _INDENT)}'
        f'Service:           {len(services)}\n'
        'Service information: '
        + (_lines(service_lines, _INDENT + '  ') if service_lines else '')
    )
