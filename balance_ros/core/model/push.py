"""Pushes: horizontal forces described by kind, size, height and direction."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
import math

from balance_ros.core.errors import ConfigError
import numpy as np

IMPULSE_DURATION = 0.1
"""Duration (s) of an impulsive push (paper, section II-C)."""


class PushKind(str, Enum):
    """Impulsive pushes are sized in N·s and last IMPULSE_DURATION; constant pushes in N."""

    IMPULSE = 'impulse'
    CONSTANT = 'constant'


@dataclass(frozen=True)
class Push:
    """
    A horizontal push.

    ``size`` is N·s for an impulse, N for a constant push; ``height`` is metres above the
    ground; ``direction`` α is radians, 0 forward (+x), clockwise seen from above positive.
    ``start`` is when it begins (s); a constant push lasts ``duration`` seconds (inf: forever).
    """

    kind: PushKind
    size: float
    height: float
    direction: float = 0.0
    start: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.size, self.height, self.direction, self.start)):
            raise ConfigError(f'push has a non-finite field: {self}')
        if self.size < 0:
            raise ConfigError(f'push size must be >= 0 (use direction for sign): {self}')

    @property
    def length(self) -> float:
        """How long the force acts (s)."""
        return IMPULSE_DURATION if self.kind is PushKind.IMPULSE else self.duration

    @property
    def force(self) -> float:
        """Force magnitude (N) while the push acts."""
        return self.size / IMPULSE_DURATION if self.kind is PushKind.IMPULSE else self.size

    def world_force(self) -> np.ndarray:
        """Return the force vector in the world frame while the push acts."""
        return direction_vector(self.direction) * self.force


def direction_vector(direction: float) -> np.ndarray:
    """
    Return unit horizontal vector.

    Of a push direction (0 forward, clockwise from above positive).
    """
    return np.array([math.cos(direction), -math.sin(direction), 0.0])


def vector_direction(vector: np.ndarray) -> float:
    """
    Return the push direction (rad) of a horizontal vector (2,) or (3,).

    The inverse of :func:`direction_vector`: 0 forward, clockwise from above positive.
    """
    return float(math.atan2(-vector[1], vector[0]))


def direction_difference(a: float, b: float) -> float:
    """Return a − b (rad), wrapped to (−π, π]."""
    difference = math.remainder(a - b, 2.0 * math.pi)
    return math.pi if difference == -math.pi else difference


def signed_push(kind: PushKind, signed_size: float, height: float, **kwargs: float) -> Push:
    """Return a sagittal-plane push from a signed size: positive forward, negative backward."""
    direction = 0.0 if signed_size >= 0 else math.pi
    return Push(kind, abs(signed_size), height, direction, **kwargs)


def force_profile(pushes: list[Push], period: float, n_periods: int) -> np.ndarray:
    """World force (3 × n_periods) held over each control period, averaged over its coverage."""
    profile = np.zeros((3, n_periods))
    starts = np.arange(n_periods) * period
    for push in pushes:
        begin, end = push.start, push.start + push.length
        overlap = np.clip(
            np.minimum(starts + period, end) - np.maximum(starts, begin), 0.0, period)
        profile += np.outer(push.world_force(), overlap / period)
    return profile
