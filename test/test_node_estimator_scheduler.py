"""
push_estimator and gain_scheduler over real DDS, each in its own process.

The test process plays the simulator: it publishes /clock, /foot/wrench and /joint_states of a
stream simulated offline with core.dynamics (1 ms physics, LQR control, an impulse then a
constant push), one control period at a time, and waits for the estimate and the desired state
of each stamp before the next (lockstep).  It checks the estimates against the core estimator
fed the same samples and against the pushes, the gains and desired states against
GainTable.lookup, and that bad input leaves both nodes running with a diagnostic.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
import math
from pathlib import Path
import shutil
import subprocess
import sys
import time

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.errors import BalanceError
from balance_ros.core.io import interfaces
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.nodes.common import LATCHED, RELIABLE
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3, WrenchStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension
from test_core_estimation import estimate_all, Sample, Simulation

OFFSET = 1.0
"""The pushes' stream starts at rest; samples before OFFSET may go unanswered while DDS matches."""
IMPULSE = Push(PushKind.IMPULSE, 6.0, 1.1, 0.0, start=OFFSET + 0.3043)
CONSTANT = Push(PushKind.CONSTANT, 30.0, 0.9, math.pi, start=OFFSET + 1.2043, duration=0.6)
HORIZON = OFFSET + 2.1
HOLD = 0.3
JOINTS = ('hip', 'ankle')
"""The scheduler's command order (the reverse of the model's), and the joint states' name order."""
REST_HEIGHT = 1.1
STEP_TIMEOUT = 15.0
"""Wall seconds a node may take to answer one sample (a loaded 2-core machine)."""
LATCHED_READER = QoSProfile(reliability=LATCHED.reliability, durability=LATCHED.durability,
                            history=LATCHED.history, depth=100)
"""Reads the latched topics without losing a message the test has not taken yet."""
MODEL_JOINTS = ('ankle', 'hip')


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


def _stamp(seconds: float) -> object:
    return Time(nanoseconds=_ns(seconds)).to_msg()


def _stamp_ns(stamp: object) -> int:
    return Time.from_msg(stamp).nanoseconds


