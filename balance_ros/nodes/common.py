"""
Plumbing shared by the balance_ros nodes.

Parameters into settings, data paths, QoS, diagnostics reported once per episode, and the standard
``main``.

Every node's settings are a frozen dataclass from :mod:`balance_ros.core.settings`; each
field becomes a declared ROS parameter with its default, type, range and documentation (read-only
unless the field is dynamic), and the dataclass validates the values (a bad value stops the node
with a message naming it; a bad run-time change is refused with it).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
import dataclasses
import math
import os
from pathlib import Path
import sys
from typing import Any, Generic, TYPE_CHECKING, TypeVar

from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.io import interfaces
from balance_ros.core.io.recording import LATCHED_QOS, SUITE_QOS
from balance_ros.core.settings import coerce, element_type, field_types, Range, RobotSettings
from balance_ros.nodes.signals import ShutdownOnSignal
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult,
)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

if TYPE_CHECKING:
    from balance_ros.core.model.contact_robot import ContactRobot

T = TypeVar('T')

RELIABLE = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST, depth=SUITE_QOS.depth,
)
"""QoS of every balance_ros topic (``core.io.recording.SUITE_QOS``): reliable, so lockstep runs
lose nothing."""
LATCHED = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST, depth=LATCHED_QOS.depth,
)
"""QoS for values a late subscriber still needs (the current gains and desired state)."""

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


PARAMETER_TYPES = {
    bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER, float: Parameter.Type.DOUBLE, str:
    Parameter.Type.STRING
}
"""The ROS parameter type of each settings field type (a tuple of them: ``ARRAY_TYPES``)."""
ARRAY_TYPES = {bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
               float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY}
INT64_MAX = 2**63 - 1
"""The upper end of an integer parameter's range when its settings range has none."""


def _parameter_type(hint: Any) -> Parameter.Type:
    scalar, array = element_type(hint)
    return (ARRAY_TYPES if array else PARAMETER_TYPES)[scalar]


def _descriptor(field: dataclasses.Field, hint: Any) -> ParameterDescriptor:
    """
    Return a settings field's parameter descriptor.

    type, description, range, read-only unless dynamic.
    """
    descriptor = ParameterDescriptor(type=_parameter_type(hint).value,
                                     description=field.metadata['doc'],
                                     read_only=not field.metadata['dynamic'])
    within: Range | None = field.metadata['range']
    if within is not None:
        descriptor.additional_constraints = str(within)
        if element_type(hint)[0] is int:
            high = INT64_MAX if math.isinf(within.high) else int(within.high)
            descriptor.integer_range = [
                IntegerRange(from_value=int(within.low), to_value=high, step=0)
            ]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(within.low), to_value=float(within.high),
                                   step=0.0)
            ]
    return descriptor


def read_settings(node: Node, cls: type[T], apply: Callable[[T], None] | None = None) -> T:
    """
    Declare one parameter per settings field and build the settings.

    Each parameter is first declared dynamically typed, so that any value it is given reaches the
    conversion to the field's type (an int for a float is accepted, as from a YAML ``damping: 5``;
    another type is a ConfigError naming the parameter) and the settings' validation; it then gets
    its descriptor: the field's type, range and documentation, read-only unless the field is
    dynamic.  Dynamic fields need ``apply``: a run-time change of them (``ros2 param set``) is
    validated by rebuilding the settings, refused with the reason if they refuse it, and else
    handed to ``apply`` as the new settings.
    """
    hints = field_types(cls)
    fields = dataclasses.fields(cls)
    values = {}
    for field in fields:
        default = (field.default if field.default is not dataclasses.MISSING
                   else field.default_factory())
        initial = list(default) if isinstance(default, tuple) else default
        value = node.declare_parameter(field.name, initial,
                                       ParameterDescriptor(dynamic_typing=True)).value
        values[field.name] = coerce(field.name, hints[field.name], value)
    settings = cls(**values)
    for field in fields:
        value, hint = values[field.name], hints[field.name]
        typed = Parameter(field.name, _parameter_type(hint),
                          list(value) if isinstance(value, tuple) else value)
        node.set_descriptor(field.name, _descriptor(field, hint), typed.get_parameter_value())
    dynamic = [field.name for field in fields if field.metadata['dynamic']]
    if dynamic:
        if apply is None:
            raise TypeError(
                f"{cls.__name__} has dynamic fields ({', '.join(dynamic)}): read_settings needs "
                'apply'
            )
        _Reconfiguration(node, settings, apply)
    return settings


