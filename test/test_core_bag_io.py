"""Tests of balance_ros.core.io.bag_io: rosbag2 (v9, MCAP) bags without DDS."""

from __future__ import annotations

import functools
import os
from pathlib import Path
import signal
import subprocess
import sys

from balance_ros.core.errors import BagError
from balance_ros.core.io import bag_io
from balance_ros.core.io.bag_io import (
    BagMessage, BagReader, BagWriter, deserialize, message_definition, message_type, QosProfile,
    serialize,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_123_456_789
F64 = 'std_msgs/msg/Float64MultiArray'
JS = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
SEP = '=' * 80
TS = get_typestore(Stores.ROS2_JAZZY)
INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def _f64(values: list[float]) -> object:
    layout = message_type('std_msgs/msg/MultiArrayLayout')(dim=[], data_offset=0)
    return message_type(F64)(layout=layout, data=np.array(values, dtype=np.float64))


def _js(sec: int, names: list[str], pos: list[float], vel: list[float],
        eff: list[float]) -> object:
    stamp = message_type('builtin_interfaces/msg/Time')(sec=sec, nanosec=500)
    header = message_type('std_msgs/msg/Header')(stamp=stamp, frame_id='base')
    return message_type(JS)(header=header, name=names,
                            position=np.array(pos, dtype=np.float64),
                            velocity=np.array(vel, dtype=np.float64),
                            effort=np.array(eff, dtype=np.float64))


def _clock(sec: int, nanosec: int) -> object:
    stamp = message_type('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec)
    return message_type(CLOCK)(clock=stamp)


@functools.lru_cache(maxsize=1)
def _rclpy_joint_state_bytes() -> bytes:
    """
    Return a JointState serialized exactly as the recorder node will get it (rclpy / Fast CDR).

    Cached: rclpy leaves padding bytes uninitialized, so every call differs in junk.
    """
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec = 42
    msg.header.stamp.nanosec = 7
    msg.header.frame_id = 'pelvis'
    msg.name = ['hip', 'knee', 'ankle']
    msg.position = [0.1, -0.2, 0.3]
    msg.velocity = [1.5, 2.5, 3.5]
    msg.effort = []  # empty trailing sequence: rmw_fastrtps pads the buffer with junk
    return bytes(serialize_message(msg))


# Written in this (non-monotonic) order; readers must yield in log-time order.
WRITES = [('/clock', T0 + 0, serialize(_clock(100, 0), CLOCK)),
          ('/balance/gains', T0 + 30, serialize(_f64([1.0, 2.0, 3.0]), F64)),
          ('/joint_states', T0 + 10,
           serialize(_js(1, ['a', 'bb'], [0.5, 1.5], [0.0, -1.0], [9.0, 8.0]), JS)),
          ('/clock', T0 + 20, serialize(_clock(100, 20), CLOCK)),
          ('/balance/gains', T0 + 40, serialize(_f64([]), F64)),
          ('/joint_states', T0 + 50, serialize(_js(2, ['a', 'bb'], [0.6, 1.6], [], []), JS)),
          ('/balance/gains', T0 + 60, serialize(_f64([-4.25]), F64)),
          ('/clock', T0 + 70, serialize(_clock(100, 70), CLOCK)), ]
CLOCK_QOS = QosProfile(reliability='best_effort', durability='volatile', history='keep_last',
                       depth=1)
GAINS_QOS = QosProfile(durability='transient_local', depth=1)


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    """Return a bag with Float64MultiArray, JointState (incl. one rclpy-serialized) and Clock."""
    path = tmp_path / 'run_bag'
    with BagWriter(path, custom_data={'scenario': 'unit'}) as writer:
        writer.add_topic('/clock', CLOCK, CLOCK_QOS)
        writer.add_topic('/joint_states', 'sensor_msgs/JointState')  # pkg/Type accepted
        writer.add_topic('/balance/gains', F64, GAINS_QOS)
        for topic, t, data in WRITES:
            writer.write(topic, data, t)
        writer.write('/joint_states', _rclpy_joint_state_bytes(), T0 + 80)
        assert writer.message_counts == {'/clock': 3, '/joint_states': 3, '/balance/gains': 3}
    return path


def _expected() -> list[tuple[str, int, bytes]]:
    rows = [*WRITES, ('/joint_states', T0 + 80, _rclpy_joint_state_bytes())]
    return sorted(rows, key=lambda r: r[1])


# --------------------------------------------------------------------------- round trips


def test_bag_reader_round_trip(bag: Path) -> None:
    reader = BagReader(bag)
    assert reader.version == 9
    assert reader.topics == {'/clock': CLOCK, '/joint_states': JS, '/balance/gains': F64}
    assert reader.message_count('/clock') == 3
    assert reader.message_count('/joint_states') == 3
    assert reader.message_count('/balance/gains') == 3
    assert reader.message_total == 9
    assert reader.start_time_ns == T0
    assert reader.duration_ns == 80

    got = list(reader.messages())
    assert [(m.topic, m.log_time_ns) for m in got] == [(t, ts) for t, ts, _ in _expected()]
    for msg, (_, _, data) in zip(got, _expected()):
        assert isinstance(msg, BagMessage)
        assert msg.type_name == reader.topics[msg.topic]
        assert msg.data == data  # the bag is byte-transparent (rclpy junk padding included)

    gains = [deserialize(m.data, m.type_name) for m in reader.messages(['/balance/gains'])]
    assert [list(g.data) for g in gains] == [[1.0, 2.0, 3.0], [], [-4.25]]
    states = [deserialize(m.data, m.type_name) for m in reader.messages(['/joint_states'])]
    assert [s.header.stamp.sec for s in states] == [1, 2, 42]
    assert states[0].name == ['a', 'bb'] and list(states[0].effort) == [9.0, 8.0]
    assert list(states[1].position) == [0.6, 1.6] and len(states[1].velocity) == 0
    assert states[2].header.frame_id == 'pelvis'
    assert list(states[2].velocity) == [1.5, 2.5, 3.5] and len(states[2].effort) == 0
    clocks = [deserialize(m.data, CLOCK).clock.nanosec for m in reader.messages('/clock')]
    assert clocks == [0, 20, 70]


def test_rosbags_reader_reads_the_bag(bag: Path) -> None:
    with RosbagsReader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            '/clock': CLOCK, '/joint_states': JS, '/balance/gains': F64}
        assert {t: c.msgcount for t, c in conns.items()} == {
            '/clock': 3, '/joint_states': 3, '/balance/gains': 3}
        assert reader.message_count == 9
        assert reader.start_time == T0
        for topic, conn in conns.items():
            assert conn.digest == TS.hash_rihs01(conn.msgtype), topic  # independent hash
            assert conn.msgdef.data == message_definition(conn.msgtype)
        clock_qos = conns['/clock'].ext.offered_qos_profiles
        assert len(clock_qos) == 1
        assert clock_qos[0].reliability.name == 'BEST_EFFORT'
        assert clock_qos[0].depth == 1
        assert conns['/balance/gains'].ext.offered_qos_profiles[0].durability.name == (
            'TRANSIENT_LOCAL')
        assert conns['/joint_states'].ext.offered_qos_profiles[0].reliability.name == 'RELIABLE'

        rows = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    assert sorted(rows, key=lambda r: r[1]) == _expected()

    # Independent deserialization: rosbags' typestore for what our serializer wrote, rclpy
    # for the rclpy-written buffer (rosbags' strict size check rejects its junk padding).
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    rclpy_raw = _rclpy_joint_state_bytes()
    by_topic: dict[str, list[object]] = {}
    for topic, _, data in rows:
        if data != rclpy_raw:
            by_topic.setdefault(topic, []).append(TS.deserialize_cdr(data, conns[topic].msgtype))
    assert [m.clock.nanosec for m in by_topic['/clock']] == [0, 20, 70]
    assert [list(m.data) for m in by_topic['/balance/gains']] == [[1.0, 2.0, 3.0], [], [-4.25]]
    assert [list(m.position) for m in by_topic['/joint_states']] == [[0.5, 1.5], [0.6, 1.6]]
    assert [m.header.stamp.sec for m in by_topic['/joint_states']] == [1, 2]
    last = deserialize_message([d for t, _, d in rows if t == '/joint_states'][-1], JointState)
    assert list(last.name) == ['hip', 'knee', 'ankle'] and last.header.stamp.nanosec == 7


def test_rclpy_serialization_is_compatible() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    # Same wire format: no padding in a Clock, so the bytes are identical.
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 100, 20
    assert bytes(serialize_message(clock)) == serialize(_clock(100, 20), CLOCK)

    # Our bytes -> rclpy objects.
    state = deserialize_message(serialize(_js(3, ['x'], [1.25], [], [-2.0]), JS), JointState)
    assert (state.header.stamp.sec, state.header.stamp.nanosec) == (3, 500)
    assert state.header.frame_id == 'base'
    assert list(state.name) == ['x'] and list(state.position) == [1.25]
    assert list(state.velocity) == [] and list(state.effort) == [-2.0]
    gains = deserialize_message(serialize(_f64([7.0, 8.0]), F64), Float64MultiArray)
    assert list(gains.data) == [7.0, 8.0]

    # rclpy bytes -> our objects, including the junk-padded buffer rosbags alone rejects.
    raw = _rclpy_joint_state_bytes()
    ours = deserialize(raw, JS)
    assert ours.name == ['hip', 'knee', 'ankle']
    assert list(ours.position) == [0.1, -0.2, 0.3] and len(ours.effort) == 0
    assert serialize(ours, JS) != raw  # rclpy leaves uninitialized padding; values agree
    assert deserialize_message(serialize(ours, JS),
                               JointState).velocity.tolist() == [1.5, 2.5, 3.5]


def test_deserialize_ignores_trailing_padding_like_rclpy() -> None:
    data = serialize(_f64([1.0, 2.0]), F64)
    with pytest.raises(SerdeError, match='size mismatch'):
        TS.deserialize_cdr(data + b'\xde\xad\xbe\xef' * 4, F64)
    assert list(deserialize(data + b'\xde\xad\xbe\xef' * 4, F64).data) == [1.0, 2.0]


def test_mcap_file_layout_matches_rosbag2_plugin(bag: Path) -> None:
    files = sorted(bag.glob('*.mcap'))
    assert [f.name for f in files] == ['run_bag_0.mcap']
    with open(files[0], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics.message_count == 9
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {CLOCK, JS, F64}
        assert all(s.encoding == 'ros2msg' for s in schemas.values())
        assert schemas[JS].data.decode() == message_definition(JS)
        channels = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == 'cdr' for c in channels.values())
        clock_meta = channels['/clock'].metadata
        # rosbags records the type hash in metadata.yaml only (type_description_hash).
        assert set(clock_meta) == {'offered_qos_profiles'}
        assert yaml.safe_load(clock_meta['offered_qos_profiles']) == [{
            'history': 'keep_last', 'depth': 1, 'reliability': 'best_effort',
            'durability': 'volatile', 'deadline': INFINITE, 'lifespan': INFINITE,
            'liveliness': 'automatic', 'liveliness_lease_duration': INFINITE,
            'avoid_ros_namespace_conventions': False}]

        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert len(records) == 1
        embedded = yaml.safe_load(records[0].metadata['serialized_metadata'])
        assert embedded['version'] == 9 and embedded['message_count'] == 9

        # A generic schema-driven decoder (what Foxglove does) parses our schema text.
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    gains = [d for t, _, d in decoded if t == '/balance/gains']
    assert [list(g.data) for g in gains] == [[1.0, 2.0, 3.0], [], [-4.25]]
    states = [d for t, _, d in decoded if t == '/joint_states']
    assert [s.header.stamp.sec for s in states] == [1, 2, 42]
    assert list(states[2].position) == [0.1, -0.2, 0.3]


def test_metadata_yaml_is_rosbag2_v9(bag: Path) -> None:
    assert not list(bag.glob('*.tmp'))
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['message_count'] == 9
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert info['duration'] == {'nanoseconds': 80}
    assert info['relative_file_paths'] == ['run_bag_0.mcap']
    assert info['files'] == [{'path': 'run_bag_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': T0},
                              'duration': {'nanoseconds': 80}, 'message_count': 9}]
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] == {'scenario': 'unit'}
    topics = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    assert list(topics) == ['/clock', '/joint_states', '/balance/gains']
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert entry['message_count'] == 3, name
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == TS.hash_rihs01(meta['type'])
        # Version 9 stores the QoS as a YAML sequence (v8 and older: a YAML string).
        assert isinstance(meta['offered_qos_profiles'], list)
    js_qos = topics['/joint_states']['topic_metadata']['offered_qos_profiles']
    assert js_qos == [{
        'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': {'sec': 9223372036, 'nsec': 854775807},
        'lifespan': {'sec': 9223372036, 'nsec': 854775807},
        'liveliness': 'automatic',
        'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
        'avoid_ros_namespace_conventions': False,
    }]
    assert topics['/joint_states']['topic_metadata']['type'] == JS


