"""
launch/balance.launch.py without launch.

Every launch argument takes effect over the parameter file.

launch and launch_ros are not installable here, so the launch file is read with ``ast`` and its
description evaluated by a small interpreter of the few constructs it uses.  Each started Node
becomes the arguments launch_ros (Jazzy) gives its process (launch_ros/actions/node.py):
``--ros-args``, ``-r __node:=NAME`` when a name is given, ``-r __ns:=NS`` when a namespace is, a
``--params-file`` per parameter file, and per parameter dict a temporary file
``yaml.dump({FULL_NAME: {'ros__parameters': dict}})``, whose key is ``/**`` unless both name and
namespace are given (``Node._create_params_file_from_dict``).  rclpy then resolves the parameters
as a real launch would: a node created in a context initialised with those arguments reads its
settings with ``read_settings``.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

from balance_ros.core.parameters import NODE_SETTINGS
from balance_ros.nodes.common import package_root, read_settings
import pytest
import rclpy
from rclpy.context import Context
import yaml

LAUNCH = Path(__file__).resolve().parent.parent / 'launch' / 'balance.launch.py'
ROBOT_NODES = ('simulator', 'push_estimator', 'gain_scheduler', 'torque_controller')
LATERAL_JOINTS = ('left_ankle', 'left_knee', 'left_hip', 'waist', 'right_hip', 'right_knee',
                  'right_ankle')


@dataclass(frozen=True)
class LaunchNode:
    """A launch_ros Node action, evaluated."""

    executable: str
    name: str | None
    namespace: str | None
    parameters: tuple[str | dict[str, Any], ...]
    started: bool


class _Launch:
    """
    Evaluates the launch file's description for given launch arguments (the constructs it uses).

    Substitutions are evaluated late, as in launch: each is a function of the launch arguments,
    which are resolved in the order they are declared once the whole description is built.
    """

    def __init__(self, tree: ast.Module, share: Path) -> None:
        self._functions = {f.name: f for f in tree.body if isinstance(f, ast.FunctionDef)}
        self._share = share
        self._arguments: dict[str, str] = {}
        self._defaults: list[tuple[str, Any]] = []
        self.declared: dict[str, str] = {}
        """Every declared launch argument and its description."""

    def nodes(self, arguments: dict[str, str]) -> list[LaunchNode]:
        """
        Return the Node actions of generate_launch_description().

        Evaluated with ``arguments``.
        """
        self._arguments, self._defaults, self.declared = dict(arguments), [], {}
        entities = self._call(self._functions['generate_launch_description'], [], {})
        for name, default in self._defaults:
            self._arguments.setdefault(name, self._text(default))
        return [self._node(**kwargs) for kwargs in entities if kwargs is not None]

    def _node(self, package: str, executable: str, name: str | None = None,
              namespace: str | None = None, parameters: tuple = (),
              condition: Any = None) -> LaunchNode:
        """
        Return a Node action's arguments evaluated.

        Parameter files as paths, dicts with their values.
        """
        assert package == 'balance_ros'
        evaluated = tuple({k: self._value(v)
                           for k, v in p.items()} if isinstance(p, dict) else self._text(p)
                          for p in parameters)
        return LaunchNode(executable, name, namespace, evaluated, condition is None or condition())

    def _call(self, definition: ast.FunctionDef, args: list[Any], kwargs: dict[str, Any]) -> Any:
        names = [a.arg for a in definition.args.args]
        given = dict(
            zip(names[len(names) - len(definition.args.defaults):], definition.args.defaults))
        scope = {name: self._eval(given[name], {}) for name in names if name in given}
        scope.update(zip(names, args))
        scope.update(kwargs)
        for statement in definition.body:
            if isinstance(statement, ast.Assign):
                scope[statement.targets[0].id] = self._eval(statement.value, scope)
            elif isinstance(statement, ast.Return):
                return self._eval(statement.value, scope)
        raise AssertionError(f'{definition.name} returns nothing')

    def _value(self, value: Any) -> Any:
        """
        Return a late value (a substitution, a condition) evaluated now.

        Anything else as it is.
        """
        return value() if callable(value) else value

    def _text(self, value: Any) -> str:
        """Return a substitution's text: a list of substitutions is their concatenation."""
        return ''.join(self._text(v)
                       for v in value) if isinstance(value, list) else str(self._value(value))

    def _eval(self, node: ast.expr, scope: dict[str, Any]) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            return scope[node.id] if node.id in scope else {'str': str, 'int': int}[node.id]
        if isinstance(node, ast.List):
            return [self._eval(e, scope) for e in node.elts]
        if isinstance(node, ast.Dict):
            result: dict[str, Any] = {}
            for key, value in zip(node.keys, node.values):
                if key is None:  # **mapping
                    result.update(self._eval(value, scope))
                else:
                    result[self._eval(key, scope)] = self._eval(value, scope)
            return result
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name), ast.dump(node)
        args = [self._eval(a, scope) for a in node.args]
        kwargs = {k.arg: self._eval(k.value, scope) for k in node.keywords}
        if node.func.id in self._functions:
            return self._call(self._functions[node.func.id], args, kwargs)
        return self._construct(node.func.id, args, kwargs)

    def _construct(self, name: str, args: list[Any], kwargs: dict[str, Any]) -> Any:
        if name == 'LaunchConfiguration':
            return lambda: self._arguments[args[0]]
        if name == 'FindPackageShare':
            return str(self._share)
        if name == 'PythonExpression':
            return lambda: str(eval(self._text(args[0])))
        if name == 'ParameterValue':
            value_type = kwargs.pop('value_type')
            assert not kwargs and value_type in (str, int), (value_type, kwargs)
            return lambda: value_type(self._text(args[0]))
        if name == 'IfCondition':
            return lambda: self._text(args[0]).lower() in ('true', '1')
        if name == 'DeclareLaunchArgument':
            self.declared[args[0]] = kwargs['description']
            self._defaults.append((args[0], kwargs['default_value']))
            return None
        if name == 'Node':
            return kwargs
        if name == 'LaunchDescription':
            return args[0]
        raise AssertionError(f'the test does not know {name}()')


