"""
Every node survives every malformed message: property-based tests (hypothesis) over real DDS.

Each node runs once per test class in its own process (sagittal model, ``config/sagittal.yaml``);
the test process is its peer.  An example is a burst (1 to 300 messages at once) of one kind of bad
input on one subscribed topic (non-finite or ±1e308 values, negative, zero, equal, older and
far-future stamps, nanosec ≥ 10⁹, wrong sizes, wrong or missing layouts, unknown, missing and
repeated joint names), then good input until the node has recovered.  Each example checks that

* the node process is alive;
* the problem the burst is made of was reported on /diagnostics exactly once (one ``event=start``:
  once per episode, not once per message) and its episode ended (``event=end``) on good input;
* no problem started more than once in the example;
* what the node published stayed finite (the torque controller: every command on
  /effort_controller/commands also within the URDF's effort limits).

Examples are derandomized (the same in every run).  Bursts are published without spinning, so
the node's answers to the good input that follows come after all of them (one writer per topic:
DDS keeps its order).
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from balance_ros.core.control.safety import (
    DESIRED_REJECTED, GAINS_REJECTED, JOINT_REJECTED, OUT_OF_ORDER, STALE, WRENCH_REJECTED,
)
from balance_ros.core.io import interfaces
from balance_ros.core.io.interfaces import (
    ESTIMATE_FIELDS, ESTIMATE_LABEL, gain_labels, PushWrench, stamp_label,
)
from balance_ros.nodes.common import LATCHED, RELIABLE
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from factory import REPO, robot
from geometry_msgs.msg import WrenchStamped
from hypothesis import event, given, HealthCheck, Phase, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

MODEL = robot('sagittal')
JOINTS = MODEL.joint_names  # config/sagittal.yaml: joints [ankle, hip], the model order
STATES = MODEL.state_names
LIMIT = np.asarray(MODEL.effort_limit, dtype=float)
FOOT = interfaces.foot_wrench_topic('foot')
PERIOD_NS = 10_000_000
WAIT = 30.0
"""Generous wall-clock bound for anything that must happen (a loaded 2-core machine)."""


def fuzz(examples: int) -> settings:
    """
    Derandomized (the same examples in every run), no deadline; no shrinking.

    The node's state has moved on, a shrunk example would not replay a failure.
    """
    return settings(derandomize=True, deadline=None, max_examples=examples, database=None,
                    phases=[Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


BAD = (math.nan, math.inf, -math.inf)
HUGE = (1e308, -1e308, 1.7976931348623157e308)

bursts = st.one_of(st.just(1), st.integers(2, 20), st.integers(100, 300))
nonfinite = st.sampled_from(BAD)
huge = st.one_of(st.sampled_from(HUGE), st.floats(-1e308, 1e308))


def stamp(ns: int) -> Time:
    """Integer nanoseconds (≥ 0) as a message stamp."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def raw_stamp(sec: int, nanosec: int) -> Time:
    """Any stamp a message can hold (int32 sec, uint32 nanosec)."""
    return Time(sec=sec, nanosec=nanosec)


OLDER = st.one_of(
    st.tuples(st.just('raw'), st.integers(-2**31, -1), st.integers(0, 2**32 - 1)),
    st.just(('raw', 0, 0)),
    st.tuples(st.just('back'), st.integers(0, 10**10)),
    st.tuples(st.just('carry'), st.integers(1_000_000_000, 2**32 - 1)))
"""How to make a stamp at or before the last one (``older``): negative, zero, equal or older,
nanosec ≥ 10⁹."""


