"""
The simulator node: Pinocchio physics of the robot, owner of /clock (docs/nodes.md).

The robot is the ``model`` parameter's model file, on its feet (core.dynamics.simulation).  Each
control period it publishes /clock, one WrenchStamped per foot (``foot_wrench_topics``, default
/<contact name>/wrench: /foot/wrench for the sagittal foot; frame_id the foot's frame, about the
sole centre), /push/applied and last /joint_states (the controlled joints: rad or m, rad/s or m/s,
N·m or N), all stamped with the sim time t_k; under a robot ``profile`` (a file, default none: the
ideal robot) these are the readings of noisy sensors of a robot unlike its model.  In ``lockstep``
mode it then waits for the first command on /effort_controller/commands that arrives after that (at
most ``lockstep_timeout`` wall seconds, else it holds the last command and reports "controller
late"), and steps one period; /clock advances only when a period is stepped.  Lockstep starts once
a controller is there (a subscriber of /joint_states and a publisher of commands); either mode
also waits for ``min_push_publishers`` publishers of /push/request to be matched to its reader
(the push player: a request it sends before then can be lost to the half-made match).  In
``realtime`` mode it steps the physics against wall time (paced at ``real_time_factor`` sim
seconds per wall second), publishing /clock each physics step, and applies commands as they
come; a period whose command has not arrived by the next period boundary counts as
late (``late_periods`` of the loop status).

Behaviour on bad input (each a /diagnostics episode, the node keeps going): a command of the wrong
size or with non-finite values is ignored (the last good one stays, and in lockstep it does not end
the wait); a push request that is not a horizontal force at a height on the body, or is stamped
before the last applied push, is ignored; one stamped in the past is applied at once ("push late").
A foot leaving the ground is an OK-level /diagnostics episode ('<foot> lifted', from the lift-off
to the touchdown or a reset); the phase (the feet on the ground) is the key-value ``phase`` of the
1 Hz 'simulator/loop' status.  A fall is an ERROR ('fell: …'); the robot stays frozen until
/simulator/reset.  Commands received between a reset and the next published state were computed for
the old state and are discarded (in lockstep the period is held at zero torque, so the next state
is the rest state).

The node itself runs on wall time: ``use_sim_time`` is forced false (it would otherwise wait for
its own /clock), so its timers (the 1 Hz diagnostics) and /diagnostics stamps are wall time.
The loop runs in its own thread; the executor (``common.run``) serves subscriptions, the reset
service and timers, and every /diagnostics report is made from the executor's thread.
"""

from __future__ import annotations

from collections.abc import Callable
import queue
import threading
import time
import traceback

from balance_ros.core.dynamics.profile import load_profile, NOMINAL
from balance_ros.core.dynamics.simulation import (
    LoopStatistics, Sample, Simulation, SimulatorSettings,
)
from balance_ros.core.errors import ConfigError
from balance_ros.core.io import interfaces
from balance_ros.nodes.common import (
    Diagnostics, ERROR, load_model, OK, read_settings, RELIABLE, resolve_path, run, WARN,
)
from balance_ros.nodes.launcher import end_process
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as WallClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

LOOP_STATUS = 'simulator/loop'
"""Name of the 1 Hz /diagnostics status with the loop's latency and real-time factor."""
DISCOVERY_POLL = 0.01
"""Wall seconds between checks for a controller before lockstep starts."""
BEHIND_PERIODS = 5
"""Control periods the physics may lag wall time before it skips ahead ("behind real time")."""
REPORT_PERIOD = 0.02
"""Wall seconds between the executor's runs of the loop thread's /diagnostics reports."""
BEHIND_CLEAR = 1.0
"""Wall seconds on schedule after which a "behind real time" episode ends (realtime mode)."""


def _lifted(foot: str) -> str:
    """Return the /diagnostics episode of a foot off the ground."""
    return f'{foot} lifted'


def stamp(seconds: float) -> Time:
    """Return a sim time (s) as a message stamp."""
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def wrench_message(seconds: float, frame: str, force: np.ndarray,
                   moment: np.ndarray) -> WrenchStamped:
    """Return a stamped wrench."""
    msg = WrenchStamped()
    msg.header.stamp = stamp(seconds)
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in force)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in moment)
    return msg


