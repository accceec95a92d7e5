"""The node suite's control chain without DDS: simulator → estimator → scheduler → controller.

Each control period, exactly as in lockstep: the simulation publishes its sample, the
estimator updates from the joint state and foot wrench, the scheduler picks gains and the
desired state for the estimate, and the controller's law (foot-aware clip) gives the command
held over the next period.  Deterministic and fast, it lets tests and tools replay push bags
against gain tables in seconds; the DDS suite must behave the same.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.estimation.observer import EstimatorSettings, PushEstimator
from balance_ros.core.optimization.evaluation import SETTLE_DRIFT, SETTLE_VELOCITY, SETTLE_WINDOW
from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.io.recording import PushRequest, load_push_schedule
from balance_ros.core.control.scheduling import GainScheduler, SchedulerSettings
from balance_ros.core.dynamics.simulation import Simulation, SimulatorSettings


@dataclass(frozen=True)
class ClosedLoopRun:
    """Per-period traces of an offline run (model joint order)."""

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    torques: np.ndarray
    push_force: np.ndarray
    estimated_force: np.ndarray
    foot_ok: bool
    fall: str | None

    @property
    def recovered(self) -> bool:
        """No fall, and at rest at the end (evaluation's settle test)."""
        if self.fall is not None:
            return False
        window = self.time >= self.time[-1] - SETTLE_WINDOW
        drift = np.max(np.abs(self.positions[window] - self.positions[-1]))
        return bool(np.max(np.abs(self.velocities[-1])) <= SETTLE_VELOCITY and drift <= SETTLE_DRIFT)


def run_closed_loop(
    robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable,
    requests: tuple[PushRequest, ...], duration: float, cop_margin: float = 0.95,
    estimator: EstimatorSettings | None = None, scheduler: SchedulerSettings | None = None,
) -> ClosedLoopRun:
    """Run the chain for ``duration`` seconds with push requests (stamps in ns of sim time)."""
    joints = robot.joint_names
    sim = Simulation(robot, SimulatorSettings(joints=joints))
    push_estimator = PushEstimator(robot, replace(estimator or EstimatorSettings(), joints=joints))
    gain_scheduler = GainScheduler(robot, replace(scheduler or SchedulerSettings(), joints=joints),
                                   impulse_table, constant_table)
    for request in requests:
        sim.request(request.stamp_ns * 1e-9, request.force, request.torque)
    times, positions, velocities, torques, pushes, estimates = [], [], [], [], [], []
    levers = robot.foot_levers()
    foot_ok = True
    sample = sim.sample()
    while sample.time < duration - 1e-9 and sample.fall is None:
        wrenches = [np.concatenate([sample.reactions[c.name].force, sample.reactions[c.name].moment])
                    for c in robot.contacts]
        estimate = push_estimator.update(sample.time, sample.position, sample.velocity, sample.effort, wrenches)
        schedule = gain_scheduler.schedule(estimate)
        state = np.concatenate([sample.position, sample.velocity])
        normals = np.array([sample.reactions[c.name].normal for c in robot.contacts])
        bounds = foot_bounds(robot.effort_limit, levers, normals, cop_margin)
        tau = control_torque(schedule.gains, state, schedule.desired, bounds, desired_effort=schedule.efforts)
        times.append(sample.time)
        positions.append(sample.position)
        velocities.append(sample.velocity)
        foot_ok &= all(bool(np.all(sample.reactions[c.name].foot_violations(c.limits) <= 0)) for c in robot.contacts)
        torques.append(tau)
        pushes.append(sample.push_force[0])
        estimates.append(estimate.force * np.cos(estimate.direction))
        sim.command(tau)
        sample = sim.step_period()
    return ClosedLoopRun(np.array(times), np.array(positions), np.array(velocities), np.array(torques),
                         np.array(pushes), np.array(estimates), foot_ok, sample.fall)


def replay_bag(robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable, bag: Path,
               start: float = 1.0, tail: float = 2.0, cop_margin: float = 0.95) -> ClosedLoopRun:
    """Replay a push bag offline, its time zero at ``start`` s, running ``tail`` s past its end."""
    offset = int(round(start * 1e9))
    requests = tuple(r.shifted(offset) for r in load_push_schedule(bag))
    duration = requests[-1].stamp_ns * 1e-9 + tail
    return run_closed_loop(robot, impulse_table, constant_table, requests, duration, cop_margin)
