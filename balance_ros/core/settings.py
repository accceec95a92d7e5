"""
Settings objects of the nodes: frozen dataclasses whose fields are the ROS parameters.

Each field carries its documentation, its range if it is a number with one, and whether its node
applies a change at run time (``setting(default, doc, within, dynamic)``); nodes declare one
parameter per field with that default, type, range and description (read-only unless dynamic),
and ``__post_init__`` validation (the ranges: :class:`Settings`) turns a bad value into a
ConfigError that names the parameter.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
import dataclasses
import functools
import math
import typing
from typing import Any

from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import foot_wrench_topic
from balance_ros.core.model.joints import JointOrder


def require(condition: bool, name: str, value: Any, what: str) -> None:
    """Raise ConfigError naming the parameter unless ``condition`` holds."""
    if not condition:
        raise ConfigError(f"parameter '{name}' = {value!r}: {what}")


@dataclasses.dataclass(frozen=True)
class Range:
    """
    The interval [low, high] a numeric setting lies in, ``low`` itself excluded when ``open_low``.

    The settings' validation, and its ROS parameter's range (which cannot exclude an end).
    """

    low: float
    high: float = math.inf
    open_low: bool = False

    def __str__(self) -> str:
        if math.isinf(self.high):
            return f'> {self.low:g}' if self.open_low else f'>= {self.low:g}'
        return f"in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"

    def contains(self, value: Any, integer: bool) -> bool:
        """
        Whether ``value`` is a finite number (an int if ``integer``; never a bool).

        In the range.
        """
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
            return False
        above = value > self.low if self.open_low else value >= self.low
        return math.isfinite(value) and above and value <= self.high


def setting(default: Any, doc: str, within: Range | None = None, dynamic: bool = False) -> Any:
    """
    Return a settings field with a default, its documentation (the parameter description).

    Its range and whether its node applies a change at run time (``ros2 param set``; else
    read-only).
    """
    return dataclasses.field(default=default,
                             metadata={'doc': doc, 'range': within, 'dynamic': dynamic})


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """Return the type hint of each field of a settings class."""
    return typing.get_type_hints(cls)


def element_type(hint: Any) -> tuple[Any, bool]:
    """
    Return a settings field's scalar type and whether the field is a tuple.

    Of them (optional fields unwrapped).
    """
    args = typing.get_args(hint)
    if type(None) in args:
        hint = next(a for a in args if a is not type(None))
    if typing.get_origin(hint) is tuple:
        return typing.get_args(hint)[0], True
    return hint, False


def coerce(name: str, hint: Any, value: Any) -> Any:
    """
    Return a parameter value as the settings field's type.

    (ints accepted for floats, lists as tuples; rclpy gives a double array as an array.array).
    """
    scalar, listed = element_type(hint)
    if listed:
        if not isinstance(value, (list, tuple, array.array)):
            raise ConfigError(f"parameter '{name}' = {value!r}: must be a list")
        return tuple(coerce(name, scalar, v) for v in value)
    if scalar is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if scalar in (int, bool, str) and type(value) is scalar:
        return value
    raise ConfigError(
        f"parameter '{name}' = {value!r}: must be a {getattr(scalar, '__name__', scalar)}")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Base of the settings classes: every field with a range lies in it (a tuple's elements)."""

    def __post_init__(self) -> None:
        types = field_types(type(self))
        for field in dataclasses.fields(self):
            within = field.metadata.get('range')
            if within is None:
                continue
            value = getattr(self, field.name)
            scalar, listed = element_type(types[field.name])
            integer = scalar is int
            what = 'an integer' if integer else 'a finite number'
            if listed:
                require(isinstance(value, tuple) and all(within.contains(v, integer)
                                                         for v in value),
                        field.name, value, f'must be a list, each element {what} {within}')
            else:
                require(within.contains(value, integer), field.name, value,
                        f'must be {what} {within}')


POSITIVE = Range(0.0, open_low=True)
"""A finite number > 0."""
NON_NEGATIVE = Range(0.0)
"""A finite number >= 0."""


@dataclasses.dataclass(frozen=True)
class RobotSettings(Settings):
    """What every node needs to know about the robot."""

    model: str = setting(
        'config/models/sagittal.yaml',
        'model file (URDF, feet, controlled joints, push chain), absolute or relative to the '
        'package share directory')
    joints: tuple[str, ...] = setting((), 'controlled joints, in command order (each joint of '
                                      "the model once; empty: the model file's order)")
    foot_wrench_topics: tuple[str, ...] = setting((
    ), "one geometry_msgs/WrenchStamped topic per foot, in the model file's contact order; empty: "
                                                  '/<contact name>/wrench')
    control_period: float = setting(0.01, 'control period T (s)', POSITIVE)

    def joint_order(self, model_names: Sequence[str]) -> JointOrder:
        """Return the ``joints`` order against a model's joint names (empty: the model's order)."""
        return JointOrder(model_names, self.joints or model_names, "parameter 'joints'")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.model, str) and self.model.strip() != '', 'model', self.model,
                'must name a model file')
        require(len(set(self.joints)) == len(self.joints), 'joints', self.joints,
                "must be distinct joint names (or empty: the model file's order)")
        require(
            all(
                isinstance(t, str) and t.startswith('/') and len(t) > 1
                for t in self.foot_wrench_topics)
            and len(set(self.foot_wrench_topics)) == len(self.foot_wrench_topics),
            'foot_wrench_topics', self.foot_wrench_topics, 'must be distinct absolute topic names')

    def foot_topics(self, contacts: Sequence[str]) -> tuple[str, ...]:
        """
        Return the wrench topic of each foot.

        (``contacts``: the model's contact names, in order).
        """
        if not self.foot_wrench_topics:
            return tuple(foot_wrench_topic(name) for name in contacts)
        require(
            len(self.foot_wrench_topics) == len(contacts), 'foot_wrench_topics',
            self.foot_wrench_topics,
            f"must name one topic per foot of the model ({', '.join(contacts)})")
        return self.foot_wrench_topics
