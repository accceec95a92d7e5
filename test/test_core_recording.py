"""
Tests of balance_ros.core.io.recording (no DDS).

Recorder topics, push scenarios and bags, playback timing.
"""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import sys

from balance_ros.core.errors import BagError, ConfigError
from balance_ros.core.io.bag_io import BagWriter, serialize
from balance_ros.core.io.interfaces import (
    DESIRED_STATE, foot_wrench_topic, GAINS, JOINT_STATES, PUSH_REQUEST, PushWrench, SUITE_TOPICS,
    suite_topics,
)
from balance_ros.core.io.recording import (
    load_push_schedule, load_scenarios, message_class, NS, ns_to_stamp, offered_qos, parse_topics,
    PlayerSettings, PushPlayback, PushRequest, RecorderSettings, scenario_header, stamp_to_ns,
    to_ns, write_scenario_bag,
)
from balance_ros.core.model.push import IMPULSE_DURATION, PushKind
from balance_ros.tools import make_bags
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores
import yaml

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / 'config' / 'push_scenarios.yaml'
LATERAL_SCENARIOS = REPO / 'config' / 'push_scenarios_lateral.yaml'
SCENARIOS_3D = REPO / 'config' / 'push_scenarios_3d.yaml'
WRENCH = SUITE_TOPICS[PUSH_REQUEST]
HEAD = 1.4918
TS = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def shipped() -> dict[str, object]:
    """Return the shipped scenarios of every model by name."""
    return {s.name: s for path in (SCENARIOS, LATERAL_SCENARIOS, SCENARIOS_3D)
            for s in load_scenarios(path)}


def write_config(tmp_path: Path, scenarios: object, model: str = 'sagittal') -> Path:
    path = tmp_path / 'scenarios.yaml'
    path.write_text(yaml.safe_dump({'model': str(REPO / 'config' / 'models' / f'{model}.yaml'),
                                    'scenarios': scenarios}))
    return path


def impulse(**fields: object) -> dict[str, object]:
    return {
        'kind': 'impulse', 'size': 5.0, 'height': 'head', 'direction': 'forward', 'start': 1.0,
        **fields
    }


# --------------------------------------------------------------------------- recorder


def test_topics_default_to_every_suite_topic() -> None:
    """
    By default the suite's topics with the default (sagittal) model's foot wrench.

    An empty list means the suite's topics without any foot's (their names come with the model).
    """
    assert RecorderSettings().topic_types() == suite_topics([foot_wrench_topic('foot')])
    assert suite_topics([foot_wrench_topic('foot')
                         ])['/foot/wrench'] == 'geometry_msgs/msg/WrenchStamped'
    assert parse_topics(None) == parse_topics(()) == SUITE_TOPICS  # `topics:=[]` arrives as None
    assert '/foot/wrench' not in SUITE_TOPICS


def test_topics_select_suite_topics_or_typed_others() -> None:
    assert parse_topics((JOINT_STATES, '/extra:std_msgs/Float64')) == {
        JOINT_STATES: SUITE_TOPICS[JOINT_STATES], '/extra': 'std_msgs/msg/Float64'}


@pytest.mark.parametrize('topics, message', [
    (('/not_ours',), 'not a suite topic'),
    (('joint_states',), 'absolute topic name'),
    ((JOINT_STATES, JOINT_STATES), 'twice'),
    (('/extra:no type',), 'invalid message type name'),
])
def test_bad_topics_name_the_parameter(topics: tuple[str, ...], message: str) -> None:
    with pytest.raises(ConfigError, match=f"'topics'.*{message}"):
        RecorderSettings(topics=topics)


def test_recorder_output_is_relative_to_the_current_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert RecorderSettings().output_path() == tmp_path / 'out' / 'run_bag'
    with pytest.raises(ConfigError, match="'output'"):
        RecorderSettings(output=' ')


def test_offered_qos_matches_the_suite() -> None:
    for topic in SUITE_TOPICS:
        qos = offered_qos(topic)
        latched = topic in (GAINS, DESIRED_STATE)
        assert (qos.reliability, qos.history) == ('reliable', 'keep_last')
        assert (qos.durability, qos.depth) == (('transient_local', 1000) if latched else
                                               ('volatile', 1000))


