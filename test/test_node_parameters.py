"""
Node parameters: declared with their type, range.

Description and read-only flag from the settings fields; the dynamic ones change a running node
(``ros2 param set``), the others are refused with a reason.

The torque controller runs in its own process and this test process calls its parameter services
over DDS, as ``ros2 param set`` / ``describe`` / ``get`` do (rcl_interfaces SetParameters,
DescribeParameters, GetParameters), and watches its damping fallback change with ``damping``.  The
declarations of every node's settings, and the estimator's and scheduler's run-time changes, are
checked in this process.
"""
from __future__ import annotations

from collections.abc import Iterator
import dataclasses
from pathlib import Path
import re
import subprocess
import sys
from typing import Any

from balance_ros.core.control.safety import ControllerSettings
from balance_ros.core.parameters import NODE_SETTINGS
from balance_ros.core.settings import field_types
from balance_ros.nodes.common import read_settings
from factory import robot
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from test_node_torque_controller import Peer as ControllerPeer, WAIT

NODE = 'torque_controller'
VELOCITY = np.array([0.01, -0.02])
"""The last joint state's velocity (ankle, hip): the fallback commands −D v, far inside the
clip."""
TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
         float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
         tuple[str, ...]: ParameterType.PARAMETER_STRING_ARRAY,
         tuple[float, ...]: ParameterType.PARAMETER_DOUBLE_ARRAY,
         tuple[str, ...] | None: ParameterType.PARAMETER_STRING_ARRAY}
"""The parameter type each settings field type must be declared with."""


def _msg(name: str, value: Any) -> ParameterMsg:
    return Parameter(name, value=value).to_parameter_msg()


class Peer(ControllerPeer):
    """
    The controller's DDS peer (test_node_torque_controller's) with clients.

    Of its parameter services.
    """

    def __init__(self) -> None:
        super().__init__(robot('sagittal'))
        self.set = self.node.create_client(SetParameters, f'/{NODE}/set_parameters')
        self.get = self.node.create_client(GetParameters, f'/{NODE}/get_parameters')
        self.describe = self.node.create_client(DescribeParameters, f'/{NODE}/describe_parameters')

    def connect(self, params: dict[str, str], log: Path) -> None:
        """
        Start a controller with ``params``.

        Then wait until its parameter services are there too.
        """
        self.start(params, log)
        self.spin_until(
            lambda: all(c.service_is_ready() for c in (self.set, self.get, self.describe)), WAIT,
            'the parameter services')

    def call(self, client: Any, request: Any) -> Any:
        """Return a service call's response."""
        future = client.call_async(request)
        self.spin_until(future.done, WAIT, f'a reply of {client.srv_name}')
        return future.result()

    def set_parameter(self, name: str, value: Any) -> Any:
        """Return the SetParameters result of one parameter (what ``ros2 param set`` reports)."""
        return self.call(self.set,
                         SetParameters.Request(parameters=[_msg(name, value)])).results[0]

    def value(self, name: str) -> Any:
        """Return a parameter's current value: its type and value."""
        value = self.call(self.get, GetParameters.Request(names=[name])).values[0]
        return Parameter.from_parameter_msg(ParameterMsg(name=name, value=value)).value, value.type

    def fallback(self, damping: float) -> None:
        """
        Wait for the damping fallback τ = −D v of the last joint state (u_d = 0).

        Then check the next three commands are that too.
        """
        expected = -damping * VELOCITY
        self.spin_until(lambda: len(self.commands) > 0
                        and np.allclose(self.commands[-1].values, expected, atol=1e-12), WAIT,
                        f'the fallback with damping {damping}')
        count = len(self.commands)
        self.spin_until(lambda: len(self.commands) >= count + 3, WAIT,
                        'three more fallback commands')
        later = [c.values for c in self.commands[count:]]
        assert all(np.allclose(c, expected, atol=1e-12) for c in later), later


@pytest.fixture(scope='module')
def controller(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Peer]:
    """
    Yield a controller on the wall clock.

    Whose damping fallback keeps the last velocity (damping 5 given as an int, as from a YAML
    ``damping: 5``), with one joint state published, so it is stale.
    """
    peer = Peer()
    try:
        peer.connect({'use_sim_time': 'false', 'damping': '5', 'damping_periods': '100000'},
                     tmp_path_factory.mktemp('parameters') / 'controller.log')
        peer.publish_state(['ankle', 'hip'], [0.0, 0.0], VELOCITY.tolist())
        yield peer
    finally:
        peer.close()


