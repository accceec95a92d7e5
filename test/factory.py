"""
Every model the package ships.

As cases for tests that run the generic core over each of them (in the manner of crocoddyl's
unittest factory). Each case carries what shared/models.md says the model must be, so a test states
the expectation once and runs it for every model.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class ModelCase:
    """A shipped model and its expected figures."""

    name: str
    joints: tuple[str, ...]
    mass: float                     # total mass (kg), feet included where the model has them
    head_height: float              # upright push-frame height (m)
    standing_dof: int               # degrees of freedom with every foot on the ground
    push_direction: float           # a push direction in the model's plane (rad, 0 forward)

    @property
    def path(self) -> Path:
        """Return the model file."""
        return REPO / 'config' / 'models' / f'{self.name}.yaml'


CASES = (ModelCase('sagittal', ('ankle', 'hip'), 48.966, 1.4918, 2, 0.0),
         ModelCase('lateral', ('left_ankle', 'left_knee', 'left_hip', 'waist', 'right_hip',
                               'right_knee', 'right_ankle'),
                   2 * 2 * 4.8685 + 7.373 + 22.119 + 2 * 0.5, 2 * 0.3305 + 0.653, 4,
                   -1.5707963267948966),
         )


@cache
def robot(name: str):
    """Return the loaded model of a case (once per test session)."""
    from balance_ros.core.model.contact_robot import load_robot
    return load_robot(REPO / 'config' / 'models' / f'{name}.yaml')