class SimulatorNode(Node):
    """Steps a :class:`Simulation` in lockstep with the controller or against wall time."""

    def __init__(self) -> None:
        super().__init__(
            'simulator',
            parameter_overrides=[Parameter('use_sim_time', Parameter.Type.BOOL, False)])
        self.add_on_set_parameters_callback(self._keep_wall_time)
        self.settings = read_settings(self, SimulatorSettings, self._reconfigure)
        robot = load_model(self.settings)
        profile = load_profile(resolve_path(
            self.settings.profile)) if self.settings.profile else NOMINAL
        self._engine = Simulation(robot, self.settings, profile)
        self._order = self._engine.order
        self._contacts = robot.contacts
        self._diagnostics = Diagnostics(self)
        self._stats = LoopStatistics(self.settings.latency_window)
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self._awaiting = False
        self._published_at = 0.0
        self._reset_pending = False
        self._status = 'starting'
        self._reports: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        # Drained by a timer: the EventsExecutor serves no guard conditions.
        self.create_timer(REPORT_PERIOD, self._drain_reports,
                          clock=WallClock(clock_type=ClockType.STEADY_TIME))

        self._clock_pub = self.create_publisher(Clock, interfaces.CLOCK, RELIABLE)
        self._wrench_pubs = [
            self.create_publisher(WrenchStamped, topic, RELIABLE)
            for topic in self.settings.foot_topics([c.name for c in robot.contacts])
        ]
        self._push_pub = self.create_publisher(WrenchStamped, interfaces.PUSH_APPLIED, RELIABLE)
        self._joint_pub = self.create_publisher(JointState, interfaces.JOINT_STATES, RELIABLE)
        self._loop_pub = self.create_publisher(DiagnosticArray, interfaces.DIAGNOSTICS, RELIABLE)
        self._command_sub = self.create_subscription(
            Float64MultiArray, interfaces.EFFORT_COMMANDS, self._on_command, RELIABLE)
        self._push_sub = self.create_subscription(WrenchStamped, interfaces.PUSH_REQUEST,
                                                  self._on_push, RELIABLE)
        self.create_service(Trigger, interfaces.RESET_SERVICE, self._on_reset)
        self.create_timer(1.0, self._publish_loop_status,
                          clock=WallClock(clock_type=ClockType.STEADY_TIME))

        st = self.settings
        self.get_logger().info(
            f'{st.mode}: joints {list(self._order.names)}, control period {st.control_period} s, '
            f'physics {st.physics_dt} s, robot profile {profile.name!r}; owns /clock and runs on '
            'wall time (use_sim_time forced false)'
        )
        self._thread = threading.Thread(target=self._run, name='simulator-loop', daemon=True)
        self._thread.start()

    def _reconfigure(self, settings: SimulatorSettings) -> None:
        """
        Apply a run-time parameter change.

        The dynamic fields of SimulatorSettings; the loop thread reads ``settings`` anew each
        period.
        """
        self.settings = settings

    def close(self) -> None:
        """Stop the loop thread (called by ``common.run`` before the node is destroyed)."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        self._thread.join(timeout=5.0)

    # ---- executor thread: parameters, subscriptions, service, timer, reports

    def _keep_wall_time(self, parameters: list[Parameter]) -> SetParametersResult:
        if any(p.name == 'use_sim_time' and p.value for p in parameters):
            return SetParametersResult(successful=False,
                                       reason='the simulator owns /clock and runs on wall time')
        return SetParametersResult(successful=True)

    def _on_command(self, msg: Float64MultiArray) -> None:
        received = time.perf_counter()
        try:
            torque = self._engine.clip_command(self._order.to_model(msg.data))
        except ConfigError as exc:
            self._diagnostics.problem('bad command', WARN, f'{exc}; holding the last good command')
            return
        self._diagnostics.clear('bad command')
        with self._lock:
            if not self._reset_pending:
                self._engine.command(torque)
            if self._awaiting:
                self._awaiting = False
                self._stats.latency(received - self._published_at)
                self._lock.notify_all()

    def _on_push(self, msg: WrenchStamped) -> None:
        seconds = interfaces.stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        w = msg.wrench
        with self._lock:
            outcome = self._engine.request(
                seconds, [w.force.x, w.force.y, w.force.z], [w.torque.x, w.torque.y, w.torque.z])
        if not outcome.accepted:
            self._diagnostics.problem('push rejected', WARN, outcome.problem)
            return
        self._diagnostics.clear('push rejected')
        if outcome.problem:
            self._diagnostics.problem('push late', WARN, outcome.problem)
        else:
            self._diagnostics.clear('push late')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self._engine.reset()
            self._reset_pending = True
            now = self._engine.time
        self._drain_reports()  # contact events of before the reset, then end their episodes
        for contact in self._contacts:
            self._diagnostics.clear(_lifted(contact.name), 'reset to rest', foot=contact.name,
                                    time=now)
        self._sync_fall()
        response.success = True
        response.message = f'reset to rest at t = {now:.3f} s'
        return response

    def _sync_fall(self) -> None:
        """Report the engine's fall state: an ERROR episode while fallen, cleared after a reset."""
        with self._lock:
            reason = self._engine.fall
        if reason is None:
            self._diagnostics.clear('fell', 'reset to rest')
        else:
            self._diagnostics.problem('fell', ERROR, reason)

    def _drain_reports(self) -> None:
        while not self._reports.empty():
            self._reports.get()()

    def _publish_loop_status(self) -> None:
        with self._lock:
            values = self._stats.summary()
            values['sim_time'] = self._engine.time
            phase = self._engine.sample().phase
        status = DiagnosticStatus(level=OK, name=LOOP_STATUS, message=self._status,
                                  hardware_id='balance_ros')
        status.values = [KeyValue(key='event', value='summary')] + [
            KeyValue(key=k, value=f'{v:.6g}') for k, v in values.items()
        ] + [
            KeyValue(key='phase', value=','.join(c.name
                                                 for c in self._contacts if c.name in phase))
        ]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._loop_pub.publish(array)

    # ---- loop thread

    def _report(self, action: Callable[[], None]) -> None:
        """
        Have the executor's thread run a /diagnostics report.

        (Diagnostics is not thread-safe).
        """
        self._reports.put(action)

    def _run(self) -> None:
        try:
            if self.settings.mode == 'lockstep':
                self._lockstep()
            else:
                self._realtime()
        # a dead loop thread must not leave a silent, frozen simulator
        except Exception:  # noqa: BLE001
            if self.context.ok() and not self._stop.is_set():
                self.get_logger().fatal(f'simulation loop failed:\n{traceback.format_exc()}')
                self.context.try_shutdown()

    def _boundary(self) -> Sample:
        """
        At a period boundary (lock held).

        The sample to publish; start waiting for its answer.
        """
        sample = self._engine.sample()
        self._reset_pending = False
        self._awaiting = True
        self._stats.period(sample.time, time.perf_counter())
        return sample

    def _publish(self, sample: Sample) -> None:
        """
        /clock, each foot's wrench, /push/applied, then /joint_states.

        All at the sample's time.
        """
        self._clock_pub.publish(Clock(clock=stamp(sample.time)))
        for contact, publisher in zip(self._contacts, self._wrench_pubs):
            reaction = sample.reactions[contact.name]
            publisher.publish(
                wrench_message(sample.time, contact.spec.frame, reaction.force, reaction.moment))
        self._push_pub.publish(
            wrench_message(sample.time, 'world', sample.push_force, sample.push_moment))
        msg = JointState(name=list(self._order.names),
                         position=self._order.from_model(sample.position).tolist(),
                         velocity=self._order.from_model(sample.velocity).tolist(),
                         effort=self._order.from_model(sample.effort).tolist())
        msg.header.stamp = stamp(sample.time)
        self._published_at = time.perf_counter()
        self._joint_pub.publish(msg)

    def _after_publish(self, sample: Sample, fall_reported: bool) -> bool:
        """
        Report contact events and a new fall; stop at the end of ``duration``.

        Returns whether a fall is reported.
        """
        for when, event in sample.events:
            self._report(self._contact_report(when, event))
        if sample.fall is not None and not fall_reported:
            self._report(self._sync_fall)
        duration = self.settings.duration
        if duration > 0 and sample.time >= duration - self.settings.physics_dt / 2:
            self.get_logger().info(f'duration {duration} s reached; stopping')
            self._stop.set()
            self.context.try_shutdown()
        return sample.fall is not None

    def _wait_for_peers(self, controller: bool) -> None:
        """
        Until /joint_states has min_subscribers matched subscribers.

        And /push/request min_push_publishers matched publishers (with ``controller``, the
        commands one too), so nobody misses the start.
        """
        self._status = 'waiting for peers'
        wanted = self.settings.min_subscribers
        pushers = self.settings.min_push_publishers
        self.get_logger().info(
            f'waiting for {wanted} subscriber(s) of {interfaces.JOINT_STATES}' +
            (f', {pushers} publisher(s) of {interfaces.PUSH_REQUEST}' if pushers else '') +
            (f' and a publisher of {interfaces.EFFORT_COMMANDS}' if controller else ''))
        while not self._stop.wait(DISCOVERY_POLL):
            if (self._joint_pub.get_subscription_count() >= wanted
                    and self._push_sub.get_publisher_count() >= pushers
                    and (not controller or self._command_sub.get_publisher_count())):
                return

    def _lockstep(self) -> None:
        self._wait_for_peers(controller=True)
        self._status = 'lockstep'
        timeout = self.settings.lockstep_timeout
        with self._lock:
            sample = self._boundary()
        late = fallen = False
        while not self._stop.is_set():
            self._publish(sample)
            fallen = self._after_publish(sample, fallen)
            with self._lock:
                answered = self._lock.wait_for(lambda: not self._awaiting or self._stop.is_set(),
                                               timeout)
                if self._stop.is_set():
                    return
                if not answered:
                    self._stats.missed()
                self._awaiting = False
                self._engine.step_period()
                sample = self._boundary()
            if late == answered:
                late = not answered
                self._report(self._late_report(late))

    def _contact_report(self, when: float, event: str) -> Callable[[], None]:
        """Return a foot's lift-off starts its 'lifted' episode, its touchdown ends it."""
        kind, _, foot = event.partition(':')
        key = _lifted(foot)
        if kind == 'lift_off':
            return lambda: self._diagnostics.problem(
                key, OK, f'off the ground from t = {when:.3f} s', foot=foot, time=when)
        return lambda: self._diagnostics.clear(key, f'touched down at t = {when:.3f} s', foot=foot,
                                               time=when)

    def _late_report(self, late: bool) -> Callable[[], None]:
        if late:
            message = (f'no command within lockstep_timeout = {self.settings.lockstep_timeout} s; '
                       f'holding the last command')
            return lambda: self._diagnostics.problem('controller late', WARN, message)
        return lambda: self._diagnostics.clear('controller late')

    def _realtime(self) -> None:
        self._wait_for_peers(controller=False)
        self._status = 'realtime'
        pace = 1.0 / self.settings.real_time_factor  # wall seconds per sim second
        dt = pace * self.settings.physics_dt
        limit = pace * BEHIND_PERIODS * self.settings.control_period
        with self._lock:
            sample = self._boundary()
        self._publish(sample)
        fallen = self._after_publish(sample, False)
        deadline = last_behind = time.perf_counter()
        behind = False
        while not self._stop.is_set():
            deadline += dt
            now = time.perf_counter()
            if now - deadline > limit:
                if not behind:
                    self._report(self._behind_report(True, now - deadline))
                behind, last_behind, deadline = True, now, now
            elif behind and now - last_behind > BEHIND_CLEAR:
                behind = False
                self._report(self._behind_report(False, 0.0))
            if deadline > now:
                self._stop.wait(deadline - now)
            with self._lock:
                self._engine.step()
                if self._engine.at_period_boundary and self._awaiting:
                    self._stats.missed()  # the last state's command did not come within its period
                sample = self._boundary() if self._engine.at_period_boundary else None
                sim_time = self._engine.time
            if sample is None:
                self._clock_pub.publish(Clock(clock=stamp(sim_time)))
            else:
                self._publish(sample)
                fallen = self._after_publish(sample, fallen)

    def _behind_report(self, behind: bool, lag: float) -> Callable[[], None]:
        if behind:
            message = f'physics fell {lag:.4f} s behind wall time; skipping ahead'
            return lambda: self._diagnostics.problem('behind real time', WARN, message)
        return lambda: self._diagnostics.clear('behind real time')


def main(argv: list[str] | None = None) -> int:
    """Run the simulator node."""
    return run(SimulatorNode, argv)


if __name__ == '__main__':
    end_process(main())