def test_empty_bag(tmp_path: Path) -> None:
    path = tmp_path / 'empty'
    with BagWriter(path) as writer:
        writer.add_topic('/clock', CLOCK)
    reader = BagReader(path)
    assert reader.topics == {'/clock': CLOCK}
    assert reader.message_count('/clock') == 0
    assert list(reader.messages()) == []
    with RosbagsReader(path) as other:
        assert other.message_count == 0
        assert [c.topic for c in other.connections] == ['/clock']


def test_messages_merge_split_files(tmp_path: Path) -> None:
    parts = []
    for i, times in enumerate([(10, 30), (20, 40)]):
        with BagWriter(tmp_path / f'p{i}') as writer:
            writer.add_topic('/clock', CLOCK)
            for t in times:
                writer.write('/clock', serialize(_clock(0, t), CLOCK), t)
        parts.append(tmp_path / f'p{i}' / f'p{i}_0.mcap')
    merged = tmp_path / 'merged'
    merged.mkdir()
    for part in parts:
        (merged / part.name).write_bytes(part.read_bytes())
    info = yaml.safe_load((tmp_path / 'p0' / 'metadata.yaml').read_text())
    info['rosbag2_bagfile_information']['relative_file_paths'] = [p.name for p in parts]
    info['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] = 4
    (merged / 'metadata.yaml').write_text(yaml.safe_dump(info))
    reader = BagReader(merged)
    assert [m.log_time_ns for m in reader.messages()] == [10, 20, 30, 40]
    assert reader.message_count('/clock') == 4


# --------------------------------------------------------------------------- writer behaviour


def test_close_is_idempotent_and_exception_in_block_still_finalizes(tmp_path: Path) -> None:
    path = tmp_path / 'crashy'
    with pytest.raises(RuntimeError, match='boom'):
        with BagWriter(path) as writer:
            writer.add_topic('/clock', CLOCK)
            writer.write('/clock', serialize(_clock(1, 2), CLOCK), 5)
            raise RuntimeError('boom')
    assert writer.closed
    writer.close()
    writer.close()
    assert BagReader(path).message_count('/clock') == 1


def test_close_from_signal_handler(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'sig')
    writer.add_topic('/clock', CLOCK)
    writer.write('/clock', serialize(_clock(1, 0), CLOCK), 1)
    previous = signal.signal(signal.SIGUSR1, lambda *_: writer.close())
    try:
        os.kill(os.getpid(), signal.SIGUSR1)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert writer.closed
    assert BagReader(tmp_path / 'sig').message_count('/clock') == 1


def test_close_reentered_during_write_is_deferred(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    writer = BagWriter(tmp_path / 'reentrant')
    writer.add_topic('/clock', CLOCK)
    real_write = writer._bag.write

    def interrupted(*args: object) -> None:
        writer.close()  # what a signal handler arriving mid-write would do
        assert not writer.closed
        real_write(*args)

    monkeypatch.setattr(writer._bag, 'write', interrupted)
    writer.write('/clock', serialize(_clock(1, 0), CLOCK), 1)
    assert writer.closed
    reader = BagReader(tmp_path / 'reentrant')
    assert reader.message_count('/clock') == 1
    assert [m.log_time_ns for m in reader.messages()] == [1]


def test_add_topic_same_twice_is_noop_conflict_raises(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic('/clock', CLOCK)
        writer.add_topic('/clock', 'rosgraph_msgs/Clock')
        with pytest.raises(BagError,
                           match=r'topic /clock already added .* rosgraph_msgs/msg/Clock'):
            writer.add_topic('/clock', F64)
        with pytest.raises(BagError, match='already added'):
            writer.add_topic('/clock', CLOCK, CLOCK_QOS)
    assert list(BagReader(tmp_path / 'b').topics) == ['/clock']


# --------------------------------------------------------------------------- error paths


def test_reader_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=f'bag {tmp_path / "nope"} does not exist'):
        BagReader(tmp_path / 'nope')


def test_reader_path_is_a_file(tmp_path: Path) -> None:
    (tmp_path / 'f.mcap').write_bytes(b'x')
    with pytest.raises(BagError, match='is not a directory'):
        BagReader(tmp_path / 'f.mcap')


def test_reader_missing_metadata(bag: Path) -> None:
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(
            BagError,
            match=f'bag {bag} has no metadata.yaml .*`balance-bag reindex {bag}` rebuilds it'):
        BagReader(bag)


def test_reader_unparsable_metadata(bag: Path) -> None:
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    with pytest.raises(BagError, match=f'cannot parse {bag / "metadata.yaml"}'):
        BagReader(bag)
    (bag / 'metadata.yaml').write_text('something_else: 1\n')
    with pytest.raises(BagError, match='no rosbag2_bagfile_information'):
        BagReader(bag)


def _edit_metadata(bag: Path, **changes: object) -> None:
    doc = yaml.safe_load((bag / 'metadata.yaml').read_text())
    doc['rosbag2_bagfile_information'].update(changes)
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(doc))


@pytest.mark.parametrize('ver', [4, 10, '9'])
def test_reader_wrong_version(bag: Path, ver: object) -> None:
    _edit_metadata(bag, version=ver)
    with pytest.raises(BagError, match=rf'{bag / "metadata.yaml"} has unsupported rosbag2 '
                                       rf'metadata version {ver!r}'):
        BagReader(bag)


@pytest.mark.parametrize('ver', [5, 8])
def test_reader_accepts_older_versions(bag: Path, ver: int) -> None:
    _edit_metadata(bag, version=ver)
    assert BagReader(bag).version == ver


def test_reader_wrong_storage(bag: Path) -> None:
    _edit_metadata(bag, storage_identifier='sqlite3')
    with pytest.raises(BagError, match="storage_identifier 'sqlite3'"):
        BagReader(bag)


def test_reader_malformed_metadata(bag: Path) -> None:
    _edit_metadata(bag, relative_file_paths=[])
    with pytest.raises(BagError, match='is malformed'):
        BagReader(bag)


def test_reader_missing_mcap_file(bag: Path) -> None:
    (bag / 'run_bag_0.mcap').unlink()
    with pytest.raises(BagError,
                       match=f'bag {bag}: storage file run_bag_0.mcap .* does not exist'):
        BagReader(bag)


def test_reader_not_an_mcap_file(bag: Path) -> None:
    (bag / 'run_bag_0.mcap').write_bytes(b'SQLite format 3\x00')
    with pytest.raises(BagError, match='run_bag_0.mcap is not an MCAP file'):
        BagReader(bag)


def test_reader_truncated_mcap_raises_bag_error(bag: Path) -> None:
    path = bag / 'run_bag_0.mcap'
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match=f'bag {bag}: cannot read run_bag_0.mcap'):
        list(BagReader(bag).messages())


