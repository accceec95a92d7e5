"""config/sagittal.yaml is generated from the node settings classes and must stay in step."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from balance_ros.core.settings import RobotSettings
from balance_ros.tools.params import NODE_SETTINGS, SIMULATION_VALUES, render


def test_parameter_file_is_up_to_date(repo_root: Path) -> None:
    """Regenerate with `balance-params` after changing a settings class."""
    assert (repo_root / "config" / "sagittal.yaml").read_text() == render()


def test_every_parameter_is_a_settings_field_with_its_default(repo_root: Path) -> None:
    """Each node section lists exactly its settings' fields (common robot fields under /**)."""
    doc = yaml.safe_load((repo_root / "config" / "sagittal.yaml").read_text())
    common = doc["/**"]["ros__parameters"]
    robot = {f.name: f.default for f in dataclasses.fields(RobotSettings)}
    unset = {name for name, default in robot.items() if default == ()}
    assert set(common) == {"use_sim_time", *robot} - unset
    for name, default in robot.items():
        if name in unset:
            continue
        assert common[name] == (list(default) if isinstance(default, tuple) else default)
    for node, cls in NODE_SETTINGS.items():
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in robot}
        written = doc[node]["ros__parameters"] or {}
        empty = {n for n, f in fields.items() if f.default == ()}
        assert set(written) == set(fields) - empty, node
        for name, value in written.items():
            expected = SIMULATION_VALUES.get(node, {}).get(name, fields[name].default)
            assert value == (list(expected) if isinstance(expected, tuple) else expected), (node, name)
