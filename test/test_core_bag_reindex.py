"""Tests of crash safety of bags (balance_ros.core.io.bag_io): flushes, reindex and info."""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

from balance_ros.core.errors import BagError
from balance_ros.core.io.bag_io import (
    bag_info, BagReader, BagWriter, message_type, QosProfile, reindex, serialize,
)
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.io.recording import LATCHED_QOS, PushRequest
from hypothesis import given, settings as hsettings, strategies as st
from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
import yaml

REPO = Path(__file__).resolve().parents[1]
WRENCH = 'geometry_msgs/msg/WrenchStamped'
CLOCK = 'rosgraph_msgs/msg/Clock'
TOPICS = {'/push/request': (WRENCH, None), '/push/applied': (WRENCH, LATCHED_QOS),
          '/clock': (CLOCK, QosProfile(reliability='best_effort', depth=1))}
N_MESSAGES = 60
FLUSH_EVERY = 5
T0 = 1_700_000_000_000_000_000
NAME = 'cut_bag'
MCAP = f'{NAME}_0.mcap'


def _message(i: int) -> tuple[str, int, bytes]:
    """Message i of the test bag: (topic, log time, CDR bytes)."""
    topic = list(TOPICS)[i % len(TOPICS)]
    t = T0 + 1_000_000 * i
    if topic == '/clock':
        stamp = message_type('builtin_interfaces/msg/Time')(sec=t // 10**9, nanosec=t % 10**9)
        return topic, t, serialize(message_type(CLOCK)(clock=stamp), CLOCK)
    return topic, t, serialize(
        PushRequest.of(t, PushWrench(float(i), 1.0, 0.0)).to_message(), WRENCH)


MESSAGES = [_message(i) for i in range(N_MESSAGES)]


def _open_writer(directory: Path, flush_interval: float | None = None) -> BagWriter:
    writer = BagWriter(directory, custom_data={'test': 'reindex'}, flush_interval=flush_interval)
    for topic, (type_name, qos) in TOPICS.items():
        writer.add_topic(topic, type_name, qos)
    return writer


@pytest.fixture(scope='module')
def flushed_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """
    Return a closed bag whose messages were flushed in groups.

    Of FLUSH_EVERY (one chunk each).
    """
    directory = tmp_path_factory.mktemp('flushed') / NAME
    with _open_writer(directory) as writer:
        for i, (topic, t, data) in enumerate(MESSAGES):
            writer.write(topic, data, t)
            if (i + 1) % FLUSH_EVERY == 0:
                writer.flush()
    return directory


def _chunks(mcap: Path) -> list[tuple[int, int]]:
    """
    Byte offsets of each chunk record's start and of just past it.

    From the file's chunk index.
    """
    with open(mcap, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length)
            for c in summary.chunk_indexes]


def _chunk_ends(mcap: Path) -> list[int]:
    return [end for _, end in _chunks(mcap)]


def _recovered(directory: Path) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.data) for m in BagReader(directory).messages()]


def _copy(source: Path, parent: Path) -> Path:
    target = parent / NAME
    shutil.copytree(source, target)
    (target / 'metadata.yaml').unlink()
    return target


# --------------------------------------------------------------------------- reindex


def _message_ends(mcap: Path) -> list[int]:
    """
    Byte offset just past each message's record.

    Its data, the record's last field, is in the file as it is (uncompressed chunks).
    """
    data = mcap.read_bytes()
    ends = [0]
    for _, _, payload in MESSAGES:
        ends.append(data.index(payload, ends[-1]) + len(payload))
    return ends[1:]


