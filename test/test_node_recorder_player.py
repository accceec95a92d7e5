"""
recorder and push_player over real DDS.

Each node in its own process, this test as the peer (publishing /clock itself).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
import signal
import subprocess
import sys
import time

from balance_ros.core.io.bag_io import BagReader, BagWriter
from balance_ros.core.io.interfaces import (
    CLOCK, DIAGNOSTICS, EFFORT_COMMANDS, foot_wrench_topic, GAINS, JOINT_STATES, PUSH_REQUEST,
    SUITE_TOPICS, suite_topics,
)
from balance_ros.core.io.recording import load_push_schedule, NS, ns_to_stamp, stamp_to_ns, to_ns
from balance_ros.nodes.common import MATCHED_PUBLISHERS, MATCHED_SUBSCRIBERS, RELIABLE
from balance_ros.nodes.recorder import Recorder
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml

REPO = Path(__file__).resolve().parents[1]
N_MESSAGES = 1000
RATE_HZ = 1000.0
CLOCK_EVERY = 10
N_QUEUED = 300
MS = 1_000_000
KEEP_EVERY_MESSAGE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST, depth=N_MESSAGES)
"""The test publishers: the suite's QoS, but every message kept until acknowledged, so that a
transport hiccup on this loaded machine is repaired and only the recorder could lose one."""
CLOCK_START = 100 * NS
STEP = to_ns(0.01)


@dataclass
class Peer:
    """This test's own ROS node and executor."""

    node: Node
    executor: SingleThreadedExecutor

    def wait_until(self, condition: Callable[[], bool], timeout: float, what: str,
                   process: subprocess.Popen | None = None) -> None:
        """
        Spin until ``condition()`` holds.

        Fail after ``timeout`` wall seconds or if ``process`` died.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            if process is not None and process.poll() is not None:
                pytest.fail(f'node exited with {process.returncode} while waiting for {what}')
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)


@pytest.fixture
def peer() -> Iterator[Peer]:
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('test_peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield Peer(node, executor)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


@pytest.fixture
def launch(tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start a node process (sim time, output to files); stopped at teardown if still running."""
    processes: list[subprocess.Popen] = []

    def start(name: str, **parameters: object) -> subprocess.Popen:
        args = [
            sys.executable, '-m', f'balance_ros.nodes.{name}', '--ros-args', '-p',
            'use_sim_time:=true'
        ]
        for key, value in parameters.items():
            args += ['-p', f'{key}:={value}']
        out = open(tmp_path / f'{name}.out', 'w')  # noqa: SIM115 - closed by the process ending
        err = open(tmp_path / f'{name}.err', 'w')  # noqa: SIM115
        process = subprocess.Popen(args, cwd=REPO, stdout=out, stderr=err)
        out.close()
        err.close()
        processes.append(process)
        return process

    yield start
    for process in processes:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)


def stderr_of(tmp_path: Path, name: str) -> str:
    return (tmp_path / f'{name}.err').read_text()


# --------------------------------------------------------------------------- recorder


