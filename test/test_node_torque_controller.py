"""
torque_controller over real DDS: the node runs in its own process, this test process is its peer.

The peer publishes joint states (with a foot wrench of the same stamp, as the simulator does),
gains and desired states, and collects the commands and the /diagnostics episodes.  Inputs on
different topics have no delivery order, so after new gains or a new desired state the test
accepts the previous inputs' command until the new one shows up (``Peer.settle``); any other
value fails.  One controller process serves every test but the stale test, which needs a short
stale time and gets its own.
"""
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
import math
from pathlib import Path
import signal
import subprocess
import sys
import time

from balance_ros.core.control.gain_table import load_table
from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.control.safety import (DESIRED_REJECTED, FOOT_STALE, GAINS_REJECTED,
                                             JOINT_REJECTED, OUT_OF_ORDER, SCHEDULE_LATE, STALE,
                                             WRENCH_REJECTED,
                                             )
from balance_ros.core.io.interfaces import (
    DESIRED_STATE, DIAGNOSTICS, EFFORT_COMMANDS, foot_wrench_topic, gain_labels, GAINS,
    JOINT_STATES,
)
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.nodes.common import LATCHED, RELIABLE
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from factory import robot
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

NODE = 'torque_controller'
COMMAND_ORDER = ('hip', 'ankle'
                 )  # the controller runs with joints:=[hip, ankle]; the model order is ankle, hip
TO_COMMAND = [1, 0]
STATES = ('ankle.position', 'hip.position', 'ankle.velocity', 'hip.velocity')
K1 = np.array([[300.0, -50.0, 40.0, 5.0], [20.0, 150.0, 10.0, 30.0]])
K2 = np.array([[250.0, -20.0, 60.0, 2.0], [10.0, 120.0, 5.0, 25.0]])
LOAD = 0.9
ZERO = (0.0, 0.0, 0.0, 0.0)
MAIN = {
    'use_sim_time': 'true', 'joints': '[hip, ankle]', 'stale_periods': '1000', 'damping_periods':
    '1000'
}
# Staleness is judged on the ROS clock: on the wall clock here, as on hardware (no /clock).
STALE_RUN = {
    'use_sim_time': 'false', 'joints': '[hip, ankle]', 'stale_periods': '50', 'damping': '200.0',
    'damping_periods': '150'
}
WAIT = 15.0  # generous: a loaded 2-core machine


def message_state(q: Sequence[float], v: Sequence[float], names: Sequence[str] = COMMAND_ORDER
                  ) -> tuple[list[str], list[float], list[float]]:
    """
    Names, positions and velocities for a model-order (ankle, hip) state.

    Listed in ``names`` order.
    """
    order = {'ankle': 0, 'hip': 1}
    return list(names), [q[order[n]] for n in names], [v[order[n]] for n in names]


@dataclass
class Received:
    """A command and the wall time it arrived."""

    values: np.ndarray
    wall: float


@dataclass
class Reply:
    """The command for a joint state and how long after publishing the state it arrived."""

    values: np.ndarray
    latency: float


