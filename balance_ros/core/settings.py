"""Settings objects of the nodes: frozen dataclasses whose fields are the ROS parameters.

Each field carries its documentation (``setting(default, doc)``); nodes declare one parameter
per field with that default and description, and ``__post_init__`` validation turns a bad
value into a ConfigError that names the parameter.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import foot_wrench_topic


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

    model: str = setting("config/models/sagittal.yaml",
                         "model file (URDF, feet, controlled joints, push chain), absolute or relative to the "
                         "package share directory")
    joints: tuple[str, ...] = setting(("ankle", "hip"), "controlled joints, in command order (each joint of the "
                                                        "model once)")
    foot_wrench_topics: tuple[str, ...] = setting(
        (), "one geometry_msgs/WrenchStamped topic per foot, in the model file's contact order; empty: "
            "/<contact name>/wrench")
    control_period: float = setting(0.01, "control period T (s)")

    def __post_init__(self) -> None:
        require(isinstance(self.model, str) and self.model.strip() != "", "model", self.model,
                "must name a model file")
        require(len(self.joints) > 0 and len(set(self.joints)) == len(self.joints), "joints", self.joints,
                "must be a non-empty list of distinct joint names")
        require(all(isinstance(t, str) and t.startswith("/") and len(t) > 1 for t in self.foot_wrench_topics)
                and len(set(self.foot_wrench_topics)) == len(self.foot_wrench_topics), "foot_wrench_topics",
                self.foot_wrench_topics, "must be distinct absolute topic names")
        positive("control_period", self.control_period)

    def foot_topics(self, contacts: Sequence[str]) -> tuple[str, ...]:
        """The wrench topic of each foot (``contacts``: the model's contact names, in order)."""
        if not self.foot_wrench_topics:
            return tuple(foot_wrench_topic(name) for name in contacts)
        require(len(self.foot_wrench_topics) == len(contacts), "foot_wrench_topics", self.foot_wrench_topics,
                f"must name one topic per foot of the model ({', '.join(contacts)})")
        return self.foot_wrench_topics