def _joint_state(i: int) -> JointState:
    msg = JointState(name=['ankle', 'hip'], position=[float(i), -float(i)], velocity=[0.5, 0.25],
                     effort=[1.0, 2.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(CLOCK_START + i * MS)
    return msg


def _acknowledged(publishers: dict[str, Publisher]) -> None:
    for topic, publisher in publishers.items():
        assert publisher.wait_for_all_acked(Duration(seconds=30)), f'{topic} not acknowledged'


def test_recorder_loses_no_message_and_finalizes_on_sigterm(peer: Peer,
                                                            launch: Callable[...,
                                                                             subprocess.Popen],
                                                            tmp_path: Path) -> None:
    bag = tmp_path / 'run_bag'
    recorder = launch('recorder', output=str(bag))
    node = peer.node
    publishers = {
        CLOCK: node.create_publisher(Clock, CLOCK, KEEP_EVERY_MESSAGE), JOINT_STATES:
        node.create_publisher(JointState, JOINT_STATES, KEEP_EVERY_MESSAGE), EFFORT_COMMANDS:
        node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, KEEP_EVERY_MESSAGE),
    }
    peer.wait_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers.values()),
                    30.0, "the recorder's subscriptions", recorder)
    begin = time.monotonic()
    for i in range(N_MESSAGES):
        state = _joint_state(i)
        if i % CLOCK_EVERY == 0:
            publishers[CLOCK].publish(Clock(clock=state.header.stamp))
        publishers[JOINT_STATES].publish(state)
        publishers[EFFORT_COMMANDS].publish(Float64MultiArray(data=[float(i), 2.0 * i]))
        time.sleep(max(0.0, begin + (i + 1) / RATE_HZ - time.monotonic()))
    _acknowledged(publishers)
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(timeout=30) == 0, stderr_of(tmp_path, 'recorder')
    assert (bag / 'metadata.yaml').is_file()

    published = {
        CLOCK: N_MESSAGES // CLOCK_EVERY, JOINT_STATES: N_MESSAGES, EFFORT_COMMANDS: N_MESSAGES
    }
    with RosbagsReader(bag) as reader:
        connections = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype
                for t, c in connections.items()} == suite_topics([foot_wrench_topic('foot')])
        assert {t: connections[t].msgcount for t in published} == published
        qos = {t: c.ext.offered_qos_profiles[0] for t, c in connections.items()}
        assert qos[GAINS].durability.name == 'TRANSIENT_LOCAL' and qos[GAINS].depth == 1000
        assert qos[JOINT_STATES].reliability.name == 'RELIABLE' and qos[JOINT_STATES].depth == 1000
        states = [(t, bytes(d)) for c, t, d in reader.messages([connections[JOINT_STATES]])]
    ours = BagReader(bag)
    assert {t: ours.message_count(t) for t in published} == published
    assert [m.data for m in ours.messages(JOINT_STATES)] == [d for _, d in states]

    decoded = [deserialize_message(d, JointState) for _, d in states]
    assert [m.position[0] for m in decoded] == [float(i) for i in range(N_MESSAGES)]  # in order
    log_times = [t for t, _ in states]
    assert log_times == sorted(log_times)
    # sim time
    assert CLOCK_START <= log_times[0] and log_times[-1] < CLOCK_START + N_MESSAGES * MS
    last_command = list(ours.messages(EFFORT_COMMANDS))[-1]
    assert deserialize_message(last_command.data,
                               Float64MultiArray).data.tolist() == [999.0, 1998.0]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data']['log_time'] == 'sim time (/clock)'


def test_recorder_summary_counts_its_matched_endpoints(
        peer: Peer, launch: Callable[..., subprocess.Popen], tmp_path: Path) -> None:
    """
    The 1 Hz /diagnostics summary counts the writers each reader has matched, per topic.

    And the readers each of its writers has matched.
    """
    recorder = launch('recorder', output=str(tmp_path / 'run_bag'))
    node = peer.node
    node.create_publisher(JointState, JOINT_STATES, RELIABLE)
    node.create_publisher(JointState, JOINT_STATES, RELIABLE)
    summaries: list[dict[str, str]] = []
    node.create_subscription(
        DiagnosticArray, DIAGNOSTICS, lambda m: summaries.extend(
            {v.key: v.value for v in s.values} for s in m.status if s.name == 'recorder'),
        RELIABLE)

    def matched() -> bool:
        # our reader and the recorder's own (it records /diagnostics)
        return any(s.get(MATCHED_PUBLISHERS + JOINT_STATES) == '2'
                   and s.get(MATCHED_SUBSCRIBERS + DIAGNOSTICS) == '2' for s in summaries)

    peer.wait_until(matched, 30.0, "the recorder's summary of its matched endpoints", recorder)
    newest = summaries[-1]
    assert newest['event'] == 'summary'
    assert newest[MATCHED_PUBLISHERS + GAINS] == '0'  # nobody writes it
    assert {key for key in newest if key.startswith(MATCHED_PUBLISHERS)} >= {
        MATCHED_PUBLISHERS + topic for topic in SUITE_TOPICS}