@hsettings(max_examples=100, deadline=None)
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_reindex_recovers_every_message_complete_before_a_cut(flushed_bag: Path,
                                                              fraction: float) -> None:
    ends = _message_ends(flushed_bag / MCAP)
    size = (flushed_bag / MCAP).stat().st_size
    cut = ends[0] - 1 + round(fraction * (size - ends[0] + 1))  # from the first message to the end
    with tempfile.TemporaryDirectory() as parent:
        bag = _copy(flushed_bag, Path(parent))
        os.truncate(bag / MCAP, cut)
        result = reindex(bag)

        expected = [m for m, end in zip(MESSAGES, ends) if end <= cut]
        assert _recovered(bag) == expected
        assert result.rewritten == ((MCAP,) if cut < size else ())
        assert 0 <= result.dropped_bytes <= cut - (ends[len(expected) - 1] if expected else 0)
        counts = {topic: sum(m[0] == topic for m in expected) for topic in TOPICS}
        assert result.message_counts == counts
        assert {t: BagReader(bag).message_count(t) for t in TOPICS} == counts
        with RosbagsReader(bag) as reader:
            assert {c.topic: c.msgcount for c in reader.connections} == counts
            assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == expected
            qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert qos['/push/applied'].durability.name == 'TRANSIENT_LOCAL'
        assert qos['/clock'].reliability.name == 'BEST_EFFORT'
        assert reindex(bag).rewritten == ()  # the rewritten file is complete


def test_reindex_of_a_cut_before_any_channel_gives_a_bag_without_topics(
        flushed_bag: Path, tmp_path: Path) -> None:
    bag = _copy(flushed_bag, tmp_path)
    first_chunk = _chunks(bag / MCAP)[0][0]
    os.truncate(bag / MCAP, first_chunk + 100)  # inside the first schema, before the channels
    result = reindex(bag)
    assert result.message_counts == {} and result.rewritten == (MCAP,)
    assert BagReader(bag).topics == {} and BagReader(bag).message_total == 0
    with RosbagsReader(bag) as reader:
        assert reader.connections == [] and reader.message_count == 0


def test_reindex_of_a_complete_bag_rebuilds_the_writers_metadata(flushed_bag: Path,
                                                                 tmp_path: Path) -> None:
    bag = _copy(flushed_bag, tmp_path)
    before = (bag / MCAP).read_bytes()
    result = reindex(bag)
    assert result.rewritten == () and result.dropped_bytes == 0
    assert (bag / MCAP).read_bytes() == before
    assert (bag / 'metadata.yaml').read_text() == (flushed_bag / 'metadata.yaml').read_text()
    assert sorted(p.name for p in bag.iterdir()) == [MCAP, 'metadata.yaml']


def test_a_killed_writer_loses_only_what_it_had_not_flushed(tmp_path: Path) -> None:
    source = tmp_path / 'live' / NAME
    writer = _open_writer(source)
    flushed = 2 * FLUSH_EVERY + 3
    for topic, t, data in MESSAGES[:flushed]:
        writer.write(topic, data, t)
    writer.flush()
    for topic, t, data in MESSAGES[flushed:]:
        writer.write(topic, data, t)
    bag = tmp_path / 'killed' / NAME
    shutil.copytree(source, bag)  # what a SIGKILL leaves on disk now
    writer.close()
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match=f'`balance-bag reindex {bag}` rebuilds it'):
        BagReader(bag)
    result = reindex(bag)
    assert _recovered(bag) == MESSAGES[:flushed]
    assert result.rewritten == (
        MCAP, ) and result.dropped_bytes == 0  # the writer was between records
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == flushed
    assert info['starting_time']['nanoseconds_since_epoch'] == T0
    assert info['duration']['nanoseconds'] == MESSAGES[flushed - 1][1] - T0
    assert info['files'][0]['path'] == MCAP and info['files'][0]['message_count'] == flushed


def test_flush_interval_flushes_on_write(tmp_path: Path) -> None:
    source = tmp_path / 'live' / NAME
    writer = _open_writer(source, flush_interval=1e-9)  # always due: every write flushes
    for topic, t, data in MESSAGES:
        writer.write(topic, data, t)
    bag = tmp_path / 'killed' / NAME
    shutil.copytree(source, bag)
    writer.close()
    reindex(bag)
    assert _recovered(bag) == MESSAGES


