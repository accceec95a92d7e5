"""
gain_scheduler: gains and desired state for the current or last detected push.

For every /push/estimate it publishes /gain_scheduler/gains (K in the ``joints`` order, layout
labelled with ``interfaces.gain_labels`` and a third dimension of size 1 carrying the stamp,
``interfaces.stamp_label``) and then /gain_scheduler/desired_state (x_d in its
positions and velocities, the desired efforts u_d in its efforts, stamped with the estimate's
stamp), both latched; at startup, before any estimate, the no-push schedule once,
stamped 0.  An estimate that cannot be decoded (wrong layout or label, wrong size, non-finite
values, unknown kind, a stamp that is no time) is ignored and reported on /diagnostics once per
episode.  Reported but still scheduled: estimates older than the previous one, lookups clamped
to a table's edge, and pushes in a region whose table entries do not recover.  The choice of
gains is in core.scheduling.
"""

from __future__ import annotations


from balance_ros.core.control.gain_table import load_table
from balance_ros.core.control.scheduling import GainScheduler, SchedulerSettings, TableSchedule
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.io import interfaces
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.nodes.common import (
    Diagnostics, LATCHED, load_model, read_settings, RELIABLE, resolve_path, run, WARN,
)
from balance_ros.nodes.launcher import end_process
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension


class GainSchedulerNode(Node):
    """Looks up gains for each push estimate and publishes them."""

    def __init__(self) -> None:
        super().__init__('gain_scheduler')
        st = read_settings(self, SchedulerSettings, self._reconfigure)
        model = load_model(st)
        self._scheduler = GainScheduler(model, st, load_table(resolve_path(st.impulse_table),
                                                              model),
                                        load_table(resolve_path(st.constant_table), model))
        self._labels = interfaces.gain_labels(self._scheduler.joints, self._scheduler.state_names)
        self._diagnostics = Diagnostics(self)
        self._gains = self.create_publisher(Float64MultiArray, interfaces.GAINS, LATCHED)
        self._desired = self.create_publisher(JointState, interfaces.DESIRED_STATE, LATCHED)
        self.create_subscription(Float64MultiArray, interfaces.PUSH_ESTIMATE, self._on_estimate,
                                 RELIABLE)
        self._publish(self._scheduler.rest(), 0.0)

    def _reconfigure(self, settings: SchedulerSettings) -> None:
        """Apply a run-time parameter change (the dynamic fields of SchedulerSettings)."""
        self._scheduler.settings = settings

    def _on_estimate(self, msg: Float64MultiArray) -> None:
        diagnostics = self._diagnostics
        try:
            if len(msg.layout.dim) != 1:
                raise ConfigError(
                    f'estimate layout has {len(msg.layout.dim)} dimensions, expected 1')
            estimate = PushEstimate.from_array(msg.layout.dim[0].label, list(msg.data))
            schedule = self._scheduler.schedule(estimate)
        except BalanceError as exc:
            diagnostics.problem('rejected estimate', WARN, f'estimate ignored: {exc}')
            return
        diagnostics.clear('rejected estimate')
        if self._scheduler.out_of_order:
            diagnostics.problem(
                'out of order', WARN, f'estimate stamped {estimate.stamp:.6f} s is older than '
                'the previous one (scheduled anyway)')
        else:
            diagnostics.clear('out of order')
        where = (f'{schedule.kind.value} push of size {schedule.size:.3g} at '
                 f'{schedule.height:.4g} m, direction {schedule.direction:.4g} rad')
        if schedule.clamped:
            diagnostics.problem(
                'clamped', WARN, f'{where} is outside the table in {list(schedule.clamped)}: '
                "gains of the table's edge")
        else:
            diagnostics.clear('clamped')
        if not schedule.recovers:
            diagnostics.problem(
                'not recovering', WARN, f'{where} is in a region whose table entries do not '
                f'recover (paper {schedule.recovered_paper}, physical '
                f'{schedule.recovered_physical})'
            )
        else:
            diagnostics.clear('not recovering')
        self._publish(schedule, estimate.stamp)

    def _publish(self, schedule: TableSchedule, stamp: float) -> None:
        """Gains, then the desired state stamped ``stamp`` (s)."""
        gains, desired, efforts = self._scheduler.in_command_order(schedule)
        message = Float64MultiArray()
        rows, cols = gains.shape
        nanoseconds = round(stamp * 1e9)
        message.layout.dim = [
            MultiArrayDimension(label=self._labels[0], size=rows, stride=rows * cols),
            MultiArrayDimension(label=self._labels[1], size=cols, stride=cols),
            MultiArrayDimension(label=interfaces.stamp_label(nanoseconds), size=1, stride=1),
        ]
        message.data = [float(x) for x in gains.ravel()]
        self._gains.publish(message)
        state = JointState()
        state.header.stamp = Time(nanoseconds=nanoseconds).to_msg()
        state.name = list(self._scheduler.joints)
        state.position = [float(x) for x in desired[:rows]]
        state.velocity = [float(x) for x in desired[rows:]]
        state.effort = [float(x) for x in efforts]
        self._desired.publish(state)


def main(argv: list[str] | None = None) -> int:
    """Run the gain scheduler node."""
    return run(GainSchedulerNode, argv)


if __name__ == '__main__':
    end_process(main())
