"""push_estimator: estimates the push from /joint_states and /foot/wrench (never the ground truth).

Each joint state is paired with the foot wrench of the same stamp; every pair gives one
/push/estimate (stamp field = the joint state's stamp) and one /push/estimate/wrench.  Input that
cannot be used is dropped and reported on /diagnostics once per episode: non-finite values, wrong
sizes, missing, unknown or repeated joint names, a stamp not after the previous pair's (at most
``max_gap`` before it), a joint state whose wrench never came or the reverse.  A jump of more than
``max_gap`` (a silent publisher, a clock reset) restarts the observers (reported too).  The math
is in core.estimation.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import Vector3, WrenchStamped
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from balance_ros.core.io import interfaces
from balance_ros.core.errors import BalanceError
from balance_ros.core.estimation.observer import EstimatorSettings, PushEstimator, StampPairer, joint_state_arrays
from balance_ros.core.model.robot import load_model as load_fixed_base
from balance_ros.nodes.common import RELIABLE, WARN, Diagnostics, load_model, read_settings, run

STATE, WRENCH = 0, 1
"""Sides of the stamp pairer."""


def _vector(msg: Vector3) -> list[float]:
    return [msg.x, msg.y, msg.z]


class PushEstimatorNode(Node):
    """Pairs joint states with foot wrenches and publishes the push estimate."""

    def __init__(self) -> None:
        super().__init__("push_estimator")
        self.settings = read_settings(self, EstimatorSettings)
        robot = load_model(self.settings)
        model = load_fixed_base(robot.spec.urdf)
        foot_topic = self.settings.foot_topics([c.name for c in robot.contacts])[0]
        self._joints = model.joint_names
        self._estimator = PushEstimator(model, self.settings)
        self._pairer = StampPairer()
        self._diagnostics = Diagnostics(self)
        self._estimate = self.create_publisher(Float64MultiArray, interfaces.PUSH_ESTIMATE, RELIABLE)
        self._wrench = self.create_publisher(WrenchStamped, interfaces.PUSH_ESTIMATE_WRENCH, RELIABLE)
        self.create_subscription(JointState, interfaces.JOINT_STATES, self._on_joint_state, RELIABLE)
        self.create_subscription(WrenchStamped, foot_topic, self._on_wrench, RELIABLE)

    def _on_joint_state(self, msg: JointState) -> None:
        self._add(STATE, msg)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._add(WRENCH, msg)

    def _add(self, side: int, msg: JointState | WrenchStamped) -> None:
        pair, dropped = self._pairer.add(side, Time.from_msg(msg.header.stamp).nanoseconds, msg)
        for lost, stamp in dropped:
            what = "joint state without foot wrench" if lost == STATE else "foot wrench without joint state"
            self._diagnostics.problem("unpaired input", WARN, f"dropped a {what}", stamp_ns=stamp)
        if pair is not None:
            if not dropped:
                self._diagnostics.clear("unpaired input")
            self._process(*pair)

    def _process(self, state: JointState, wrench: WrenchStamped) -> None:
        diagnostics = self._diagnostics
        stamp = Time.from_msg(state.header.stamp).nanoseconds * 1e-9
        try:
            q, v, effort = joint_state_arrays(state.name, state.position, state.velocity, state.effort,
                                              self._joints)
            estimate = self._estimator.update(stamp, q, v, effort, _vector(wrench.wrench.force),
                                              _vector(wrench.wrench.torque))
        except BalanceError as exc:
            diagnostics.problem("rejected input", WARN, f"sample dropped: {exc}", stamp=stamp)
            return
        diagnostics.clear("rejected input")
        if self._estimator.restarted:
            diagnostics.problem("input gap", WARN, f"stamps jumped by more than {self.settings.max_gap} s "
                                "(silent input or clock reset): observers restarted", stamp=stamp)
        else:
            diagnostics.clear("input gap")
        message = Float64MultiArray()
        size = len(interfaces.ESTIMATE_FIELDS)
        message.layout.dim = [MultiArrayDimension(label=interfaces.ESTIMATE_LABEL, size=size, stride=size)]
        message.data = [float(x) for x in estimate.to_array()]
        self._estimate.publish(message)
        force, moment = interfaces.PushWrench(estimate.force, estimate.height, estimate.direction).to_wrench()
        out = WrenchStamped()
        out.header.stamp = state.header.stamp
        out.header.frame_id = "world"
        out.wrench.force = Vector3(x=force[0], y=force[1], z=force[2])
        out.wrench.torque = Vector3(x=moment[0], y=moment[1], z=moment[2])
        self._wrench.publish(out)


def main(argv: list[str] | None = None) -> int:
    """Run the push estimator node."""
    return run(PushEstimatorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