def test_describe_gives_type_range_description_and_read_only(controller: Peer) -> None:
    """
    ``ros2 param describe``: each parameter's type, range and description are its settings field's.

    read-only unless the field is dynamic.
    """
    fields = {f.name: f for f in dataclasses.fields(ControllerSettings)}
    names = ['damping', 'stale_periods', 'cop_margin', 'fallback', 'model', 'joints', 'mode']
    described = {d.name: d for d in controller.call(
        controller.describe, DescribeParameters.Request(names=names)).descriptors}
    damping = described['damping']
    assert damping.type == ParameterType.PARAMETER_DOUBLE and not damping.read_only
    assert damping.description == fields['damping'].metadata['doc']
    assert [(r.from_value, r.to_value)
            for r in damping.floating_point_range] == [(0.0, float('inf'))]
    stale = described['stale_periods']
    assert stale.type == ParameterType.PARAMETER_INTEGER and stale.integer_range[0].from_value == 1
    assert described['cop_margin'].additional_constraints == 'in (0, 1]'
    assert [(r.from_value, r.to_value)
            for r in described['cop_margin'].floating_point_range] == [(0.0, 1.0)]
    assert described[
        'fallback'].type == ParameterType.PARAMETER_STRING and not described['fallback'].read_only
    assert described['joints'].type == ParameterType.PARAMETER_STRING_ARRAY
    assert all(described[n].read_only for n in ('model', 'joints', 'mode'))


def test_set_parameters_changes_the_fallback_or_is_refused_with_the_reason(
        controller: Peer) -> None:
    """
    ``ros2 param set``: a dynamic parameter changes what the controller commands.

    (ints accepted for floats, at start-up and at run time); a read-only one, a wrong type, a value
    out of range or one the settings refuse is refused with the reason and changes nothing.
    """
    assert controller.value('damping') == (5.0, ParameterType.PARAMETER_DOUBLE
                                           )  # `damping:=5` at start-up
    controller.fallback(5.0)
    assert controller.set_parameter('damping', 20.0).successful
    controller.fallback(20.0)
    assert controller.set_parameter('damping',
                                    7).successful  # `ros2 param set ... damping 7`: an integer
    assert controller.value('damping') == (7.0, ParameterType.PARAMETER_DOUBLE)
    controller.fallback(7.0)
    refused = {
        ('model', 'config/models/lateral.yaml'): 'read-only', ('mode', 'realtime'): 'read-only',
        ('damping', -1.0): 'out of range', ('damping', 'strong'): 'Wrong parameter type',
        ('stale_periods', 0): 'out of range', ('cop_margin', 0.0):
        "parameter 'cop_margin' = 0.0: must be a finite number in (0, 1]", ('damping_periods', 2):
        "parameter 'damping_periods' = 2: must be at least stale_periods (5)",
        ('fallback', 'hold'): "parameter 'fallback' = 'hold': must be one of",
    }
    for (name, value), reason in refused.items():
        result = controller.set_parameter(name, value)
        assert not result.successful and reason in result.reason, (name, value, result.reason)
    assert controller.value('damping') == (7.0, ParameterType.PARAMETER_DOUBLE)
    assert controller.value('mode') == ('lockstep', ParameterType.PARAMETER_STRING)
    controller.fallback(7.0)
    assert controller.set_parameter('fallback', 'zero').successful
    controller.fallback(0.0)