def test_require_topic(bag: Path) -> None:
    reader = BagReader(bag)
    reader.require_topic('/joint_states', JS)
    reader.require_topic('/joint_states', 'sensor_msgs/JointState')
    with pytest.raises(BagError, match=rf'bag {bag} has no topic /imu \(topics: '
                                       r'/balance/gains, /clock, /joint_states\)'):
        reader.require_topic('/imu', 'sensor_msgs/msg/Imu')
    with pytest.raises(BagError, match=rf'topic /clock in bag {bag} has type '
                                       rf'{CLOCK}, expected {JS}'):
        reader.require_topic('/clock', JS)
    with pytest.raises(BagError, match='has no topic /imu'):
        reader.message_count('/imu')
    with pytest.raises(BagError, match='has no topic /imu'):
        reader.messages(['/clock', '/imu'])


def test_writer_refuses_non_empty_directory(tmp_path: Path) -> None:
    path = tmp_path / 'existing'
    with BagWriter(path) as writer:
        writer.add_topic('/clock', CLOCK)
        writer.write('/clock', serialize(_clock(1, 0), CLOCK), 1)
    with pytest.raises(BagError, match=f'cannot write bag {path}: directory exists and is not '
                                       'empty'):
        BagWriter(path)
    assert BagReader(path).message_count('/clock') == 1  # untouched
    with BagWriter(path, overwrite=True) as writer:
        writer.add_topic('/joint_states', JS)
    assert BagReader(path).topics == {'/joint_states': JS}
    (tmp_path / 'empty_dir').mkdir()
    BagWriter(tmp_path / 'empty_dir').close()  # an empty directory is fine


