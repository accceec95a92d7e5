"""
Node parameters that follow from a model file (ROS-free): one source for every model.

The generated parameter files (``balance-params``: ``config/<model>.yaml``) and the offline twin
(:mod:`balance_ros.core.control.closed_loop`) both take a model's values from here, so the DDS
suite and the twin run a model the same way: its joints and control period, one wrench topic per
foot, the simulator's physics step (and the estimator's matching sensor window), the scheduler's
and controller's tables (``gain_tables/<model>_<kind>.json``) and no-push height (the head), and
what the recorder records.
"""

from __future__ import annotations

from typing import Any, TypeVar

from balance_ros.core.control.safety import ControllerSettings
from balance_ros.core.control.scheduling import SchedulerSettings
from balance_ros.core.dynamics.simulation import SimulatorSettings
from balance_ros.core.estimation.observer import EstimatorSettings
from balance_ros.core.io.interfaces import foot_wrench_topic, SUITE_TOPICS, WRENCH_STAMPED
from balance_ros.core.io.recording import PlayerSettings, RecorderSettings
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind

T = TypeVar('T')

COMMON = '/**'
"""The parameter-file section every node reads (the RobotSettings fields)."""
NODE_SETTINGS: dict[str, type] = {
    'simulator': SimulatorSettings,
    'push_estimator': EstimatorSettings,
    'gain_scheduler': SchedulerSettings,
    'torque_controller': ControllerSettings,
    'recorder': RecorderSettings,
    'push_player': PlayerSettings,
}
"""Each node executable and the settings class its parameters fill."""
HEIGHT_DECIMALS = 6
"""Heights written to parameter files are rounded to the micrometre."""


def table_path(model: str, kind: PushKind) -> str:
    """Return the gain table of a model and push kind, relative to the package share directory."""
    return f'gain_tables/{model}_{kind.value}.json'


def foot_topics(robot: ContactRobot) -> tuple[str, ...]:
    """Return the default wrench topic of each foot, in contact order."""
    return tuple(foot_wrench_topic(c.name) for c in robot.contacts)


def model_values(robot: ContactRobot, model_file: str) -> dict[str, dict[str, Any]]:
    """
    Return the parameter values a model file gives.

    By node (``COMMON`` for every node's robot fields).

    ``model_file`` is how the ``model`` parameter names the file (relative to the share directory
    in parameter files).
    """
    spec = robot.spec
    feet = foot_topics(robot)
    return {
        COMMON: {'model': model_file, 'joints': robot.joint_names, 'foot_wrench_topics': feet,
                 'control_period': spec.control_period},
        'simulator': {'physics_dt': spec.physics_dt},
        'push_estimator': {'wrench_window': spec.physics_dt},
        'gain_scheduler': {'impulse_table': table_path(robot.name, PushKind.IMPULSE),
                           'constant_table': table_path(robot.name, PushKind.CONSTANT),
                           'rest_height': round(robot.head_height(), HEIGHT_DECIMALS)},
        'torque_controller': {'startup_table': table_path(robot.name, PushKind.IMPULSE)},
        'recorder': {'topics': (*SUITE_TOPICS, *(f'{topic}:{WRENCH_STAMPED}' for topic in feet))},
        'push_player': {},
    }


def node_settings(cls: type[T], node: str, robot: ContactRobot, model_file: str,
                  **overrides: Any) -> T:
    """
    Return a node's settings for a model.

    The defaults, the model's values, then ``overrides``.
    """
    values = model_values(robot, model_file)
    fields = set(cls.__dataclass_fields__)
    merged = {**values[COMMON], **values[node], **overrides}
    return cls(**{name: value for name, value in merged.items() if name in fields})