def test_message_class_resolves_types_without_rclpy() -> None:
    code = ('import sys; from balance_ros.core.io.recording import message_class as m; '
            "c = m('sensor_msgs/msg/JointState'); assert c.__name__ == 'JointState', c; "
            "assert m('rosgraph_msgs/Clock').__module__.startswith('rosgraph_msgs.msg'); "
            "assert 'rclpy' not in sys.modules")
    subprocess.run([sys.executable, '-c', code], check=True, cwd=REPO, timeout=60)
    with pytest.raises(ConfigError, match='nosuch_msgs.msg'):
        message_class('nosuch_msgs/msg/Thing')
    with pytest.raises(ConfigError, match='no class Nothing'):
        message_class('std_msgs/msg/Nothing')


# --------------------------------------------------------------------------- scenarios


def test_shipped_scenarios_follow_the_paper(shipped: dict) -> None:
    assert list(shipped) == [
        'impulse_series', 'constant_series', 'mixed_sequence', 'lateral_mixed_sequence',
        '3d_mixed_sequence'
    ]
    impulses, constants, mixed, *_ = shipped.values()
    assert [p.size for p in impulses.pushes] == [2.5, 5.0, 8.0, 10.0, 11.0]  # Fig. 3
    # Fig. 4 is 10-40 N; the node suite recovers head constant pushes up to 31.5 N (README)
    assert [p.size for p in constants.pushes] == [6.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    for scenario, kind in ((impulses, PushKind.IMPULSE), (constants, PushKind.CONSTANT)):
        assert all(p.kind is kind and p.height == pytest.approx(HEAD) and p.direction == 0.0
                   for p in scenario.pushes)
        gaps = [
            b.start - (a.start + a.length) for a, b in zip(scenario.pushes, scenario.pushes[1:])
        ]
        assert min(gaps + [scenario.recovery]) >= 4.0 - 1e-9
    assert all(p.duration == 4.0 for p in constants.pushes)

    last = mixed.pushes[-1]
    assert last.start + last.length == pytest.approx(8.5) and mixed.recovery == 4.0  # Fig. 5
    assert {p.kind for p in mixed.pushes} == set(PushKind)
    assert {round(p.height, 4) for p in mixed.pushes} == {0.5, 1.1, HEAD}
    assert {p.direction for p in mixed.pushes} == {0.0, math.pi}


def test_lateral_sequence_is_sideways_and_on_the_table_rows(shipped: dict) -> None:
    """
    Left and right impulses and constant pushes at the pelvis, torso and head.

    On the lateral tables' rows (a push below the lowest row is clamped to it, and fell), and
    within what the upright LQR recovers by the paper's criterion (impulses <= 6 N*s, constant <=
    20 N).
    """
    from balance_ros.core.control.gain_table import load_table
    lateral = shipped['lateral_mixed_sequence']
    assert {p.kind for p in lateral.pushes} == set(PushKind)
    assert {p.direction for p in lateral.pushes} == {-math.pi / 2, math.pi / 2}
    assert {round(p.height, 4) for p in lateral.pushes} == {0.661, 1.0, 1.314}
    repo = Path(__file__).resolve().parent.parent
    for kind in PushKind:
        heights = load_table(repo / 'gain_tables' / f'lateral_{kind.value}.json').heights
        assert all(heights[0] - 1e-9 <= p.height <= heights[-1] + 1e-9 for p in lateral.pushes
                   if p.kind is kind)
    assert all(p.size <= (6.0 if p.kind is PushKind.IMPULSE else 20.0) for p in lateral.pushes)


def test_3d_sequence_comes_from_every_side_within_the_upright_lqr(shipped: dict) -> None:
    """
    Impulses and constant pushes from five directions, at the 3-D table heights.

    (the torso, 1.0 m, and the head) and well within what the upright LQR recovers in its weakest
    direction (README: 5.75 N*s and 12.5 N sideways), as the 3-D suite runs on it.
    """
    sequence = shipped['3d_mixed_sequence']
    assert {p.kind for p in sequence.pushes} == set(PushKind)
    assert len({round(p.direction, 6) for p in sequence.pushes}) == 5
    assert {round(p.height, 4) for p in sequence.pushes} == {1.0, 1.3107}
    assert all(p.size <= (3.0 if p.kind is PushKind.IMPULSE else 8.0) for p in sequence.pushes)


def test_mixed_sequence_stays_inside_what_the_tables_recover(shipped: dict) -> None:
    limits = {(PushKind.IMPULSE, HEAD): 11.0, (PushKind.CONSTANT, HEAD): 30.0,
              (PushKind.CONSTANT, 1.1): 45.0}
    for push in shipped['mixed_sequence'].pushes:
        height = round(push.height, 4)
        limit = 60.0 if height == 0.5 else limits.get((push.kind, height), 11.0)
        assert push.size <= 0.7 * limit, push


def test_requests_start_and_end_each_push_then_end_the_scenario(tmp_path: Path) -> None:
    path = write_config(
        tmp_path, {
            's': {
                'pushes': [
                    impulse(start=0.5, size=2.0), {
                        'kind': 'constant', 'size': 20.0, 'height': 1.1, 'direction': 'backward',
                        'start': 2.0, 'duration': 1.0
                    }, {
                        'kind': 'constant', 'size': 30.0, 'height': 0.5, 'direction': 0.25,
                        'start': 3.0, 'duration': 0.5
                    },
                ], 'recovery':
                2.0
            }
        })
    (scenario,) = load_scenarios(path)
    requests = scenario.requests()
    assert [r.stamp_ns for r in requests] == [to_ns(t) for t in (0.5, 0.6, 2.0, 3.0, 3.5, 5.5)]
    pushes = [PushWrench.from_wrench(np.array(r.force), np.array(r.torque)) for r in requests]
    assert [p.force
            for p in pushes] == pytest.approx([2.0 / IMPULSE_DURATION, 0.0, 20.0, 30.0, 0.0, 0.0])
    assert [p.height for p in pushes] == pytest.approx([HEAD, 0.0, 1.1, 0.5, 0.0, 0.0])
    assert pushes[2].direction == pytest.approx(
        math.pi) and pushes[3].direction == pytest.approx(0.25)
    assert requests[0].force[0] > 0 > requests[2].force[0]  # forward +x, backward -x
    assert all(r.frame_id == 'world' for r in requests)
    assert scenario.duration == pytest.approx(5.5)


def test_no_end_request_when_there_is_no_recovery(tmp_path: Path) -> None:
    (scenario, ) = load_scenarios(
        write_config(tmp_path, {'s': {'pushes': [impulse()], 'recovery': 0.0}}))
    assert [r.stamp_ns for r in scenario.requests()] == [to_ns(1.0), to_ns(1.1)]


@pytest.mark.parametrize('scenario, field, message', [
    ({'pushes': [impulse(kind='pull')], 'recovery': 1.0
      }, 'pushes[0].kind', "impulse' or 'constant"),
    ({'pushes': [impulse(size=-1.0)], 'recovery': 1.0}, 'pushes[0].size', 'must be > 0'),
    ({'pushes': [impulse(size='big')], 'recovery': 1.0}, 'pushes[0].size', 'finite number'),
    ({'pushes': [impulse(height='neck')], 'recovery': 1.0}, 'pushes[0].height', "or 'head'"),
    ({'pushes': [impulse(direction='up')], 'recovery': 1.0
      }, 'pushes[0].direction', "'forward', 'backward', 'left', 'right'"),
    ({'pushes': [impulse(start=-0.5)], 'recovery': 1.0}, 'pushes[0].start', '>= 0'),
    ({'pushes': [impulse(duration=1.0)], 'recovery': 1.0
      }, 'pushes[0].duration', 'give no duration'),
    ({'pushes': [impulse(kind='constant')], 'recovery': 1.0
      }, 'pushes[0].duration', 'finite number'),
    ({'pushes': [impulse(colour='red')], 'recovery': 1.0}, 'pushes[0]', 'unknown field'),
    ({'pushes': [impulse(start=1.0), impulse(start=1.05)], 'recovery': 1.0
      }, 'pushes[1].start', 'previous push ends'),
    ({'pushes': [], 'recovery': 1.0}, 'pushes', 'non-empty list'),
    ({'pushes': [impulse()]}, 'recovery', 'finite number'),
    ({'pushes': [impulse()], 'recovery': 1.0, 'extra': 1}, '', 'must be a mapping of description'),
])
def test_scenario_errors_name_the_file_and_field(tmp_path: Path, scenario: dict, field: str,
                                                 message: str) -> None:
    path = write_config(tmp_path, {'bad': scenario})
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    text = str(info.value)
    assert text.startswith(f"{path}: scenarios.bad{'.' + field if field else ''}:"), text
    assert message in text


def test_scenario_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='not found'):
        load_scenarios(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: [unclosed')
    with pytest.raises(ConfigError, match=f'{bad}: not valid YAML'):
        load_scenarios(bad)
    bad.write_text(yaml.safe_dump({'model': 'nope.yaml', 'scenarios': {'s': {}}}))
    with pytest.raises(ConfigError, match=f'{bad}: model: '):
        load_scenarios(bad)
    bad.write_text(
        yaml.safe_dump({'model': {'urdf': '../urdf/sagittal.urdf'}, 'scenarios': {'s': {}}}))
    with pytest.raises(ConfigError, match=f'{bad}: model must name a model file'):
        load_scenarios(bad)
    with pytest.raises(ConfigError, match="demo: 'other' is not one of its scenarios"):
        doc = yaml.safe_load(
            write_config(tmp_path, {'s': {'pushes': [impulse()], 'recovery': 1.0}}).read_text())
        bad.write_text(yaml.safe_dump({**doc, 'demo': 'other'}))
        load_scenarios(bad)
    with pytest.raises(ConfigError, match='plain directory name'):
        load_scenarios(
            write_config(tmp_path, {'../escape': {'pushes': [impulse()], 'recovery': 1.0}}))


# --------------------------------------------------------------------------- push bags


def test_scenario_bag_round_trip_with_rosbags(tmp_path: Path, shipped: dict) -> None:
    scenario = shipped['mixed_sequence']
    bag = write_scenario_bag(scenario, tmp_path / 'mixed', 'push_scenarios.yaml')
    requests = scenario.requests()
    with RosbagsReader(bag) as reader:
        assert [(c.topic, c.msgtype, c.msgcount) for c in reader.connections] == [
            (PUSH_REQUEST, WRENCH, len(requests))]
        rows = [(t, TS.deserialize_cdr(d, c.msgtype)) for c, t, d in reader.messages()]
    for (log_time, msg), request in zip(rows, requests, strict=True):
        assert log_time == stamp_to_ns(msg.header.stamp.sec,
                                       msg.header.stamp.nanosec) == request.stamp_ns
        assert msg.header.frame_id == 'world'
        wrench = msg.wrench
        assert (wrench.force.x, wrench.force.y, wrench.force.z) == request.force
        assert (wrench.torque.x, wrench.torque.y, wrench.torque.z) == request.torque
    custom = yaml.safe_load(
        (bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['custom_data']
    assert custom['scenario'] == 'mixed_sequence' and float(
        custom['duration']) == pytest.approx(12.5)
    assert [p['size']
            for p in yaml.safe_load(custom['pushes'])] == [p.size for p in scenario.pushes]
    assert load_push_schedule(bag) == requests


def test_lateral_scenarios_push_sideways_at_the_lateral_head(tmp_path: Path) -> None:
    """Directions left (+y) and right (−y); 'head' is the lateral model's head (1.314 m)."""
    path = write_config(
        tmp_path, {
            's': {
                'pushes': [impulse(direction='left'),
                           impulse(direction='right', start=2.0)], 'recovery': 0.0
            }
        }, model='lateral')
    (scenario,) = load_scenarios(path)
    first, _, second, _ = scenario.requests()
    assert first.force == pytest.approx(
        (0.0, 5.0 / IMPULSE_DURATION, 0.0))  # 5 N*s over 0.1 s, towards +y
    assert second.force[1] < 0.0 and abs(second.force[0]) < 1e-12
    assert PushWrench.from_wrench(np.array(first.force),
                                  np.array(first.torque)).height == pytest.approx(1.314)
    assert scenario_header(LATERAL_SCENARIOS) == (REPO / 'config' / 'models' / 'lateral.yaml',
                                                  'lateral_mixed_sequence')
    assert scenario_header(SCENARIOS)[1] == 'mixed_sequence'


def test_shipped_bags_are_up_to_date(shipped: dict, tmp_path: Path) -> None:
    configs = [arg for path in (SCENARIOS, LATERAL_SCENARIOS, SCENARIOS_3D)
               for arg in ('--config', str(path))]
    assert make_bags.main([*configs, '--output-dir', str(tmp_path)]) == 0
    assert sorted(p.name for p in (REPO / 'bags').iterdir()) == sorted(shipped)
    for name, scenario in shipped.items():
        assert load_push_schedule(REPO / 'bags' / name) == scenario.requests(), name
        for part in ('metadata.yaml', f'{name}_0.mcap'):
            assert (REPO / 'bags' / name /
                    part).read_bytes() == (tmp_path / name / part).read_bytes(), (
                        f'bags/{name} is stale: run balance-make-bags')


def test_make_bags_reports_a_bad_config(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert make_bags.main(['--config',
                           str(tmp_path / 'none.yaml'), '--output-dir',
                           str(tmp_path)]) == 2
    assert 'none.yaml: scenario file not found' in capsys.readouterr().err


def _bag(tmp_path: Path, topic: str, type_name: str, messages: list[bytes]) -> Path:
    path = tmp_path / 'bag'
    with BagWriter(path) as writer:
        writer.add_topic(topic, type_name)
        for i, data in enumerate(messages):
            writer.write(topic, data, i)
    return path


def _request_bytes(stamp: float, force: float = 1.0) -> bytes:
    return serialize(
        PushRequest(to_ns(stamp), (force, 0.0, 0.0), (0.0, force, 0.0)).to_message(), WRENCH)


@pytest.mark.parametrize('topic, type_name, messages, message', [
    ('/other', WRENCH, [_request_bytes(0.0)], 'has no topic /push/request'),
    (PUSH_REQUEST, 'std_msgs/msg/Float64', [],
     'topic /push/request .* has type std_msgs/msg/Float64'),
    (PUSH_REQUEST, WRENCH, [], 'has no messages on /push/request'),
    (PUSH_REQUEST, WRENCH, [_request_bytes(2.0), _request_bytes(1.0)
                            ], 'message 1 is stamped before'),
    (PUSH_REQUEST, WRENCH, [_request_bytes(1.0, math.nan)], 'message 0 has a non-finite wrench'),
])
def test_push_schedule_refuses_bad_bags(tmp_path: Path, topic: str, type_name: str,
                                        messages: list[bytes], message: str) -> None:
    with pytest.raises(BagError, match=message):
        load_push_schedule(_bag(tmp_path, topic, type_name, messages))


# --------------------------------------------------------------------------- playback


def playback(**settings: float) -> PushPlayback:
    stamps = (0.0, 1.0, 1.1)
    requests = tuple(
        PushRequest(to_ns(t), (float(i), 0.0, 0.0), (0.0, 0.0, 0.0)) for i, t in enumerate(stamps))
    return PushPlayback(
        requests,
        PlayerSettings(**{'start_delay': 1.0, 'lead_time': 0.5, 'tail': 0.0, **settings}))


def test_playback_shifts_the_schedule_to_the_start() -> None:
    play = playback()
    assert not play.started
    schedule = play.start(10 * NS)
    assert play.started and play.remaining == 3
    assert [r.stamp_ns for r in schedule] == [to_ns(t) for t in (11.0, 12.0, 12.1)]
    assert [r.force[0] for r in schedule] == [0.0, 1.0, 2.0]
    with pytest.raises(RuntimeError, match='already started'):
        play.start(11 * NS)


def test_playback_publishes_each_request_lead_time_ahead() -> None:
    play = playback()
    play.start(10 * NS)
    assert play.tick(to_ns(10.49)).due == ()
    tick = play.tick(to_ns(10.5))  # 11.0 - 0.5: due exactly now
    assert [r.stamp_ns for r in tick.due] == [to_ns(11.0)] and tick.late == 0 and not tick.done
    assert play.tick(to_ns(10.6)).due == ()  # each request once
    tick = play.tick(to_ns(11.7))  # both remaining requests at once, in order
    assert [r.stamp_ns for r in tick.due] == [to_ns(12.0), to_ns(12.1)] and tick.late == 0
    assert play.remaining == 0 and not tick.done
    assert not play.tick(to_ns(12.09)).done
    assert play.tick(to_ns(12.1)).done


def test_playback_reports_late_requests_clock_jumps_and_waits_the_tail() -> None:
    play = playback(start_delay=0.0, tail=2.0)
    play.start(5 * NS)
    tick = play.tick(5 *
                     NS)  # start_delay < lead_time: the first request is already due at its stamp
    assert len(tick.due) == 1 and tick.late == 1 and not tick.backwards
    tick = play.tick(to_ns(4.0))
    assert tick.backwards and tick.due == ()
    assert not play.tick(to_ns(4.1)).backwards
    tick = play.tick(to_ns(6.05))
    assert len(tick.due) == 2 and tick.late == 1 and not tick.done  # 6.0 late, 6.1 ahead
    assert not play.tick(to_ns(8.09)).done
    assert play.tick(to_ns(8.1)).done


def test_playback_needs_a_start_and_requests() -> None:
    with pytest.raises(RuntimeError, match='before start'):
        playback().tick(0)
    with pytest.raises(BagError, match='at least one request'):
        PushPlayback((), PlayerSettings())


@pytest.mark.parametrize('field, value', [
    ('bag', ''), ('topic', 'push/request'), ('start_delay', -1.0), ('lead_time', math.inf),
    ('tail', -0.1), ('wait_timeout', 0.0), ('exit_when_done', 1),
])
def test_player_settings_name_the_bad_parameter(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"parameter '{field}'"):
        PlayerSettings(**{field: value})


def test_stamp_conversions() -> None:
    assert ns_to_stamp(to_ns(12.345)) == (12, 345_000_000)
    assert stamp_to_ns(12, 345_000_000) == to_ns(12.345)
    assert ns_to_stamp(to_ns(0.1) + to_ns(0.2)) == (0, 300_000_000)  # exact, unlike float seconds
