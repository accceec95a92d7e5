"""
Node parameters that follow from a model file (ROS-free): one source for every model.

The generated parameter files (``balance-params``: ``config/<model>.yaml``) and the offline twin
(:mod:`balance_ros.core.control.closed_loop`) both take a model's values from here, so the DDS
suite and the twin run a model the same way: its joints and control period, one wrench topic per
foot, the simulator's physics step (and the estimator's matching sensor window), the scheduler's
and controller's tables (``gain_tables/<model>_<kind>.json``) and no-push height (the head), and
what the recorder records; and the values measured for a model, beyond what its model file
gives, from its tuning file (``config/tuning/<model>.yaml``, optional).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, TypeVar

from balance_ros.core.control.safety import ControllerSettings
from balance_ros.core.control.scheduling import scheduler_sensor_settings, SchedulerSettings
from balance_ros.core.dynamics.profile import RobotProfile
from balance_ros.core.dynamics.simulation import SimulatorSettings
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.observer import EstimatorSettings, sensor_settings
from balance_ros.core.io.interfaces import foot_wrench_topic, SUITE_TOPICS, WRENCH_STAMPED
from balance_ros.core.io.recording import PlayerSettings, RecorderSettings
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.model.spec import checked_mapping, read_yaml
from balance_ros.core.settings import coerce, field_types, RobotSettings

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


TUNING_DIR = 'tuning'
"""The tuning files' directory, a sibling of the model files' (``config/tuning``)."""


def tuning_file(robot: ContactRobot) -> Path:
    """Return where a model's tuning file is: ``<model file's dir>/../tuning/<model>.yaml``."""
    return robot.spec.path.parent.parent / TUNING_DIR / f'{robot.name}.yaml'


NOISY_READINGS = 'noisy_readings'
"""The tuning file's section of the values measured for noisy joint readings, by node."""


def _tuned_nodes(raw: Any, where: str) -> dict[str, dict[str, Any]]:
    """Check a tuning file's parameter values by node (ConfigError naming ``where``)."""
    common = {f.name for f in dataclasses.fields(RobotSettings)}
    tuning = {}
    for node, values in raw.items():
        cls = NODE_SETTINGS[node]
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in common}
        checked_mapping(values, f'{where}: {node}', (), tuple(fields))
        hints = field_types(cls)
        try:
            typed = {name: coerce(name, hints[name], value) for name, value in values.items()}
            cls(**typed)
        except ConfigError as exc:
            raise ConfigError(f'{where}: {node}: {exc}') from exc
        tuning[node] = typed
    return tuning


def model_tuning(robot: ContactRobot, noisy: bool = False) -> dict[str, dict[str, Any]]:
    """
    Return the node parameter values measured for a model, by node: its tuning file's.

    With ``noisy``, those of its NOISY_READINGS section instead: the values measured for noisy
    joint readings, which a robot profile's sensors take after the nodes' own rules for them
    (:func:`sensor_node_settings`).  Empty without a tuning file (or section).  The file names its
    ``model`` and, by node, parameters that are not the model file's (``RobotSettings``);
    ConfigError naming the file for another model, an unknown node or parameter, a value of the
    wrong type or one its settings refuse.
    """
    path = tuning_file(robot)
    if not path.exists():
        return {}
    raw = checked_mapping(read_yaml(path, 'tuning'), str(path), ('model', ),
                          (*NODE_SETTINGS, NOISY_READINGS))
    if raw['model'] != robot.name:
        raise ConfigError(f"{path}: tunes model {raw['model']!r}, not {robot.name!r}")
    noisy_section = _tuned_nodes(
        checked_mapping(raw.get(NOISY_READINGS, {}), f'{path}: {NOISY_READINGS}', (),
                        tuple(NODE_SETTINGS)), f'{path}: {NOISY_READINGS}')
    if noisy:
        return noisy_section
    return _tuned_nodes({node: values for node, values in raw.items()
                         if node in NODE_SETTINGS}, str(path))


def model_values(robot: ContactRobot, model_file: str) -> dict[str, dict[str, Any]]:
    """
    Return the parameter values a model file gives.

    By node (``COMMON`` for every node's robot fields).

    ``model_file`` is how the ``model`` parameter names the file (relative to the share directory
    in parameter files).
    """
    spec = robot.spec
    feet = foot_topics(robot)
    values = {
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
    for node, tuned in model_tuning(robot).items():
        values[node] = {**values[node], **tuned}
    return values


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


SENSOR_RULES: dict[str, Callable[[Any, RobotProfile], Any]] = {
    'push_estimator': sensor_settings,
    'gain_scheduler': scheduler_sensor_settings,
}
"""The nodes whose settings follow a robot profile's joint readings, and each one's rule."""


def sensor_node_settings(cls: type[T], node: str, robot: ContactRobot, model_file: str,
                         profile: RobotProfile) -> T:
    """
    Return a node's settings for the sensors of a robot profile.

    The model's (:func:`node_settings`), set by the node's rule for the profile's readings
    (SENSOR_RULES), then, for noisy readings, the values the model's tuning file measured for them
    (:func:`model_tuning` with ``noisy``).
    """
    settings = SENSOR_RULES[node](node_settings(cls, node, robot, model_file), profile)
    if not profile.noisy_readings:
        return settings
    return dataclasses.replace(settings, **model_tuning(robot, noisy=True).get(node, {}))