def older(spec: tuple, last_ns: int) -> Time:
    """
    Return a stamp at or before ``last_ns`` (≥ 10 s) as drawn.

    From OLDER (strategies must not depend on the node's state: hypothesis replays them).
    """
    if spec[0] == 'raw':
        return raw_stamp(spec[1], spec[2])
    if spec[0] == 'back':
        return stamp(max(last_ns - spec[1], 0))
    return raw_stamp(last_ns // 1_000_000_000 - 5, spec[1])  # sec − 5 + at most 4.29 s


def future_stamps() -> st.SearchStrategy:
    """Stamps far after any the test uses: up to int32 seconds and the largest nanosec."""
    return st.one_of(st.just((2**31 - 1, 2**32 - 1)), st.just((2**31 - 1, 0)),
                     st.tuples(st.integers(10**6, 2**31 - 1),
                               st.integers(0, 2**32 - 1))).map(lambda s: raw_stamp(*s))


def any_stamps() -> st.SearchStrategy:
    return st.tuples(st.integers(-2**31, 2**31 - 1),
                     st.integers(0, 2**32 - 1)).map(lambda s: raw_stamp(*s))


def with_one(values: Sequence[float], bad: st.SearchStrategy) -> st.SearchStrategy:
    """``values`` with one entry replaced by a draw of ``bad``."""
    return st.tuples(st.integers(0, len(values) - 1), bad).map(
        lambda ib: [ib[1] if i == ib[0] else v for i, v in enumerate(values)])


def bad_names() -> st.SearchStrategy:
    """Joint name lists with an unknown, repeated or missing name (as many values as names)."""
    return st.sampled_from([['ankle', 'knee'], ['ankle', 'ankle'], ['ankle'],
                            ['hip', 'ankle', 'hip'], ['', 'hip'], ['ankle', 'hip', 'waist'], []])


@st.composite
def bad_joint_content(draw: st.DrawFn) -> tuple[list[str], list[float], list[float]]:
    """
    (names, positions, velocities) a joint state must reject.

    non-finite, wrong sizes, bad names.
    """
    kind = draw(st.sampled_from(['position', 'velocity', 'size', 'names']))
    names, q, v = list(JOINTS), [0.0, 0.0], [0.0, 0.0]
    if kind == 'position':
        q = draw(with_one(q, nonfinite))
    elif kind == 'velocity':
        v = draw(with_one(v, nonfinite))
    elif kind == 'size':
        q = draw(st.lists(huge, max_size=5).filter(lambda x: len(x) != 2))
        v = draw(st.one_of(st.just(v), st.lists(huge, max_size=5)))
    else:
        names = draw(bad_names())
        q = v = [0.0] * len(names)
    return names, q, v


# --------------------------------------------------------------------------- the peer


@dataclass
class Peer:
    """The test's node, one node process and what that process reported."""

    name: str
    log: Path
    context: Context = field(default_factory=Context)
    statuses: list[tuple[str, str, str]] = field(default_factory=list)  # (event, key, message)
    violations: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f'{self.name}_fuzzer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics = self.node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS,
                                                         self._on_diagnostics, RELIABLE)
        self.process: subprocess.Popen | None = None
        self.arrays = 0

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.arrays += 1
        for status in msg.status:
            if status.name != self.name:
                continue
            event = next((kv.value for kv in status.values if kv.key == 'event'), '')
            if event in ('start', 'end'):
                key, _, message = status.message.partition(': ')
                if event == 'start' and status.level == DiagnosticStatus.OK and key.endswith(
                        ' lifted'):
                    continue  # a contact phase, not a problem
                self.statuses.append((event, key, message))

    def start(self, *parameters: str) -> None:
        """
        Run the node with the sagittal parameter file and ``parameters``.

        ``parameters`` are ``name:=value``, given for this node: the file's node section would
        win over a plain ``-p``.
        """
        args = [sys.executable, '-m', f'balance_ros.nodes.{self.name}', '--ros-args',
                '--params-file', str(REPO / 'config' / 'sagittal.yaml')]
        for parameter in parameters:
            args += ['-p', f'{self.name}:{parameter}']
        self.process = subprocess.Popen(args, cwd=REPO, stdout=self.log.open('w'),
                                        stderr=subprocess.STDOUT)

    def stop(self) -> None:
        """SIGINT the node (kill if it hangs) and close the peer."""
        try:
            if self.process is not None and self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(timeout=10)
        finally:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.shutdown(context=self.context)

    def assert_alive(self) -> None:
        assert self.process is not None and self.process.poll() is None, (
            f'{self.name} died:\n{self.log.read_text(errors="replace")[-4000:]}')

    def spin_until(self, condition: Callable[[], bool], what: str, timeout: float = WAIT) -> None:
        """Process callbacks until ``condition`` holds; fail if the node exits or on timeout."""
        deadline = time.monotonic() + timeout
        while not condition():
            self.assert_alive()
            assert time.monotonic() < deadline, (
                f'timed out waiting for {what}\n{self.log.read_text(errors="replace")[-3000:]}')
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, condition: Callable[[], bool], seconds: float) -> None:
        """
        Process callbacks until ``condition`` holds.

        Or ``seconds`` passed (no failure: the caller checks what happened).
        """
        deadline = time.monotonic() + seconds
        while not condition() and time.monotonic() < deadline:
            self.assert_alive()
            self.executor.spin_once(timeout_sec=0.005)

    def count(self, event: str, key: str, since: int = 0) -> int:
        return sum(1 for e, k, _ in self.statuses[since:] if e == event and k == key)

    def active(self, key: str) -> bool:
        """Whether the key's episode is open (its last event was a start)."""
        events = [e for e, k, _ in self.statuses if k == key]
        return bool(events) and events[-1] == 'start'

    def open_problems(self) -> set[str]:
        return {k for _, k, _ in self.statuses if self.active(k)}

    def recovered(self, expected: Sequence[str]) -> bool:
        """Whether each expected problem was reported since the mark and no problem is open."""
        return all(self.count('start', k, self.mark) > 0
                   for k in expected) and not self.open_problems()

    def good(self) -> None:
        """Good input, and its answer."""
        raise NotImplementedError

    def recover(self, expected: Sequence[str]) -> None:
        """Good input until the expected problems were reported and every episode ended."""
        deadline = time.monotonic() + WAIT
        while not self.recovered(expected):
            assert time.monotonic() < deadline, (
                f'{expected} not reported, or {self.open_problems()} never ended: '
                f'{self.statuses[self.mark:]} ({self.arrays} diagnostics arrays received)\n'
                f'{self.log.read_text(errors="replace")[-3000:]}')
            self.good()

    def check_example(self, mark: int, expected: Sequence[str]) -> None:
        """
        After an example: the node lives.

        Each expected problem started exactly once (the burst is one episode) and ended, and
        nothing it published was unsafe. (Other problems may have more than one episode: a burst
        beyond a topic's keep-last 100 loses messages, so, say, the estimator's 'unpaired input'
        can end and start again within it.)
        """
        self.assert_alive()
        started = [k for e, k, _ in self.statuses[mark:] if e == 'start']
        for key in expected:
            assert started.count(key) == 1, (key, self.statuses[mark:])
            assert not self.active(key), (key, self.statuses[mark:])
        assert not self.violations, self.violations[:5]


def fuzz_peer(name: str, tmp_path_factory: pytest.TempPathFactory, cls: type, *parameters:
              str) -> Iterator[Any]:
    """Yield a peer of ``cls`` and its node process, for one test class."""
    peer = cls(name, tmp_path_factory.mktemp(name) / f'{name}.log')
    try:
        peer.start(*parameters)
        peer.connect()
        yield peer
    finally:
        peer.stop()


def joint_state(st_: Time, names: Sequence[str], q: Sequence[float], v: Sequence[float],
                effort: Sequence[float] = ()) -> JointState:
    msg = JointState(name=list(names), position=[float(x) for x in q],
                     velocity=[float(x) for x in v], effort=[float(x) for x in effort])
    msg.header.stamp = st_
    return msg


def wrench(st_: Time, values: Sequence[float], frame: str = 'foot') -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp, msg.header.frame_id = st_, frame
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(x) for x in values)
    return msg


