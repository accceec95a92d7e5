"""
Every model the package ships.

As cases for tests that run the generic core over each of them (in the manner of crocoddyl's
unittest factory). Each case carries what shared/models.md says the model must be, so a test states
the expectation once and runs it for every model.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache
import math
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
    body_heights: tuple[float, float] = (0.5, 1.1)
    """A low and a high height (m) where a push in push_direction through the sole origin meets
    the body (the lateral model's left leg and its torso; the 3-D model's torso, as its forward
    push at 0.5 m would pass between its legs, and 30 N at 0.7 m, just above the pelvis,
    straightens its uncontrolled knees to their stop within 0.3 s)."""
    rest_efforts: tuple[tuple[str, float], ...] = ()
    """The efforts (N·m) of the joints without springs that hold the rest posture, where not 0."""

    @property
    def path(self) -> Path:
        """Return the model file."""
        return REPO / 'config' / 'models' / f'{self.name}.yaml'

    @property
    def has_tables(self) -> bool:
        """Whether the model's gain tables (gain_tables/<name>_{impulse,constant}.json) exist."""
        return all((REPO / 'gain_tables' / f'{self.name}_{kind}.json').is_file()
                   for kind in ('impulse', 'constant'))


_LEAN = math.sin(0.1)  # the 3-D stance: calves 0.1 rad forward, thighs 0.1 rad back, torso upright
_STANCE_EFFORTS = tuple(
    (f'{side}_{joint}', 9.81 * value) for side in ('left', 'right') for joint, value in (
        # each leg carries half the pelvis and torso (their CoM above the hips, above the
        # ankles); the knee, 0.3305 sin 0.1 m ahead of both, holds that half and the thigh (CoM
        # 0.2645 m from the knee along it) from folding forward, the ankle holds the calf (CoM
        # 0.2645 m up it) and the thigh (0.066 m ahead of the ankle)
        ('knee', -((7.373 + 22.119) / 2 * 0.3305 + 4.8685 * 0.2645) * _LEAN),
        ('ankle_pitch', 4.8685 * (0.2645 + 0.066) * _LEAN)))
CASES = (ModelCase('sagittal', ('ankle', 'hip'), 48.966, 1.4918, 2, 0.0),
         ModelCase('lateral', ('left_ankle', 'left_knee', 'left_hip', 'waist', 'right_hip',
                               'right_knee', 'right_ankle'),
                   2 * 2 * 4.8685 + 7.373 + 22.119 + 2 * 0.5, 2 * 0.3305 + 0.653, 4,
                   -1.5707963267948966),
         ModelCase('3d', ('left_ankle_roll', 'left_ankle_pitch', 'left_ankle_yaw', 'left_knee',
                          'left_hip_roll', 'left_hip_pitch', 'waist', 'right_hip_pitch',
                          'right_hip_roll', 'right_knee', 'right_ankle_yaw', 'right_ankle_pitch',
                          'right_ankle_roll'),
                   2 * 2 * 4.8685 + 7.373 + 22.119 + 2 * 0.5,
                   2 * 0.3305 * math.cos(0.1) + 0.653, 7, 0.0, (0.9, 1.2), _STANCE_EFFORTS),
         )


def benchmark_script(name: str):
    """Return benchmarks/<name>.py as a module (benchmarks/ is no package)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, REPO / 'benchmarks' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@cache
def robot(name: str):
    """Return the loaded model of a case (once per test session)."""
    from balance_ros.core.model.contact_robot import load_robot
    return load_robot(REPO / 'config' / 'models' / f'{name}.yaml')