KILL_RATE_HZ = 100.0
KILL_AFTER = 4.0
"""Wall seconds of publishing before the recorder is killed (it is still receiving then)."""
SAFE_AGE = 1.0
"""The recorder's promise: every message published this long before a SIGKILL is in the bag."""


def test_recorder_killed_mid_run_loses_at_most_the_last_second(peer: Peer,
                                                               launch: Callable[...,
                                                                                subprocess.Popen],
                                                               tmp_path: Path) -> None:
    bag = tmp_path / 'killed_bag'
    recorder = launch('recorder', output=str(bag), topics=f"['{JOINT_STATES}']")
    node = peer.node
    clock = node.create_publisher(Clock, CLOCK, KEEP_EVERY_MESSAGE)
    states = node.create_publisher(JointState, JOINT_STATES, KEEP_EVERY_MESSAGE)
    peer.wait_until(
        lambda: states.get_subscription_count() >= 1 and clock.get_subscription_count() >= 1, 30.0,
        "the recorder's subscriptions", recorder)
    published: list[float] = []  # wall time (steady clock) of each publish
    begin = time.monotonic()
    while time.monotonic() - begin < KILL_AFTER:
        i = len(published)
        state = _joint_state(i)
        if i % CLOCK_EVERY == 0:
            clock.publish(Clock(clock=state.header.stamp))
        states.publish(state)
        published.append(time.monotonic())
        time.sleep(max(0.0, begin + (i + 1) / KILL_RATE_HZ - time.monotonic()))
    recorder.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    assert recorder.wait(timeout=30) == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()

    done = subprocess.run([sys.executable, '-m', 'balance_ros.tools.bag', 'reindex',
                           str(bag)], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    reader = BagReader(bag)
    positions = [
        deserialize_message(m.data, JointState).position[0] for m in reader.messages(JOINT_STATES)
    ]
    assert positions == [float(i)
                         for i in range(len(positions))]  # every one up to the last, in order
    must_have = sum(t < killed - SAFE_AGE for t in published)
    lost = len(published) - len(positions)
    print(
        f'SIGKILL after {len(published)} messages at {KILL_RATE_HZ:g} Hz: {len(positions)} in the '
        f'bag, {lost} lost ({lost / KILL_RATE_HZ:.2f} s); {must_have} were older than '
        f'{SAFE_AGE:g} s')
    assert len(positions) >= must_have
    assert reader.message_count(JOINT_STATES) == len(positions)
    with RosbagsReader(bag) as rosbags:
        assert {c.topic: c.msgcount for c in rosbags.connections} == {JOINT_STATES: len(positions)}
        assert rosbags.connections[0].ext.offered_qos_profiles[0].depth == 1000
    assert f'{len(positions)} messages ({JOINT_STATES} {len(positions)})' in done.stdout


def test_recorder_close_writes_what_is_still_queued(peer: Peer, tmp_path: Path) -> None:
    bag = tmp_path / 'queued_bag'
    rclpy.init(args=['--ros-args', '-p', f'output:={bag}', '-p', f"topics:=['{JOINT_STATES}']"])
    try:
        recorder = Recorder()  # never spun: everything it receives stays queued
        publishers = {
            JOINT_STATES: peer.node.create_publisher(JointState, JOINT_STATES, KEEP_EVERY_MESSAGE)
        }
        peer.wait_until(lambda: publishers[JOINT_STATES].get_subscription_count() >= 1, 30.0,
                        "the recorder's subscription")
        for i in range(N_QUEUED):
            publishers[JOINT_STATES].publish(_joint_state(i))
        _acknowledged(publishers)
        recorder.close()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown()
    reader = BagReader(bag)
    assert reader.topics == {JOINT_STATES: SUITE_TOPICS[JOINT_STATES]}
    positions = [deserialize_message(m.data, JointState).position[0] for m in reader.messages()]
    assert positions == [float(i) for i in range(N_QUEUED)]


def test_messages_taken_before_sim_time_begins_are_logged_at_the_first_tick(
        peer: Peer, tmp_path: Path) -> None:
    """
    Log at the first /clock tick what came before it, not at 0.

    Joint states taken before any /clock (DDS orders no two topics) are held by the sim-time
    recorder and logged at the first tick's time; the recorder here is never spun, so its close
    takes the joint states first and the clock last.
    """
    bag = tmp_path / 'early_bag'
    rclpy.init(args=['--ros-args', '-p', f'output:={bag}', '-p', 'use_sim_time:=true',
                     '-p', f"topics:=['{JOINT_STATES}', '{CLOCK}']"])
    try:
        recorder = Recorder()
        publishers = {
            JOINT_STATES: peer.node.create_publisher(JointState, JOINT_STATES, KEEP_EVERY_MESSAGE),
            CLOCK: peer.node.create_publisher(Clock, CLOCK, KEEP_EVERY_MESSAGE),
        }
        peer.wait_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers.values()),
                        30.0, "the recorder's subscriptions")
        for i in range(3):
            publishers[JOINT_STATES].publish(_joint_state(i))
        publishers[CLOCK].publish(Clock(clock=_joint_state(0).header.stamp))
        _acknowledged(publishers)
        recorder.close()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown()
    logged = {topic: [m.log_time_ns for m in BagReader(bag).messages([topic])]
              for topic in (JOINT_STATES, CLOCK)}
    assert logged == {JOINT_STATES: [CLOCK_START] * 3, CLOCK: [CLOCK_START]}