def launch_file() -> ast.Module:
    """Return the launch file's syntax tree."""
    return ast.parse(LAUNCH.read_text())


def launch(arguments: dict[str, str]) -> dict[str, LaunchNode]:
    """
    Return the nodes ``ros2 launch balance_ros balance.launch.py`` starts with ``arguments``.

    By executable.
    """
    return {
        n.executable: n
        for n in _Launch(launch_file(), package_root()).nodes(arguments) if n.started
    }


def ros_arguments(node: LaunchNode, directory: Path) -> list[str]:
    """
    Return what launch_ros passes the node's process after its executable.

    (parameter dicts as files).
    """
    args = ['--ros-args']
    if node.name is not None:
        args += ['-r', f'__node:={node.name}']
    full_name = '/**'
    if node.namespace is not None:
        namespace = '/' + node.namespace.strip('/')
        args += ['-r', f'__ns:={namespace}']
        if node.name is not None:
            full_name = f"{namespace.rstrip('/')}/{node.name}"
    for index, parameters in enumerate(node.parameters):
        if isinstance(parameters, dict):
            path = directory / f'launch_params_{node.executable}_{index}'
            path.write_text(
                yaml.dump({full_name: {'ros__parameters': parameters}}, default_flow_style=False))
            parameters = str(path)
        args += ['--params-file', parameters]
    return args


def effective(node: LaunchNode, directory: Path) -> tuple[str, bool, Any]:
    """
    Return the node's full name.

    use_sim_time and settings when started with launch_ros's arguments (each balance_ros node is
    named after its executable).
    """
    context = Context()
    rclpy.init(args=[node.executable, *ros_arguments(node, directory)], context=context)
    try:
        ros_node = rclpy.create_node(node.executable, context=context)
        try:
            settings = read_settings(ros_node, NODE_SETTINGS[node.executable], lambda _: None)
            return ros_node.get_fully_qualified_name(), ros_node.get_parameter(
                'use_sim_time').value, settings
        finally:
            ros_node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.fixture
def custom_file(tmp_path: Path) -> Path:
    """
    Return a user's parameter file.

    The sagittal one with the controller's damping as the int 5 and its own recorder output and
    player bag (which the launch arguments must beat).
    """
    doc = yaml.safe_load((package_root() / 'config' / 'sagittal.yaml').read_text())
    doc['torque_controller']['ros__parameters']['damping'] = 5
    doc['recorder']['ros__parameters']['output'] = 'from/the/file'
    doc['push_player']['ros__parameters']['bag'] = 'bags/constant_series'
    path = tmp_path / 'custom.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


