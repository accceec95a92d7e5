"""The node suite's control chain without DDS: simulator → estimator → scheduler → controller.

Each control period, exactly as in lockstep (``core.control.safety``, mode ``lockstep``): the
simulation publishes its sample; the controller's law u = clip(u_d − K(x − x_d)) with the
per-foot clip gives the command held over the next period, from the schedule computed in the
previous period (the no-push schedule in the first); the estimator updates from the joint state
and every foot's wrench, and the scheduler picks the gains, desired state and desired efforts
for the estimate, which the next period's command uses.
Generic over the model (any ContactRobot, with the parameters its generated parameter file
gives).  Deterministic and fast, it lets tests and tools replay push bags against gain tables;
the DDS suite must behave the same (test_suite.py checks it to 1e-6 for both shipped models).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from balance_ros.core.control.law import control_torque, foot_bounds
from balance_ros.core.estimation.observer import EstimatorSettings, PushEstimator
from balance_ros.core.optimization.evaluation import SETTLE_DRIFT, SETTLE_VELOCITY, SETTLE_WINDOW
from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.push import direction_vector
from balance_ros.core.parameters import node_settings
from balance_ros.core.io.recording import PushRequest, load_push_schedule
from balance_ros.core.control.scheduling import GainScheduler, SchedulerSettings
from balance_ros.core.dynamics.simulation import Simulation, SimulatorSettings


@dataclass(frozen=True)
class ClosedLoopRun:
    """Per-period traces of an offline run (model joint order, ``n`` periods).

    ``positions``, ``velocities``, ``torques`` (n × nu); ``push_force`` and ``estimated_force``
    (n × 3, world) the true and the estimated push; ``phases`` the feet on the ground at each
    period start; ``events`` the contact events (time, event); ``foot_ok`` whether every foot
    stayed on the ground, in its friction cone, with its centre of pressure on its sole.
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    torques: np.ndarray
    push_force: np.ndarray
    estimated_force: np.ndarray
    phases: tuple[Phase, ...]
    events: tuple[tuple[float, str], ...]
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
    """Run the chain for ``duration`` seconds with push requests (stamps in ns of sim time).

    Every node's settings are the model's (:func:`parameters.node_settings`, as the generated
    parameter files give them); ``estimator`` and ``scheduler`` replace those two.
    """
    model_file = str(robot.spec.path)
    sim = Simulation(robot, node_settings(SimulatorSettings, "simulator", robot, model_file))
    push_estimator = PushEstimator(robot, estimator or node_settings(
        EstimatorSettings, "push_estimator", robot, model_file))
    gain_scheduler = GainScheduler(robot, scheduler or node_settings(
        SchedulerSettings, "gain_scheduler", robot, model_file), impulse_table, constant_table)
    for request in requests:
        sim.request(request.stamp_ns * 1e-9, request.force, request.torque)
    times, positions, velocities, torques, pushes, estimates, phases, events = [], [], [], [], [], [], [], []
    levers = robot.foot_levers()
    foot_ok = True
    sample = sim.sample()
    schedule = gain_scheduler.rest()
    while sample.time < duration - 1e-9 and sample.fall is None:
        readings = [sample.reactions[c.name] for c in robot.contacts]
        state = np.concatenate([sample.position, sample.velocity])
        bounds = foot_bounds(robot.effort_limit, levers, np.array([r.normal for r in readings]), cop_margin)
        tau = control_torque(schedule.gains, state, schedule.desired, bounds, desired_effort=schedule.efforts)
        estimate = push_estimator.update(sample.time, sample.position, sample.velocity, sample.effort,
                                         [np.concatenate([r.force, r.moment]) for r in readings])
        schedule = gain_scheduler.schedule(estimate)
        times.append(sample.time)
        positions.append(sample.position)
        velocities.append(sample.velocity)
        phases.append(sample.phase)
        events += sample.events
        foot_ok &= sample.phase == robot.all_contacts and all(
            bool(np.all(r.foot_violations(c.limits) <= 0)) for c, r in zip(robot.contacts, readings))
        torques.append(tau)
        pushes.append(sample.push_force)
        estimates.append(estimate.force * direction_vector(estimate.direction))
        sim.command(tau)
        sample = sim.step_period()
    return ClosedLoopRun(np.array(times), np.array(positions), np.array(velocities), np.array(torques),
                         np.array(pushes), np.array(estimates), tuple(phases), tuple(events), foot_ok, sample.fall)


def replay_bag(robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable, bag: Path,
               start: float = 1.0, tail: float = 2.0, cop_margin: float = 0.95) -> ClosedLoopRun:
    """Replay a push bag offline, its time zero at ``start`` s, running ``tail`` s past its end."""
    offset = int(round(start * 1e9))
    requests = tuple(r.shifted(offset) for r in load_push_schedule(bag))
    duration = requests[-1].stamp_ns * 1e-9 + tail
    return run_closed_loop(robot, impulse_table, constant_table, requests, duration, cop_margin)
