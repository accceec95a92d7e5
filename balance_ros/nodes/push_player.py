"""
push_player: replay a push bag's /push/request messages against sim time.

The bag's stamps are seconds from the scenario start. The player starts at the first /clock it
receives while /push/request has ``min_subscribers`` matched subscribers (the simulator, and a
recorder that must not miss the first request); the scenario's time zero is then that sim time
plus ``start_delay``. Each request, re-stamped in absolute sim time, is published at the first
/clock tick at or after its stamp minus ``lead_time`` (the simulator queues it and applies it
exactly at its stamp). A relative ``bag`` path is looked up in the current directory first,
then in the package share directory.

Bad input (/diagnostics, once per episode): a /clock that is no time (``interfaces.check_time``:
before 0 or from 2³¹ s on) is ignored ("clock rejected"); a request whose shifted stamp is no time
(the scenario started too close to the end of int32 seconds) is dropped ("request dropped").
"""

from __future__ import annotations

from pathlib import Path
import time

from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import check_time, CLOCK, stamp_seconds
from balance_ros.core.io.recording import (
    load_push_schedule, ns_to_stamp, PlayerSettings, PushPlayback, PushRequest, stamp_to_ns,
)
from balance_ros.nodes.common import Diagnostics, read_settings, RELIABLE, resolve_path, run, WARN
from balance_ros.nodes.launcher import end_process
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

WAIT_CHECK_PERIOD = 0.2
"""Wall seconds between checks for a subscriber and /clock before the start."""
ACK_TIMEOUT = Duration(seconds=2.0)
"""How long the player waits, before exiting, for the subscribers to acknowledge the requests."""


def find_bag(path: str) -> Path:
    """
    Return an absolute path as is.

    A relative one in the current directory if it exists there, else in the package share
    directory.
    """
    candidate = Path(path).expanduser()
    return candidate if candidate.is_absolute() or candidate.exists() else resolve_path(path)


def to_message(request: PushRequest) -> WrenchStamped:
    """Return a push request as a WrenchStamped."""
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(request.stamp_ns)
    msg.header.frame_id = request.frame_id
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = request.force
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = request.torque
    return msg


class PushPlayer(Node):
    """Publishes a push bag's requests, shifted to start after the first /clock."""

    def __init__(self) -> None:
        super().__init__('push_player')
        self.settings = read_settings(self, PlayerSettings, self._reconfigure)
        self._bag = find_bag(self.settings.bag)
        self._playback = PushPlayback(load_push_schedule(self._bag, self.settings.topic),
                                      self.settings)
        self._diagnostics = Diagnostics(self)
        self._publisher = self.create_publisher(WrenchStamped, self.settings.topic, RELIABLE)
        self.create_subscription(ClockMsg, CLOCK, self._on_clock, RELIABLE)
        self._clock_seen = False
        self._waiting_since = time.monotonic()
        self._wait_timer = self.create_timer(WAIT_CHECK_PERIOD, self._check_waiting,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'{self._playback.remaining} requests from {self._bag} on {self.settings.topic}; '
            f'waiting for {self.settings.min_subscribers} subscriber(s) and /clock')

    def _reconfigure(self, settings: PlayerSettings) -> None:
        """Apply a run-time parameter change (the dynamic fields of PlayerSettings)."""
        self.settings = settings

    def _check_waiting(self) -> None:
        if time.monotonic() - self._waiting_since < self.settings.wait_timeout:
            return
        count = self._publisher.get_subscription_count()
        if count < self.settings.min_subscribers:
            self._diagnostics.problem(
                'no subscriber', WARN, f'{count} of {self.settings.min_subscribers} subscriber(s) '
                f'of {self.settings.topic} after {self.settings.wait_timeout:g} s; still waiting')
        elif not self._clock_seen:
            self._diagnostics.problem(
                'no clock', WARN, f'no {CLOCK} after {self.settings.wait_timeout:g} s; '
                'still waiting')

    def _start(self, now_ns: int) -> None:
        self.destroy_timer(self._wait_timer)
        self._diagnostics.clear('no subscriber')
        self._diagnostics.clear('no clock')
        schedule = self._playback.start(now_ns)
        self.get_logger().info(
            f'scenario starts at sim time {(now_ns * 1e-9) + self.settings.start_delay:.3f} s; '
            f'last request at {schedule[-1].stamp_ns * 1e-9:.3f} s')

    def _on_clock(self, msg: ClockMsg) -> None:
        try:
            check_time(stamp_seconds(msg.clock.sec, msg.clock.nanosec), CLOCK)
        except ConfigError as exc:
            self._diagnostics.problem('clock rejected', WARN, f'ignored: {exc}')
            return
        self._diagnostics.clear('clock rejected')
        now_ns = stamp_to_ns(msg.clock.sec, msg.clock.nanosec)
        self._clock_seen = True
        if not self._playback.started:
            if self._publisher.get_subscription_count() < self.settings.min_subscribers:
                return
            self._start(now_ns)
        tick = self._playback.tick(now_ns)
        for request in tick.due:
            try:
                check_time(request.stamp_ns * 1e-9, 'request stamp')
            except ConfigError as exc:
                self._diagnostics.problem('request dropped', WARN,
                                          f'{exc} (the scenario started too late)')
                continue
            self._publisher.publish(to_message(request))
            self._diagnostics.clear('request dropped')
            force = ', '.join(f'{f:.1f}' for f in request.force)
            self.get_logger().info(
                f'request for t={request.stamp_ns * 1e-9:.3f} s: force ({force}) N')
        if tick.backwards:
            self._diagnostics.problem('clock jumped back', WARN,
                                      f'{CLOCK} went back to {now_ns * 1e-9:.3f} s')
        else:
            self._diagnostics.clear('clock jumped back')
        if tick.late:
            self._diagnostics.problem(
                'request late', WARN, f'{tick.late} request(s) published at or after '
                'their stamp (start_delay shorter than lead_time, or /clock jumped)')
        elif tick.due:
            self._diagnostics.clear('request late')
        if tick.done and self.settings.exit_when_done:
            self._publisher.wait_for_all_acked(ACK_TIMEOUT)
            self.get_logger().info('all requests played; exiting')
            rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    """Run the player until it is done (exit_when_done) or SIGINT/SIGTERM."""
    return run(PushPlayer, argv)


if __name__ == '__main__':
    end_process(main())