def test_writer_overwrite_refuses_non_bag_directory(tmp_path: Path) -> None:
    (tmp_path / 'src').mkdir()
    (tmp_path / 'src' / 'important.py').write_text('x = 1\n')
    with pytest.raises(BagError, match=r'refusing to overwrite .*important.py'):
        BagWriter(tmp_path / 'src', overwrite=True)
    assert (tmp_path / 'src' / 'important.py').exists()
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagError, match='is not a directory'):
        BagWriter(tmp_path / 'file', overwrite=True)


def test_writer_unknown_topic_and_bad_input(tmp_path: Path) -> None:
    path = tmp_path / 'w'
    writer = BagWriter(path)
    writer.add_topic('/clock', CLOCK)
    data = serialize(_clock(1, 0), CLOCK)
    with pytest.raises(BagError, match=rf'bag {path} has no topic /imu .*topics: /clock'):
        writer.write('/imu', data, 1)
    with pytest.raises(BagError, match='takes CDR bytes, got'):
        writer.write('/clock', _clock(1, 0), 1)  # type: ignore[arg-type]
    with pytest.raises(BagError, match='not CDR'):
        writer.write('/clock', b'\x01\x02', 1)
    with pytest.raises(BagError, match='log_time_ns must be an int'):
        writer.write('/clock', data, -1)
    with pytest.raises(BagError, match='log_time_ns must be an int'):
        writer.write('/clock', data, 1.5)  # type: ignore[arg-type]
    with pytest.raises(BagError, match='invalid topic name'):
        writer.add_topic('clock', CLOCK)
    with pytest.raises(BagError, match="invalid message type name 'Clock'"):
        writer.add_topic('/c2', 'Clock')
    with pytest.raises(BagError, match='invalid message type name'):
        writer.add_topic('/c2', 'std_srvs/srv/Trigger')
    with pytest.raises(BagError, match='no .msg definition for nosuch_msgs/msg/Thing'):
        writer.add_topic('/c2', 'nosuch_msgs/Thing')
    writer.close()
    with pytest.raises(BagError, match=f'bag {path} is closed'):
        writer.write('/clock', data, 2)
    assert BagReader(path).message_count('/clock') == 0


