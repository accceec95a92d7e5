"""Plumbing shared by the balance_ros nodes: parameters into settings, data paths, QoS,
diagnostics reported once per episode, and the standard ``main``.

Every node's settings are a frozen dataclass from :mod:`balance_ros.core.settings`; each
field becomes a declared ROS parameter with its default and its documentation, and the
dataclass validates the values (a bad value stops the node with a message naming it).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import typing
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.settings import RobotSettings

if TYPE_CHECKING:
    from balance_ros.core.model.contact_robot import ContactRobot

T = TypeVar("T")

RELIABLE = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST, depth=100,
)
"""QoS of every balance_ros topic: reliable, so lockstep runs lose nothing."""
LATCHED = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST, depth=1,
)
"""QoS for values a late subscriber still needs (the current gains and desired state)."""
LATCHED_READER = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST, depth=100,
)
"""A subscriber's QoS of latched topics that must not lose one (the controller pairs every
schedule by stamp): it gets the current value when it joins, then every one, as RELIABLE."""

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _coerce(name: str, hint: Any, value: Any) -> Any:
    """A parameter value as the settings field's type (ints accepted for floats, lists as tuples)."""
    args = typing.get_args(hint)
    if type(None) in args:
        if value is None:
            return None
        hint = next(a for a in args if a is not type(None))
    if typing.get_origin(hint) is tuple:
        if value is None:
            return ()
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"parameter '{name}' = {value!r}: must be a list")
        return tuple(_coerce(name, typing.get_args(hint)[0], v) for v in value)
    if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if hint in (int, bool, str) and type(value) is hint:
        return value
    raise ConfigError(f"parameter '{name}' = {value!r}: must be a {getattr(hint, '__name__', hint)}")


def read_settings(node: Node, cls: type[T]) -> T:
    """Declare one parameter per settings field (default, doc) and build the settings.

    Parameters are declared dynamically typed and converted to the field's type here, so a
    wrong type (or an int for a float) gets a ConfigError naming the parameter.
    """
    hints = typing.get_type_hints(cls)
    values = {}
    for field in dataclasses.fields(cls):
        descriptor = ParameterDescriptor(description=field.metadata.get("doc", ""), dynamic_typing=True)
        default = field.default if field.default is not dataclasses.MISSING else field.default_factory()
        initial = list(default) if isinstance(default, tuple) else default
        value = node.declare_parameter(field.name, initial, descriptor).value
        values[field.name] = _coerce(field.name, hints[field.name], value)
    return cls(**values)


def package_root() -> Path:
    """Where data files live: the installed share directory, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        return Path(get_package_share_directory("balance_ros"))
    except (ImportError, LookupError, OSError, PackageNotFoundError):
        return Path(__file__).resolve().parents[2]


def resolve_path(path: str) -> Path:
    """An absolute path as is; a relative one against the package's data root."""
    candidate = Path(os.path.expanduser(path))
    return candidate if candidate.is_absolute() else package_root() / candidate


def load_model(settings: RobotSettings) -> ContactRobot:
    """The robot of the ``model`` parameter, with the ``joints`` and ``foot_wrench_topics``
    parameters checked against it (ConfigError naming the parameter)."""
    # Imported here: the model needs Pinocchio, which the recorder and the player never load.
    from balance_ros.core.model.contact_robot import load_robot
    from balance_ros.core.model.joints import JointOrder

    robot = load_robot(resolve_path(settings.model))
    JointOrder(robot.joint_names, settings.joints, "parameter 'joints'")
    settings.foot_topics([c.name for c in robot.contacts])
    return robot


class Diagnostics:
    """Publishes a node's health on /diagnostics: each problem once when it starts and once
    when it clears (an episode), plus a 1 Hz (wall-clock) summary of what is active.

    Every status carries a KeyValue ``event``: ``start``, ``end`` or ``summary``.
    """

    def __init__(self, node: Node, name: str | None = None) -> None:
        self._node = node
        self._name = name or node.get_name()
        self._publisher = node.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self._active: dict[str, tuple[int, str]] = {}
        self.episodes: dict[str, int] = {}
        node.create_timer(1.0, self._summary, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def problem(self, key: str, level: int, message: str, **values: Any) -> None:
        """Report a problem (level OK: a notable state, such as a foot off the ground, logged at
        info); repeated reports of an active problem are not republished."""
        if key in self._active:
            return
        self._active[key] = (level, message)
        self.episodes[key] = self.episodes.get(key, 0) + 1
        # rclpy refuses one call site logging at two severities: keep the calls apart
        if level >= ERROR:
            self._node.get_logger().error(f"{key}: {message}")
        elif level >= WARN:
            self._node.get_logger().warning(f"{key}: {message}")
        else:
            self._node.get_logger().info(f"{key}: {message}")
        self._publish([(level, f"{key}: {message}", {"event": "start", **values})])

    def clear(self, key: str, message: str = "recovered", **values: Any) -> None:
        """End a problem's episode (published once)."""
        if self._active.pop(key, None) is not None:
            self._node.get_logger().info(f"{key}: {message}")
            self._publish([(OK, f"{key}: {message}", {"event": "end", **values})])

    def is_active(self, key: str) -> bool:
        """Whether a problem is in an open episode."""
        return key in self._active

    def _summary(self) -> None:
        if not self._active:
            self._publish([(OK, "ok", {"event": "summary"})])
        else:
            self._publish([(lvl, f"{key}: {msg}", {"event": "summary"}) for key, (lvl, msg) in self._active.items()])

    def _publish(self, statuses: Iterable[tuple[int, str, dict[str, Any]]]) -> None:
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        for level, message, values in statuses:
            status = DiagnosticStatus(level=level, name=self._name, message=message,
                                      hardware_id="balance_ros")
            status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
            array.status.append(status)
        self._publisher.publish(array)


SHUTDOWN_GRACE = 1.0
"""Wall seconds a failed take waits for a shutdown in progress before it counts as an error."""


def _shuts_down(seconds: float) -> bool:
    """Whether the default context shuts down within ``seconds`` (polled)."""
    deadline = time.monotonic() + seconds
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def run(make_node: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Standard node main: init, build, spin until SIGINT/SIGTERM (rclpy's handlers), clean shutdown.

    A BalanceError while building the node (bad parameter, bad file) is printed and exits 2.
    """
    rclpy.init(args=argv if argv is not None else sys.argv)  # installs SIGINT and SIGTERM handlers
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except BalanceError as exc:
        print(f"{sys.argv[0]}: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy can fail to take a message whose context a SIGINT/SIGTERM is shutting down (the
        # signal's handler may not have finished when the take fails): that is the end of a clean
        # shutdown, anything else is a real error
        if not _shuts_down(SHUTDOWN_GRACE):
            raise
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
