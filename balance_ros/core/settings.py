"""Settings objects of the nodes: frozen dataclasses whose fields are the ROS parameters.

Each field carries its documentation (``setting(default, doc)``); nodes declare one parameter
per field with that default and description, and ``__post_init__`` validation turns a bad
value into a ConfigError that names the parameter.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from balance_ros.core.errors import ConfigError


def setting(default: Any, doc: str) -> Any:
    """A settings field with a default and its documentation (the parameter description)."""
    return dataclasses.field(default=default, metadata={"doc": doc})


def require(condition: bool, name: str, value: Any, what: str) -> None:
    """Raise ConfigError naming the parameter unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"parameter '{name}' = {value!r}: {what}")


def positive(name: str, value: float) -> None:
    """A finite number > 0."""
    require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0, name, value,
            "must be a finite number > 0")


@dataclasses.dataclass(frozen=True)
class RobotSettings:
    """What every node needs to know about the robot."""

    urdf: str = setting("urdf/sagittal.urdf", "robot URDF, absolute or relative to the package share directory")
    push_frame: str = setting("head", "URDF frame at the top of the push chain (pushes act below it)")
    joints: tuple[str, ...] = setting(("ankle", "hip"), "controlled joints, in command order")
    control_period: float = setting(0.01, "control period T (s)")

    def __post_init__(self) -> None:
        require(len(self.joints) > 0 and len(set(self.joints)) == len(self.joints), "joints", self.joints,
                "must be a non-empty list of distinct joint names")
        positive("control_period", self.control_period)