def multi_array(dims: Sequence[tuple[str, int, int]], data: Sequence[float],
                offset: int = 0) -> Float64MultiArray:
    msg = Float64MultiArray(data=[float(x) for x in data])
    msg.layout.dim = [
        MultiArrayDimension(label=label, size=size, stride=stride) for label, size, stride in dims
    ]
    msg.layout.data_offset = offset
    return msg


UPRIGHT = [0.0, 0.0, MODEL.weight, 0.0, 0.0, 0.0]
"""The sagittal foot's reading standing still."""


# --------------------------------------------------------------------------- torque controller


class ControllerPeer(Peer):
    """Publishes the controller's inputs and /clock; checks every command it publishes."""

    def connect(self) -> None:
        n = self.node
        self.clock = n.create_publisher(Clock, interfaces.CLOCK, RELIABLE)
        self.states = n.create_publisher(JointState, interfaces.JOINT_STATES, RELIABLE)
        self.wrench = n.create_publisher(WrenchStamped, FOOT, RELIABLE)
        # keep-last 100 (not the scheduler's depth 1), so that a burst is not overwritten before
        # delivery
        self.gains = n.create_publisher(Float64MultiArray, interfaces.GAINS, LATCHED)
        self.desired = n.create_publisher(JointState, interfaces.DESIRED_STATE, LATCHED)
        self.commands: list[np.ndarray] = []
        self.command_sub = n.create_subscription(Float64MultiArray, interfaces.EFFORT_COMMANDS,
                                                 self._on_command, RELIABLE)
        self.cursor = 1000 * PERIOD_NS
        self.sim_time = 1000.0
        endpoints = [self.states, self.wrench, self.gains, self.desired]
        self.spin_until(
            lambda: all(p.get_subscription_count() >= 1 for p in endpoints) and self.command_sub.
            get_publisher_count() >= 1 and self.diagnostics.get_publisher_count() >= 1,
            'the controller to connect', 60.0)
        self.publish_clock()
        self.good()

    def _on_command(self, msg: Float64MultiArray) -> None:
        command = np.array(msg.data)
        self.commands.append(command)
        if command.shape != LIMIT.shape or not np.all(np.isfinite(command)) or np.any(
                np.abs(command) > LIMIT):
            self.violations.append(f'command {command.tolist()} (limits ±{LIMIT.tolist()})')

    def publish_clock(self) -> None:
        self.clock.publish(Clock(clock=stamp(round(self.sim_time * 1e9))))

    def next_stamp(self) -> Time:
        self.cursor += PERIOD_NS
        return stamp(self.cursor)

    def publish_state(self, st_: Time, q: Sequence[float] = (0.0, 0.0),
                      v: Sequence[float] = (0.0, 0.0), foot: Sequence[float] = UPRIGHT) -> None:
        self.wrench.publish(wrench(st_, foot))
        self.states.publish(joint_state(st_, JOINTS, q, v))

    def good(self) -> None:
        """
        Publish valid gains, desired state, wrench and joint state.

        Wait for the joint state's command.
        """
        st_ = self.next_stamp()
        labels = gain_labels(JOINTS, STATES)
        self.gains.publish(multi_array([(labels[0], 2, 8), (labels[1], 4, 4)], [10.0] * 8))
        self.desired.publish(joint_state(st_, JOINTS, [0.0, 0.0], [0.0, 0.0]))
        self.command_once(st_)

    def command_once(self, st_: Time, q: Sequence[float] = (0.0, 0.0),
                     v: Sequence[float] = (0.0, 0.0), foot: Sequence[float] = UPRIGHT) -> None:
        count = len(self.commands)
        self.publish_state(st_, q, v, foot)
        self.spin_until(lambda: len(self.commands) > count, 'a command')


@pytest.fixture(scope='class', params=['lockstep', 'realtime'])
def controller(request: pytest.FixtureRequest,
               tmp_path_factory: pytest.TempPathFactory) -> Iterator[ControllerPeer]:
    """
    One torque controller per mode.

    (lockstep: each good joint state comes with the desired state of its stamp, so none waits for
    its schedule).
    """
    yield from fuzz_peer('torque_controller', tmp_path_factory, ControllerPeer,
                         f'mode:={request.param}')


@st.composite
def bad_gains(draw: st.DrawFn) -> Float64MultiArray:
    """Return a gains message the controller must reject."""
    labels = gain_labels(JOINTS, STATES)
    good = [(labels[0], 2, 8), (labels[1], 4, 4)]
    data = [10.0] * 8
    kind = draw(st.sampled_from(['dims', 'label', 'size', 'data', 'nonfinite', 'names', 'stamp']))
    if kind == 'dims':
        dims = draw(st.sampled_from([[], good[:1], good + [(stamp_label(0), 1, 1), ('x', 1, 1)]]))
    elif kind == 'label':
        dims = [(draw(st.text(max_size=20).filter(lambda t: not t.startswith('efforts='))), 2, 8),
                good[1]]
    elif kind == 'size':
        dims = [(labels[0], draw(st.integers(0, 2**32 - 1).filter(lambda s: s != 2)), 8), good[1]]
    elif kind == 'data':
        data = draw(st.lists(huge, max_size=20).filter(lambda d: len(d) != 8))
        dims = good
    elif kind == 'nonfinite':
        data, dims = draw(with_one(data, nonfinite)), good
    elif kind == 'names':
        efforts = draw(st.sampled_from([('ankle', 'knee'), ('ankle', 'ankle'), ('hip', '')]))
        dims = [(gain_labels(efforts, STATES)[0], 2, 8), good[1]]
    else:
        label = draw(
            st.sampled_from(
                ['stamp_ns=²', 'stamp_ns=' + '9' * 400, 'stamp_ns=-5', 'stamp_ns=', 'when=1']))
        dims = good + [(label, 1, 1)]
    return multi_array(dims, data,
                       draw(st.sampled_from([0, 0, 0, 2**32 - 1])) if kind == 'data' else 0)