class Peer:
    """The test's node: simulator-side publishers and recorders of what the two nodes publish."""

    def __init__(self, processes: dict[str, subprocess.Popen], logs: dict[str, Path]) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('estimator_scheduler_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.processes, self.logs = processes, logs
        node = self.node
        self.clock = node.create_publisher(Clock, interfaces.CLOCK, RELIABLE)
        self.joint_states = node.create_publisher(JointState, interfaces.JOINT_STATES, RELIABLE)
        self.wrench = node.create_publisher(WrenchStamped, interfaces.foot_wrench_topic('foot'),
                                            RELIABLE)
        self.fake_estimate = node.create_publisher(Float64MultiArray, interfaces.PUSH_ESTIMATE,
                                                   RELIABLE)
        self.estimates: dict[int, PushEstimate] = {}
        self.estimate_wrenches: dict[int, WrenchStamped] = {}
        self.gains: list[Float64MultiArray] = []
        self.desired: dict[int, JointState] = {}
        self.schedules: dict[int, tuple[Float64MultiArray, JointState]] = {}
        self.diagnostics: list[tuple[str, str]] = []
        self.estimate_sub = node.create_subscription(Float64MultiArray, interfaces.PUSH_ESTIMATE,
                                                     self._on_estimate, RELIABLE)
        node.create_subscription(
            WrenchStamped, interfaces.PUSH_ESTIMATE_WRENCH,
            lambda m: self.estimate_wrenches.__setitem__(_stamp_ns(m.header.stamp), m), RELIABLE)
        self.gains_sub = node.create_subscription(Float64MultiArray, interfaces.GAINS,
                                                  self.gains.append, LATCHED_READER)
        node.create_subscription(JointState, interfaces.DESIRED_STATE,
                                 lambda m: self.desired.__setitem__(_stamp_ns(m.header.stamp), m),
                                 LATCHED_READER)
        node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS, self._on_diagnostics,
                                 RELIABLE)

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        """Record the estimator's estimates (the test's own garbage ones fail to decode)."""
        try:
            estimate = PushEstimate.from_array(msg.layout.dim[0].label, list(msg.data))
        except (IndexError, BalanceError):
            return
        self.estimates[_ns(estimate.stamp)] = estimate

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Record the problems that start (not the summaries of active ones, nor the ends)."""
        self.diagnostics.extend((s.name, s.message) for s in msg.status
                                if any(v.key == 'event' and v.value == 'start' for v in s.values))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def wait_for(self, condition: Callable[[], bool], what: str,
                 timeout: float = STEP_TIMEOUT) -> None:
        """Spin until ``condition`` holds; fail at once if a node process died."""
        deadline = time.monotonic() + timeout
        while not condition():
            for name, process in self.processes.items():
                if process.poll() is not None:
                    pytest.fail(
                        f'{name} exited with {process.returncode} while waiting for {what}:\n'
                        f'{self.logs[name].read_text()[-3000:]}')
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def send(self, sample: Sample, names: tuple[str, ...] = JOINTS, wrench: bool = True,
             state: bool = True, q: object = None) -> None:
        """
        Publish a sample like the simulator.

        clock, foot wrench, then the joint state (in the order of ``names``; names the model lacks
        get the ankle's values).
        """
        stamp = _stamp(sample.stamp)
        self.clock.publish(Clock(clock=stamp))
        if wrench:
            msg = WrenchStamped(header=Header(stamp=stamp, frame_id='foot'))
            msg.wrench.force = Vector3(x=float(sample.force[0]), y=float(sample.force[1]),
                                       z=float(sample.force[2]))
            msg.wrench.torque = Vector3(x=float(sample.moment[0]), y=float(sample.moment[1]),
                                        z=float(sample.moment[2]))
            self.wrench.publish(msg)
        if state:
            index = [MODEL_JOINTS.index(n) if n in MODEL_JOINTS else 0 for n in names]
            position = sample.q if q is None else np.asarray(q, dtype=float)
            self.joint_states.publish(
                JointState(header=Header(stamp=stamp), name=list(names),
                           position=[float(position[i])
                                     for i in index], velocity=[float(sample.v[i]) for i in index],
                           effort=[float(sample.effort[i]) for i in index]))

    def step(self, sample: Sample, required: bool = True) -> bool:
        """
        Send a sample and wait for its estimate.

        Gains and desired state (recorded as its schedule); False if it stayed unanswered and was
        not ``required``.
        """
        ns, before = _ns(sample.stamp), len(self.gains)
        self.send(sample)
        try:
            self.wait_for(
                lambda: ns in self.estimates and ns in self.desired and len(self.gains) > before,
                f'the estimate and schedule of {sample.stamp:.2f} s',
                STEP_TIMEOUT if required else 1.0)
        except pytest.fail.Exception:
            if required:
                raise
            return False
        self.schedules[ns] = (self.gains[-1], self.desired[ns])
        return True

    def problem(self, node: str, key: str, contains: str, since: int) -> None:
        """
        Wait for a diagnostic of ``node``, after the ``since``-th one.

        Reporting ``key`` with a message containing ``contains``.
        """
        self.wait_for(lambda: any(n == node and m.startswith(key + ': ') and contains in m
                                  for n, m in self.diagnostics[since:]),
                      f'{node} diagnostic {key!r} mentioning {contains!r}')


@pytest.fixture(scope='module')
def tables(tmp_path_factory: pytest.TempPathFactory, repo_root: Path,
           sagittal_model: RobotModel) -> dict[PushKind, tuple[Path, GainTable]]:
    """Private copies of the shipped tables, loaded (they may be regenerated meanwhile)."""
    directory = tmp_path_factory.mktemp('tables')
    copies = {}
    for kind in PushKind:
        path = directory / f'sagittal_{kind.value}.json'
        shutil.copy(repo_root / 'gain_tables' / path.name, path)
        copies[kind] = (path, load_table(path, sagittal_model))
    return copies


@pytest.fixture(scope='module')
def stream(sagittal_model: RobotModel, optimize_config_path: Path) -> list[Sample]:
    """Return the simulated samples: rest, an impulse, rest, a constant push, rest."""
    return Simulation(sagittal_model, optimize_config_path).run([IMPULSE, CONSTANT], HORIZON)


@pytest.fixture(scope='module')
def peer(tmp_path_factory: pytest.TempPathFactory, repo_root: Path,
         tables: dict[PushKind, tuple[Path, GainTable]]) -> Iterator[Peer]:
    """Both nodes in their own processes (sim time) and the test's peer node."""
    logs_dir = tmp_path_factory.mktemp('logs')
    arguments = {
        'push_estimator':
        ['wrench_window:=0.0'],  # the stream's wrenches are instantaneous readings
        'gain_scheduler': [
            f'joints:=[{",".join(JOINTS)}]', f'impulse_hold:={HOLD}',
            f'rest_height:={REST_HEIGHT}', f'impulse_table:={tables[PushKind.IMPULSE][0]}',
            f'constant_table:={tables[PushKind.CONSTANT][0]}'
        ],
    }
    processes, logs = {}, {}
    try:
        for name, params in arguments.items():
            logs[name] = logs_dir / f'{name}.log'
            command = [
                sys.executable, '-m', f'balance_ros.nodes.{name}', '--ros-args', '-p',
                'use_sim_time:=true'
            ]
            for param in params:
                command += ['-p', param]
            with logs[name].open('w') as log:
                processes[name] = subprocess.Popen(command, cwd=repo_root, stdout=log,
                                                   stderr=subprocess.STDOUT)
        peer = Peer(processes, logs)
        try:
            peer.wait_for(
                lambda: peer.joint_states.get_subscription_count() >= 1 and peer.
                wrench.get_subscription_count() >= 1 and peer.fake_estimate.get_subscription_count(
                ) >= 2 and peer.estimate_sub.get_publisher_count() >= 2 and peer.gains_sub.
                get_publisher_count() >= 1, 'the nodes to be discovered', 60.0)
            yield peer
        finally:
            peer.close()
    finally:
        for process in processes.values():
            process.terminate()
        for name, process in processes.items():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _model_order(gains: Float64MultiArray, model: RobotModel) -> np.ndarray:
    """K from a gains message, rearranged by its layout labels into model order."""
    efforts, states = interfaces.parse_gain_labels(
        (gains.layout.dim[0].label, gains.layout.dim[1].label))
    assert (gains.layout.dim[0].size, gains.layout.dim[1].size) == (len(efforts), len(states))
    matrix = np.array(gains.data).reshape(len(efforts), len(states))
    rows = [efforts.index(j) for j in model.joint_names]
    cols = [states.index(s) for s in model.state_names]
    return matrix[np.ix_(rows, cols)]


def _desired_model_order(desired: JointState, model: RobotModel) -> np.ndarray:
    """x_d (positions, velocities) and u_d (the efforts) of a desired state, in model order."""
    index = [list(desired.name).index(j) for j in model.joint_names]
    assert len(desired.effort) == len(desired.name)
    return np.array([desired.position[i] for i in index] + [desired.velocity[i] for i in index]
                    + [desired.effort[i] for i in index])


def _expected(estimates: list[PushEstimate]) -> list[tuple[PushKind, tuple[float, float, float]]]:
    """
    Table and lookup point for each estimate.

    Of a sequence (the paper's schedule, spelled out).
    """
    expected, ended = [], None
    for e in estimates:
        ended = (ended or e.stamp) if e.kind is PushKind.IMPULSE and e.force == 0 else None
        if e.kind is None or (ended is not None and e.stamp - ended >= HOLD):
            expected.append((PushKind.IMPULSE, (0.0, REST_HEIGHT, 0.0)))
        else:
            expected.append((e.kind, (e.size, e.height, e.direction)))
    return expected


def test_stream_estimates_and_schedules(peer: Peer, stream: list[Sample],
                                        sagittal_model: RobotModel,
                                        tables: dict[PushKind, tuple[Path, GainTable]]) -> None:
    """
    The estimate sequence follows the pushes (and equals the core estimator's).

    And every estimate gets the table's gains, desired state and desired efforts, in the joints
    order, stamped like it.
    """
    model = sagittal_model
    peer.wait_for(lambda: 0 in peer.desired and peer.gains, 'the startup schedule')
    startup = tables[PushKind.IMPULSE][1].lookup(0.0, REST_HEIGHT, 0.0)
    np.testing.assert_allclose(_model_order(peer.gains[0], model), startup.gains, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(_desired_model_order(peer.desired[0], model),
                               np.concatenate([startup.desired, startup.u_desired]), rtol=0,
                               atol=1e-12)
    assert list(peer.desired[0].name) == list(JOINTS)
    answered = False
    for sample in stream:
        answered = peer.step(sample, required=answered or sample.stamp >= OFFSET) or answered

    offline = estimate_all(stream)
    answered_offline = [e for e in offline if _ns(e.stamp) in peer.schedules]
    assert all(_ns(e.stamp) in peer.schedules for e in offline if e.stamp >= OFFSET)
    received = [peer.estimates[_ns(e.stamp)] for e in answered_offline]
    for e, reference in zip(received, answered_offline):
        np.testing.assert_allclose(e.to_array(), reference.to_array(), rtol=1e-9, atol=1e-9)

    onset = next(e for e in received if e.kind is not None)
    assert 0 <= onset.stamp - IMPULSE.start <= 0.02 and onset.kind is PushKind.IMPULSE
    kept = [e for e in received if IMPULSE.start + 0.2 <= e.stamp < CONSTANT.start]
    assert kept and all(e.kind is PushKind.IMPULSE and e.force == 0 for e in kept)
    assert abs(kept[-1].size - IMPULSE.size) < 0.05 * IMPULSE.size and abs(kept[-1].height -
                                                                           IMPULSE.height) < 0.05
    constant = [
        e for e in received if CONSTANT.start + 0.2 <= e.stamp < CONSTANT.start + CONSTANT.duration
    ]
    assert constant and all(e.kind is PushKind.CONSTANT for e in constant)
    assert all(
        abs(e.size - CONSTANT.size) < 0.05 * CONSTANT.size and abs(e.height - CONSTANT.height) <
        0.05 and abs(math.remainder(e.direction - math.pi, 2 * math.pi)) < 1e-6 for e in constant)
    assert received[-1].kind is None
    last = constant[-1]
    wrench = peer.estimate_wrenches[_ns(last.stamp)]
    force, moment = interfaces.PushWrench(last.force, last.height, last.direction).to_wrench()
    assert [wrench.wrench.force.x, wrench.wrench.torque.y] == pytest.approx([force[0], moment[1]])

    # the schedule of each stamp is the table lookup the paper's rule picks for the sequence
    phases = set()
    for e, (kind, point) in zip(received, _expected(received)):
        gains, desired = peer.schedules[_ns(e.stamp)]
        found = tables[kind][1].lookup(*point)
        assert list(desired.name) == list(JOINTS)
        np.testing.assert_allclose(_model_order(gains, model), found.gains, rtol=0, atol=1e-12)
        np.testing.assert_allclose(_desired_model_order(desired, model),
                                   np.concatenate([found.desired, found.u_desired]), rtol=0,
                                   atol=1e-12)
        rest = point == (0.0, REST_HEIGHT, 0.0)
        phases.add('expired' if rest and e.kind is not None else 'rest' if rest else 'constant'
                   if kind is PushKind.CONSTANT else 'held' if e.force == 0 else 'running')
    assert phases == {'rest', 'running', 'held', 'expired', 'constant'}


def _estimate_message(values: list[float], label: str = interfaces.ESTIMATE_LABEL, dims: int = 1
                      ) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))
                      ] * dims
    msg.data = values
    return msg