def test_a_flush_before_any_message_writes_no_empty_chunk(tmp_path: Path) -> None:
    writer = _open_writer(tmp_path / NAME, flush_interval=1e-9)  # every write flushes
    writer.flush()  # nothing to flush: the schemas and channels wait for the first message's chunk
    for topic, t, data in MESSAGES[:3]:
        writer.write(topic, data, t)
    writer.close()
    with open(tmp_path / NAME / MCAP, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert [(c.message_start_time, c.message_end_time) for c in summary.chunk_indexes] == [
        (t, t) for _, t, _ in MESSAGES[:3]]
    assert _recovered(tmp_path / NAME) == MESSAGES[:3]


def test_without_flush_interval_nothing_is_flushed_before_close(tmp_path: Path) -> None:
    source = tmp_path / 'live' / NAME
    writer = _open_writer(source)
    for topic, t, data in MESSAGES:
        writer.write(topic, data, t)
    bag = tmp_path / 'killed' / NAME
    shutil.copytree(source, bag)
    writer.close()
    assert (bag / MCAP).stat().st_size == 0
    with pytest.raises(BagError, match=f'{bag / MCAP} is empty'):
        reindex(bag)


@pytest.mark.parametrize('value', [0, -1.0, float('inf'), float('nan'), '1', True])
def test_bad_flush_interval(tmp_path: Path, value: object) -> None:
    with pytest.raises(BagError, match='flush_interval must be a number of seconds > 0'):
        BagWriter(tmp_path / 'b', flush_interval=value)  # type: ignore[arg-type]
    assert not (tmp_path / 'b').exists()


def test_flush_after_close_is_refused(tmp_path: Path) -> None:
    writer = _open_writer(tmp_path / NAME)
    writer.close()
    with pytest.raises(BagError, match='is closed'):
        writer.flush()


def test_reindex_refuses_a_corrupt_chunk_and_changes_nothing(flushed_bag: Path,
                                                             tmp_path: Path) -> None:
    bag = _copy(flushed_bag, tmp_path)
    start, end = _chunks(bag / MCAP)[3]
    data = bytearray((bag / MCAP).read_bytes())
    # The top byte of the length of the fourth chunk's first record (after the opcode, 9 + 40
    # bytes into the chunk record): its records cannot be parsed. (rosbags writes no chunk CRC,
    # so a flipped byte inside a message's data would go unnoticed.)
    data[start + 9 + 40 + 8] ^= 0xFF
    (bag / MCAP).write_bytes(bytes(data))
    with pytest.raises(BagError,
                       match=rf'{bag / MCAP}: the record at byte {start} is corrupt') as error:
        reindex(bag)
    assert 'cannot be recovered' in str(error.value)
    assert (bag / MCAP).read_bytes() == bytes(data)
    assert sorted(p.name for p in bag.iterdir()) == [MCAP]


def test_reindex_errors_name_the_directory(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=f'bag {tmp_path / "nope"} does not exist'):
        reindex(tmp_path / 'nope')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagError, match=f'bag {tmp_path / "file"} is not a directory'):
        reindex(tmp_path / 'file')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=f'bag {tmp_path / "empty"} has no MCAP file'):
        reindex(tmp_path / 'empty')
    (tmp_path / 'text').mkdir()
    (tmp_path / 'text' / 'a_0.mcap').write_text('not an mcap file')
    with pytest.raises(BagError, match=f'{tmp_path / "text" / "a_0.mcap"} is not an MCAP file'):
        reindex(tmp_path / 'text')


# --------------------------------------------------------------------------- info

IMPULSE_SERIES_INFO = ("""
Files:             impulse_series_0.mcap
Bag size:          9.8 KiB
Storage id:        mcap
ROS Distro:        jazzy
Duration:          22.100000000s
Start:             Jan  1 1970 00:00:00.500000000 (0.500000000)
End:               Jan  1 1970 00:00:22.600000000 (22.600000000)
Messages:          11
Topic information: Topic: /push/request | Type: geometry_msgs/msg/WrenchStamped | Count: 11 | """
                       """Serialization Format: cdr
Service:           0
Service information: """)