@st.composite
def bad_desired(draw: st.DrawFn) -> JointState:
    """Return a desired state the controller must reject (any stamp)."""
    if draw(st.booleans()):
        names, q, v = draw(bad_joint_content())
        effort: list[float] = []
    else:
        names, q, v = list(JOINTS), [0.0, 0.0], [0.0, 0.0]
        effort = draw(
            st.one_of(with_one([0.0, 0.0], nonfinite),
                      st.lists(huge, min_size=1, max_size=5).filter(lambda e: len(e) != 2)))
    return joint_state(draw(any_stamps()), names, q, v, effort)


def controller_examples() -> st.SearchStrategy:
    """(topic, messages, expected problem, what follows): one kind of bad input per example."""
    return st.one_of(
        st.tuples(st.just('joint content'), bad_joint_content(), any_stamps()),
        st.tuples(st.just('joint older'), st.just(None), OLDER),
        st.tuples(
            st.just('joint future'),
            st.tuples(st.just(list(JOINTS)), st.lists(huge, min_size=2, max_size=2),
                      st.lists(huge, min_size=2, max_size=2)), future_stamps()),
        st.tuples(st.just('wrench bad'), with_one(UPRIGHT, nonfinite), any_stamps()),
        st.tuples(st.just('wrench huge'), st.lists(huge, min_size=6, max_size=6), st.just(None)),
        st.tuples(st.just('gains bad'), bad_gains(), st.just(None)),
        st.tuples(st.just('gains huge'), st.lists(huge, min_size=8, max_size=8), st.just(None)),
        st.tuples(st.just('desired bad'), bad_desired(), st.just(None)),
        st.tuples(st.just('desired huge'), st.lists(huge, min_size=6, max_size=6), any_stamps()),
    )


class TestTorqueController:
    """
    Every subscribed topic of the controller.

    /joint_states, /foot/wrench, gains, desired state.
    """

    @fuzz(80)
    @given(data=st.data(), burst=bursts)
    def test_bad_input_is_reported_once_and_commands_stay_safe(self, controller: ControllerPeer,
                                                               data: st.DataObject,
                                                               burst: int) -> None:
        peer = controller
        kind, content, extra = data.draw(controller_examples(), label='example')
        event(kind)
        peer.mark = mark = len(peer.statuses)
        expected: tuple[str, ...] = ()
        if kind == 'joint content':
            names, q, v = content
            for _ in range(burst):
                peer.states.publish(joint_state(extra, names, q, v))
            expected = (JOINT_REJECTED,)
        elif kind == 'joint older':
            st_ = older(extra, peer.cursor)
            for _ in range(burst):
                peer.publish_state(st_)
            expected = (OUT_OF_ORDER,)
        elif kind == 'joint future':
            _, q, v = content
            # one message: its copies would be 'joint older' (and could still be on their way when
            # the stale episode below lets the controller follow any stamp)
            count = len(peer.commands)
            peer.publish_state(extra, q, v)
            peer.spin_until(lambda: len(peer.commands) > count,
                            'the command of a far-future joint state')
            # the controller now drops every joint state stamped before it, until joint states are
            # stale (ROS clock): then it follows the next one, whatever its stamp
            # rclpy's time source reads /clock best effort, depth 1: repeat the tick until it is
            # taken
            peer.sim_time += 1.0
            deadline = time.monotonic() + WAIT
            while peer.count('start', STALE, mark) == 0:
                assert time.monotonic() < deadline, f'no stale episode: {peer.statuses[mark:]}'
                peer.publish_clock()
                peer.spin_for(lambda: peer.count('start', STALE, mark) > 0, 0.1)
            expected = (STALE,)
        elif kind == 'wrench bad':
            for _ in range(burst):
                peer.wrench.publish(wrench(extra, content))
            expected = (WRENCH_REJECTED,)
        # accepted: the clip follows the normal force (negative: nothing)
        elif kind == 'wrench huge':
            st_ = peer.next_stamp()
            for _ in range(burst - 1):
                peer.wrench.publish(wrench(st_, content))
            peer.command_once(st_, q=(0.1, -0.2), v=(1.0, -1.0), foot=content)
        elif kind == 'gains bad':
            for _ in range(burst):
                peer.gains.publish(content)
            expected = (GAINS_REJECTED,)
        elif kind == 'gains huge':
            labels = gain_labels(JOINTS, STATES)
            for _ in range(burst):
                peer.gains.publish(multi_array([(labels[0], 2, 8), (labels[1], 4, 4)], content))
            peer.command_once(peer.next_stamp(), q=(0.1, -0.2), v=(1.0, -1.0))
        elif kind == 'desired bad':
            for _ in range(burst):
                peer.desired.publish(content)
            expected = (DESIRED_REJECTED,)
        else:
            for _ in range(burst):
                peer.desired.publish(
                    joint_state(extra, JOINTS, content[:2], content[2:4], content[4:]))
            peer.command_once(peer.next_stamp())
        peer.recover(expected)
        peer.check_example(mark, expected)


# --------------------------------------------------------------------------- push estimator