EXERCISED = ('model', 'params_file', 'simulator', 'bag', 'record')
"""The launch arguments the tests below give."""


def test_the_tests_exercise_every_launch_argument() -> None:
    """The launch file declares exactly the arguments these tests give, each with a description."""
    evaluator = _Launch(launch_file(), package_root())
    evaluator.nodes({})
    assert sorted(evaluator.declared) == sorted(EXERCISED)
    assert all(evaluator.declared.values())


def test_defaults_run_the_sagittal_suite_without_a_player(tmp_path: Path) -> None:
    """
    No arguments: the five nodes (no bag: no player) named after their executables, on sim time.

    With the sagittal model and parameter file, recording to out/run_bag.
    """
    nodes = launch({})
    assert sorted(nodes) == sorted((*ROBOT_NODES, 'recorder'))
    for executable, node in nodes.items():
        name, sim_time, settings = effective(node, tmp_path)
        assert name == f'/{executable}' and sim_time is True
        if executable in ROBOT_NODES:
            assert settings.model == 'config/models/sagittal.yaml' and settings.joints == ('ankle',
                                                                                           'hip')
    assert effective(nodes['recorder'], tmp_path)[2].output == 'out/run_bag'
    assert effective(nodes['simulator'], tmp_path)[2].min_push_publishers == 0


def test_record_and_bag_beat_the_parameter_file(tmp_path: Path) -> None:
    """
    record:= and bag:= reach the recorder and the player.

    Whose sections in the parameter file name other values (the bug: launch_ros wrote the dicts
    under /**, which node sections beat).  With a bag the simulator waits for the player.
    """
    nodes = launch({'record': str(tmp_path / 'my_run'), 'bag': '123'})
    assert effective(nodes['recorder'], tmp_path)[2].output == str(tmp_path / 'my_run')
    assert effective(nodes['push_player'],
                     tmp_path)[2].bag == '123'  # a string, though YAML would read a number
    assert effective(nodes['simulator'], tmp_path)[2].min_push_publishers == 1


def test_model_selects_the_model_and_its_parameter_file(tmp_path: Path) -> None:
    """model:=lateral: the lateral model file and the lateral parameter file (7 joints, 1 ms)."""
    nodes = launch({'model': 'lateral'})
    for executable in ROBOT_NODES:
        settings = effective(nodes[executable], tmp_path)[2]
        assert settings.model == 'config/models/lateral.yaml', executable
        assert settings.joints == LATERAL_JOINTS and settings.control_period == 0.001, executable


def test_params_file_takes_effect_below_the_arguments(tmp_path: Path, custom_file: Path) -> None:
    """
    params_file:= a user's file.

    Its values take effect (damping 5, an int for a float), except where a launch argument says
    otherwise (record, bag).
    """
    nodes = launch({'params_file': str(custom_file), 'bag': 'bags/mixed_sequence'})
    assert effective(nodes['torque_controller'], tmp_path)[2].damping == 5.0
    assert effective(nodes['recorder'], tmp_path)[2].output == 'out/run_bag'
    assert effective(nodes['push_player'], tmp_path)[2].bag == 'bags/mixed_sequence'


def test_simulator_false_leaves_the_simulator_out() -> None:
    """simulator:=false: everything but the simulator (and the player without a bag)."""
    assert sorted(launch({'simulator': 'false'})) == sorted(('push_estimator', 'gain_scheduler',
                                                             'torque_controller', 'recorder'))


def test_a_parameter_file_of_another_model_stops_the_node_naming_joints(tmp_path: Path) -> None:
    """
    model:=lateral with the sagittal parameter file.

    The controller stops naming 'joints' (exit 2).
    """
    node = launch(
        {'model': 'lateral', 'params_file': str(package_root() / 'config' / 'sagittal.yaml')})
    result = subprocess.run([sys.executable, '-m', 'balance_ros.nodes.torque_controller',
                             *ros_arguments(node['torque_controller'], tmp_path)],
                            capture_output=True, text=True, timeout=120, env=os.environ)
    assert result.returncode == 2 and "parameter 'joints'" in result.stderr, \
        result.stdout + result.stderr