class Peer:
    """The controller's DDS peer: publishers of its inputs, subscribers of its outputs."""

    def __init__(self, model: ContactRobot) -> None:
        self.model = model
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('torque_controller_peer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.joint_states = self.node.create_publisher(JointState, JOINT_STATES, RELIABLE)
        self.wrench = self.node.create_publisher(WrenchStamped, foot_wrench_topic('foot'),
                                                 RELIABLE)
        self.gains = self.node.create_publisher(Float64MultiArray, GAINS, LATCHED)
        self.desired = self.node.create_publisher(JointState, DESIRED_STATE, LATCHED)
        self.commands: list[Received] = []
        self.statuses: list[DiagnosticStatus] = []
        self.command_sub = self.node.create_subscription(
            Float64MultiArray, EFFORT_COMMANDS,
            lambda m: self.commands.append(Received(np.array(m.data), time.monotonic())), RELIABLE)
        self.diagnostics_sub = self.node.create_subscription(
            DiagnosticArray, DIAGNOSTICS,
            lambda m: self.statuses.extend(s for s in m.status if s.name == NODE), RELIABLE)
        self.tick = 1000  # stamps in control periods (10 ms), exact in builtin Time
        self.process: subprocess.Popen | None = None
        self.params: dict[str, str] | None = None
        self.log: Path | None = None

    # --- the controller process ---

    def start(self, params: dict[str, str], log: Path) -> None:
        """
        Run a controller with ``params`` (restarting only if they differ).

        And wait until it is connected.
        """
        if self.process is not None and self.params == params and self.process.poll() is None:
            return
        self.stop()
        args = [a for k, v in params.items() for a in ('-p', f'{k}:={v}')]
        self.log, self.params = log, params
        with open(log, 'wb') as out:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'balance_ros.nodes.torque_controller', '--ros-args', *args],
                stdout=out, stderr=subprocess.STDOUT)
        endpoints = [
            self.joint_states.get_subscription_count, self.wrench.get_subscription_count,
            self.gains.get_subscription_count, self.desired.get_subscription_count,
            self.command_sub.get_publisher_count, self.diagnostics_sub.get_publisher_count
        ]
        self.spin_until(lambda: all(count() >= 1 for count in endpoints), 60.0,
                        'the controller to connect')
        # what this peer sees matched, the controller's side may match a moment later: a command
        # published before its writer matched this reader would be lost (volatile QoS)
        self.observe(0.5)

    def stop(self) -> None:
        """Stop the controller process (SIGINT, then kill)."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)
        self.process = None

    def assert_alive(self) -> None:
        """Check that the controller process is still running."""
        assert self.process is not None and self.process.poll(
        ) is None, f'controller died:\n{self.output()}'

    def output(self) -> str:
        """Return the controller's log so far."""
        return self.log.read_text(errors='replace')[-4000:] if self.log else ''

    def spin_until(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        """
        Process callbacks until ``condition`` holds.

        Fail on timeout or if the controller exits.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            self.assert_alive()
            assert time.monotonic(
            ) < deadline, f'timed out after {timeout} s waiting for {what}\n{self.output()}'
            self.executor.spin_once(timeout_sec=0.01)

    def observe(self, seconds: float) -> None:
        """Process callbacks for a fixed window (to check that something does NOT happen)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    # --- inputs ---

    def stamp(self, tick: int | None = None) -> Time:
        """Return the next stamp, or the stamp of control period ``tick``."""
        if tick is None:
            self.tick += 1
            tick = self.tick
        return Time(sec=tick // 100, nanosec=(tick % 100) * 10_000_000)

    def publish_state(self, names: Sequence[str], positions: Sequence[float],
                      velocities: Sequence[float], stamp: Time | None = None,
                      load: float | None = LOAD) -> Time:
        """
        Return a foot wrench (unless ``load`` is None) and then a joint state.

        Both with one stamp.
        """
        stamp = self.stamp() if stamp is None else stamp
        if load is not None:
            wrench = WrenchStamped()
            wrench.header.stamp, wrench.header.frame_id = stamp, 'foot'
            wrench.wrench.force.z = load * self.model.weight
            self.wrench.publish(wrench)
        msg = JointState(name=list(names), position=[float(p) for p in positions],
                         velocity=[float(v) for v in velocities])
        msg.header.stamp = stamp
        self.joint_states.publish(msg)
        return stamp

    def publish_gains(self, gains: np.ndarray, efforts: Sequence[str] = ('ankle', 'hip'),
                      states: Sequence[str] = STATES, data: Sequence[float] | None = None) -> None:
        """
        Gains whose rows/columns are labelled ``efforts``/``states``.

        (``data`` overrides the values).
        """
        labels = gain_labels(tuple(efforts), tuple(states))
        msg = Float64MultiArray(
            data=[float(x) for x in (np.ravel(gains) if data is None else data)])
        msg.layout.dim = [
            MultiArrayDimension(label=labels[0], size=len(efforts),
                                stride=len(efforts) * len(states)),
            MultiArrayDimension(label=labels[1], size=len(states), stride=len(states))
        ]
        self.gains.publish(msg)

    def publish_desired(self, q: Sequence[float], v: Sequence[float], stamp: Time,
                        names: Sequence[str] = ('hip', 'ankle'), u: Sequence[float] = ()) -> None:
        """
        Publish a desired state listed in ``names`` order.

        Model-order q, v and efforts u: none for zeros.
        """
        names, positions, velocities = message_state(q, v, names)
        msg = JointState(name=names, position=positions, velocity=velocities,
                         effort=message_state(u, u, names)[1] if len(u) else [])
        msg.header.stamp = stamp
        self.desired.publish(msg)

    # --- outputs ---

    def command_for(self, q: Sequence[float], v: Sequence[float],
                    names: Sequence[str] = COMMAND_ORDER, load: float | None = LOAD) -> Reply:
        """Publish a joint state and return the next command."""
        count = len(self.commands)
        sent = time.monotonic()
        self.publish_state(*message_state(q, v, names), load=load)
        self.spin_until(lambda: len(self.commands) > count, WAIT, 'a command')
        received = self.commands[count]
        return Reply(received.values, received.wall - sent)

    def settle(self, q: Sequence[float], v: Sequence[float], expected: np.ndarray,
               previous: Sequence[np.ndarray] | None) -> Reply:
        """
        Commands for repeated joint states until one equals ``expected``.

        Until then each must be a ``previous`` value (the controller had not taken all new inputs
        yet), or anything with None.
        """
        deadline = time.monotonic() + WAIT
        while True:
            reply = self.command_for(q, v)
            if np.allclose(reply.values, expected, rtol=1e-9, atol=1e-9):
                return reply
            assert previous is None or any(
                np.allclose(reply.values, p, rtol=1e-9, atol=1e-9) for p in previous
            ), (f'command {reply.values}: neither the expected {expected} nor a previous '
                f'{list(previous)}'
                )
            assert time.monotonic(
            ) < deadline, f'the controller never used the new inputs (expected {expected})'

    def starts(self, key: str) -> int:
        """
        Episode starts of a problem.

        (statuses tagged event=start; the 1 Hz summary is event=summary).
        """
        return sum(1 for s in self.statuses
                   if s.level != DiagnosticStatus.OK and s.message.startswith(key + ':')
                   and any(kv.key == 'event' and kv.value == 'start' for kv in s.values))

    def clears(self, key: str) -> int:
        """Episode ends of a problem."""
        return sum(1 for s in self.statuses
                   if s.level == DiagnosticStatus.OK and s.message.startswith(key + ':'))

    def wait_for_clear(self, key: str, before: int) -> None:
        """Until the problem's episode has ended once more than ``before``."""
        self.spin_until(lambda: self.clears(key) > before, WAIT, f"the end of the '{key}' episode")

    def close(self) -> None:
        """Stop the controller and the peer."""
        self.stop()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope='module')
def peer() -> Iterator[Peer]:
    """Yield the test's peer node (one per module) and its controller process."""
    p = Peer(robot('sagittal'))
    yield p
    p.close()


@pytest.fixture
def controller(peer: Peer, tmp_path: Path) -> Iterator[Peer]:
    """
    Yield the shared controller, joints hip, ankle; stale detection effectively off.

    Commands stay safe.
    """
    peer.start(MAIN, tmp_path / 'controller.log')
    yield peer
    check_commands(peer)


def check_commands(peer: Peer) -> None:
    """Every command so far is finite and within ±effort limits, and the controller still runs."""
    limit = peer.model.effort_limit[TO_COMMAND]
    for received in peer.commands:
        assert received.values.shape == (2,) and np.all(np.isfinite(received.values))
        assert np.all(
            np.abs(received.values) <= limit), f'command {received.values} beyond ±{limit}'
    peer.assert_alive()


def clip(model: ContactRobot, load: float) -> np.ndarray:
    """Return the per-foot clip at a foot load (normal force over body weight), model order."""
    return foot_bounds(model.effort_limit, model.foot_levers(), np.array([load * model.weight]),
                       0.95)


def expected(model: ContactRobot, gains: np.ndarray, x: Sequence[float], x_d: Sequence[float],
             load: float, u_d: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Return the command the controller must publish, in command order."""
    return control_torque(gains, np.asarray(x, dtype=float), np.asarray(x_d, dtype=float),
                          clip(model, load), desired_effort=np.asarray(u_d,
                                                                       dtype=float))[TO_COMMAND]


def restore(peer: Peer) -> None:
    """
    Set the baseline of a test: K1 and a zero desired state stamped with the last joint state.

    That is the schedule the next joint state is commanded with, settled on whatever came
    before (the tests check values after this).
    """
    peer.publish_gains(K1)
    peer.publish_desired((0.0, 0.0), (0.0, 0.0), peer.stamp(peer.tick))
    x = (0.01, -0.01, 0.0, 0.0)
    peer.settle(x[:2], x[2:], expected(peer.model, K1, x, ZERO, LOAD), None)


def test_startup_schedule_and_stale_foot_wrench(controller: Peer, repo_root: Path) -> None:
    """
    Before any scheduler or foot wrench: startup table gains, foot clip at load 0.5 (one episode).

    The first test of the module: the controller process has not been sent gains or a desired state
    yet.
    """
    model = controller.model
    start = load_table(repo_root / 'gain_tables' / 'sagittal_impulse.json',
                       model).lookup(0.0, model.head_height(), 0.0)
    x = (0.05, -0.02, 0.1, 0.0)
    for _ in range(3):
        command = controller.command_for(x[:2], x[2:], load=None).values
        np.testing.assert_allclose(command, expected(model, start.gains, x, start.desired, 0.5),
                                   rtol=1e-9)
    assert abs(command[1]) == pytest.approx(50 * 0.5 *
                                            0.95)  # the ankle saturates at the reduced clip
    before = controller.clears(FOOT_STALE)
    controller.settle(x[:2], x[2:], expected(model, start.gains, x, start.desired, LOAD),
                      [expected(model, start.gains, x, start.desired, 0.5)])
    controller.wait_for_clear(FOOT_STALE, before)
    assert controller.starts(FOOT_STALE) == 1


def test_known_gains_by_label_and_joint_names(controller: Peer) -> None:
    """
    K with shuffled labels, x_d and joint states listed in either order.

    The command is control_torque's.
    """
    model = controller.model
    restore(controller)
    efforts, states = ('hip', 'ankle'), ('hip.velocity', 'ankle.position', 'hip.position',
                                         'ankle.velocity')
    controller.publish_gains(K2[np.ix_([1, 0], [3, 0, 1, 2])], efforts, states)
    x_d = (0.01, -0.02, 0.0, 0.05)
    controller.publish_desired(x_d[:2], x_d[2:], controller.stamp(controller.tick),
                               names=('hip', 'ankle'))
    x = (0.03, 0.01, -0.1, 0.2)
    controller.settle(
        x[:2], x[2:], expected(model, K2, x, x_d, LOAD),
        [expected(model, k, x, d, LOAD) for k, d in ((K1, ZERO), (K2, ZERO), (K1, x_d))])
    for x in (ZERO, (-0.04, 0.1, 0.3, -0.2), (0.2, -0.3, 1.0, 1.0)):
        for names in (('hip', 'ankle'), ('ankle', 'hip')):
            command = controller.command_for(x[:2], x[2:], names).values
            np.testing.assert_allclose(command, expected(model, K2, x, x_d, LOAD), rtol=1e-9,
                                       atol=1e-12)
    u_d = (4.0, -9.0)  # the desired state's efforts are u_d, matched by name like its positions
    controller.publish_desired(x_d[:2], x_d[2:], controller.stamp(controller.tick),
                               names=('hip', 'ankle'), u=u_d)
    controller.settle(x[:2], x[2:], expected(model, K2, x, x_d, LOAD, u_d),
                      [expected(model, K2, x, x_d, LOAD)])
    command = controller.command_for(x[:2], x[2:]).values
    np.testing.assert_allclose(command, expected(model, K2, x, x_d, LOAD, u_d), rtol=1e-9,
                               atol=1e-12)
    assert not np.allclose(command, expected(model, K2, x, x_d, LOAD))
    count = len(controller.commands)
    controller.observe(0.1)
    assert len(controller.commands) == count, 'a command without a joint state'


def test_lockstep_pairing_and_schedule_late(controller: Peer) -> None:
    """
    Each joint state is commanded with the schedule of the joint state before it.

    At once when that is held, else when it arrives, else after schedule_timeout with the newest
    held (one 'schedule late' episode per late stretch).
    """
    model = controller.model
    restore(controller)
    controller.spin_until(
        lambda: controller.starts(SCHEDULE_LATE) == controller.clears(SCHEDULE_LATE), WAIT,
        "no 'schedule late' episode open")
    late_starts, late_clears = controller.starts(SCHEDULE_LATE), controller.clears(SCHEDULE_LATE)
    x_a, x_b = (0.02, 0.0, 0.0, 0.0), (-0.03, 0.01, 0.0, 0.0)
    x = (0.01, -0.01, 0.0, 0.0)
    controller.publish_desired(x_a[:2], x_a[2:],
                               controller.stamp(1))  # older than every joint state
    late = controller.settle(x[:2], x[2:], expected(model, K1, x, x_a, LOAD),
                             [expected(model, K1, x, ZERO, LOAD)])
    assert late.latency >= 0.05, (f'a late command came {late.latency:.3f} s after its joint '
                                  'state, before the timeout')
    for _ in range(2):  # the late stretch goes on: still one episode
        assert controller.command_for(x[:2], x[2:]).latency >= 0.05
    previous = controller.stamp(controller.tick)
    controller.publish_state(*message_state(x[:2],
                                            x[2:]))  # waits for the schedule of ``previous``
    count = len(controller.commands)
    controller.observe(0.02)
    assert len(controller.commands) == count, 'commanded before its schedule arrived'
    controller.publish_desired(x_b[:2], x_b[2:],
                               previous)  # the scheduler's answer for the state before
    controller.spin_until(lambda: len(controller.commands) > count, WAIT, 'the paired command')
    np.testing.assert_allclose(controller.commands[count].values,
                               expected(model, K1, x, x_b, LOAD), rtol=1e-9)
    controller.wait_for_clear(SCHEDULE_LATE, late_clears)
    assert controller.starts(SCHEDULE_LATE) == late_starts + 1
    assert controller.command_for(x[:2],
                                  x[2:]).latency >= 0.05  # a second late stretch: a second episode
    previous = controller.stamp(controller.tick)
    controller.publish_state(*message_state(x[:2], x[2:]))
    controller.publish_desired(x_b[:2], x_b[2:], previous)
    controller.wait_for_clear(SCHEDULE_LATE, late_clears + 1)
    controller.spin_until(lambda: controller.starts(SCHEDULE_LATE) >= late_starts + 2, WAIT,
                          'the second episode')
    controller.observe(0.1)
    assert controller.starts(SCHEDULE_LATE) == late_starts + 2
    restore(controller)


BAD_JOINT_STATES = {
    'nan position': (['hip', 'ankle'], [math.nan, 0.01], [0.0, 0.0]),
    'inf velocity': (['hip', 'ankle'], [0.0, 0.01], [0.0, math.inf]),
    'wrong sizes': (['hip', 'ankle'], [0.0], [0.0, 0.0]),
    'unknown joint': (['hip', 'knee'], [0.0, 0.01], [0.0, 0.0]),
    'missing joint': (['hip'], [0.0], [0.0]),
    'duplicate joint': (['hip', 'hip'], [0.0, 0.01], [0.0, 0.0]),
}


@pytest.mark.parametrize('case', BAD_JOINT_STATES)
def test_bad_joint_states_get_no_command_and_one_episode(controller: Peer, case: str) -> None:
    """
    Three bad joint states: no command, one 'joint state rejected' episode.

    The next valid one is commanded.
    """
    restore(controller)
    starts, clears = controller.starts(JOINT_REJECTED), controller.clears(JOINT_REJECTED)
    count = len(controller.commands)
    for _ in range(3):
        controller.publish_state(*BAD_JOINT_STATES[case])
    x = (0.02, 0.03, 0.0, 0.1)
    good = controller.command_for(x[:2], x[2:]).values
    np.testing.assert_allclose(good, expected(controller.model, K1, x, ZERO, LOAD), rtol=1e-9)
    controller.wait_for_clear(JOINT_REJECTED, clears)
    assert len(controller.commands) == count + 1, 'a bad joint state was commanded'
    assert controller.starts(JOINT_REJECTED) == starts + 1


def test_out_of_order_and_duplicate_stamps_are_dropped(controller: Peer) -> None:
    """
    Older and repeated stamps get no command and make one episode.

    A newer stamp is commanded.
    """
    restore(controller)
    starts, clears = controller.starts(OUT_OF_ORDER), controller.clears(OUT_OF_ORDER)
    x = (0.01, 0.02, 0.0, 0.0)
    controller.command_for(x[:2], x[2:])
    last = controller.tick
    count = len(controller.commands)
    for tick in (last, last - 5, last, last - 1):
        controller.publish_state(*message_state(x[:2], x[2:]), stamp=controller.stamp(tick))
    command = controller.command_for(x[:2], x[2:]).values
    np.testing.assert_allclose(command, expected(controller.model, K1, x, ZERO, LOAD), rtol=1e-9)
    controller.wait_for_clear(OUT_OF_ORDER, clears)
    assert len(controller.commands) == count + 1, 'an out-of-order joint state was commanded'
    assert controller.starts(OUT_OF_ORDER) == starts + 1


BAD_GAINS = {
    'nan gains': {'gains': np.full((2, 4), math.nan)},
    'inf gain': {'gains': K2, 'data': [math.inf] + list(K2.ravel())[1:]},
    'unknown effort label': {'gains': K2, 'efforts': ('ankle', 'knee')},
    'unknown state label': {'gains': K2, 'states': STATES[:3] + ('hip.acceleration',)},
    'wrong size': {'gains': K2, 'data': list(K2.ravel())[:7]},
}


@pytest.mark.parametrize('case', BAD_GAINS)
def test_bad_gains_keep_the_last_valid_and_make_one_episode(controller: Peer, case: str) -> None:
    """
    Bad gains are reported once and ignored (K1 stays in use).

    Valid K2 then ends the episode.
    """
    model = controller.model
    restore(controller)
    starts, clears = controller.starts(GAINS_REJECTED), controller.clears(GAINS_REJECTED)
    x = (0.03, -0.02, 0.1, 0.0)
    for _ in range(2):
        controller.publish_gains(**BAD_GAINS[case])
        controller.spin_until(lambda: controller.starts(GAINS_REJECTED) > starts, WAIT,
                              'the gains rejection')
        np.testing.assert_allclose(controller.command_for(x[:2], x[2:]).values,
                                   expected(model, K1, x, ZERO, LOAD), rtol=1e-9)
    controller.publish_gains(K2)
    controller.settle(x[:2], x[2:], expected(model, K2, x, ZERO, LOAD),
                      [expected(model, K1, x, ZERO, LOAD)])
    controller.wait_for_clear(GAINS_REJECTED, clears)
    assert controller.starts(GAINS_REJECTED) == starts + 1


def test_bad_desired_state_and_foot_wrench(controller: Peer) -> None:
    """A NaN desired state and a NaN foot wrench are reported once each and ignored."""
    model = controller.model
    restore(controller)
    x = (0.03, -0.02, 0.1, 0.0)
    desired_starts, desired_clears = controller.starts(DESIRED_REJECTED), controller.clears(
        DESIRED_REJECTED)
    for _ in range(2):
        msg = JointState(name=['hip', 'ankle'], position=[math.nan, 0.1], velocity=[0.0, 0.0])
        msg.header.stamp = controller.stamp(controller.tick)
        controller.desired.publish(msg)
        controller.spin_until(lambda: controller.starts(DESIRED_REJECTED) > desired_starts, WAIT,
                              'the rejection')
        np.testing.assert_allclose(controller.command_for(x[:2], x[2:]).values,
                                   expected(model, K1, x, ZERO, LOAD), rtol=1e-9)
    restore(controller)
    controller.wait_for_clear(DESIRED_REJECTED, desired_clears)
    assert controller.starts(DESIRED_REJECTED) == desired_starts + 1

    wrench_starts, wrench_clears = controller.starts(WRENCH_REJECTED), controller.clears(
        WRENCH_REJECTED)
    for _ in range(3):
        command = controller.command_for(x[:2], x[2:], load=math.nan).values
        # the valid wrench of the period before is still fresh: its load is used
        np.testing.assert_allclose(command, expected(model, K1, x, ZERO, LOAD), rtol=1e-9)
    controller.command_for(x[:2], x[2:])
    controller.wait_for_clear(WRENCH_REJECTED, wrench_clears)
    assert controller.starts(WRENCH_REJECTED) == wrench_starts + 1


def test_silent_publisher_gives_fallback_then_recovery(peer: Peer, tmp_path: Path) -> None:
    """
    Joint states stop: damping fallback −D v_last at the control rate (stale foot clip), then zero.

    One 'joint states stale' episode; the next joint state is commanded normally again.
    """
    peer.start(STALE_RUN, tmp_path / 'stale.log')
    model = peer.model
    restore(peer)
    v = (0.05, -0.1)
    x = (0.01, -0.01, *v)
    starts, clears = peer.starts(STALE), peer.clears(STALE)
    peer.command_for(x[:2], x[2:])
    count = len(peer.commands)
    last = peer.commands[-1].wall
    peer.spin_until(lambda: any(not np.any(c.values) for c in peer.commands[count:]), WAIT,
                    'zero fallback')
    fallback = [c.values for c in peer.commands[count:]]
    stale_clip = clip(model, 0.5)
    damping = np.clip(-200.0 * np.array(v), -stale_clip, stale_clip)[TO_COMMAND]
    kinds = [
        'zero' if not np.any(c) else 'damping' if np.allclose(c, damping) else f'unexpected {c}'
        for c in fallback
    ]
    first_zero = kinds.index('zero')
    assert set(kinds[:first_zero]) == {'damping'} and set(kinds[first_zero:]) == {'zero'}, kinds
    # the damping fallback lasts from 0.5 s to 1.5 s at the 10 ms control rate: ~100 commands
    assert first_zero >= 20, (f'only {first_zero} damping commands: not published at the control '
                              'rate')
    # stale after 0.5 s without a joint state (0.1 s allowance for uneven delivery delays)
    assert peer.commands[count].wall - last >= 0.4, 'fallback before stale_periods had passed'
    assert peer.starts(STALE) == starts + 1
    x = (0.02, 0.0, 0.0, 0.0)
    peer.publish_state(*message_state(x[:2], x[2:]))
    normal = expected(model, K1, x, ZERO, LOAD)
    peer.spin_until(lambda: any(np.allclose(c.values, normal) for c in peer.commands[count:]),
                    WAIT, 'recovery')
    peer.wait_for_clear(STALE, clears)
    recovered = len(peer.commands)
    peer.observe(0.2)
    assert len(peer.commands) == recovered, 'fallback commands after recovery'
    assert peer.starts(STALE) == starts + 1
    check_commands(peer)
