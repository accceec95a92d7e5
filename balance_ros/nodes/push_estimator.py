"""
push_estimator: estimates the push.

From /joint_states and every foot's wrench (never the ground truth).

Each joint state is matched with the wrench of every foot (``foot_wrench_topics``) of the same
stamp; every complete set gives one /push/estimate (stamp field = the joint state's stamp) and one
/push/estimate/wrench.  Input that cannot be used is dropped and reported on /diagnostics once per
episode: non-finite values or values beyond ±``observer.MAX_MAGNITUDE``, wrong sizes, missing,
unknown or repeated joint names, a stamp that is no time (``interfaces.check_time``) or not after
the previous set's (at most ``max_gap`` before it), a joint state whose wrenches never all came or
a wrench whose joint state never came.  A jump of more than ``max_gap`` (a silent
publisher, a clock reset) restarts the observers (reported too).  The math is in core.estimation.
"""

from __future__ import annotations

import functools

from balance_ros.core.errors import BalanceError
from balance_ros.core.estimation.observer import (
    EstimatorSettings, joint_state_arrays, PushEstimator, StampPairer,
)
from balance_ros.core.io import interfaces
from balance_ros.nodes.common import Diagnostics, load_model, read_settings, RELIABLE, run, WARN
from balance_ros.nodes.launcher import end_process
from geometry_msgs.msg import Vector3, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

STATE = 0
"""Stream of the joint states in the stamp pairer; foot i's wrenches are stream i + 1."""


def _vector(msg: Vector3) -> list[float]:
    return [msg.x, msg.y, msg.z]


def _seconds(msg: JointState | WrenchStamped) -> float:
    return interfaces.stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)


class PushEstimatorNode(Node):
    """Matches joint states with the feet's wrenches and publishes the push estimate."""

    def __init__(self) -> None:
        super().__init__('push_estimator')
        self.settings = read_settings(self, EstimatorSettings, self._reconfigure)
        model = load_model(self.settings)
        self._joints = model.joint_names
        self._feet = tuple(c.name for c in model.contacts)
        self._estimator = PushEstimator(model, self.settings)
        self._pairer = StampPairer(1 + len(self._feet))
        self._diagnostics = Diagnostics(self)
        self._estimate = self.create_publisher(Float64MultiArray, interfaces.PUSH_ESTIMATE,
                                               RELIABLE)
        self._wrench = self.create_publisher(WrenchStamped, interfaces.PUSH_ESTIMATE_WRENCH,
                                             RELIABLE)
        self.create_subscription(JointState, interfaces.JOINT_STATES,
                                 functools.partial(self._add, STATE), RELIABLE)
        for side, topic in enumerate(self.settings.foot_topics(self._feet), start=1):
            self.create_subscription(WrenchStamped, topic, functools.partial(self._add, side),
                                     RELIABLE)

    def _reconfigure(self, settings: EstimatorSettings) -> None:
        """
        Apply a run-time parameter change.

        The dynamic fields of EstimatorSettings: thresholds, max_gap.
        """
        self.settings = self._estimator.settings = settings

    def _add(self, side: int, msg: JointState | WrenchStamped) -> None:
        matched, dropped = self._pairer.add(side, _seconds(msg), msg)
        for lost, stamp in dropped:
            what = ('joint state without foot wrench' if lost == STATE
                    else f'{self._feet[lost - 1]} wrench without joint state')
            self._diagnostics.problem('unpaired input', WARN, f'dropped a {what}', stamp=stamp)
        if matched is not None:
            if not dropped:
                self._diagnostics.clear('unpaired input')
            self._process(matched[STATE], matched[STATE + 1:])

    def _process(self, state: JointState, wrenches: tuple[WrenchStamped, ...]) -> None:
        diagnostics = self._diagnostics
        stamp = _seconds(state)
        try:
            q, v, effort = joint_state_arrays(state.name, state.position, state.velocity,
                                              state.effort, self._joints)
            feet = [_vector(w.wrench.force) + _vector(w.wrench.torque) for w in wrenches]
            estimate = self._estimator.update(stamp, q, v, effort, feet)
        except BalanceError as exc:
            diagnostics.problem('rejected input', WARN, f'sample dropped: {exc}', stamp=stamp)
            return
        diagnostics.clear('rejected input')
        if self._estimator.restarted:
            diagnostics.problem(
                'input gap', WARN, f'stamps jumped by more than {self.settings.max_gap} s '
                '(silent input or clock reset): observers restarted', stamp=stamp)
        else:
            diagnostics.clear('input gap')
        message = Float64MultiArray()
        size = len(interfaces.ESTIMATE_FIELDS)
        message.layout.dim = [
            MultiArrayDimension(label=interfaces.ESTIMATE_LABEL, size=size, stride=size)
        ]
        message.data = [float(x) for x in estimate.to_array()]
        self._estimate.publish(message)
        force, moment = interfaces.PushWrench(estimate.force, estimate.height,
                                              estimate.direction).to_wrench()
        out = WrenchStamped()
        out.header.stamp = state.header.stamp
        out.header.frame_id = 'world'
        out.wrench.force = Vector3(x=force[0], y=force[1], z=force[2])
        out.wrench.torque = Vector3(x=moment[0], y=moment[1], z=moment[2])
        self._wrench.publish(out)


def main(argv: list[str] | None = None) -> int:
    """Run the push estimator node."""
    return run(PushEstimatorNode, argv)


if __name__ == '__main__':
    end_process(main())