def test_recorder_refuses_an_existing_bag(launch: Callable[..., subprocess.Popen],
                                          tmp_path: Path) -> None:
    bag = tmp_path / 'old_bag'
    with BagWriter(bag) as writer:
        writer.add_topic(JOINT_STATES, SUITE_TOPICS[JOINT_STATES])
    before = sorted(p.name for p in bag.iterdir())
    recorder = launch('recorder', output=str(bag), topics=f"['{JOINT_STATES}']")
    assert recorder.wait(timeout=30) == 2
    assert 'overwrite' in stderr_of(tmp_path, 'recorder')
    assert sorted(p.name for p in bag.iterdir()) == before


# --------------------------------------------------------------------------- push_player


def test_player_replays_a_push_bag_shifted_and_ahead_of_time(peer: Peer,
                                                             launch: Callable[...,
                                                                              subprocess.Popen],
                                                             tmp_path: Path) -> None:
    bag = REPO / 'bags' / 'impulse_series'
    schedule = load_push_schedule(bag)
    start_delay, lead = to_ns(1.0), to_ns(0.5)
    player = launch('push_player', bag=str(bag), start_delay=1.0, lead_time=0.5, tail=0.0,
                    exit_when_done=True)
    node = peer.node
    now = [CLOCK_START]
    received: list[tuple[WrenchStamped, int]] = []
    node.create_subscription(WrenchStamped, PUSH_REQUEST, lambda m: received.append((m, now[0])),
                             RELIABLE)
    clock_publisher = node.create_publisher(Clock, CLOCK, RELIABLE)

    def publish_clock() -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns_to_stamp(now[0])
        clock_publisher.publish(msg)

    # The player's time source and its own /clock subscription.
    peer.wait_until(lambda: clock_publisher.get_subscription_count() >= 2, 30.0,
                    "the player's /clock", player)
    ticks = time.monotonic()

    def started() -> bool:
        nonlocal ticks
        if time.monotonic() - ticks > 0.05:  # the clock stands still until the player starts
            publish_clock()
            ticks = time.monotonic()
        return 'scenario starts at sim time' in stderr_of(tmp_path, 'push_player')

    peer.wait_until(started, 30.0, 'the player to start', player)
    t_start = CLOCK_START + start_delay

    for i, request in enumerate(schedule):
        due = t_start + request.stamp_ns - lead
        while now[0] < due:
            assert len(received) == i, f'request {i} arrived at {now[0]}, before {due}'
            now[0] = min(now[0] + STEP, due)
            publish_clock()
            peer.executor.spin_once(timeout_sec=0.0005)
        peer.wait_until(lambda: len(received) > i, 20.0, f'request {i}',
                        player)  # the clock holds at `due`

    assert len(received) == len(schedule)
    for (msg, arrival), request in zip(received, schedule):
        stamp = stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert stamp == t_start + request.stamp_ns
        assert stamp - arrival >= lead
        assert msg.header.frame_id == 'world'
        force, torque = msg.wrench.force, msg.wrench.torque
        assert (force.x, force.y, force.z, torque.x, torque.y,
                torque.z) == request.force + request.torque

    now[0] = t_start + schedule[-1].stamp_ns
    publish_clock()
    peer.wait_until(lambda: player.poll() is not None, 20.0, 'the player to exit when done')
    assert player.returncode == 0, stderr_of(tmp_path, 'push_player')


