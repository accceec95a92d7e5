"""
The node suite's control chain without DDS: simulator → estimator → scheduler → controller.

The scheduling step is pluggable (:class:`SchedulePolicy`): the suite's :class:`GainScheduler`
(:func:`run_closed_loop`), or, for benchmarks in the suite's own simulator
(:func:`run_policy_loop`), :class:`FixedGains` (the upright LQR whatever the estimate) and
:class:`Oracle` (the scheduler told the true push from its start instead of the estimate).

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
from typing import Protocol

from balance_ros.core.control.gain_table import GainTable
from balance_ros.core.control.lqr_tables import upright_lqr
from balance_ros.core.control.safety import ControllerSettings, foot_clip
from balance_ros.core.control.scheduling import GainScheduler, SchedulerSettings, TableSchedule
from balance_ros.core.dynamics.profile import NOMINAL, RobotProfile
from balance_ros.core.dynamics.simulation import Simulation, SimulatorSettings
from balance_ros.core.estimation.observer import EstimatorSettings, PushEstimator
from balance_ros.core.io.interfaces import PushEstimate, PushWrench
from balance_ros.core.io.recording import load_push_schedule, PushRequest
from balance_ros.core.io.run_analysis import RunRecord
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.push import direction_vector, Push, PushKind
from balance_ros.core.optimization.evaluation import SETTLE_DRIFT, SETTLE_VELOCITY, SETTLE_WINDOW
from balance_ros.core.optimization.statics import Statics
from balance_ros.core.parameters import node_settings, sensor_node_settings
import numpy as np


@dataclass(frozen=True)
class ClosedLoopRun:
    """
    Per-period traces of an offline run (model joint order, ``n`` periods).

    ``positions``, ``velocities``, ``torques`` (n × nu; positions and velocities as the joint
    states read them, so with a robot profile's noise and quantisation); ``true_positions``,
    ``true_velocities`` (n × nu) the joints as they are, which judge the run; ``push_force`` and
    ``estimated_force`` (n × 3, world) the true and the estimated push, ``push_moment`` (n × 3) the
    true push's moment about the sole origin; ``estimates`` (n × ``interfaces.ESTIMATE_FIELDS``)
    the estimator's outputs; ``phases`` the feet on the ground at each period start; ``events`` the
    contact events (time, event); ``foot_ok`` whether every foot stayed on the ground, in its
    friction cone, with its centre of pressure on its sole.
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    true_positions: np.ndarray
    true_velocities: np.ndarray
    torques: np.ndarray
    push_force: np.ndarray
    estimated_force: np.ndarray
    push_moment: np.ndarray
    estimates: np.ndarray
    phases: tuple[Phase, ...]
    events: tuple[tuple[float, str], ...]
    foot_ok: bool
    fall: str | None

    @property
    def recovered(self) -> bool:
        """
        No fall, and at rest at the end.

        (evaluation's settle test, on the true joint states: a sensor's noise does not make a robot
        at rest move).
        """
        if self.fall is not None:
            return False
        window = self.time >= self.time[-1] - SETTLE_WINDOW
        drift = np.max(np.abs(self.true_positions[window] - self.true_positions[-1]))
        return bool(
            np.max(np.abs(self.true_velocities[-1])) <= SETTLE_VELOCITY and drift <= SETTLE_DRIFT)

    def record(self, joints: tuple[str, ...]) -> RunRecord:
        """
        Return the run as a recorded run.

        Of the suite (``joints``: the model's joint order; the efforts are the commands), so that
        ``run_analysis`` judges it (e.g. ``push_episodes``).
        """
        heights = np.array([
            PushWrench.from_wrench(f, m).height for f, m in zip(self.push_force, self.push_moment)
        ])
        return RunRecord(joints, self.time, self.positions, self.velocities, self.torques,
                         self.time, self.push_force, heights, self.time, self.estimates, ())


class SchedulePolicy(Protocol):
    """
    The scheduling step of the chain.

    The gains, desired state and efforts for the next period.
    """

    def rest(self) -> TableSchedule:
        """Return the schedule of the first period, before any estimate."""

    def schedule(self, estimate: PushEstimate) -> TableSchedule:
        """Return the schedule for the period after this estimate's."""


class FixedGains:
    """One schedule whatever the estimate."""

    def __init__(self, fixed: TableSchedule) -> None:
        self.fixed = fixed

    @classmethod
    def upright_lqr(cls, robot: ContactRobot) -> FixedGains:
        """
        Return the upright LQR (:func:`lqr_tables.upright_lqr`).

        x_d = 0 (upright), u_d the upright efforts.
        """
        gains, efforts, stable = upright_lqr(robot)
        return cls(
            TableSchedule(gains, np.zeros(robot.nx), efforts, PushKind.IMPULSE, 0.0,
                          robot.head_height(), 0.0, (), stable, stable, 'fixed upright LQR'))

    def rest(self) -> TableSchedule:
        return self.fixed

    def schedule(self, estimate: PushEstimate) -> TableSchedule:
        return self.fixed


class Oracle:
    """
    A gain scheduler told the true push instead of the estimate.

    The table lookup for ``push`` (its ``start`` in s of sim time) from the period it starts, the
    no-push schedule before (``scheduler`` knowing the push's kind: no running gate).
    """

    def __init__(self, scheduler: GainScheduler, push: Push) -> None:
        self.scheduler = scheduler.knowing_the_kind()
        self.push = push
        self.lead = scheduler.model.spec.control_period
        """A schedule applies one period after its estimate's stamp."""

    def rest(self) -> TableSchedule:
        return self.scheduler.rest()

    def schedule(self, estimate: PushEstimate) -> TableSchedule:
        return self.scheduler.schedule(true_estimate(self.push, estimate.stamp + self.lead))


def true_estimate(push: Push, time: float) -> PushEstimate:
    """
    Return what a perfect estimator would say about ``push`` at ``time`` (s).

    No push before it starts; its kind, size, height and direction from then, with its force while
    it acts (0 once an impulse has ended) and the impulse delivered so far.
    """
    elapsed = time - push.start
    if elapsed < -1e-9:
        return PushEstimate(time, None, 0.0, push.height, push.direction, 0.0, 0.0, 0.0)
    acting = elapsed < push.length - 1e-9
    return PushEstimate(time, push.kind, push.size, push.height, push.direction,
                        push.force if acting else 0.0,
                        push.force * min(max(elapsed, 0.0), push.length), max(elapsed, 0.0))


def suite_scheduler(robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable,
                    settings: SchedulerSettings | None = None,
                    profile: RobotProfile = NOMINAL) -> GainScheduler:
    """
    Return the suite's gain scheduler on these tables.

    With the model's settings set for ``profile``'s sensors
    (:func:`parameters.sensor_node_settings`) unless ``settings``.
    """
    return GainScheduler(
        robot, settings or sensor_node_settings(SchedulerSettings, 'gain_scheduler', robot,
                                                str(robot.spec.path), profile),
        impulse_table, constant_table)


def run_closed_loop(
    robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable,
    requests: tuple[PushRequest, ...], duration: float, cop_margin: float = 0.95,
    estimator: EstimatorSettings | None = None, scheduler: SchedulerSettings | None = None,
    profile: RobotProfile = NOMINAL,
) -> ClosedLoopRun:
    """
    Run the chain for ``duration`` seconds with push requests (stamps in ns of sim time).

    Every node's settings are the model's (:func:`parameters.node_settings`, as the generated
    parameter files give them), the estimator's and scheduler's set for the profile's sensors
    (:func:`parameters.sensor_node_settings`, as ``tools.demo.run_scenario`` sets the nodes);
    ``estimator`` and ``scheduler`` replace those two.
    The simulated robot is ``profile``'s (the simulator node's ``profile`` parameter); the traces
    are what its sensors read.
    """
    return run_policy_loop(
        robot, suite_scheduler(robot, impulse_table, constant_table, scheduler, profile),
        requests, duration, cop_margin, estimator, profile)


def run_policy_loop(robot: ContactRobot, policy: SchedulePolicy, requests: tuple[PushRequest, ...],
                    duration: float, cop_margin: float = 0.95,
                    estimator: EstimatorSettings | None = None, profile: RobotProfile = NOMINAL,
                    controller: ControllerSettings | None = None) -> ClosedLoopRun:
    """
    :func:`run_closed_loop` with ``policy``.

    As the scheduling step (the estimator still runs and its estimates are the policy's input and
    the run's ``estimated_force``). The clip is the torque controller's (``safety.foot_clip`` with
    ``cop_margin``), whose ``predict_foot_load`` is the model's parameter, or ``controller``'s.
    """
    model_file = str(robot.spec.path)
    sim = Simulation(robot, node_settings(SimulatorSettings, 'simulator', robot, model_file),
                     profile)
    push_estimator = PushEstimator(robot, estimator or sensor_node_settings(
        EstimatorSettings, 'push_estimator', robot, model_file, profile))
    for request in requests:
        sim.request(request.stamp_ns * 1e-9, request.force, request.torque)
    times, positions, velocities, true_positions, true_velocities, torques = [], [], [], [], [], []
    phases, events = [], []
    pushes, moments, estimates, outputs = [], [], [], []
    controller = controller or node_settings(ControllerSettings, 'torque_controller', robot,
                                             model_file)
    clip = foot_clip(Statics(robot), cop_margin, controller.predict_foot_load)
    previous = None
    foot_ok = True
    sample = sim.sample()
    schedule = policy.rest()
    while sample.time < duration - 1e-9 and sample.fall is None:
        readings = [sample.reactions[c.name] for c in robot.contacts]
        state = np.concatenate([sample.position, sample.velocity])
        tau = clip.command(schedule, state, np.array([r.normal for r in readings]), previous)
        previous = tau
        estimate = push_estimator.update(sample.time, sample.position, sample.velocity,
                                         sample.effort,
                                         [np.concatenate([r.force, r.moment]) for r in readings])
        schedule = policy.schedule(estimate)
        times.append(sample.time)
        positions.append(sample.position)
        velocities.append(sample.velocity)
        true_position, true_velocity = sim.true_joint_state()
        true_positions.append(true_position)
        true_velocities.append(true_velocity)
        phases.append(sample.phase)
        events += sample.events
        foot_ok &= sample.phase == robot.all_contacts and all(
            bool(np.all(r.foot_violations(c.limits) <= 0))
            for c, r in zip(robot.contacts, readings))
        torques.append(tau)
        pushes.append(sample.push_force)
        moments.append(sample.push_moment)
        outputs.append(estimate.to_array())
        estimates.append(estimate.force * direction_vector(estimate.direction))
        sim.command(tau)
        sample = sim.step_period()
    return ClosedLoopRun(np.array(times), np.array(positions), np.array(velocities),
                         np.array(true_positions), np.array(true_velocities), np.array(torques),
                         np.array(pushes), np.array(estimates), np.array(moments),
                         np.array(outputs), tuple(phases), tuple(events), foot_ok, sample.fall)


def replay_bag(robot: ContactRobot, impulse_table: GainTable, constant_table: GainTable, bag: Path,
               start: float = 1.0, tail: float = 2.0, cop_margin: float = 0.95,
               profile: RobotProfile = NOMINAL,
               estimator: EstimatorSettings | None = None) -> ClosedLoopRun:
    """
    Replay a push bag offline, its time zero at ``start`` s, running ``tail`` s past its end.

    On the robot of ``profile`` (``estimator`` as in :func:`run_closed_loop`).
    """
    offset = int(round(start * 1e9))
    requests = tuple(r.shifted(offset) for r in load_push_schedule(bag))
    duration = requests[-1].stamp_ns * 1e-9 + tail
    return run_closed_loop(robot, impulse_table, constant_table, requests, duration, cop_margin,
                           estimator, profile=profile)