def test_qos_profile_validation() -> None:
    assert QosProfile() == QosProfile('reliable', 'volatile', 'keep_last', 10)
    with pytest.raises(BagError, match='reliability'):
        QosProfile(reliability='sometimes')  # type: ignore[arg-type]
    with pytest.raises(BagError, match='durability'):
        QosProfile(durability='forever')  # type: ignore[arg-type]
    with pytest.raises(BagError, match='history'):
        QosProfile(history='keep_some')  # type: ignore[arg-type]
    with pytest.raises(BagError, match='depth'):
        QosProfile(depth=-1)


# --------------------------------------------------------------------------- message definitions


def test_message_definition_joint_state() -> None:
    share = Path(sys.prefix) / 'share'
    js_text = (share / 'sensor_msgs/msg/JointState.msg').read_text()
    header_text = (share / 'std_msgs/msg/Header.msg').read_text()
    time_text = (share / 'builtin_interfaces/msg/Time.msg').read_text()
    text = message_definition(JS)
    # rosbag2's layout: own text, then each dependency once, depth first.
    assert text == (js_text + f'\n{SEP}\nMSG: std_msgs/Header\n' + header_text
                    + f'\n{SEP}\nMSG: builtin_interfaces/Time\n' + time_text)
    assert text.count('MSG: ') == 2
    assert message_definition('sensor_msgs/JointState') == text
    assert message_definition(JS) is text  # cached
    # Both independent parsers understand it and find the same fields.
    types = get_types_from_msg(text, JS)
    assert set(types) == {JS, 'std_msgs/msg/Header', 'builtin_interfaces/msg/Time'}
    assert [f[0] for f in types[JS][1]] == ['header', 'name', 'position', 'velocity', 'effort']


