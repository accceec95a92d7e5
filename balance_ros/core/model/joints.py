"""
Joints matched by name: every message, parameter and table names its joints.

And the core works in model order. One mechanism for all of them, so every node reports a wrong
joint set the same way.
"""

from __future__ import annotations

from collections.abc import Sequence

from balance_ros.core.errors import ConfigError
import numpy as np


def name_indices(names: Sequence[str], expected: Sequence[str], what: str) -> np.ndarray:
    """
    For each expected name, its index in ``names``.

    ConfigError on duplicate, unknown or missing names.
    """
    names = list(names)
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f'{what}: duplicate names {duplicates}')
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise ConfigError(f'{what}: unknown names {unknown} (expected {list(expected)})')
    missing = [n for n in expected if n not in names]
    if missing:
        raise ConfigError(f'{what}: missing names {missing}')
    return np.array([names.index(n) for n in expected], dtype=int)


class JointOrder:
    """Maps values between an external joint order (a parameter's, a message's) and model order."""

    def __init__(self, model_names: Sequence[str], names: Sequence[str],
                 source: str = 'joint names') -> None:
        self.names = tuple(names)
        self._to_model = name_indices(self.names, model_names, source)
        self._from_model = name_indices(model_names, self.names, source)

    @property
    def model_indices(self) -> np.ndarray:
        """Each of ``names``' index in model order (len(names),)."""
        return self._from_model

    def to_model(self, values: Sequence[float]) -> np.ndarray:
        """Values in this order, re-ordered to model order; ConfigError on a wrong count."""
        values = np.asarray(values, dtype=float)
        if values.shape != self._to_model.shape:
            raise ConfigError(
                f'expected {len(self.names)} values (one per joint of {list(self.names)}), got '
                f'{values.size}'
            )
        return values[self._to_model]

    def from_model(self, values: np.ndarray) -> np.ndarray:
        """Model-order values, re-ordered to this order."""
        return np.asarray(values, dtype=float)[self._from_model]