class EstimatorPeer(Peer):
    """Publishes joint states and foot wrenches; checks every estimate is finite."""

    def connect(self) -> None:
        n = self.node
        self.states = n.create_publisher(JointState, interfaces.JOINT_STATES, RELIABLE)
        self.wrench = n.create_publisher(WrenchStamped, FOOT, RELIABLE)
        self.estimates: list[Float64MultiArray] = []
        self.estimate_sub = n.create_subscription(Float64MultiArray, interfaces.PUSH_ESTIMATE,
                                                  self._on_estimate, RELIABLE)
        self.cursor = 1000 * PERIOD_NS
        self.spin_until(
            lambda: self.states.get_subscription_count() >= 1 and self.wrench.
            get_subscription_count() >= 1 and self.estimate_sub.get_publisher_count() >= 1 and self
            .diagnostics.get_publisher_count() >= 1, 'the estimator to connect', 60.0)
        self.good()

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        self.estimates.append(msg)
        if not all(math.isfinite(x)
                   for x in msg.data) or [d.label for d in msg.layout.dim] != [ESTIMATE_LABEL]:
            self.violations.append(f'estimate {list(msg.data)} {msg.layout}')

    def next_stamp(self) -> Time:
        self.cursor += PERIOD_NS
        return stamp(self.cursor)

    def sample(self, st_: Time, names: Sequence[str] = JOINTS, q: Sequence[float] = (0.0, 0.0),
               v: Sequence[float] = (0.0, 0.0), effort: Sequence[float] = (0.0, 0.0),
               foot: Sequence[float] = UPRIGHT, state: bool = True,
               foot_wrench: bool = True) -> None:
        if foot_wrench:
            self.wrench.publish(wrench(st_, foot))
        if state:
            self.states.publish(joint_state(st_, names, q, v, effort))

    def good(self) -> None:
        """Send a valid sample, and wait a moment for its estimate (a rejected one gets none)."""
        count = len(self.estimates)
        self.sample(self.next_stamp())
        self.spin_for(lambda: len(self.estimates) > count, 0.2)

    def recover(self, expected: Sequence[str]) -> None:
        """
        As Peer.recover, then a last good sample whose estimate must come.

        Everything sent before it has been taken (one writer per topic), so nothing spills into the
        next example.
        """
        super().recover(expected)
        last = self.next_stamp()
        self.sample(last)
        seconds = interfaces.stamp_seconds(last.sec, last.nanosec)
        self.spin_until(lambda: bool(self.estimates) and self.estimates[-1].data[0] == seconds,
                        'the last estimate')


@pytest.fixture(scope='class')
def estimator(tmp_path_factory: pytest.TempPathFactory) -> Iterator[EstimatorPeer]:
    yield from fuzz_peer('push_estimator', tmp_path_factory, EstimatorPeer)


REJECTED_INPUT, UNPAIRED, GAP = 'rejected input', 'unpaired input', 'input gap'


def estimator_examples() -> st.SearchStrategy:
    content = st.one_of(
        bad_joint_content().map(
            lambda c: {'names': c[0], 'q': c[1], 'v': c[2], 'effort': [0.0] * len(c[0])}),
        with_one([0.0, 0.0], nonfinite).map(lambda e: {'effort': e}),
        st.lists(huge, max_size=5).filter(lambda e: len(e) != 2).map(lambda e: {'effort': e}),
        with_one(UPRIGHT, nonfinite).map(lambda w: {'foot': w}),
        st.sampled_from(HUGE).map(lambda x: {'v': [x, x]}),  # overflows the observers
        st.sampled_from(HUGE).map(lambda x: {'effort': [x, -x]}),
    )
    return st.one_of(
        st.tuples(st.just('content'), content, st.just(None)),
        st.tuples(st.just('recent'), st.just({}),
                  st.integers(0, 9)),  # periods before the last sample
        st.tuples(
            st.just('no time'), st.just({}),
            st.one_of(st.tuples(st.integers(-2**31, -1), st.integers(0, 2**32 - 1)),
                      st.tuples(st.just(2**31 - 1),
                                st.integers(1_000_000_000,
                                            2**32 - 1))).map(lambda s: raw_stamp(*s))),
        st.tuples(
            st.just('jump'),
            st.just({}),
            st.one_of(  # a stamp, or how far back (ns, > max_gap)
                future_stamps().filter(lambda s: s.sec + s.nanosec * 1e-9 < 2**31),
                st.integers(2 * 10**8, 10**10))),
        st.tuples(st.just('unpaired'), st.sampled_from([{'state': False}, {'foot_wrench': False}]),
                  st.just(None)),
    )


class TestPushEstimator:
    """The estimator's topics: /joint_states and /foot/wrench (matched by stamp)."""

    @fuzz(80)
    @given(data=st.data(), burst=bursts)
    def test_bad_input_is_reported_once_and_estimates_stay_finite(self, estimator: EstimatorPeer,
                                                                  data: st.DataObject,
                                                                  burst: int) -> None:
        peer = estimator
        kind, fields, extra = data.draw(estimator_examples(), label='example')
        event(kind)
        peer.mark = mark = len(peer.statuses)
        if kind in ('content', 'unpaired'):
            for _ in range(burst):  # each with its own stamp, as a sensor stream
                peer.sample(peer.next_stamp(), **fields)
            expected = (REJECTED_INPUT,) if kind == 'content' else (UNPAIRED,)
        elif kind in ('recent', 'no time'):
            st_ = stamp(peer.cursor - extra * PERIOD_NS) if kind == 'recent' else extra
            for _ in range(burst):
                peer.sample(st_)
            expected = (REJECTED_INPUT,)
        else:
            count = len(peer.estimates)
            # accepted: the observers restart (and again on the way back)
            peer.sample(extra if isinstance(extra, Time) else stamp(max(peer.cursor - extra, 0)))
            peer.spin_until(lambda: len(peer.estimates) > count, 'the estimate after a jump')
            expected = (GAP,)
        peer.recover(expected)
        peer.check_example(mark, expected)


# --------------------------------------------------------------------------- gain scheduler