def test_message_definition_float64_multi_array_and_clock() -> None:
    text = message_definition(F64)
    assert text.count('MSG: ') == 2
    assert f'\n{SEP}\nMSG: std_msgs/MultiArrayLayout\n' in text
    assert f'\n{SEP}\nMSG: std_msgs/MultiArrayDimension\n' in text
    assert text.index('MultiArrayLayout\n') < text.index('MSG: std_msgs/MultiArrayDimension')
    clock = message_definition(CLOCK)
    assert clock.count('MSG: ') == 1 and 'MSG: builtin_interfaces/Time\n' in clock


def test_message_definition_unknown_type_names_type_and_dirs() -> None:
    with pytest.raises(BagError) as info:
        message_definition('nosuch_msgs/msg/Thing')
    msg = str(info.value)
    assert 'nosuch_msgs/msg/Thing' in msg
    assert str(Path(sys.prefix) / 'share' / 'nosuch_msgs' / 'msg') in msg
    with pytest.raises(BagError, match='invalid message type name'):
        message_definition('not a type')


CUSTOM_MSG = """\
# A test message with every .msg feature.
uint8 MODE_IDLE=0   # a constant with a comment
string GREETING="hi # not a comment"
int32[] counts
float64[3] fixed      # fixed array
string<=8 short_name
string<=4[<=2] bounded_strings
Inner inner           # same-package type, unqualified
Inner[<=3] inners
builtin_interfaces/Time stamp
bool flag true        # default value
"""
INNER_MSG = """\
float32 x
std_msgs/Header header
"""