def test_player_starts_once_the_topic_has_min_subscribers(
        peer: Peer, launch: Callable[..., subprocess.Popen], tmp_path: Path) -> None:
    """
    With min_subscribers 2, one subscriber of /push/request does not start the playback.

    (the simulator alone: the recorder would miss the first requests); a second one does.
    """
    player = launch('push_player', bag=str(REPO / 'bags' / 'impulse_series'), min_subscribers=2,
                    exit_when_done=True)
    node = peer.node
    first = node.create_subscription(WrenchStamped, PUSH_REQUEST, lambda _: None, RELIABLE)
    clock_publisher = node.create_publisher(Clock, CLOCK, RELIABLE)

    def matched() -> bool:
        return clock_publisher.get_subscription_count() >= 2 and first.get_publisher_count() >= 1

    peer.wait_until(matched, 30.0, "the player's topics", player)

    def started() -> bool:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns_to_stamp(CLOCK_START)
        clock_publisher.publish(msg)
        time.sleep(0.05)
        return 'scenario starts at sim time' in stderr_of(tmp_path, 'push_player')

    deadline = time.monotonic() + 2.0  # 40 ticks with one subscriber matched
    while time.monotonic() < deadline:
        assert not started(), 'the playback started with one subscriber of two'
        peer.executor.spin_once(timeout_sec=0.001)
    node.create_subscription(WrenchStamped, PUSH_REQUEST, lambda _: None, RELIABLE)
    peer.wait_until(started, 30.0, 'the player to start with two subscribers', player)


def test_an_ended_node_is_unmatched_at_once(peer: Peer,
                                            launch: Callable[..., subprocess.Popen]) -> None:
    """
    A node that ends (SIGINT) leaves no endpoint behind: its peers unmatch it within 5 s.

    Its endpoints are released (common.release_endpoints) though its DDS participant is left to
    the process's end; were neither, its peers would hold the match for the participant's 20 s
    lease.
    """
    player = launch('push_player', bag=str(REPO / 'bags' / 'impulse_series'))
    requests = peer.node.create_subscription(WrenchStamped, PUSH_REQUEST, lambda _: None, RELIABLE)
    peer.wait_until(lambda: requests.get_publisher_count() == 1, 30.0, "the player's writer",
                    player)
    player.send_signal(signal.SIGINT)
    assert player.wait(timeout=30.0) == 0
    peer.wait_until(lambda: requests.get_publisher_count() == 0, 5.0, 'the writer to go')


@pytest.mark.parametrize('topic, type_name, expected', [
    ('/push/other', SUITE_TOPICS[PUSH_REQUEST], 'has no topic /push/request'),
    (PUSH_REQUEST, 'std_msgs/msg/Float64MultiArray', 'topic /push/request'),
])
def test_player_refuses_a_bag_without_the_push_topic(launch: Callable[..., subprocess.Popen],
                                                     tmp_path: Path, topic: str, type_name: str,
                                                     expected: str) -> None:
    bag = tmp_path / 'bad_bag'
    with BagWriter(bag) as writer:
        writer.add_topic(topic, type_name)
    player = launch('push_player', bag=str(bag))
    assert player.wait(timeout=30) == 2
    err = stderr_of(tmp_path, 'push_player')
    assert expected in err and str(bag) in err
