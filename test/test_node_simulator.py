"""
The simulator node over real DDS: the test process is a trivial upright-LQR controller.

One lockstep simulator process serves the module (joints in non-model order, so the joint
mapping is exercised); a second one checks real-time mode and `duration`.
"""
from collections.abc import Callable, Iterator
import math
from pathlib import Path
import signal
import subprocess
import sys
import time

from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.io import interfaces
from balance_ros.core.model.joints import JointOrder
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.constrained_lqr import lqr_gains as manifold_lqr_gains
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory
from balance_ros.core.optimization.statics import Statics
from balance_ros.nodes.common import ERROR, OK, RELIABLE, WARN
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from factory import robot
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

JOINTS = ('hip', 'ankle')
"""The command order given to the simulator: not the model's, so mapping mistakes show."""
PERIOD_NS = 10_000_000
LOCKSTEP_TIMEOUT = 2.0
REALTIME_DURATION = 3.0
WAIT = 20.0
"""Generous wall-clock bound for anything that should happen (loaded 2-core machine)."""


def ns(stamp) -> int:
    """Return a message stamp in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def start_simulator(log: Path, *parameters: str) -> subprocess.Popen:
    """Return the simulator node in its own process (DDS domain inherited from conftest)."""
    args = [
        sys.executable, '-m', 'balance_ros.nodes.simulator', '--ros-args', '-p',
        'use_sim_time:=true'
    ]
    for parameter in parameters:
        args += ['-p', parameter]
    return subprocess.Popen(args, stdout=log.open('w'), stderr=subprocess.STDOUT)


def spin_while(executor: SingleThreadedExecutor, keep_going: Callable[[], bool],
               seconds: float) -> None:
    """Spin the executor while ``keep_going()`` holds, for at most ``seconds`` of wall time."""
    deadline = time.monotonic() + seconds
    while keep_going() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


def stop(process: subprocess.Popen, log: Path) -> int:
    """SIGINT the process and return its exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=WAIT)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail(f'simulator did not stop on SIGINT:\n{log.read_text()[-3000:]}')


