"""
Closed-loop runs of u = clip(u_d − K(x − x_d)) on a robot standing on its feet (NumPy, Pinocchio).

The controller holds its efforts over each control period; physics runs at the model file's
``physics_dt`` through :class:`ContactDynamics`, feet lifting and landing as they will.  The
clip is :class:`FootClip` with each foot's normal force as its sensor last measured it (the
last physics step of the previous period), or the actuator limits alone (``cop_margin=None``);
with a ``load_response``, also on the loads each command will leave (as the torque controller's
``predict_foot_load``).
A run returns what judging it needs (:func:`judge_contact_run`): the controller states at the
period starts, the efforts, each foot's worst physical-foot margins per period, the phases and
contact events, and the paper's stage costs Σ T(ΔxᵀQΔx + ΔuᵀRΔu).
"""

from __future__ import annotations

from dataclasses import dataclass

from balance_ros.core.control.law import FootClip, Schedule
from balance_ros.core.dynamics.contact import ContactDynamics, ContactState
from balance_ros.core.model.contact_robot import Phase
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.evaluation import (
    SETTLE_DRIFT, SETTLE_VELOCITY, SETTLE_WINDOW, Verdict,
)
from balance_ros.core.optimization.rollout import FOOT_CHECKS
import numpy as np

LIFTED = 1.0
"""The lift-off margin of a foot off the ground (a violation: any value > 0 is one)."""


@dataclass(frozen=True)
class ContactRun:
    """
    Per-period traces of one run (``n`` periods; a fall ends it early).

    ``states`` (nx × n+1) are controller states at period starts, ``efforts`` (nu × n),
    ``foot_margins`` (n_feet × 4 × n) each foot's worst (lift-off, slip, CoP x, CoP y) excess in
    the period (≤ 0 is fine), ``phases`` the phase at each period start, ``events`` the contact
    events with their times, ``stage_costs`` (n,), ``fall`` why the run ended early or None.
    """

    time: np.ndarray
    states: np.ndarray
    efforts: np.ndarray
    foot_margins: np.ndarray
    phases: tuple[Phase, ...]
    events: tuple[tuple[float, str], ...]
    stage_costs: np.ndarray
    fall: str | None

    @property
    def cost(self) -> float:
        """Return the paper's total cost of the run."""
        return float(self.stage_costs.sum())


def run_contact_loop(
    dynamics: ContactDynamics, gains: np.ndarray, desired: np.ndarray, desired_efforts: np.ndarray,
    profile: np.ndarray, point: PushPoint | None, start: ContactState, cop_margin: float | None,
    load_response: np.ndarray | None = None,
) -> ContactRun:
    """
    Run the loop for ``profile.shape[1]`` control periods.

    ``profile`` (3 × periods) is the world push force held over each period, applied at ``point``;
    ``load_response`` (n_feet × nu) as in :class:`FootClip`.
    """
    robot = dynamics.robot
    spec = robot.spec
    clip = FootClip(robot.effort_limit, robot.foot_levers(), cop_margin, load_response)
    schedule = Schedule(gains, desired, desired_efforts)
    names = [c.name for c in robot.contacts]
    limits = [c.limits for c in robot.contacts]
    q_weight, r_weight = np.asarray(spec.state_weight), np.asarray(spec.effort_weight)
    state = start
    normals = _standing_normals(dynamics, start, desired_efforts)
    previous = desired_efforts  # what the first normals are measured under
    n_periods = profile.shape[1]
    states = [robot.controller_state(state.q, state.v)]
    efforts, margins, phases, events, costs = [], [], [], [], []
    fall = None
    for k in range(n_periods):
        x = states[-1]
        u = previous = clip.command(schedule, x, normals, previous)
        error = x - desired
        du = u - desired_efforts
        costs.append(spec.control_period * (error @ (q_weight * error) + du @ (r_weight * du)))
        phases.append(state.phase)
        worst = np.full((len(names), len(FOOT_CHECKS)), -np.inf)
        for step in range(spec.substeps):
            result = dynamics.step(state, u, profile[:, k], point, spec.physics_dt)
            for name in result.events:
                events.append(((k * spec.substeps + step + 1) * spec.physics_dt, name))
            for c, (name, foot) in enumerate(zip(names, limits)):
                reaction = result.reactions[name]
                excess = reaction.foot_violations(foot) if name in state.phase else np.array(
                    [LIFTED, 0.0, 0.0, 0.0])
                worst[c] = np.maximum(worst[c], excess)
            state = result.state
        normals = np.array([result.reactions[name].normal for name in names])
        efforts.append(u)
        margins.append(worst)
        states.append(robot.controller_state(state.q, state.v))
        fall = _fall(robot, states[-1], (k + 1) * spec.control_period)
        if fall:
            break
    n = len(efforts)
    return ContactRun(
        np.arange(n + 1) * spec.control_period,
        np.array(states).T,
        np.array(efforts).T, np.stack(margins, axis=2), tuple(phases), tuple(events),
        np.array(costs), fall)


def _standing_normals(dynamics: ContactDynamics, start: ContactState,
                      efforts: np.ndarray) -> np.ndarray:
    """Each foot's normal force at the start, as a sensor would read it before the first period."""
    tau = dynamics.generalized_force(start.q, start.v, efforts, np.zeros(3), None)
    _, _, wrenches = dynamics.solve(start, tau)
    return np.array(
        [wrenches[c.name][2] if c.name in wrenches else 0.0 for c in dynamics.robot.contacts])


def _fall(robot, x: np.ndarray, time: float) -> str | None:
    n = robot.nu
    if not np.all(np.isfinite(x)):
        return f'non-finite state at t={time:.3f} s'
    q = x[:n]
    outside = (q <= robot.position_lower) | (q >= robot.position_upper)
    if np.any(outside):
        return (f'joint {robot.joint_names[int(np.argmax(outside))]} left its limits at '
                f't={time:.3f} s')
    return None


def judge_contact_run(robot, run: ContactRun) -> Verdict:
    """
    Paper: finite, inside the joint limits throughout, at rest at the end.

    Physical foot: additionally every foot stays on the ground, inside its friction cone, with its
    centre of pressure on its sole, throughout.
    """
    if run.fall:
        return Verdict(False, False, run.fall)
    n = robot.nu
    q = run.states[:n]
    window = run.time >= run.time[-1] - SETTLE_WINDOW
    speed = float(np.max(np.abs(run.states[n:, -1])))
    drift = float(np.max(np.abs(q[:, window] - q[:, -1:])))
    if speed > SETTLE_VELOCITY or drift > SETTLE_DRIFT:
        return Verdict(False, False,
                       f'not at rest at the end (speed {speed:.3f}, drift {drift:.3f})')
    worst = np.max(run.foot_margins, axis=2)
    if np.any(worst > 0):
        broken = [f'{c.name}: {check}' for c, row in zip(robot.contacts, worst)
                  for check, w in zip(FOOT_CHECKS, row) if w > 0]
        return Verdict(True, False, f"physical foot violated: {', '.join(broken)}")
    return Verdict(True, True, 'recovered')
