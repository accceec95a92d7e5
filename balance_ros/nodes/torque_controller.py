"""
torque_controller node: u = clip(u_d − K(x − x_d)) on every valid joint state, safety first.

Subscribes /joint_states and every foot's wrench (``foot_wrench_topics``; reliable),
/gain_scheduler/gains and /gain_scheduler/desired_state (x_d, and u_d in its efforts; latched by
the scheduler, read volatile);
publishes /effort_controller/commands in the order of the ``joints`` parameter, each foot's joints
clipped by that foot's measured normal force.  Validation, lockstep pairing, fallback and the
torque guard live in :mod:`balance_ros.core.control.safety` (its docstring lists the documented
behaviours); this node converts messages, feeds the core, publishes its commands and reports its
problems on /diagnostics once per episode.  A steady-clock timer at the control period drives the
schedule timeout (wall time) and stale detection (the ROS clock: sim time under use_sim_time, so a
lockstep simulator waiting on a slow loop is not mistaken for a silent one).
"""

from __future__ import annotations

import functools

from balance_ros.core.control.gain_table import load_table
from balance_ros.core.control.safety import (
    ControllerSettings, Output, Problem, SafeController, startup_schedule,
)
from balance_ros.core.io.interfaces import (
    DESIRED_STATE, EFFORT_COMMANDS, GAINS, JOINT_STATES, stamp_seconds,
)
from balance_ros.nodes.common import (
    Diagnostics, ERROR, load_model, read_settings, RELIABLE, resolve_path, run,
    WARN,
)
from balance_ros.nodes.launcher import end_process
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


def _seconds(stamp: Time) -> float:
    return stamp_seconds(stamp.sec, stamp.nanosec)


class TorqueController(Node):
    """The controller node: messages in, core.safety decisions out."""

    def __init__(self) -> None:
        super().__init__('torque_controller')
        settings = read_settings(self, ControllerSettings, self._reconfigure)
        model = load_model(settings)
        table = load_table(resolve_path(settings.startup_table), model)
        self._core = SafeController(settings, model, startup_schedule(table, model))
        self._diagnostics = Diagnostics(self)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._commands = self.create_publisher(Float64MultiArray, EFFORT_COMMANDS, RELIABLE)
        # Messages ready together are taken in subscription creation order: a period's foot
        # wrenches, gains and desired state before its joint state.
        for foot, topic in zip(self._core.feet, settings.foot_topics(self._core.feet)):
            self.create_subscription(WrenchStamped, topic,
                                     functools.partial(self._on_wrench, foot), RELIABLE)
        # volatile: a transient-local reader lost schedules mid-run (Fast DDS), and the controller
        # starts on its own startup schedule anyway
        self.create_subscription(Float64MultiArray, GAINS, self._on_gains, RELIABLE)
        self.create_subscription(JointState, DESIRED_STATE, self._on_desired, RELIABLE)
        self.create_subscription(JointState, JOINT_STATES, self._on_joint_state, RELIABLE)
        self.create_timer(settings.control_period, self._on_tick, clock=self._steady)

    def _reconfigure(self, settings: ControllerSettings) -> None:
        """Apply a run-time parameter change (the dynamic fields of ControllerSettings)."""
        self._core.reconfigure(settings)

    def _now(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _ros_time(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_wrench(self, foot: str, msg: WrenchStamped) -> None:
        force, torque = msg.wrench.force, msg.wrench.torque
        self._apply(
            self._core.on_foot_wrench(foot, _seconds(msg.header.stamp),
                                      (force.x, force.y, force.z, torque.x, torque.y, torque.z)))

    def _on_gains(self, msg: Float64MultiArray) -> None:
        dims = msg.layout.dim
        self._apply(self._core.on_gains([d.label for d in dims], [d.size for d in dims], msg.data,
                                        msg.layout.data_offset))

    def _on_desired(self, msg: JointState) -> None:
        self._apply(
            self._core.on_desired(_seconds(msg.header.stamp), msg.name, msg.position, msg.velocity,
                                  msg.effort))

    def _on_joint_state(self, msg: JointState) -> None:
        self._apply(
            self._core.on_joint_state(_seconds(msg.header.stamp), msg.name, msg.position,
                                      msg.velocity, self._now(), self._ros_time()))

    def _on_tick(self) -> None:
        self._apply(self._core.tick(self._now(), self._ros_time()))

    def _apply(self, output: Output) -> None:
        if output.command is not None:
            self._commands.publish(Float64MultiArray(data=output.command.tolist()))
        for event in output.events:
            if isinstance(event, Problem):
                self._diagnostics.problem(event.key, ERROR if event.error else WARN, event.message,
                                          **event.values)
            else:
                self._diagnostics.clear(event.key)


def main(argv: list[str] | None = None) -> int:
    """Run the torque controller until shutdown."""
    return run(TorqueController, argv)


if __name__ == '__main__':
    end_process(main())
