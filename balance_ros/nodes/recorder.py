"""recorder: write the suite's topics to a rosbag2 (MCAP) bag, losing no message.

Each topic is subscribed raw (CDR bytes, never deserialized) and written as it arrives. Log and
publish time are both the node's clock when the message is taken: sim time with
``use_sim_time`` (so a message may carry the time of the /clock tick before its own stamp).
The bag metadata records the QoS the suite's publishers offer (``core.recording.offered_qos``).
On SIGINT/SIGTERM the node takes what is still queued, then finalizes the bag (metadata.yaml).
"""

from __future__ import annotations

import functools
import sys

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from balance_ros.core.io.bag_io import BagWriter, QosProfile
from balance_ros.core.errors import BagError
from balance_ros.core.io.recording import RecorderSettings, message_class, offered_qos
from balance_ros.nodes.common import ERROR, Diagnostics, read_settings, run

RECORD_DEPTH = 1000
"""Messages a topic may queue while the recorder is busy (ten times a publisher's history)."""


def subscription_qos(offered: QosProfile) -> QoSProfile:
    """A reliable subscription compatible with the offered QoS, with room for RECORD_DEPTH messages."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if offered.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if offered.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE),
        history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
    )


class Recorder(Node):
    """Subscribes the configured topics raw and writes every message to the bag."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.settings = read_settings(self, RecorderSettings)
        topics = self.settings.topic_types()
        classes = {topic: message_class(type_name) for topic, type_name in topics.items()}
        clock = "sim time (/clock)" if self.get_parameter("use_sim_time").value else "system time"
        self._writer = BagWriter(self.settings.output_path(), overwrite=self.settings.overwrite,
                                 custom_data={"recorder": "balance_ros recorder", "log_time": clock})
        try:
            for topic, type_name in topics.items():
                self._writer.add_topic(topic, type_name, offered_qos(topic))
        except BagError:
            self._writer.close()
            raise
        self._diagnostics = Diagnostics(self)
        self._subscriptions_by_topic: dict[str, Subscription] = {
            topic: self.create_subscription(classes[topic], topic, functools.partial(self._write, topic),
                                            subscription_qos(offered_qos(topic)), raw=True)
            for topic in topics
        }
        self.get_logger().info(f"recording {len(topics)} topics to {self._writer.directory} (log time: {clock})")

    def _append(self, topic: str, data: bytes) -> None:
        now = self.get_clock().now().nanoseconds
        self._writer.write(topic, data, now, publish_time_ns=now)

    def _write(self, topic: str, data: bytes) -> None:
        try:
            self._append(topic, data)
        except BagError as exc:
            self._diagnostics.problem("write failed", ERROR, str(exc), topic=topic)
            return
        self._diagnostics.clear("write failed")

    def close(self) -> None:
        """Write what the subscriptions still hold, then finalize the bag."""
        if self._writer.closed:
            return
        queued = 0
        try:
            for topic, subscription in self._subscriptions_by_topic.items():
                # The executor has stopped: take the queued messages the way it would have.
                with subscription.handle:
                    while (taken := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                        self._append(topic, taken[0])
                        queued += 1
        except BagError as exc:
            self.get_logger().error(f"queued messages not written: {exc}")
        try:
            self._writer.close()
        except BagError as exc:
            self.get_logger().error(str(exc))
            return
        counts = self._writer.message_counts
        self.get_logger().info(f"wrote {sum(counts.values())} messages ({queued} still queued at shutdown) "
                               f"to {self._writer.directory}: {counts}")


def main(argv: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM."""
    return run(Recorder, argv)


if __name__ == "__main__":
    sys.exit(main())