class Peer:
    """
    The test's ROS side: records everything the simulator publishes and answers each joint state.

    With τ = −K x (upright LQR) unless told otherwise.
    """

    process: subprocess.Popen

    def __init__(self, context: Context, model: RobotModel, gains: np.ndarray, log: Path) -> None:
        self.node = Node('simulator_test_peer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.log = log
        self.model, self.gains = model, gains
        self.command_order = JointOrder(model.joint_names, JOINTS)
        self.clocks: list[int] = []
        self.states: list[JointState] = []
        self.applied: dict[int, WrenchStamped] = {}
        self.feet: dict[int, WrenchStamped] = {}
        self.statuses: list[DiagnosticStatus] = []
        self.answering = True
        self.policy: Callable[[JointState], list[list[float]]] = self.lqr
        node = self.node
        node.create_subscription(Clock, interfaces.CLOCK,
                                 lambda m: self.clocks.append(ns(m.clock)), RELIABLE)
        node.create_subscription(WrenchStamped, interfaces.PUSH_APPLIED,
                                 lambda m: self.applied.__setitem__(ns(m.header.stamp), m),
                                 RELIABLE)
        node.create_subscription(WrenchStamped, interfaces.foot_wrench_topic('foot'),
                                 lambda m: self.feet.__setitem__(ns(m.header.stamp), m), RELIABLE)
        node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS,
                                 lambda m: self.statuses.extend(m.status), RELIABLE)
        self.push_pub = node.create_publisher(WrenchStamped, interfaces.PUSH_REQUEST, RELIABLE)
        self.reset_client = node.create_client(Trigger, interfaces.RESET_SERVICE)
        node.create_subscription(JointState, interfaces.JOINT_STATES, self._on_state, RELIABLE)
        self.command_pub = node.create_publisher(Float64MultiArray, interfaces.EFFORT_COMMANDS,
                                                 RELIABLE)

    def lqr(self, msg: JointState) -> list[list[float]]:
        """τ = −K x, read by name from the message, sent in JOINTS order."""
        order = JointOrder(self.model.joint_names, msg.name, 'joint_states names')
        x = np.concatenate([order.to_model(msg.position), order.to_model(msg.velocity)])
        return [self.command_order.from_model(-self.gains @ x).tolist()]

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        if self.answering:
            self.answer(msg)

    def answer(self, msg: JointState) -> None:
        """Publish the policy's command(s) for a joint state."""
        for values in self.policy(msg):
            self.command_pub.publish(Float64MultiArray(data=values))

    def spin_until(self, condition: Callable[[], bool], what: str, timeout: float = WAIT) -> None:
        """Spin until the condition holds; fail fast if the simulator died, or on timeout."""
        deadline = time.monotonic() + timeout
        while not condition():
            if self.process.poll() is not None:
                pytest.fail(f'simulator exited ({self.process.returncode}) waiting for {what}:\n'
                            f'{self.log.read_text()[-3000:]}')
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        """Spin for a wall-clock time (to observe that something does NOT happen)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def more_states(self, count: int) -> list[JointState]:
        """Wait for ``count`` further joint states and return them."""
        start = len(self.states)
        self.spin_until(lambda: len(self.states) >= start + count, f'{count} joint states')
        return self.states[start:start + count]

    def status(self, level: int, prefix: str, name: str = 'simulator',
               after: int = 0) -> DiagnosticStatus | None:
        """
        Return the first diagnostic status of a level whose message starts so.

        The search starts at index ``after``.
        """
        for status in self.statuses[after:]:
            if status.name == name and status.level == level and status.message.startswith(prefix):
                return status
        return None

    def wait_status(self, level: int, prefix: str, name: str = 'simulator',
                    after: int = 0) -> DiagnosticStatus:
        """Spin until such a status arrives."""
        self.spin_until(lambda: self.status(level, prefix, name, after) is not None,
                        f'diagnostic {prefix!r}')
        return self.status(level, prefix, name, after)

    def request_push(self, stamp_ns: int, size: float, height: float) -> None:
        """Publish a push request (size 0: end the push)."""
        force, moment = interfaces.PushWrench(size, height, 0.0).to_wrench()
        self.publish_wrench(stamp_ns, force, moment)

    def publish_wrench(self, stamp_ns: int, force: np.ndarray, moment: np.ndarray) -> None:
        """Publish a raw /push/request wrench."""
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = 'world'
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, force)
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = map(float, moment)
        self.push_pub.publish(msg)


@pytest.fixture(scope='module')
def context() -> Iterator[Context]:
    """Yield a private rclpy context for this module."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


@pytest.fixture(scope='class')
def peer(context: Context, sagittal_model: RobotModel, optimize_config_path: Path,
         tmp_path_factory: pytest.TempPathFactory) -> Iterator[Peer]:
    """Yield a lockstep simulator process and the test's controller, running."""
    log = tmp_path_factory.mktemp('simulator') / 'simulator.log'
    factory = RolloutFactory(sagittal_model, load_optimize_config(optimize_config_path).rollout)
    gains = lqr_gains(factory, np.zeros(4), np.zeros(3),
                      sagittal_model.push_point(sagittal_model.head_height()))
    test_peer = Peer(context, sagittal_model, gains, log)  # first, so that discovery is prompt
    test_peer.process = process = start_simulator(
        log, f'joints:=[{",".join(JOINTS)}]', f'lockstep_timeout:={LOCKSTEP_TIMEOUT}')
    test_peer.spin_until(lambda: len(test_peer.states) >= 5, 'the first joint states')
    yield test_peer
    test_peer.node.destroy_node()
    assert stop(process, log) == 0, log.read_text()[-3000:]