class SchedulerPeer(Peer):
    """Publishes push estimates; checks every schedule is finite."""

    def connect(self) -> None:
        n = self.node
        self.estimate = n.create_publisher(Float64MultiArray, interfaces.PUSH_ESTIMATE, RELIABLE)
        self.gains: list[Float64MultiArray] = []
        self.desired_stamps: set[int] = set()
        self.gains_sub = n.create_subscription(Float64MultiArray, interfaces.GAINS, self._on_gains,
                                               LATCHED)
        self.desired_sub = n.create_subscription(JointState, interfaces.DESIRED_STATE,
                                                 self._on_desired, LATCHED)
        self.cursor = 1000 * PERIOD_NS
        self.spin_until(
            lambda: self.estimate.get_subscription_count() >= 1 and self.gains_sub.
            get_publisher_count() >= 1 and self.diagnostics.get_publisher_count() >= 1,
            'the scheduler to connect', 60.0)
        self.good()

    def _on_gains(self, msg: Float64MultiArray) -> None:
        self.gains.append(msg)
        if not all(math.isfinite(x) for x in msg.data) or len(msg.data) != 8:
            self.violations.append(f'gains {list(msg.data)}')

    def _on_desired(self, msg: JointState) -> None:
        self.desired_stamps.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        if not all(math.isfinite(x) for x in [*msg.position, *msg.velocity, *msg.effort]):
            self.violations.append(f'desired state {msg}')

    def publish(self, values: Sequence[float], label: str = ESTIMATE_LABEL) -> None:
        n = len(values)
        self.estimate.publish(multi_array([(label, n, n)], values))

    def good(self) -> None:
        """Publish a no-push estimate; wait for its desired state (stamped as the estimate)."""
        self.cursor += PERIOD_NS
        self.publish([self.cursor * 1e-9, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        self.spin_until(lambda: self.cursor in self.desired_stamps,
                        'the schedule of a good estimate')


@pytest.fixture(scope='class')
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SchedulerPeer]:
    yield from fuzz_peer('gain_scheduler', tmp_path_factory, SchedulerPeer)


STAMP_MARK = 12.5
"""The stamp field of a drawn estimate that the test replaces by the current stamp."""


@st.composite
def bad_estimates(draw: st.DrawFn) -> Float64MultiArray:
    """
    Return an estimate the scheduler must reject.

    (wrong layout, label, size, values, kind or stamp); a stamp field of STAMP_MARK is the test's
    to set.
    """
    values = [STAMP_MARK, 1.0, 5.0, 1.0, 0.0, 0.0, 5.0, 0.05]
    n = len(values)
    kind = draw(
        st.sampled_from(['dims', 'label', 'size', 'nonfinite', 'kind', 'repeated', 'stamp']))
    if kind == 'dims':
        dims = draw(st.sampled_from([[], [(ESTIMATE_LABEL, n, n), (ESTIMATE_LABEL, n, n)]]))
        return multi_array(dims, values)
    if kind == 'label':
        label = draw(st.one_of(st.text(max_size=30).filter(lambda t: not t.startswith('push=')),
                               st.just('push=' + ','.join(ESTIMATE_FIELDS[:-1]) + ',mass')))
        return multi_array([(label, n, n)], values)
    if kind == 'size':
        values = draw(st.lists(huge, max_size=12).filter(lambda v: len(v) != n))
    elif kind == 'nonfinite':
        values = draw(with_one(values, nonfinite))
    elif kind == 'kind':
        values[1] = draw(st.one_of(huge, nonfinite, st.sampled_from([3.0, -1.0, 0.5])).filter(
            lambda k: k not in (0.0, 1.0, 2.0)))
    elif kind == 'repeated':
        label = 'push=' + ','.join((*ESTIMATE_FIELDS, 'kind'))
        return multi_array([(label, n + 1, n + 1)], [*values, 2.0])
    else:
        values[0] = draw(
            st.one_of(st.floats(max_value=-1e-9), st.floats(min_value=2.0**31),
                      st.sampled_from(HUGE)))
    return multi_array([(ESTIMATE_LABEL, len(values), len(values))], values)


class TestGainScheduler:
    """The scheduler's topic: /push/estimate."""

    @fuzz(60)
    @given(data=st.data(), burst=bursts)
    def test_bad_estimates_are_reported_once_and_schedules_stay_finite(
            self, scheduler: SchedulerPeer, data: st.DataObject, burst: int) -> None:
        peer = scheduler
        kind = data.draw(st.sampled_from(['bad', 'older', 'huge']), label='kind')
        event(kind)
        now = peer.cursor * 1e-9
        peer.mark = mark = len(peer.statuses)
        if kind == 'bad':
            message = data.draw(bad_estimates(), label='estimate')
            if len(message.data) == 8 and message.data[0] == STAMP_MARK:
                message.data[0] = now
            for _ in range(burst):
                peer.estimate.publish(message)
            expected = ('rejected estimate',)
        elif kind == 'older':
            stamp_ = now * data.draw(st.floats(0.0, 1.0, exclude_max=True), label='stamp')
            for _ in range(burst):
                peer.publish([stamp_, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
            expected = ('out of order',)
        else:
            extreme = st.sampled_from(HUGE)
            values = data.draw(
                st.tuples(st.sampled_from([1.0, 2.0]), extreme, huge, huge, extreme, huge, huge),
                label='push')
            peer.cursor += PERIOD_NS
            for _ in range(burst):
                peer.publish([peer.cursor * 1e-9, *values])
            expected = ('clamped',)
        peer.recover(expected)
        peer.check_example(mark, expected)


# --------------------------------------------------------------------------- simulator


class SimulatorPeer(Peer):
    """
    The simulator's controller.

    Answers each joint state with zero torque; publishes push requests and calls the reset service.
    """

    def connect(self) -> None:
        n = self.node
        self.commands = n.create_publisher(Float64MultiArray, interfaces.EFFORT_COMMANDS, RELIABLE)
        self.push = n.create_publisher(WrenchStamped, interfaces.PUSH_REQUEST, RELIABLE)
        self.reset = n.create_client(Trigger, interfaces.RESET_SERVICE)
        self.states: list[JointState] = []
        self.state_sub = n.create_subscription(JointState, interfaces.JOINT_STATES, self._on_state,
                                               RELIABLE)
        self.applied: list[float] = []
        n.create_subscription(WrenchStamped, interfaces.PUSH_APPLIED,
                              lambda m: self.applied.append(m.wrench.force.x), RELIABLE)
        self.spin_until(lambda: len(self.states) >= 3 and self.push.get_subscription_count() >= 1
                        and self.reset.service_is_ready(), 'the simulator to run', 60.0)

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if not all(math.isfinite(x) for x in [*msg.position, *msg.velocity, *msg.effort]):
            self.violations.append(f'joint state {msg}')
        self.commands.publish(Float64MultiArray(data=[0.0, 0.0]))

    def more_states(self, count: int) -> None:
        target = len(self.states) + count
        self.spin_until(lambda: len(self.states) >= target, f'{count} more joint states')

    def request(self, st_: Time, force: Sequence[float], moment: Sequence[float]) -> None:
        self.push.publish(wrench(st_, [*force, *moment], 'world'))

    def call_reset(self, times: int) -> None:
        """Make ``times`` reset calls at once; each answers success."""
        futures = [self.reset.call_async(Trigger.Request()) for _ in range(times)]
        self.spin_until(lambda: all(f.done() for f in futures), 'the reset calls')
        assert all(f.result().success for f in futures)

    def good(self) -> None:
        """
        Request a zero push now, then good commands and a reset while fallen.

        The good commands are each joint state's answer.
        """
        self.request(stamp(0), [0.0] * 3, [0.0] * 3)
        if self.active('fell'):
            self.call_reset(1)
        self.more_states(2)


@pytest.fixture(scope='class')
def simulator(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SimulatorPeer]:
    yield from fuzz_peer('simulator', tmp_path_factory, SimulatorPeer, 'lockstep_timeout:=5.0')


@st.composite
def bad_pushes(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    """
    Return a push wrench the simulator must reject.

    non-finite, overflowing, not horizontal, off the body.
    """
    force, moment = list(PushWrench(20.0, 1.0, 0.0).to_wrench()[0]), list(
        PushWrench(20.0, 1.0, 0.0).to_wrench()[1])
    kind = draw(st.sampled_from(['nonfinite', 'overflow', 'vertical', 'height']))
    if kind == 'nonfinite':
        which = draw(st.booleans())
        force, moment = (draw(with_one(force, nonfinite)),
                         moment) if which else (force, draw(with_one(moment, nonfinite)))
    elif kind == 'overflow':
        force = [1.7e308, draw(st.sampled_from([1.7e308, -1.7e308])), 0.0]
    elif kind == 'vertical':
        force[2] = draw(st.one_of(st.floats(1.0, 1e300), st.sampled_from([-1e308, 1e308])))
    elif kind == 'height':
        moment = list(
            PushWrench(20.0, draw(st.one_of(st.floats(2.0, 1e300), st.floats(-1e300, -0.01))),
                       0.0).to_wrench()[1])
    return force, moment


class TestSimulator:
    """The simulator's inputs: /effort_controller/commands, /push/request, /simulator/reset."""

    @fuzz(60)
    @given(data=st.data(), burst=bursts)
    def test_bad_input_is_reported_once_and_the_loop_goes_on(self, simulator: SimulatorPeer,
                                                             data: st.DataObject,
                                                             burst: int) -> None:
        peer = simulator
        kind = data.draw(
            st.sampled_from(['command', 'push', 'push stamp', 'huge push', 'future push']),
            label='kind')
        event(kind)
        peer.mark = mark = len(peer.statuses)
        if kind == 'command':
            command = data.draw(
                st.one_of(with_one([0.0, 0.0], nonfinite),
                          st.lists(huge, max_size=5).filter(lambda c: len(c) != 2)),
                label='command')
            for _ in range(burst):
                peer.commands.publish(Float64MultiArray(data=command))
            expected = ('bad command',)
        elif kind == 'push':
            force, moment = data.draw(bad_pushes(), label='push')
            st_ = data.draw(any_stamps(), label='stamp')
            for _ in range(burst):
                peer.request(st_, force, moment)
            expected = ('push rejected',)
        elif kind == 'push stamp':  # negative: before any time (sec < 0 with nanosec < 10⁹·|sec|)
            st_ = data.draw(
                st.tuples(st.integers(-2**31, -1), st.integers(0, 2**32 - 1)).filter(
                    lambda s: s[0] * 1_000_000_000 + s[1] < 0).map(lambda s: raw_stamp(*s)),
                label='stamp')
            force, moment = PushWrench(20.0, 1.0, 0.0).to_wrench()
            for _ in range(burst):
                peer.request(st_, force, moment)
            expected = ('push rejected',)
        # a horizontal force of up to 1e308 N at the hip: the robot falls
        elif kind == 'huge push':
            size = data.draw(st.sampled_from([1e308, 1.7976931348623157e308, 1e200]), label='size')
            force, moment = PushWrench(size, 1.0,
                                       data.draw(st.sampled_from([0.0, math.pi]))).to_wrench()
            for _ in range(burst):
                peer.request(stamp(0), force, moment)
            peer.spin_until(lambda: peer.count('start', 'fell', mark) > 0, 'the fall')
            # every request of the burst taken (a zero push after them is in force), then resets
            applied = len(peer.applied)
            peer.request(stamp(0), [0.0] * 3, [0.0] * 3)
            peer.spin_until(lambda: any(f == 0.0 for f in peer.applied[applied:]),
                            'the zero push after the burst')
            # at most 10 calls at once: a service's requests are kept last 10 (rmw's services
            # default)
            peer.call_reset(data.draw(st.integers(1, 10), label='resets'))
            expected = ('fell',)
        else:  # queued far in the future: never applied, nothing to report
            st_ = data.draw(future_stamps(), label='stamp')
            force, moment = PushWrench(20.0, 1.0, 0.0).to_wrench()
            for _ in range(burst):
                peer.request(st_, force, moment)
            expected = ()
        peer.recover(expected)
        peer.more_states(2)
        peer.check_example(mark, expected)
        assert peer.count('start', 'push late', mark) == 0


# --------------------------------------------------------------------------- push player


class PlayerPeer(Peer):
    """Publishes /clock to a push player and subscribes its requests (so that it starts)."""

    def connect(self) -> None:
        n = self.node
        self.clock = n.create_publisher(Clock, interfaces.CLOCK, RELIABLE)
        self.requests: list[WrenchStamped] = []
        self.request_sub = n.create_subscription(WrenchStamped, interfaces.PUSH_REQUEST,
                                                 self._on_request, RELIABLE)
        self.cursor = self.start_ns
        # two /clock subscriptions: the player's and its time source's (use_sim_time)
        self.spin_until(
            lambda: self.clock.get_subscription_count() >= 2 and self.request_sub.
            get_publisher_count() >= 1 and self.diagnostics.get_publisher_count() >= 1,
            'the player to connect', 60.0)

    start_ns = 1000 * PERIOD_NS

    def _on_request(self, msg: WrenchStamped) -> None:
        self.requests.append(msg)
        w = msg.wrench
        if not all(
                math.isfinite(x)
                for x in (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)):
            self.violations.append(f'request {msg}')

    def tick(self, st_: Time) -> None:
        self.clock.publish(Clock(clock=st_))

    def open_problems(self) -> set[str]:
        """
        As Peer's, but for 'request late'.

        It ends only with a request on time, and once the far ticks played the whole bag there is
        none left.
        """
        return super().open_problems() - {'request late'}

    def good(self) -> None:
        """Publish the next clock tick (the player answers nothing to it but due requests)."""
        self.cursor += PERIOD_NS
        self.tick(stamp(self.cursor))
        count = len(self.statuses)
        self.spin_for(lambda: len(self.statuses) > count, 0.05)


def player_peer(tmp_path_factory: pytest.TempPathFactory, start_ns: int, *parameters:
                str) -> Iterator[PlayerPeer]:
    """
    Yield a player of bags/impulse_series (staying after its last request) whose clock starts.

    At ``start_ns``.
    """
    cls = type('StartedPlayerPeer', (PlayerPeer,), {'start_ns': start_ns})
    yield from fuzz_peer('push_player', tmp_path_factory, cls, 'bag:=bags/impulse_series',
                         'exit_when_done:=false', *parameters)


@pytest.fixture(scope='class')
def player(tmp_path_factory: pytest.TempPathFactory) -> Iterator[PlayerPeer]:
    yield from player_peer(tmp_path_factory, 1000 * PERIOD_NS)


class TestPushPlayer:
    """The player's one subscription: /clock."""

    @fuzz(40)
    @given(data=st.data(), burst=bursts)
    def test_bad_clocks_are_reported_once(self, player: PlayerPeer, data: st.DataObject,
                                          burst: int) -> None:
        peer = player
        kind = data.draw(st.sampled_from(['no time', 'back', 'forward']), label='kind')
        event(kind)
        peer.mark = mark = len(peer.statuses)
        # from 2³¹ s on (a negative /clock: test_a_negative_clock_kills_sim_time_nodes)
        if kind == 'no time':
            st_ = raw_stamp(2**31 - 1,
                            data.draw(st.integers(1_000_000_000, 2**32 - 1), label='nanosec'))
            for _ in range(burst):
                peer.tick(st_)
            expected: tuple[str, ...] = ('clock rejected',)
        elif kind == 'back':
            peer.good()  # started (a subscriber and a clock), so that a jump back is one
            back = max(
                1,
                int(peer.cursor * data.draw(st.floats(0.0, 1.0, exclude_max=True), label='back')))
            for _ in range(burst):
                peer.tick(stamp(peer.cursor - back))
            expected = ('clock jumped back',)
        else:  # a burst of ticks far ahead: every request due at once, late
            ahead = data.draw(st.integers(1, 10**6), label='seconds ahead') * 1_000_000_000
            for k in range(burst):
                peer.tick(stamp(peer.cursor + ahead + k * PERIOD_NS))
            peer.cursor += ahead + burst * PERIOD_NS
            expected = ()
        peer.recover(expected)
        peer.check_example(mark, expected)


def test_a_player_started_at_the_end_of_time_drops_its_requests(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """
    Started at a /clock of 2³¹ − 1 s, the scenario's requests are no times.

    They are dropped and reported once (publishing one raised in rclpy, int32 sec, and killed the
    player). A long lead time makes them due before the clock runs out.
    """
    for peer in player_peer(tmp_path_factory, (2**31 - 1) * 1_000_000_000, 'lead_time:=100.0'):
        peer.mark = 0
        peer.spin_until(lambda: peer.good() is None and peer.count('start', 'request dropped') > 0,
                        'a dropped request')
        for _ in range(20):
            peer.good()
        peer.assert_alive()
        assert peer.count('start', 'request dropped') == 1 and peer.active('request dropped')
        assert peer.requests == [] and not peer.violations


def test_a_negative_clock_is_reported_and_survived(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """
    A /clock with a negative sec makes rclpy's own time source.

    Of any use_sim_time node raise (here the player's, whose own /clock callback rejects it as
    well) before any node code runs: common.run_nodes keeps the node up and reports it under
    '<node>/clock' once, until the clock moves on. That subscription is best effort, depth 1: the
    clocks go one at a time, a moment apart.
    """
    for peer in player_peer(tmp_path_factory, 1000 * PERIOD_NS):
        peer.name = 'push_player/clock'  # the process's clock guard, beside the node's own status
        peer.mark = len(peer.statuses)
        for _ in range(20):
            peer.tick(raw_stamp(-1, 0))
            peer.spin_for(lambda: False, 0.05)
        peer.recover(('clock rejected',))
        peer.assert_alive()
        assert peer.count('start', 'clock rejected', peer.mark) == 1, peer.statuses[peer.mark:]
