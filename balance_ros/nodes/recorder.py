"""
recorder: write the suite's topics to a rosbag2 (MCAP) bag, losing no message.

Each topic is subscribed raw (CDR bytes, never deserialized) and written as it arrives. Log and
publish time are both the node's clock when the message is taken: sim time with
``use_sim_time`` (so a message may carry the time of the /clock tick before its own stamp).
A message taken before sim time has begun (no /clock taken yet and the clock still at 0: DDS
delivers topics in no common order) is held and logged at the first /clock tick's time, not 0.
The bag metadata records the QoS the suite's publishers offer (``core.recording.offered_qos``).
On SIGINT/SIGTERM the node takes what is still queued, then finalizes the bag (metadata.yaml).

Crash safety: the bag is flushed every FLUSH_INTERVAL wall seconds (a steady-clock timer, and on
any write once that long has passed since the last flush), closing the open MCAP chunk, so a
SIGKILL or crash loses at most the messages of the last FLUSH_INTERVAL plus what DDS had not yet
delivered. Such a bag lacks metadata.yaml; ``balance-bag reindex DIR`` rebuilds it.
"""

from __future__ import annotations

from collections.abc import Callable
import functools

from balance_ros.core.errors import BagError
from balance_ros.core.io import interfaces
from balance_ros.core.io.bag_io import BagWriter, QosProfile
from balance_ros.core.io.recording import (
    message_class, offered_qos, RecorderSettings, stamp_to_ns, SUITE_QOS,
)
from balance_ros.nodes.common import Diagnostics, ERROR, read_settings, run
from balance_ros.nodes.launcher import end_process
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMessage

RECORD_DEPTH = 10 * SUITE_QOS.depth
"""Messages a topic may queue while the recorder is busy (ten times a publisher's history)."""
FLUSH_INTERVAL = 0.5
"""Wall seconds between flushes of the bag: the most a SIGKILL loses of what was written."""


def subscription_qos(offered: QosProfile) -> QoSProfile:
    """
    Return a subscription compatible with the offered QoS: reliable if it is, volatile.

    With room for RECORD_DEPTH messages.  Volatile even for a latched (transient-local) topic:
    over Fast DDS, the recorder's transient-local readers lost 1 to 20 of the scheduler's desired
    states in 3 of 24 suite runs, never repaired, while its volatile readers lost none in 12 (nor
    of any other topic); the price is that a value published before the recorder matched its
    writer is not in the bag.
    """
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE
        if offered.reliability == 'reliable' else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
    )


class Recorder(Node):
    """Subscribes the configured topics raw and writes every message to the bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.settings = read_settings(self, RecorderSettings)
        topics = self.settings.topic_types()
        classes = {topic: message_class(type_name) for topic, type_name in topics.items()}
        sim_time = bool(self.get_parameter('use_sim_time').value)
        clock = 'sim time (/clock)' if sim_time else 'system time'
        self._before_clock: list[tuple[str, bytes]] | None = [] if sim_time else None
        """Messages taken before sim time began (None once it has, or without sim time)."""
        self._sim_time = sim_time
        self._tick = 0
        """The newest /clock recorded (ns; sim time only)."""
        self._writer = BagWriter(
            self.settings.output_path(), overwrite=self.settings.overwrite,
            custom_data={'recorder': 'balance_ros recorder', 'log_time':
                         clock}, flush_interval=FLUSH_INTERVAL)
        try:
            for topic, type_name in topics.items():
                self._writer.add_topic(topic, type_name, offered_qos(topic))
        except BagError:
            self._writer.close()
            raise
        self._diagnostics = Diagnostics(self)
        # Steady time: the flushes go on while sim time stands still.
        self.create_timer(FLUSH_INTERVAL, self._flush,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._subscriptions_by_topic: dict[str, Subscription] = {
            topic:
            self.create_subscription(classes[topic], topic, functools.partial(self._write, topic),
                                     subscription_qos(offered_qos(topic)), raw=True)
            for topic in topics
        }
        self.get_logger().info(
            f'recording {len(topics)} topics to {self._writer.directory} (log time: {clock})')

    def _append(self, topic: str, data: bytes) -> None:
        if topic == interfaces.CLOCK and self._sim_time:
            # rclpy's time source takes /clock on a subscription of its own, which may not have
            # taken this tick yet (a joint state logged at 0 after the first tick, in a CI run):
            # no log time falls behind the newest tick recorded
            tick = deserialize_message(data, ClockMessage).clock
            self._tick = max(self._tick, stamp_to_ns(tick.sec, tick.nanosec))
        now = max(self.get_clock().now().nanoseconds, self._tick)
        if self._before_clock is not None:
            if topic != interfaces.CLOCK and now == 0:
                self._before_clock.append((topic, data))
                return
            for held_topic, held_data in self._before_clock:  # in the order they came
                self._writer.write(held_topic, held_data, now)
            self._before_clock = None
        self._writer.write(topic, data, now)

    def _write(self, topic: str, data: bytes) -> None:
        self._reporting('write failed', functools.partial(self._append, topic, data), topic=topic)

    def _flush(self) -> None:
        self._reporting('flush failed', self._writer.flush)

    def _reporting(self, problem: str, action: Callable[[], None], **values: str) -> None:
        """Run a bag operation; a BagError opens the problem's episode on /diagnostics."""
        try:
            action()
        except BagError as exc:
            self._diagnostics.problem(problem, ERROR, str(exc), **values)
            return
        self._diagnostics.clear(problem)

    def close(self) -> None:
        """Write what the subscriptions still hold, then finalize the bag."""
        if self._writer.closed:
            return
        queued = 0
        try:
            for topic, subscription in self._subscriptions_by_topic.items():
                # The executor has stopped: take the queued messages the way it would have.
                with subscription.handle:
                    while (taken := subscription.handle.take_message(subscription.msg_type,
                                                                     True)) is not None:
                        self._append(topic, taken[0])
                        queued += 1
            for topic, data in self._before_clock or ():  # sim time never began: at 0
                self._writer.write(topic, data, 0)
        except BagError as exc:
            self.get_logger().error(f'queued messages not written: {exc}')
        try:
            self._writer.close()
        except BagError as exc:
            self.get_logger().error(str(exc))
            return
        counts = self._writer.message_counts
        self.get_logger().info(
            f'wrote {sum(counts.values())} messages ({queued} still queued at shutdown) '
            f'to {self._writer.directory}: {counts}')


def main(argv: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM."""
    return run(Recorder, argv)


if __name__ == '__main__':
    end_process(main())