def test_message_definition_custom_package(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    msg_dir = tmp_path / 'prefix' / 'share' / 'zz_test_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Outer.msg').write_text(CUSTOM_MSG)
    (msg_dir / 'Inner.msg').write_text(INNER_MSG)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'prefix'))
    text = message_definition('zz_test_msgs/Outer')
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert headers == ['MSG: builtin_interfaces/Time', 'MSG: zz_test_msgs/Inner',
                       'MSG: std_msgs/Header']
    assert text.startswith(CUSTOM_MSG)
    types = get_types_from_msg(text, 'zz_test_msgs/msg/Outer')
    assert 'zz_test_msgs/msg/Inner' in types

    # Unknown types are registered from disk, so offline tools can (de)serialize them.
    cls = message_type('zz_test_msgs/msg/Outer')
    inner_cls = message_type('zz_test_msgs/msg/Inner')
    hdr = message_type('std_msgs/msg/Header')(
        stamp=message_type('builtin_interfaces/msg/Time')(sec=1, nanosec=2), frame_id='f')
    inner = inner_cls(x=np.float32(0.5), header=hdr)
    msg = cls(counts=np.array([1, -2], dtype=np.int32), fixed=np.array([1.0, 2.0, 3.0]),
              short_name='abc', bounded_strings=['a'], inner=inner, inners=[inner],
              stamp=hdr.stamp, flag=True)
    back = deserialize(serialize(msg, 'zz_test_msgs/Outer'), 'zz_test_msgs/Outer')
    assert list(back.counts) == [1, -2] and back.inners[0].header.frame_id == 'f'
    assert back.short_name == 'abc' and back.flag is True

    (msg_dir / 'Broken.msg').write_text('zz_test_msgs/Missing thing\n')
    with pytest.raises(BagError,
                       match=r'zz_test_msgs/msg/Missing.*needed by zz_test_msgs/msg/Broken'):
        message_definition('zz_test_msgs/Broken')


def test_serialize_and_deserialize_errors() -> None:
    with pytest.raises(BagError, match='cannot serialize'):
        serialize(_clock(1, 2), F64)
    with pytest.raises(BagError, match='not CDR'):
        deserialize(b'\x07\x07\x00\x00', CLOCK)
    with pytest.raises(BagError, match='cannot deserialize'):
        deserialize(b'\x00\x01\x00\x00\x01', JS)
    with pytest.raises(BagError, match='takes bytes'):
        deserialize('text', CLOCK)  # type: ignore[arg-type]


def test_bag_io_does_not_import_rclpy() -> None:
    code = ('import sys, balance_ros.core.io.bag_io as b; b.message_definition("%s"); '
            'assert "rclpy" not in sys.modules, "bag_io imported rclpy"' % JS)
    subprocess.run([sys.executable, '-c', code], check=True, cwd=REPO)


def test_public_api() -> None:
    assert set(bag_io.__all__) == {
        'BagMessage', 'BagReader', 'BagWriter', 'QosProfile', 'ReindexResult', 'bag_info',
        'deserialize', 'message_definition', 'message_type', 'normalize_type_name', 'reindex',
        'serialize'
    }
    assert bag_io.normalize_type_name('std_msgs/Float64MultiArray') == F64