class _Reconfiguration(Generic[T]):
    """
    Run-time changes of a node's dynamic settings: the settings class validates, ``apply`` applies.

    rclpy itself refuses read-only parameters, wrong types and values out of range; an int for a
    float parameter is set as that float (``ros2 param set /torque_controller damping 5``).
    """

    def __init__(self, node: Node, settings: T, apply: Callable[[T], None]) -> None:
        self._settings, self._apply = settings, apply
        self._hints = field_types(type(settings))
        node.add_pre_set_parameters_callback(self._floats)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._applied)

    def _floats(self, parameters: list[Parameter]) -> list[Parameter]:
        return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if p.type_ is Parameter.Type.INTEGER and p.name in self._hints
                and _parameter_type(self._hints[p.name]) is Parameter.Type.DOUBLE else p
                for p in parameters]

    def _updated(self, parameters: list[Parameter]) -> T:
        """
        Return the settings with the changes.

        Of ``parameters`` (ConfigError if they refuse them).
        """
        changes = {
            p.name: coerce(p.name, self._hints[p.name], p.value)
            for p in parameters if p.name in self._hints
        }
        return dataclasses.replace(self._settings, **changes) if changes else self._settings

    def _check(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self._updated(parameters)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter]) -> None:
        updated = self._updated(parameters)
        if updated != self._settings:
            self._settings = updated
            self._apply(updated)


