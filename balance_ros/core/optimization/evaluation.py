"""Judging a rollout: did the robot recover, by the paper's criterion and the physical foot's."""

from __future__ import annotations

from dataclasses import dataclass

from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.rollout import FOOT_CHECKS, Trajectory
import numpy as np


@dataclass(frozen=True)
class Verdict:
    """Recovery by both criteria, with the reason when one fails."""

    paper: bool
    physical: bool
    reason: str

    @property
    def recovered(self) -> bool:
        """Recovered by the paper's criterion (joint and torque limits only)."""
        return self.paper


SETTLE_WINDOW = 1.0
"""Seconds at the end of a rollout in which the robot must be still."""
SETTLE_VELOCITY = 0.05
"""Largest joint speed (rad/s) at the end of a settled rollout."""
SETTLE_DRIFT = 0.01
"""Largest joint motion (rad) over the settle window."""


def judge(model: RobotModel, trajectory: Trajectory) -> Verdict:
    """
    Paper: finite, inside the joint limits throughout, at rest at the end.

    Physical foot: additionally the ground never pulls, the friction cone holds (μ from the
    rollout settings) and the centre of pressure stays on the sole.
    """
    states = trajectory.states
    n = model.nq
    if not np.all(np.isfinite(states)):
        return Verdict(False, False, 'non-finite state')
    q = states[:n]
    low = q <= model.position_lower[:, None]
    high = q >= model.position_upper[:, None]
    if np.any(low | high):
        period = int(np.argmax(np.any(low | high, axis=0)))
        joint = model.joint_names[int(np.argmax((low | high)[:, period]))]
        return Verdict(False, False,
                       f'joint {joint} left its limits at t={trajectory.time[period]:.2f} s')
    window = trajectory.time >= trajectory.time[-1] - SETTLE_WINDOW
    speed = float(np.max(np.abs(states[n:, -1])))
    drift = float(np.max(np.abs(q[:, window] - q[:, -1:])))
    if speed > SETTLE_VELOCITY or drift > SETTLE_DRIFT:
        return Verdict(False, False,
                       f'not at rest at the end (speed {speed:.3f} rad/s, drift {drift:.3f} rad)')
    worst = np.max(trajectory.foot_margins, axis=1)
    if np.any(worst > 0):
        broken = [name for name, w in zip(FOOT_CHECKS, worst) if w > 0]
        return Verdict(True, False, f"physical foot violated: {', '.join(broken)}")
    return Verdict(True, True, 'recovered')