def test_a_wrong_type_at_start_up_names_the_parameter(tmp_path: Path) -> None:
    """A float for an integer parameter stops the node with a message naming it (exit code 2)."""
    result = subprocess.run([
        sys.executable, '-m', 'balance_ros.nodes.torque_controller', '--ros-args', '-p',
        'stale_periods:=2.5'
    ], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "parameter 'stale_periods' = 2.5" in result.stderr


def test_a_bad_robot_profile_stops_the_simulator_naming_the_file_and_field(tmp_path: Path) -> None:
    """
    The simulator's profile file is validated at start-up.

    Exit code 2, the file and the field named.
    """
    profile = tmp_path / 'bad_profile.yaml'
    text = (Path(__file__).resolve().parent.parent / 'config' / 'profiles' /
            'realistic.yaml').read_text()
    profile.write_text(
        text.replace('value: 0.1\n    unit: fraction', 'value: 0.3\n    unit: fraction'))
    result = subprocess.run([
        sys.executable, '-m', 'balance_ros.nodes.simulator', '--ros-args', '-p',
        f'profile:={profile}'
    ], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f'{profile}: options.model_error: 0.3 must be' in result.stderr


@pytest.fixture
def context() -> Iterator[Context]:
    """Yield an rclpy context of this process, shut down after the test."""
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize('node_name', list(NODE_SETTINGS))
def test_every_field_is_declared_with_its_descriptor(node_name: str, context: Context) -> None:
    """
    Every node's parameters: the field's type, documentation and range, read-only unless dynamic.

    rclpy refuses setting a read-only one, the settings accept their own defaults for a dynamic
    one.
    """
    cls = NODE_SETTINGS[node_name]
    node = Node(node_name, context=context)
    try:
        applied: list[Any] = []
        read_settings(node, cls, applied.append)
        for field in dataclasses.fields(cls):
            descriptor = node.describe_parameter(field.name)
            assert descriptor.type == TYPES[field_types(cls)[field.name]], field.name
            assert descriptor.description == field.metadata['doc']
            assert not descriptor.dynamic_typing
            assert descriptor.read_only is not field.metadata['dynamic'], field.name
            within = field.metadata['range']
            ranges = [(r.from_value, r.to_value)
                      for r in (*descriptor.floating_point_range, *descriptor.integer_range)]
            integer = field_types(cls)[field.name] is int
            high = None if within is None else 2**63 - 1 if integer and within.high == float(
                'inf') else within.high
            assert ranges == ([] if within is None else [(within.low, high)]), field.name
            result = node.set_parameters([node.get_parameter(field.name)])[0]
            assert result.successful is field.metadata['dynamic'], (field.name, result.reason)
        assert len(applied) == 0  # setting the values a node has changes nothing
    finally:
        node.destroy_node()


def test_settings_with_dynamic_fields_need_apply(context: Context) -> None:
    """A node that would not apply its dynamic parameters cannot declare them."""
    node = Node('controller_without_apply', context=context)
    try:
        with pytest.raises(TypeError, match='damping'):
            read_settings(node, ControllerSettings)
    finally:
        node.destroy_node()


@pytest.fixture
def default_context() -> Iterator[None]:
    """Yield rclpy's default context (the node classes create their nodes in it)."""
    rclpy.init()
    try:
        yield
    finally:
        rclpy.shutdown()


def test_estimator_and_scheduler_apply_their_dynamic_parameters(default_context: None) -> None:
    """
    The estimator's thresholds and the scheduler's table choice reach their core objects.

    Values the settings refuse (a release above the onset) are refused with the reason.
    """
    from balance_ros.nodes.gain_scheduler import GainSchedulerNode
    from balance_ros.nodes.push_estimator import PushEstimatorNode

    estimator = PushEstimatorNode()
    scheduler = GainSchedulerNode()
    try:
        assert estimator.set_parameters([Parameter('onset_threshold', value=8.0)])[0].successful
        assert estimator._estimator.settings.onset_threshold == 8.0
        assert estimator.settings.onset_threshold == 8.0
        result = estimator.set_parameters([Parameter('release_threshold', value=9.0)])[0]
        assert not result.successful and 'must be at most onset_threshold (8.0)' in result.reason
        assert estimator._estimator.settings.release_threshold == 2.5
        assert scheduler.set_parameters([Parameter('running_constant_force',
                                                   value=[25.0, 30.0])])[0].successful
        assert scheduler._scheduler.settings.running_constant_force == (25.0, 30.0)
        result = scheduler.set_parameters([Parameter('running_constant_force',
                                                     value=[25.0, -1.0])])[0]
        assert not result.successful and 'each element a finite number >= 0' in result.reason
        assert scheduler._scheduler.settings.running_constant_force == (25.0, 30.0)
        assert not scheduler.set_parameters([Parameter('impulse_table', value='other.json')
                                             ])[0].successful
    finally:
        estimator.destroy_node()
        scheduler.destroy_node()


def test_the_docs_list_the_dynamic_parameters(repo_root: Path) -> None:
    """docs/nodes.md's table of dynamic parameters is the settings fields marked dynamic."""
    text = (repo_root / 'docs' / 'nodes.md').read_text()
    section = text.split('## Parameters', 1)[1].split('\n## ', 1)[0]
    rows = dict(re.findall(r'^\| `(\w+)` \| (.+) \|$', section, re.MULTILINE))
    assert sorted(rows) == sorted(NODE_SETTINGS)
    for node, cls in NODE_SETTINGS.items():
        dynamic = [f.name for f in dataclasses.fields(cls) if f.metadata['dynamic']]
        assert re.findall(r'`(\w+)`', rows[node]) == dynamic or (rows[node] == 'none'
                                                                 and not dynamic), node