class TestLockstep:
    """One lockstep simulator (stopped after these tests, before the real-time one starts)."""

    def test_joint_states_clock_and_wrenches(self, peer: Peer) -> None:
        """
        Joint states carry the `joints` names and sizes.

        Each period's /clock, foot wrench and applied push share the joint state's stamp, one
        period apart.
        """
        states = peer.more_states(20)
        for msg in states:
            assert list(msg.name) == list(JOINTS)
            assert len(msg.position) == len(msg.velocity) == len(msg.effort) == len(JOINTS)
            assert all(math.isfinite(v) for v in [*msg.position, *msg.velocity, *msg.effort])
        stamps = [ns(m.header.stamp) for m in states]
        assert np.all(np.diff(stamps) == PERIOD_NS) and stamps[0] % PERIOD_NS == 0
        assert set(stamps) <= set(peer.clocks)
        assert np.all(np.diff(
            peer.clocks) == PERIOD_NS)  # lockstep: one /clock per period, no gaps
        for stamp_ns in stamps:
            assert peer.feet[stamp_ns].header.frame_id == 'foot'
            assert peer.applied[stamp_ns].header.frame_id == 'world'
        weight = peer.model.weight
        assert peer.feet[stamps[-1]].wrench.force.z == pytest.approx(weight, rel=0.01)

    def test_clock_waits_for_the_command(self, peer: Peer) -> None:
        """
        Without a command the simulator does not step (well inside lockstep_timeout).

        The command, when it comes, is applied at once and the next state is the next period.
        """
        peer.answering = False
        pending = peer.more_states(1)[0]
        clocks = len(peer.clocks)
        mark = len(peer.statuses)
        peer.spin_for(0.5)
        assert len(peer.clocks) == clocks and peer.states[-1] is pending
        peer.answering = True
        peer.answer(pending)
        following = peer.more_states(1)[0]
        assert ns(following.header.stamp) == ns(pending.header.stamp) + PERIOD_NS
        assert peer.status(WARN, 'controller late', after=mark) is None

    def test_push_requests_apply_at_their_stamps(self, peer: Peer) -> None:
        """
        Two requests (push on, push off 0.1 s later), sent ahead of time.

        Show in /push/applied exactly from their stamps, and move the robot.
        """
        peer.spin_until(lambda: peer.push_pub.get_subscription_count() > 0,
                        'the push request subscription')
        now = ns(peer.states[-1].header.stamp)
        begin = (now // 100_000_000 + 3) * 100_000_000
        end = begin + 100_000_000
        head = peer.model.head_height()
        peer.request_push(begin, 60.0, head)
        peer.request_push(end, 0.0, 0.0)
        peer.spin_until(lambda: ns(peer.states[-1].header.stamp) >= end + 100_000_000,
                        'the push to pass')
        force, moment = interfaces.PushWrench(60.0, head, 0.0).to_wrench()
        for stamp_ns in range(now + PERIOD_NS, end + 100_000_000, PERIOD_NS):
            msg = peer.applied[stamp_ns].wrench
            expected = (force, moment) if begin <= stamp_ns < end else (np.zeros(3), np.zeros(3))
            np.testing.assert_allclose([msg.force.x, msg.force.y, msg.force.z], expected[0],
                                       atol=1e-12)
            np.testing.assert_allclose([msg.torque.x, msg.torque.y, msg.torque.z], expected[1],
                                       atol=1e-12)
        during = [m for m in peer.states if begin < ns(m.header.stamp) <= end + 100_000_000]
        assert max(abs(m.velocity[1]) for m in during) > 0.05  # ankle (JOINTS[1]) swayed

    def test_bad_commands_and_pushes_are_reported_not_fatal(self, peer: Peer) -> None:
        """
        Commands of NaN or of the wrong size are rejected.

        That is a diagnostic episode, the last good command is kept, the wait goes on; a push
        outside the body is rejected; the loop keeps running.
        """
        mark = len(peer.statuses)
        peer.policy = lambda msg: [[math.nan, 0.0], [1.0, 2.0, 3.0], *peer.lqr(msg)]
        peer.more_states(3)
        peer.policy = peer.lqr
        bad = peer.wait_status(WARN, 'bad command: ', after=mark)
        assert 'finite' in bad.message
        peer.wait_status(OK, 'bad command: recovered', after=mark)
        peer.policy = lambda msg: [[1.0, 2.0, 3.0], *peer.lqr(msg)]
        peer.more_states(2)
        peer.policy = peer.lqr
        peer.wait_status(WARN, 'bad command: expected 2 values', after=mark)
        peer.request_push(0, 50.0, 5.0)  # 5 m: above the head
        rejected = peer.wait_status(WARN, 'push rejected: ', after=mark)
        assert 'outside the body' in rejected.message
        peer.publish_wrench(0, np.array([math.nan, 0.0, 0.0]), np.zeros(3))
        peer.more_states(5)
        assert peer.status(WARN, 'controller late', after=mark) is None
        assert all(math.isfinite(v) for v in peer.states[-1].position)

    def test_fall_and_reset(self, peer: Peer) -> None:
        """
        Full hip torque folds the robot past its hip limit: an ERROR 'fell.

        …'; the reset service brings it back to rest (exactly upright, still) and ends the episode.
        """
        mark = len(peer.statuses)
        peer.policy = lambda msg: [peer.command_order.from_model(np.array([0.0, -157.0])).tolist()]
        fell = peer.wait_status(ERROR, 'fell: ', after=mark)
        assert "joint 'hip'" in fell.message
        peer.policy = peer.lqr
        peer.spin_until(lambda: peer.reset_client.service_is_ready(), 'the reset service')
        future = peer.reset_client.call_async(Trigger.Request())
        peer.spin_until(future.done, 'the reset response')
        assert future.result().success
        responded = len(peer.states)

        def at_rest(msg: JointState) -> bool:
            return not any([*msg.position, *msg.velocity, *msg.effort])

        peer.spin_until(lambda: any(at_rest(m) for m in peer.states[responded:]),
                        'a rest state after the reset')
        first = next(i for i in range(responded, len(peer.states)) if at_rest(peer.states[i]))
        assert first - responded <= 3
        after = peer.more_states(5)
        assert all(at_rest(m) for m in peer.states[first:]), [list(m.position) for m in after]
        for msg in after:
            applied = peer.applied[ns(msg.header.stamp)].wrench.force
            assert (applied.x, applied.y, applied.z) == (0.0, 0.0, 0.0)
        peer.wait_status(OK, 'fell: reset to rest', after=mark)

    def test_controller_late(self, peer: Peer) -> None:
        """
        When the controller stops answering, the simulator waits lockstep_timeout.

        Reports 'controller late', and steps on with the last command; answers end the episode.
        """
        mark = len(peer.statuses)
        peer.answering = False
        pending = peer.more_states(1)[0]
        silent_since = time.monotonic()
        peer.more_states(1)
        assert time.monotonic() - silent_since > 0.8 * LOCKSTEP_TIMEOUT
        late = peer.wait_status(WARN, 'controller late: ', after=mark)
        assert 'lockstep_timeout' in late.message
        peer.answering = True
        peer.answer(peer.states[-1])
        peer.more_states(3)
        peer.wait_status(OK, 'controller late: recovered', after=mark)
        assert ns(peer.states[-1].header.stamp) > ns(pending.header.stamp)
        loop = peer.wait_status(OK, 'lockstep', name='simulator/loop', after=len(peer.statuses))
        assert float({kv.key: kv.value for kv in loop.values}['late_periods']) >= 1

    def test_loop_statistics_status(self, peer: Peer) -> None:
        """
        The 1 Hz 'simulator/loop' status reports latency percentiles.

        The real-time factor and the contact phase (the feet on the ground: the sagittal model's
        one bolted foot).
        """
        mark = len(peer.statuses)
        status = peer.wait_status(OK, 'lockstep', name='simulator/loop', after=mark)
        values = {kv.key: kv.value for kv in status.values}
        assert values.pop('event') == 'summary'
        assert values.pop('phase') == 'foot'
        values = {key: float(value) for key, value in values.items()}
        assert 0 < values['latency_p50_ms'] <= values['latency_p99_ms'] <= values['latency_max_ms']
        assert values['real_time_factor'] > 0 and values['latency_samples'] > 10


def test_realtime_mode_runs_against_wall_time(context: Context, tmp_path: Path) -> None:
    """
    Real-time mode steps without any controller, publishes /clock every physics step.

    No faster than wall time, and exits 0 by itself after `duration`.
    """
    log = tmp_path / 'realtime.log'
    node = Node('realtime_test_peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clocks: list[tuple[int, float]] = []
    node.create_subscription(Clock, interfaces.CLOCK, lambda m: clocks.append(
        (ns(m.clock), time.monotonic())), RELIABLE)
    # the simulator starts once our /joint_states subscription is matched, so /clock is too
    node.create_subscription(JointState, interfaces.JOINT_STATES, lambda m: None, RELIABLE)
    process = start_simulator(log, 'mode:=realtime', f'duration:={REALTIME_DURATION}')
    try:
        spin_while(executor, lambda: process.poll() is None, WAIT)
        assert process.wait(timeout=WAIT) == 0, log.read_text()[-3000:]
    finally:
        node.destroy_node()
        stop(process, log)
    assert len(clocks) > 100, log.read_text()[-3000:]
    steps = np.diff([c for c, _ in clocks])
    assert np.all(steps > 0) and np.median(steps) == 1_000_000
    sim_elapsed = (clocks[-1][0] - clocks[0][0]) * 1e-9
    wall_elapsed = clocks[-1][1] - clocks[0][1]
    assert sim_elapsed <= wall_elapsed + 0.05
    assert clocks[-1][0] == int(REALTIME_DURATION * 1e9)


def test_the_run_waits_for_min_push_publishers(context: Context, tmp_path: Path) -> None:
    """
    With min_push_publishers 1 no /clock comes until a /push/request writer is matched to it.

    Though /joint_states has its subscriber; then the run starts (and ends after ``duration``).
    """
    log = tmp_path / 'gated.log'
    node = Node('gated_test_peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clocks: list[int] = []
    node.create_subscription(Clock, interfaces.CLOCK, lambda m: clocks.append(ns(m.clock)),
                             RELIABLE)
    states = node.create_subscription(JointState, interfaces.JOINT_STATES, lambda m: None,
                                      RELIABLE)
    process = start_simulator(log, 'mode:=realtime', 'duration:=0.2', 'min_push_publishers:=1')
    try:
        spin_while(executor, lambda: not states.get_publisher_count(), WAIT)
        assert states.get_publisher_count(), log.read_text()[-3000:]
        spin_while(executor, lambda: True, 1.0)
        assert not clocks and process.poll() is None, log.read_text()[-3000:]
        assert '1 publisher(s) of /push/request' in log.read_text()
        node.create_publisher(WrenchStamped, interfaces.PUSH_REQUEST, RELIABLE)
        spin_while(executor, lambda: process.poll() is None, WAIT)
        assert process.wait(timeout=WAIT) == 0, log.read_text()[-3000:]
    finally:
        node.destroy_node()
        stop(process, log)
    assert clocks and clocks[-1] == 200_000_000, log.read_text()[-3000:]


def test_bad_parameter_exits_2(tmp_path: Path) -> None:
    """An invalid parameter stops the node with exit code 2 and a message naming it."""
    log = tmp_path / 'bad.log'
    process = start_simulator(log, 'mode:=bogus')
    assert process.wait(timeout=60) == 2
    assert "parameter 'mode'" in log.read_text()


def test_lateral_feet_phase_and_lift_episodes(context: Context, tmp_path: Path) -> None:
    """
    The lateral model over DDS.

    One wrench topic per foot (frame = the foot), knee states in m and N (their upright force at
    rest), the phase in the loop status, and a sideways head impulse that lifts the right foot: an
    OK episode 'right_foot lifted' from lift-off to touchdown, during which that foot's wrench is
    zero; a reset ends a lift episode too.
    """
    lateral = robot('lateral')
    statics = Statics(lateral)
    gains = manifold_lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    levers, joints = lateral.foot_levers(), lateral.joint_names
    log = tmp_path / 'lateral.log'
    node = Node('lateral_test_peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    feet: dict[str, dict[int, WrenchStamped]] = {c.name: {} for c in lateral.contacts}
    states: list[JointState] = []
    statuses: list[DiagnosticStatus] = []
    answering = [True]
    hold_airborne_after = [
        math.inf
    ]  # stop answering at the first state after this stamp with the right foot up
    for contact in lateral.contacts:
        node.create_subscription(
            WrenchStamped, interfaces.foot_wrench_topic(contact.name),
            lambda m, name=contact.name: feet[name].__setitem__(ns(m.header.stamp), m), RELIABLE)
    node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS,
                             lambda m: statuses.extend(m.status), RELIABLE)
    commands = node.create_publisher(Float64MultiArray, interfaces.EFFORT_COMMANDS, RELIABLE)
    pushes = node.create_publisher(WrenchStamped, interfaces.PUSH_REQUEST, RELIABLE)
    reset = node.create_client(Trigger, interfaces.RESET_SERVICE)

    def on_state(msg: JointState) -> None:
        states.append(msg)
        wrench = feet['right_foot'].get(ns(msg.header.stamp))
        if ns(msg.header.stamp
              ) > hold_airborne_after[0] and wrench is not None and wrench.wrench.force.z == 0.0:
            answering[
                0] = False  # lockstep holds this state (lockstep_timeout) with the foot in the air
        if not answering[0]:
            return
        order = JointOrder(joints, msg.name)
        x = np.concatenate([order.to_model(msg.position), order.to_model(msg.velocity)])
        normals = [
            feet[c.name][max(feet[c.name])].wrench.force.z if feet[c.name] else 0.0
            for c in lateral.contacts
        ]
        bounds = foot_bounds(lateral.effort_limit, levers, np.array(normals), 0.95)
        u = control_torque(gains, x, np.zeros(lateral.nx), bounds,
                           desired_effort=statics.upright.efforts)
        commands.publish(Float64MultiArray(data=order.from_model(u).tolist()))

    node.create_subscription(JointState, interfaces.JOINT_STATES, on_state, RELIABLE)
    process = start_simulator(log, f'model:={lateral.spec.path}', f'joints:=[{",".join(joints)}]',
                              f'control_period:={lateral.spec.control_period}',
                              'lockstep_timeout:=2.0')

    def spin_until(condition: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + 3 * WAIT
        while not condition():
            assert process.poll(
            ) is None, f'simulator exited waiting for {what}:\n{log.read_text()[-3000:]}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            executor.spin_once(timeout_sec=0.02)

    def episode(prefix: str, after: int = 0) -> int:
        spin_until(
            lambda: any(s.name == 'simulator' and s.level == OK and s.message.startswith(prefix)
                        for s in statuses[after:]), f'diagnostic {prefix!r}')
        return len(statuses)

    def push(size: float) -> None:
        # stamped 0.5 s of sim time ahead, so that both requests arrive before their stamps even
        # when this process lags the simulator (a late end request would shorten the impulse)
        now = ns(states[-1].header.stamp)
        for begin, force in ((now + 500_000_000, 10 * size), (now + 600_000_000, 0.0)):
            msg = WrenchStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(begin, 1_000_000_000)
            f, m = interfaces.PushWrench(force, lateral.head_height(),
                                         -math.pi / 2).to_wrench()  # towards +y
            msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = map(float, f)
            msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = map(float, m)
            pushes.publish(msg)

    try:
        spin_until(lambda: len(states) >= 20, 'the first joint states')
        first = states[0]
        assert list(first.name) == list(joints)
        knee = list(first.name).index('left_knee')
        assert first.effort[knee] == pytest.approx(
            statics.upright.efforts[joints.index('left_knee')], rel=1e-9)
        assert first.effort[knee] == pytest.approx(192.4, abs=0.1)
        stamp = ns(states[5].header.stamp)
        spin_until(lambda: all(stamp in feet[c.name] for c in lateral.contacts),
                   'the foot wrenches of one stamp')
        for contact in lateral.contacts:
            assert feet[contact.name][stamp].header.frame_id == contact.spec.frame
            assert feet[contact.name][stamp].wrench.force.z == pytest.approx(
                lateral.weight / 2, rel=1e-3)
        spin_until(
            lambda: any(s.name == 'simulator/loop' and s.message == 'lockstep' for s in statuses),
            'loop status')
        loop = next(s for s in statuses if s.name == 'simulator/loop' and s.message == 'lockstep')
        assert {kv.key: kv.value for kv in loop.values}['phase'] == 'left_foot,right_foot'
        spin_until(lambda: pushes.get_subscription_count() > 0, 'the push subscription')
        push(7.0)
        lifted = episode('right_foot lifted: off the ground')
        episode('right_foot lifted: touched down', lifted)
        airborne = [w for w in feet['right_foot'].values() if w.wrench.force.z == 0.0]
        assert airborne and all(w.wrench.force.y == 0.0 for w in airborne)
        hold_airborne_after[0] = ns(states[-1].header.stamp) + 500_000_000
        push(7.0)  # again, and reset while the foot is up: the peer stops answering once it is
        spin_until(lambda: not answering[0], 'the right foot up after the second push')
        lifted = episode('right_foot lifted: off the ground', lifted)
        spin_until(reset.service_is_ready, 'the reset service')
        future = reset.call_async(Trigger.Request())
        spin_until(future.done, 'the reset')
        answering[0], hold_airborne_after[0] = True, math.inf
        on_state(states[-1])
        episode('right_foot lifted: reset to rest', lifted)
    finally:
        node.destroy_node()
        stop(process, log)