@pytest.fixture
def utc(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Local time is UTC (ros2 bag info prints local time)."""
    monkeypatch.setenv('TZ', 'UTC')
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


def test_info_of_a_shipped_bag_is_what_ros2_bag_info_prints(utc: None) -> None:
    assert bag_info(REPO / 'bags' / 'impulse_series') == IMPULSE_SERIES_INFO


def test_info_lists_files_and_topics_one_a_line_and_services_apart(flushed_bag: Path,
                                                                   tmp_path: Path,
                                                                   utc: None) -> None:
    bag = tmp_path / NAME
    shutil.copytree(flushed_bag, bag)
    (bag / f'{NAME}_1.mcap').write_bytes((bag / MCAP).read_bytes())
    doc = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    info['relative_file_paths'].append(f'{NAME}_1.mcap')
    info['topics_with_message_count'].append({
        'topic_metadata': {'name': '/trigger/_service_event', 'type': 'std_srvs/srv/Trigger_Event',
                           'serialization_format': 'cdr'},
        'message_count': 4})
    info['message_count'] += 4
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(doc))
    size = sum(p.stat().st_size for p in bag.iterdir())
    lines = bag_info(bag).split('\n')
    indent = ' ' * 19
    assert lines[1:4] == [
        f'Files:             {MCAP}', f'{indent}{NAME}_1.mcap',
        f'Bag size:          {size / 1024:.1f} KiB'
    ]
    assert lines[6] == 'Duration:          0.059000000s'
    assert lines[7] == 'Start:             Nov 14 2023 22:13:20.000000000 (1700000000.000000000)'
    assert lines[9] == f'Messages:          {N_MESSAGES}'
    assert lines[10:13] == [
        f'Topic information: Topic: /push/request | Type: {WRENCH} | Count: 20 | Serialization '
        'Format: cdr',
        f'{indent}Topic: /push/applied | Type: {WRENCH} | Count: 20 | Serialization Format: cdr',
        f'{indent}Topic: /clock | Type: {CLOCK} | Count: 20 | Serialization Format: cdr'
    ]
    assert lines[13:] == [
        'Service:           1', 'Service information: Service: /trigger | '
        'Type: std_srvs/srv/Trigger | Event Count: 4 | Serialization Format: cdr', ''
    ]


# --------------------------------------------------------------------------- balance-bag


def _balance_bag(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'balance_ros.tools.bag', *args], cwd=REPO,
                          env={**os.environ, 'TZ':
                               'UTC'}, capture_output=True, text=True, timeout=60)


def test_balance_bag_info_prints_the_shipped_bags_info() -> None:
    done = _balance_bag('info', 'bags/impulse_series')
    assert (done.returncode, done.stdout, done.stderr) == (0, IMPULSE_SERIES_INFO + '\n', '')


def test_balance_bag_reindex_reports_what_it_recovered(flushed_bag: Path, tmp_path: Path) -> None:
    bag = _copy(flushed_bag, tmp_path)
    ends = _chunk_ends(bag / MCAP)
    os.truncate(bag / MCAP, ends[1] + 3)
    done = _balance_bag('reindex', str(bag))
    assert done.returncode == 0, done.stderr
    recovered = 2 * FLUSH_EVERY
    assert done.stdout.splitlines()[0] == (
        f'{bag}: {recovered} messages (/push/request 4, /push/applied 3, '
        '/clock 3); metadata.yaml rebuilt')
    assert f'{MCAP} had no summary or footer: rewritten complete' in done.stdout
    assert f'{bag}: left out the last 3 bytes: a record cut short' in done.stdout
    assert BagReader(bag).message_total == recovered


@pytest.mark.parametrize('command', ['info', 'reindex'])
def test_balance_bag_errors_name_the_directory_without_a_traceback(tmp_path: Path,
                                                                   command: str) -> None:
    (tmp_path / 'empty').mkdir()
    done = _balance_bag(command, str(tmp_path / 'empty'))
    problem = 'has no metadata.yaml' if command == 'info' else 'has no MCAP file'
    assert done.returncode == 2
    assert done.stdout == ''
    assert done.stderr.startswith(f'balance-bag: bag {tmp_path / "empty"} {problem}')
    assert len(done.stderr.splitlines()) == 1 and 'Traceback' not in done.stderr
