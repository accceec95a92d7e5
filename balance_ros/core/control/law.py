"""The control law τ = clip(−K(x − x_d)), shared by rollouts (CasADi) and the controller (NumPy).

The clip is the URDF's effort limits, except at the foot joints: their limit is the paper's
cap (the torque the sole can carry at body weight) scaled by the normal force the foot's
force/torque sensor last measured, times a safety margin.  With the ground carrying less than
body weight the sole can carry proportionally less torque before it tilts, so this keeps the
centre of pressure on the sole.  ``foot_load`` is that normal force over body weight.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

ArrayLike = Any
MinMax = Callable[[ArrayLike, ArrayLike], ArrayLike]


def effort_bounds(
    effort_limit: ArrayLike, foot_mask: ArrayLike, foot_load: ArrayLike, cop_margin: float,
    fmin: MinMax = np.minimum, fmax: MinMax = np.maximum,
) -> ArrayLike:
    """Per-joint torque bound: effort limit, scaled at the foot joints by the measured load."""
    load = fmin(fmax(foot_load, 0.0), 1.0) * cop_margin
    return effort_limit * (1 - foot_mask + foot_mask * load)


def control_torque(
    gains: ArrayLike, state: ArrayLike, desired: ArrayLike, bounds: ArrayLike,
    fmin: MinMax = np.minimum, fmax: MinMax = np.maximum,
) -> ArrayLike:
    """τ = −K(x − x_d), each entry clipped to ±bound."""
    return fmin(fmax(-(gains @ (state - desired)), -bounds), bounds)
