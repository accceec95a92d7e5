"""
The control law u = clip(u_d − K(x − x_d)), shared by rollouts (CasADi) and the controller (NumPy).

u_d is the desired effort at the desired state: zero at the zero-torque leans of the sagittal
model, the knees' upright force in the lateral model
(:mod:`balance_ros.core.optimization.statics`).

The clip is the URDF's effort limits, except at the foot joints: their limit is the paper's
cap (the torque the sole can carry at body weight) scaled by the normal force the foot's
force/torque sensor last measured, times a safety margin.  With the ground carrying less than
body weight the sole can carry proportionally less torque before it tilts, so this keeps the
centre of pressure on the sole.  ``foot_load`` is that normal force over body weight.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Schedule:
    """
    Gains K (nu × nx), desired state x_d (nx,) and desired efforts u_d (nu,), in model order.

    What the control law runs (:func:`control_torque`).
    """

    gains: np.ndarray
    desired: np.ndarray
    efforts: np.ndarray


ArrayLike = Any
MinMax = Callable[[ArrayLike, ArrayLike], ArrayLike]


def effort_bounds(
    effort_limit: ArrayLike, foot_mask: ArrayLike, foot_load: ArrayLike, cop_margin: float,
    fmin: MinMax = np.minimum, fmax: MinMax = np.maximum,
) -> ArrayLike:
    """Per-joint torque bound: effort limit, scaled at the foot joints by the measured load."""
    load = fmin(fmax(foot_load, 0.0), 1.0) * cop_margin
    return effort_limit * (1 - foot_mask + foot_mask * load)


def foot_bounds(effort_limit: np.ndarray, foot_levers: np.ndarray, normals: np.ndarray,
                cop_margin: float | None,
                ) -> np.ndarray:
    """
    Per-effort bound (nu,) of a robot on several feet.

    The effort limit, and at each foot's joints the torque its sole carries before it tips,
    ``margin × min(limit, lever × normal)``.

    ``foot_levers`` (n_feet × nu) is the sole half-extent each foot's joint tips the foot about
    (0 where the joint does not act on that foot), ``normals`` (n_feet,) the measured normal
    forces (N).  With a lever equal to the effort cap over body weight this is
    :func:`effort_bounds`.  ``cop_margin`` None gives the actuator limits alone, except that a
    foot off the ground (normal ≤ 0) gives its joints nothing to push against: bound 0.
    """
    levers = np.asarray(foot_levers, dtype=float)
    normals = np.maximum(np.asarray(normals, dtype=float), 0.0)
    on_foot = np.any(levers > 0, axis=0)
    if cop_margin is None:
        grounded = (levers > 0).T @ (normals > 0) > 0
        return np.where(on_foot & ~grounded, 0.0, effort_limit)
    return np.where(on_foot, cop_margin * np.minimum(effort_limit, levers.T @ normals),
                    effort_limit)


def control_torque(
    gains: ArrayLike, state: ArrayLike, desired: ArrayLike, bounds: ArrayLike,
    fmin: MinMax = np.minimum, fmax: MinMax = np.maximum, desired_effort: ArrayLike = 0.0,
) -> ArrayLike:
    """
    Return u = u_d − K(x − x_d).

    Each entry clipped to ±bound (u_d: ``desired_effort``, default 0).
    """
    return fmin(fmax(desired_effort - gains @ (state - desired), -bounds), bounds)
