"""
The suite's chain without DDS (core.closed_loop).

The shipped bags are recovered, and a push far beyond the tables is not (so the check can fail).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from balance_ros.core.control.closed_loop import (
    FixedGains, replay_bag, run_closed_loop, run_policy_loop, suite_scheduler,
)
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.control.safety import ControllerSettings
from balance_ros.core.control.scheduling import SchedulerSettings
from balance_ros.core.dynamics.profile import NOMINAL
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.io.recording import PushRequest
from balance_ros.core.model.push import PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.parameters import node_settings
from factory import robot
import numpy as np
import pytest


@pytest.fixture(scope='module')
def tables(repo_root: Path, sagittal_model: RobotModel) -> tuple[GainTable, GainTable]:
    """Return the shipped impulse and constant tables."""
    return tuple(load_table(repo_root / 'gain_tables' / f'sagittal_{k}.json', sagittal_model)
                 for k in ('impulse', 'constant'))


@pytest.mark.parametrize('bag', ['impulse_series', 'constant_series', 'mixed_sequence'])
def test_shipped_bags_are_recovered(repo_root: Path, sagittal_model: RobotModel, tables: tuple,
                                    bag: str) -> None:
    """No fall, at rest at the end, and the push the estimator saw follows the true one."""
    run = replay_bag(robot('sagittal'), *tables, repo_root / 'bags' / bag, tail=4.0)
    assert run.fall is None and run.recovered
    size = np.linalg.norm(run.push_force, axis=1)
    active = size > 5.0
    assert active.any()
    # the estimate lags by at most a period or two, so compare where the push has lasted a while
    steady = active & (np.linalg.norm(run.push_force - run.estimated_force, axis=1)
                       < 0.05 * size + 1.0)
    assert steady.sum() > 0.7 * active.sum()


def test_a_released_constant_push_keeps_the_centre_of_pressure_on_the_sole(
        tables: tuple) -> None:
    """
    A 25 N head push held 3 s, then released: the foot holds by the physical criterion.

    With the sagittal model's ``release_blend`` (config/tuning/sagittal.yaml); released at once
    (0), the no-push gains' hip torque swings within a period and the centre of pressure passes
    the toe (measured 40 ms after the release, by 6.2 % of the sole's bound on constant_series).
    """
    model = robot('sagittal')
    head = model.head_height()
    requests = (PushRequest.of(int(1e9), PushWrench(25.0, head, 0.0)),
                PushRequest.of(int(4e9), PushWrench(0.0, 0.0, 0.0)))
    settings = node_settings(SchedulerSettings, 'gain_scheduler', model, str(model.spec.path))
    assert settings.release_blend > 0
    held = {}
    for blend in (settings.release_blend, 0.0):
        scheduler = suite_scheduler(model, *tables, replace(settings, release_blend=blend))
        run = run_policy_loop(model, scheduler, requests, 4.5)
        assert run.fall is None
        held[blend] = run.foot_ok
    assert held == {settings.release_blend: True, 0.0: False}


def test_3d_chain_clips_on_the_loads_its_commands_leave(repo_root: Path) -> None:
    """
    A 16 N constant head push forward on the 3-D tables: the feet hold by the physical criterion.

    With the model's ``predict_foot_load`` (config/tuning/3d.yaml). On the measured loads alone,
    the first constant gains jump the knees' and hips' efforts, which unload both feet within the
    period while the ankles sit at their clip on the load before, and a centre of pressure passes
    a sole's end (3 ms into the push).
    """
    model = robot('3d')
    tables = [load_table(repo_root / 'gain_tables' / f'3d_{k}.json', model)
              for k in ('impulse', 'constant')]
    requests = (PushRequest.of(int(0.2e9), PushWrench(16.0, model.head_height(), 0.0)),)
    settings = node_settings(ControllerSettings, 'torque_controller', model, str(model.spec.path))
    assert settings.predict_foot_load
    held = {}
    for predict in (True, False):
        run = run_policy_loop(model, suite_scheduler(model, *tables), requests, 1.0,
                              controller=replace(settings, predict_foot_load=predict))
        assert run.fall is None
        held[predict] = run.foot_ok
    assert held == {True: True, False: False}


def test_3d_running_gate_serves_the_hypothesis_at_stake(repo_root: Path) -> None:
    """
    On the 3-D gates (config/tuning/3d.yaml) 26 and 40 N constant and 3.5 N·s head pushes hold.

    The constant pushes forward and at 3 pi/8, the impulse to the right, all by the physical
    criterion. The force estimate reads a step at 1.27 x its size in its first sample: at a 30 N
    gate the 26 N push passes it, runs 0.15 s on the impulse table with an upright target, and an
    ankle pitch leaves its limit; so does the 40 N push at 3 pi/8 at a 38 N gate, which the gate
    there (60 N) keeps on the constant table. At a 60 N gate to the right the impulse (35 N for
    0.1 s) runs on the constant table at its force, whose lean slips the left foot within 10 ms.
    """
    model = robot('3d')
    tables = [load_table(repo_root / 'gain_tables' / f'3d_{k}.json', model)
              for k in ('impulse', 'constant')]
    settings = node_settings(SchedulerSettings, 'gain_scheduler', model, str(model.spec.path))
    head = model.head_height()
    constant = (PushRequest.of(int(0.2e9), PushWrench(26.0, head, 0.0)),)
    oblique = (PushRequest.of(int(0.2e9), PushWrench(40.0, head, 3 * math.pi / 8)),)
    impulse = (PushRequest.of(int(0.2e9), PushWrench(35.0, head, math.pi / 2)),
               PushRequest.of(int(0.3e9), PushWrench(0.0, 0.0, 0.0)))

    def held(requests: tuple[PushRequest, ...], gates: tuple[float, ...]) -> bool:
        scheduler = suite_scheduler(model, *tables,
                                    replace(settings, running_constant_force=gates))
        run = run_policy_loop(model, scheduler, requests, 1.2)
        return run.fall is None and run.foot_ok

    gates = settings.running_constant_force
    assert held(constant, gates) and held(oblique, gates) and held(impulse, gates)
    assert not held(constant, (30.0,))
    assert not held(oblique, (38.0,))
    assert not held(impulse, (60.0,))


def test_a_push_beyond_the_tables_topples_the_robot(sagittal_model: RobotModel,
                                                    tables: tuple) -> None:
    """80 N at the head is beyond what any entry recovers: the run must report the fall."""
    requests = (PushRequest.of(int(1e9), PushWrench(80.0, sagittal_model.head_height(), 0.0)),)
    run = run_closed_loop(robot('sagittal'), *tables, requests, 5.0)
    assert run.fall is not None and not run.recovered


def test_drives_one_period_late_need_the_delay1_tables(
        repo_root: Path, sagittal_model: RobotModel, tables: tuple) -> None:
    """
    Recover a lagging robot's 5 N·s head impulse on the delay1 tables only.

    With the drives acting one control period after the command (profile ``actuation_delay`` 1),
    the impulse topples the robot on the shipped tables and is recovered on the tables optimised
    with that delay in their rollouts (config/optimize_sagittal_delay1.yaml).
    """
    model = robot('sagittal')
    head = model.head_height()
    requests = (PushRequest.of(int(1e9), PushWrench(50.0, head, 0.0)),
                PushRequest.of(int(1.1e9), PushWrench(0.0, 0.0, 0.0)))
    lagging = replace(NOMINAL, actuation_delay=1)
    delay1 = tuple(
        load_table(repo_root / 'gain_tables' / f'sagittal_delay1_{k}.json', sagittal_model)
        for k in ('impulse', 'constant'))
    assert run_closed_loop(model, *tables, requests, 7.0, profile=lagging).fall is not None
    run = run_closed_loop(model, *delay1, requests, 7.0, profile=lagging)
    assert run.recovered and run.foot_ok, run.fall


def test_a_run_is_judged_on_the_true_joints() -> None:
    """
    Standing under the fixed upright LQR with 0.05 rad/s.

    Of velocity noise the readings do not look at rest, the true joints do: the run is recovered.
    Without a profile truth and readings agree.
    """
    model = robot('sagittal')
    noisy = replace(NOMINAL, velocity_noise_revolute=0.05)
    run = run_policy_loop(model, FixedGains.upright_lqr(model), (), 3.0, profile=noisy)
    assert np.max(np.abs(run.velocities[-1])) > 0.05 and run.recovered
    exact = run_policy_loop(model, FixedGains.upright_lqr(model), (), 1.0)
    assert np.array_equal(exact.velocities, exact.true_velocities)
    assert np.array_equal(exact.positions, exact.true_positions)


@pytest.fixture(scope='module')
def lateral_tables() -> tuple[GainTable, GainTable]:
    """
    Return the lateral model's upright-LQR tables.

    (built in memory: the optimised ones come later).
    """
    tables = upright_lqr_tables(robot('lateral'))
    return tables[PushKind.IMPULSE], tables[PushKind.CONSTANT]


def test_lateral_chain_recovers_within_the_lqr_limits(lateral_tables: tuple) -> None:
    """
    The lateral model's chain.

    (two feet sensed, 7 efforts, u_d = the knees' upright force) recovers from a sideways head
    impulse and a sideways constant push at the leg, tracking them.
    """
    lateral = robot('lateral')
    head = lateral.head_height()
    requests = (PushRequest.of(int(0.3e9), PushWrench(50.0, head, -math.pi / 2)),
                PushRequest.of(int(0.4e9), PushWrench(0.0, 0.0, 0.0)),
                PushRequest.of(int(1.0e9), PushWrench(15.0, 0.5, math.pi / 2)),
                PushRequest.of(int(2.0e9), PushWrench(0.0, 0.0, 0.0)))
    run = run_closed_loop(lateral, *lateral_tables, requests, 3.5)
    assert run.fall is None and run.recovered
    assert run.torques.shape == (len(run.time), lateral.nu)
    knee = lateral.joint_names.index('left_knee')
    assert run.torques[0, knee] == pytest.approx(192.4, abs=0.1)
    size = np.linalg.norm(run.push_force, axis=1)
    active = size > 5.0
    steady = active & (np.linalg.norm(run.push_force - run.estimated_force, axis=1)
                       < 0.05 * size + 1.0)
    assert active.sum() > 1000 and steady.sum() > 0.9 * active.sum()
    assert abs(run.push_force[:, 0]).max() < 1e-12 and abs(
        run.push_force[:, 1]).max() == pytest.approx(50.0)


def test_lateral_push_beyond_the_lqr_topples_the_robot(lateral_tables: tuple) -> None:
    """
    40 N held at the head is far beyond the upright LQR's reach.

    The far foot lifts and the run reports the fall.
    """
    lateral = robot('lateral')
    requests = (PushRequest.of(int(0.3e9), PushWrench(40.0, lateral.head_height(), math.pi / 2)),)
    run = run_closed_loop(lateral, *lateral_tables, requests, 3.0)
    assert run.fall is not None and not run.recovered and not run.foot_ok
    assert any(event.startswith('lift_off:left_foot') for _, event in run.events)
