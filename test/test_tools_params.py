"""
The generated parameter files stay in step with the code.

config/<model>.yaml are generated from the node settings classes and the model files and must
stay in step.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from balance_ros.core.parameters import COMMON
from balance_ros.core.settings import RobotSettings
from balance_ros.tools.params import (
    file_values, model_files, NODE_SETTINGS, parameter_file, render,
)
from factory import CASES
import pytest
import yaml

MODEL_FILES = model_files()


def test_every_model_file_has_a_parameter_file(repo_root: Path) -> None:
    """One parameter file per shipped model file, the sagittal and the lateral one at least."""
    assert {p.stem for p in MODEL_FILES} >= {'sagittal', 'lateral'}
    assert {parameter_file(p)
            for p in MODEL_FILES
            } <= {p.relative_to(repo_root)
                  for p in (repo_root / 'config').glob('*.yaml')}


@pytest.mark.parametrize('model_file', MODEL_FILES, ids=[p.stem for p in MODEL_FILES])
def test_parameter_file_is_up_to_date(repo_root: Path, model_file: Path) -> None:
    """Regenerate with `balance-params` after changing a settings class or a model file."""
    assert (repo_root / parameter_file(model_file)).read_text() == render(model_file)


@pytest.mark.parametrize('model_file', MODEL_FILES, ids=[p.stem for p in MODEL_FILES])
def test_every_parameter_is_a_settings_field_with_its_value(repo_root: Path,
                                                            model_file: Path) -> None:
    """
    Each node section lists exactly its settings' fields (common robot fields under /**).

    Each with the model's value, this simulation's value or else the settings' default.
    """
    doc = yaml.safe_load((repo_root / parameter_file(model_file)).read_text())
    values = file_values(model_file)
    common = doc['/**']['ros__parameters']
    robot = {f.name: f.default for f in dataclasses.fields(RobotSettings)}
    assert set(common) == {'use_sim_time', *robot}  # every robot field has a model value
    for name in robot:
        expected = values[COMMON][name]
        assert common[name] == (list(expected) if isinstance(expected, tuple) else expected), name
    for node, cls in NODE_SETTINGS.items():
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in robot}
        written = doc[node]['ros__parameters'] or {}
        empty = {n for n, f in fields.items() if values[node].get(n, f.default) == ()}
        assert set(written) == set(fields) - empty, node
        for name, value in written.items():
            expected = values[node].get(name, fields[name].default)
            assert value == (list(expected) if isinstance(expected, tuple) else expected), (node,
                                                                                            name)


def test_the_lateral_file_names_its_feet_joints_and_rate(repo_root: Path) -> None:
    """
    The lateral file: 7 joints in the paper's order.

    A wrench topic per foot (recorded with its type), 1 ms control, its own tables and head height.
    """
    doc = yaml.safe_load((repo_root / 'config' / 'lateral.yaml').read_text())
    common = doc['/**']['ros__parameters']
    assert common['joints'] == [
        'left_ankle', 'left_knee', 'left_hip', 'waist', 'right_hip', 'right_knee', 'right_ankle'
    ]
    assert common['foot_wrench_topics'] == ['/left_foot/wrench', '/right_foot/wrench']
    assert common['control_period'] == 0.001 and doc['push_estimator']['ros__parameters'][
        'wrench_window'] == 0.001
    assert doc['gain_scheduler']['ros__parameters'][
        'impulse_table'] == 'gain_tables/lateral_impulse.json'
    assert doc['gain_scheduler']['ros__parameters']['rest_height'] == pytest.approx(1.314)
    assert '/right_foot/wrench:geometry_msgs/msg/WrenchStamped' in doc['recorder'][
        'ros__parameters']['topics']


def _typed(value: Any) -> Any:
    """Return a YAML value as its settings field holds it (a list as a tuple)."""
    return tuple(value) if isinstance(value, list) else value


@pytest.mark.parametrize('model', [case.name for case in CASES])
def test_a_tuning_file_sets_its_models_measured_values(repo_root: Path, model: str) -> None:
    """
    Each value of a model's tuning file reaches its parameter file and the offline chain.

    (config/tuning/<model>.yaml: the sagittal scheduler's gate and release blend, the 3-D one's
    gate); the scheduler's gate and blend keep their defaults where no file sets them (the
    lateral model has no tuning file).
    """
    from balance_ros.core.control.scheduling import SchedulerSettings
    from balance_ros.core.parameters import NODE_SETTINGS, node_settings, NOISY_READINGS
    from factory import robot

    path = repo_root / 'config' / 'tuning' / f'{model}.yaml'
    tuned = yaml.safe_load(path.read_text()) if path.exists() else {'model': model}
    assert tuned.pop('model') == model
    tuned.pop(NOISY_READINGS, None)  # not the nodes' own values (the next test)
    assert tuned or model == 'lateral'  # the models whose tuning was measured have a file
    doc = yaml.safe_load((repo_root / 'config' / f'{model}.yaml').read_text())
    for node, values in tuned.items():
        cls = NODE_SETTINGS[node]
        settings = node_settings(cls, node, robot(model), 'm.yaml')
        for name, value in values.items():
            typed = _typed(value)
            assert typed != getattr(cls(), name), (node, name)
            assert doc[node]['ros__parameters'][name] == value
            assert getattr(settings, name) == typed
    scheduler = node_settings(SchedulerSettings, 'gain_scheduler', robot(model), 'm.yaml')
    gate = tuple(tuned.get('gain_scheduler', {}).get('running_constant_force', ()))
    assert scheduler.running_constant_force == gate
    assert scheduler.release_blend == tuned.get('gain_scheduler', {}).get(
        'release_blend', SchedulerSettings().release_blend)


@pytest.mark.parametrize('model', [case.name for case in CASES])
def test_noisy_tuning_reaches_a_noisy_profile_only(repo_root: Path, model: str) -> None:
    """
    The values a tuning file measured for noisy readings set a node for a noisy profile's sensors.

    After the node's own rule for them (the sagittal scheduler's gate under the realistic
    profile), not for the ideal robot, and not in the generated parameter file.
    """
    from balance_ros.core.dynamics.profile import load_profile, NOMINAL
    from balance_ros.core.parameters import (
        NODE_SETTINGS, NOISY_READINGS, node_settings, SENSOR_RULES, sensor_node_settings)
    from factory import robot

    path = repo_root / 'config' / 'tuning' / f'{model}.yaml'
    noisy = (yaml.safe_load(path.read_text()) if path.exists() else {}).get(NOISY_READINGS, {})
    assert noisy or model != 'sagittal'  # the model whose noisy values were measured
    realistic = load_profile(repo_root / 'config' / 'profiles' / 'realistic.yaml')
    doc = yaml.safe_load((repo_root / 'config' / f'{model}.yaml').read_text())
    for node, rule in SENSOR_RULES.items():
        cls = NODE_SETTINGS[node]
        own = node_settings(cls, node, robot(model), 'm.yaml')
        assert sensor_node_settings(cls, node, robot(model), 'm.yaml', NOMINAL) == own
        ruled = rule(own, realistic)
        settings = sensor_node_settings(cls, node, robot(model), 'm.yaml', realistic)
        values = {name: _typed(value) for name, value in noisy.get(node, {}).items()}
        for name in (f.name for f in dataclasses.fields(cls)):
            assert getattr(settings, name) == values.get(name, getattr(ruled, name)), name
        for name, value in values.items():
            assert value != getattr(ruled, name), (node, name)
            assert _typed(doc[node]['ros__parameters'][name]) != value, (node, name)


@pytest.mark.parametrize('text, problem', [
    ('model: lateral\n', "tunes model 'lateral', not 'sagittal'"),
    ('gain_scheduler: {}\n', "missing field(s) ['model']"),
    ('model: sagittal\nplanner: {x: 1}\n', "unknown field(s) ['planner']"),
    ('model: sagittal\ngain_scheduler: {hold: 1.0}\n',
     "gain_scheduler: unknown field(s) ['hold']"),
    ('model: sagittal\ngain_scheduler: {joints: [a]}\n', 'unknown field(s)'),
    ('model: sagittal\ngain_scheduler: {release_blend: forty}\n',
     "gain_scheduler: parameter 'release_blend' = 'forty': must be a float"),
    ('model: sagittal\ngain_scheduler: {release_blend: -1.0}\n',
     "gain_scheduler: parameter 'release_blend' = -1.0: must be a finite number >= 0"),
    ('model: sagittal\ngain_scheduler: {running_constant_force: 40.0}\n',
     "gain_scheduler: parameter 'running_constant_force' = 40.0: must be a list"),
    ('model: sagittal\ngain_scheduler: {running_constant_force: [40.0, forty]}\n',
     "gain_scheduler: parameter 'running_constant_force' = 'forty': must be a float"),
    ('model: sagittal\ngain_scheduler: {running_constant_force: [40.0, -1.0]}\n',
     "gain_scheduler: parameter 'running_constant_force' = (40.0, -1.0): must be a list, each "
     'element a finite number >= 0'),
    ('model: [sagittal\n', 'not valid YAML'),
    ('model: sagittal\nnoisy_readings: {planner: {x: 1}}\n',
     "noisy_readings: unknown field(s) ['planner']"),
    ('model: sagittal\nnoisy_readings: {gain_scheduler: {running_constant_force: forty}}\n',
     "noisy_readings: gain_scheduler: parameter 'running_constant_force' = 'forty': must be a "
     'list'),
    ('model: sagittal\nnoisy_readings: [1]\n', 'noisy_readings: must be a mapping'),
])
def test_a_bad_tuning_file_is_refused_naming_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                text: str, problem: str) -> None:
    """Another model, unknown nodes or parameters, wrong types, refused values: ConfigError."""
    from balance_ros.core import parameters
    from balance_ros.core.errors import ConfigError
    from factory import robot

    path = tmp_path / 'sagittal.yaml'
    path.write_text(text)
    monkeypatch.setattr(parameters, 'tuning_file', lambda _robot: path)
    with pytest.raises(ConfigError) as raised:
        parameters.model_values(robot('sagittal'), 'm.yaml')
    assert str(raised.value).startswith(str(path)) and problem in str(raised.value)