def package_root() -> Path:
    """Where data files live: the installed share directory, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        return Path(get_package_share_directory('balance_ros'))
    except (ImportError, LookupError, OSError, PackageNotFoundError):
        return Path(__file__).resolve().parents[2]


DDS_PROFILE = 'config/dds/fastdds.xml'
"""The Fast DDS profile every balance_ros process loads (a 50 ms writer heartbeat: the file says
why)."""
DDS_PROFILE_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')
"""Fast DDS reads its XML profile from the first of these that is set."""


def use_dds_profile() -> Path | None:
    """
    Point Fast DDS at the shipped profile (DDS_PROFILE) before rclpy creates a participant.

    Unless the user named a profile of their own in DDS_PROFILE_VARIABLES; returns the file used
    (None: the user's).
    """
    if any(os.environ.get(variable) for variable in DDS_PROFILE_VARIABLES):
        return None
    profile = resolve_path(DDS_PROFILE)
    os.environ[DDS_PROFILE_VARIABLES[0]] = str(profile)
    return profile


def resolve_path(path: str) -> Path:
    """Return an absolute path as is; a relative one against the package's data root."""
    candidate = Path(os.path.expanduser(path))
    return candidate if candidate.is_absolute() else package_root() / candidate


def load_model(settings: RobotSettings) -> ContactRobot:
    """
    Return the robot of the ``model`` parameter.

    With the ``joints`` and ``foot_wrench_topics`` parameters checked against it (ConfigError
    naming the parameter).
    """
    # Imported here: the model needs Pinocchio, which the recorder and the player never load.
    from balance_ros.core.model.contact_robot import load_robot

    robot = load_robot(resolve_path(settings.model))
    settings.joint_order(robot.joint_names)
    settings.foot_topics([c.name for c in robot.contacts])
    return robot


MATCHED_SUBSCRIBERS = 'subscribers '
"""Key prefix of a summary value: the readers matched to this node's writer of the topic."""
MATCHED_PUBLISHERS = 'publishers '
"""Key prefix of a summary value: the writers matched to this node's reader of the topic."""


def matched_endpoints(node: Node) -> dict[str, int]:
    """
    Return, per topic of the node, how many endpoints DDS has matched to it.

    Keys MATCHED_SUBSCRIBERS + topic for each publisher (its writer's matched readers) and
    MATCHED_PUBLISHERS + topic for each subscription (its reader's matched writers): the node's
    own side of each match, which the graph (``ros2 topic info``) does not show.
    """
    counts: dict[str, int] = {}
    for publisher in node.publishers:
        key = MATCHED_SUBSCRIBERS + publisher.topic_name
        counts[key] = counts.get(key, 0) + publisher.get_subscription_count()
    for subscription in node.subscriptions:
        key = MATCHED_PUBLISHERS + subscription.topic_name
        counts[key] = counts.get(key, 0) + subscription.get_publisher_count()
    return counts


class Diagnostics:
    """
    Publishes a node's health on /diagnostics.

    Each problem once when it starts and once when it clears (an episode), plus a 1 Hz (wall-clock)
    summary of what is active, whose values also count the node's matched endpoints
    (:func:`matched_endpoints`).

    Every status carries a KeyValue ``event``: ``start``, ``end`` or ``summary``.
    """

    def __init__(self, node: Node, name: str | None = None) -> None:
        self._node = node
        self._name = name or node.get_name()
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self._active: dict[str, tuple[int, str]] = {}
        self.episodes: dict[str, int] = {}
        node.create_timer(1.0, self._summary, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def problem(self, key: str, level: int, message: str, **values: Any) -> None:
        """
        Report a problem; repeated reports of an active problem are not republished.

        Level OK is a notable state, such as a foot off the ground, logged at info.
        """
        if key in self._active:
            return
        self._active[key] = (level, message)
        self.episodes[key] = self.episodes.get(key, 0) + 1
        # rclpy refuses one call site logging at two severities: keep the calls apart
        if level >= ERROR:
            self._node.get_logger().error(f'{key}: {message}')
        elif level >= WARN:
            self._node.get_logger().warning(f'{key}: {message}')
        else:
            self._node.get_logger().info(f'{key}: {message}')
        self._publish([(level, f'{key}: {message}', {'event': 'start', **values})])

    def clear(self, key: str, message: str = 'recovered', **values: Any) -> None:
        """End a problem's episode (published once)."""
        if self._active.pop(key, None) is not None:
            self._node.get_logger().info(f'{key}: {message}')
            self._publish([(OK, f'{key}: {message}', {'event': 'end', **values})])

    def is_active(self, key: str) -> bool:
        """Whether a problem is in an open episode."""
        return key in self._active

    def _summary(self) -> None:
        values = {'event': 'summary', **matched_endpoints(self._node)}
        if not self._active:
            self._publish([(OK, 'ok', values)])
        else:
            self._publish([(lvl, f'{key}: {msg}', values)
                           for key, (lvl, msg) in self._active.items()])

    def _publish(self, statuses: Iterable[tuple[int, str, dict[str, Any]]]) -> None:
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        for level, message, values in statuses:
            status = DiagnosticStatus(level=level, name=self._name, message=message,
                                      hardware_id='balance_ros')
            status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
            array.status.append(status)
        self._publisher.publish(array)


EXECUTOR_VARIABLE = 'BALANCE_ROS_EXECUTOR'
"""Environment variable choosing the executor of a node process: ``events`` (rclpy's
EventsExecutor, the default: see benchmarks/loop.py) or ``single`` (SingleThreadedExecutor)."""
EXECUTORS = ('events', 'single')


SPIN_TIMEOUT = 0.1
"""Wall seconds the executor waits for work before the process checks for a shutdown signal."""


def make_executor(kind: str | None = None) -> Executor:
    """Return the executor named by ``kind`` (default: the EXECUTOR_VARIABLE, else ``events``)."""
    kind = kind or os.environ.get(EXECUTOR_VARIABLE, EXECUTORS[0])
    if kind == 'events':
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ConfigError(f"{EXECUTOR_VARIABLE}={kind!r}: must be one of {', '.join(EXECUTORS)}")


def run_nodes(make_nodes: Iterable[Callable[[], Node]], argv: list[str] | None = None,
              executor: str | None = None) -> int:
    """
    Host nodes in this process.

    On one executor until SIGINT/SIGTERM (any number of them, at any time:
    :class:`ShutdownOnSignal`) or a node shuts the context down; then close (``node.close()`` if it
    has one) and release the endpoints of every node (:func:`release_endpoints`), in reverse order,
    and return 0.  The nodes themselves, and with them the process's DDS participant, are left
    to the process's end (the executables end with ``os._exit``: ``launcher.run_executable``).

    A BalanceError while building a node (bad parameter, bad file) is printed and returns 2;
    a signal arriving while the nodes are built ends the start quietly.
    """
    signals = ShutdownOnSignal.install()
    use_dds_profile()
    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    try:
        spinner = make_executor(executor)
        for make_node in make_nodes:
            if signals.requested.is_set():
                break  # signalled during the start: build no more
            nodes.append(make_node())
            spinner.add_node(nodes[-1])
        context = rclpy.get_default_context()
        clock = _ClockGuard(nodes[0]) if nodes else None
        while context.ok() and not signals.requested.is_set():
            try:
                spinner.spin_once(timeout_sec=SPIN_TIMEOUT)
            except (ValueError, OverflowError) as exc:
                if clock is None or not _from_time_source(exc):
                    raise
                clock.rejected(exc)
            if clock is not None:
                clock.check()
    except BalanceError as exc:
        print(f'{sys.argv[0]}: {exc}', file=sys.stderr)
        return 2
    except ExternalShutdownException:
        # a node ended the process (rclpy.try_shutdown: a player done, a simulator's duration)
        pass
    except RuntimeError:
        # rclpy fails to create or take from entities of a context a signal is shutting down
        if not signals.received:
            raise
    finally:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            release_endpoints(node)
        rclpy.try_shutdown()
        signals.ignore_further()
    return 0


def release_endpoints(node: Node) -> None:
    """
    Destroy a node's publishers, subscriptions, clients, services, timers and guard conditions.

    Its peers unmatch them at once.  The node itself is not destroyed: destroying a process's last
    node deletes its DDS participant, and Fast DDS 2.14 (the Jazzy wheels') then waits for any
    discovery callback in flight by spinning on a lock that callback needs
    (eProsima/Fast-DDS#6513):
    when every node of a run shut down at once, a simulator spun so for minutes, at 85 % of a core,
    deaf to signals (its main thread inside rcl_node_fini).
    """
    for entities, destroy in ((node.publishers, node.destroy_publisher),
                              (node.subscriptions, node.destroy_subscription),
                              (node.clients, node.destroy_client),
                              (node.services, node.destroy_service),
                              (node.timers, node.destroy_timer),
                              (node.guards, node.destroy_guard_condition)):
        for entity in list(entities):
            destroy(entity)


class _ClockGuard:
    """
    A guard against a /clock that is no time.

    Such a clock (a negative or out-of-range stamp) makes rclpy's own sim-time subscription
    raise before any node sees it; the process goes on, the clock keeps its last time, and the
    episode ("clock rejected", status ``<node>/clock``) lasts until sim time moves on.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._diagnostics: Diagnostics | None = None
        self._since: int | None = None

    def rejected(self, exc: BaseException) -> None:
        """Report the refused /clock."""
        if self._diagnostics is None:
            self._diagnostics = Diagnostics(self._node, f'{self._node.get_name()}/clock')
        self._since = self._node.get_clock().now().nanoseconds
        self._diagnostics.problem(
            'clock rejected', WARN, f'a {interfaces.CLOCK} message is no time ({exc}); '
            'the clock stays at its last valid time')

    def check(self) -> None:
        """End the episode once the clock has moved on."""
        if self._since is not None and self._node.get_clock().now().nanoseconds != self._since:
            self._since = None
            self._diagnostics.clear('clock rejected', 'the clock moves on')


def _from_time_source(exc: BaseException) -> bool:
    """
    Whether an exception was raised.

    By rclpy's sim-time subscription (TimeSource.clock_callback).
    """
    trace = exc.__traceback__
    while trace is not None:
        code = trace.tb_frame.f_code
        if code.co_name == 'clock_callback' and code.co_filename.endswith('time_source.py'):
            return True
        trace = trace.tb_next
    return False


def run(make_node: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Return standard node main: :func:`run_nodes` of one node."""
    return run_nodes([make_node], argv)
