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

The efforts a command changes move the feet's loads at once (a knee torque that lifts the body
unloads the feet within the period).  :class:`FootClip` can clip on the loads the command will
leave instead: each foot's measured normal force plus its load response times the effort change,
where that is lower (``load_response``, ``ContactDynamics.load_response`` at the upright posture;
NumPy only).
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


LOAD_PASSES = 20
"""At most this many clips of a command on the loads the previous clip's command leaves
(:class:`FootClip`)."""
LOAD_TOLERANCE = 0.01
"""N: the clips stop once the loads a command leaves are within this of those it was clipped on.
Each clip moves the loads by the response of the clipped joints' own change (the 3-D model's
ankles: 0.2 N per N of load, so 5-6 passes from a 30 N step; two passes left a foot 4 N
lighter than its clip assumed, and a centre of pressure past the sole, 3 ms into a 24 N push
at π/8)."""


@dataclass(frozen=True)
class FootClip:
    """
    The clip of a robot on its feet: :func:`foot_bounds`, on the measured or the coming loads.

    ``effort_limit`` (nu,), ``foot_levers`` (n_feet × nu) and ``cop_margin`` as in
    :func:`foot_bounds`. With a ``load_response`` (n_feet × nu: each foot's normal force change per
    unit effort change) and the previous command, a command is clipped again, each foot on the
    lower of its measured normal force and the one the last clipped command leaves, until those
    loads agree within LOAD_TOLERANCE (at most LOAD_PASSES clips); while every foot is loaded (the
    response is the standing phase's).
    """

    effort_limit: np.ndarray
    foot_levers: np.ndarray
    cop_margin: float | None
    load_response: np.ndarray | None = None

    def bounds(self, normals: np.ndarray) -> np.ndarray:
        """Per-effort bound (nu,) at these normal forces (n_feet,)."""
        return foot_bounds(self.effort_limit, self.foot_levers, normals, self.cop_margin)

    def command(self, schedule: Schedule, state: np.ndarray, normals: np.ndarray,
                previous: np.ndarray | None) -> np.ndarray:
        """
        Return the clipped u = u_d − K(x − x_d) (nu,) of ``schedule`` at ``state`` (nx,).

        ``normals`` (n_feet,) the measured normal forces, ``previous`` (nu,) the command they were
        measured under (None: the measured loads alone).
        """
        def clipped(loads: np.ndarray) -> np.ndarray:
            return control_torque(schedule.gains, state, schedule.desired, self.bounds(loads),
                                  desired_effort=schedule.efforts)

        effort = clipped(normals)
        if self.load_response is None or previous is None or not np.all(normals > 0.0):
            return effort
        loads = normals
        for _ in range(LOAD_PASSES):
            left = np.fmin(normals, normals + self.load_response @ (effort - previous))
            if np.all(np.abs(left - loads) <= LOAD_TOLERANCE):
                break
            loads = left
            effort = clipped(loads)
        return effort


def control_torque(
    gains: ArrayLike, state: ArrayLike, desired: ArrayLike, bounds: ArrayLike,
    fmin: MinMax = np.minimum, fmax: MinMax = np.maximum, desired_effort: ArrayLike = 0.0,
) -> ArrayLike:
    """
    Return u = u_d − K(x − x_d).

    Each entry clipped to ±bound (u_d: ``desired_effort``, default 0).
    """
    return fmin(fmax(desired_effort - gains @ (state - desired), -bounds), bounds)