def test_bad_input_keeps_both_nodes_alive(peer: Peer, stream: list[Sample]) -> None:
    """
    Bad input gives diagnostics.

    NaN joint states, unknown joint names, lost wrenches, garbage and mislabelled estimates
    and out-of-table pushes give diagnostics; both nodes keep answering good samples.
    """
    last = stream[-1]
    t = max(max(peer.estimates, default=0) * 1e-9, last.stamp)

    def sample() -> Sample:
        nonlocal t
        t += 0.01
        return Sample(t, last.q, last.v, last.effort, last.force, last.moment)

    for kwargs, key, contains in [
        ({'q': [math.nan, 0.0]}, 'rejected input', 'non-finite'),
        ({'names': ('knee', 'elbow')}, 'rejected input', 'unknown names'),
        ({'names': ('hip', 'ankle', 'wrist')}, 'rejected input', "unknown names ['wrist']"),
        ({'wrench': False}, 'unpaired input', 'joint state without foot wrench'),
    ]:
        peer.step(sample())
        since = len(peer.diagnostics)
        peer.send(sample(), **kwargs)
        if not kwargs.get('wrench', True):
            peer.step(sample())  # the lost wrench shows when the next pair completes
        peer.problem('push_estimator', key, contains, since)

    for values, label, dims, contains in [
        ([0.0] * 8, 'forces=a,b', 1, 'does not start with'),
        ([1.0, 2.0], interfaces.ESTIMATE_LABEL, 1, '2 values'),
        ([t, 1.0, math.nan, 1.0, 0.0, 10.0, 1.0, 0.1], interfaces.ESTIMATE_LABEL, 1, 'non-finite'),
        ([t, 7.0, 1.0, 1.0, 0.0, 10.0, 1.0, 0.1], interfaces.ESTIMATE_LABEL, 1, 'kind 7.0'),
        ([t, 1.0, 1.0, 1.0, 0.0, 10.0, 1.0, 0.1], interfaces.ESTIMATE_LABEL, 2, '2 dimensions'),
        ([-5.0, 1.0, 1.0, 1.0, 0.0, 10.0, 1.0, 0.1], interfaces.ESTIMATE_LABEL, 1, 'not a time'),
    ]:
        peer.step(sample())
        since, published = len(peer.diagnostics), len(peer.desired)
        peer.fake_estimate.publish(_estimate_message(values, label, dims))
        peer.problem('gain_scheduler', 'rejected estimate', contains, since)
        peer.step(sample())
        assert len(peer.desired
                   ) == published + 1, f'the scheduler answered a garbage estimate ({contains})'

    since = len(peer.diagnostics)
    peer.fake_estimate.publish(
        _estimate_message([t + 0.005, 2.0, 200.0, 1.4918, 0.0, 200.0, 0.0, 1.0]))
    peer.problem('gain_scheduler', 'clamped', "['size']", since)
    peer.problem('gain_scheduler', 'not recovering', 'constant push of size 200', since)
    peer.step(sample())
    assert all(p.poll() is None for p in peer.processes.values())
