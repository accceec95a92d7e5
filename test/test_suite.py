"""
The whole node suite over real DDS, one process per node.

The shipped sagittal push bags and short lateral and 3-D scenarios (upright-LQR tables, built
here), and the mixed bag again with the nodes in one ``suite`` process and on the
SingleThreadedExecutor, are recovered, the run bag reads back with the independent rosbags reader,
the estimator meets its accuracy targets on every push, and the suite reproduces the offline twin
(core.control.closed_loop) to 1e-6, also with the simulator under the realistic robot profile.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.dynamics.profile import load_profile, NOMINAL, RobotProfile
from balance_ros.core.io import interfaces
from balance_ros.core.io.recording import (
    LATCHED_QOS, load_push_schedule, load_scenarios, offered_qos, write_scenario_bag,
)
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.push import PushKind
from balance_ros.core.parameters import foot_topics, table_path
from balance_ros.nodes.common import MATCHED_PUBLISHERS, MATCHED_SUBSCRIBERS
from balance_ros.nodes.suite import DEFAULT_NODES
from balance_ros.tools.demo import model_file, REPO, run_scenario, unmatched
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
import yaml

SAGITTAL_BAGS = ('impulse_series', 'constant_series', 'mixed_sequence')
# a few seconds of 1 kHz lockstep: both kinds of push, sideways, at the head and the leg
LATERAL_SHORT = {
    'scenarios': {'lateral_short': {
        'pushes': [{'kind': 'impulse', 'size': 5.0, 'height': 'head', 'direction': 'left',
                    'start': 0.1},
                   {'kind': 'constant', 'size': 15.0, 'height': 0.5, 'direction': 'right',
                    'start': 0.5, 'duration': 0.5}],
        'recovery': 0.3}},
}
SHORT_3D = {
    'scenarios': {'3d_short': {
        'pushes': [{'kind': 'impulse', 'size': 3.0, 'height': 'head',
                    'direction': 2.356194490192345, 'start': 0.1},
                   {'kind': 'constant', 'size': 8.0, 'height': 1.0, 'direction': 'left',
                    'start': 0.5, 'duration': 0.5}],
        'recovery': 0.3}},
}
"""A few seconds of the 3-D model at 1 kHz: an impulse backward-right at the head, a constant push
to the left at the torso."""
SHORT = {'lateral': LATERAL_SHORT, '3d': SHORT_3D}


@dataclass(frozen=True)
class Case:
    """One suite run: its model, bag, table files and what it recorded."""

    model: ContactRobot
    bag: Path
    tables: dict[PushKind, Path]
    run_bag: Path
    run: object
    summary: object
    problems: list[str]

    def loaded_tables(self) -> list[GainTable]:
        """Return the tables the suite ran on (impulse, constant)."""
        return [
            load_table(self.tables[kind], self.model)
            for kind in (PushKind.IMPULSE, PushKind.CONSTANT)
        ]


def _lqr_inputs(model_name: str, directory: Path) -> tuple[Path, dict[PushKind, Path]]:
    """
    Return the short bag of a contact model (SHORT).

    And upright-LQR tables (the optimised tables may not exist yet).
    """
    robot = load_robot(model_file(model_name))
    config = directory / f'{model_name}_short.yaml'
    config.write_text(yaml.safe_dump({**SHORT[model_name], 'model': str(robot.spec.path)}))
    (scenario,) = load_scenarios(config)
    bag = write_scenario_bag(scenario, directory / f'{model_name}_short', config.name)
    tables = {}
    for kind, table in upright_lqr_tables(robot).items():
        tables[kind] = directory / f'{model_name}_{kind.value}_lqr.json'
        table.save(tables[kind])
    return bag, tables


HOSTING = {
    '': {}, '_container': {'container': DEFAULT_NODES}, '_single_threaded': {'executor': 'single'}
}
"""How the nodes run: each in its own process on the default executor (EventsExecutor), all but
the player in the one-process ``suite``, each in its own process on the SingleThreadedExecutor."""
CASES = [('sagittal', b, '') for b in SAGITTAL_BAGS] + [
    (name, f'{name}_short', '') for name in SHORT] + [
    ('sagittal', 'mixed_sequence', hosting) for hosting in HOSTING if hosting]


@pytest.fixture(scope='module', params=CASES, ids=[bag + hosting for _, bag, hosting in CASES])
def case(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Case:
    """Run the suite of a model on one bag (lockstep), its nodes hosted as the case says."""
    model_name, bag_name, hosting = request.param
    output = tmp_path_factory.mktemp(bag_name)
    if model_name in SHORT:
        bag, tables = _lqr_inputs(model_name, output)
        tail = 0.5
    else:
        bag, tables = REPO / 'bags' / bag_name, {
            kind: REPO / table_path('sagittal', kind)
            for kind in PushKind
        }
        tail = 2.0
    run, summary, problems = run_scenario(bag, output, tail=tail, timeout=600.0, model=model_name,
                                          tables=tables, **HOSTING[hosting])
    return Case(load_robot(model_file(model_name)), bag, tables, output / 'run_bag', run, summary,
                problems)


def test_the_robot_recovers_and_nothing_fails(case: Case) -> None:
    """No fall, every node ran and stopped cleanly, every push of the bag was seen."""
    assert case.problems == [], case.problems
    assert not case.summary.fell
    requests = load_push_schedule(case.bag)
    assert len(case.summary.episodes) == sum(1 for r in requests if any(r.force))


def test_run_bag_reads_back_with_rosbags(case: Case) -> None:
    """
    Every suite topic with its type, one wrench topic per foot.

    One state, wrench per foot, truth and estimate per period.
    """
    with Reader(Path(case.run_bag)) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    feet = foot_topics(case.model)
    assert topics == interfaces.suite_topics(feet)
    assert len(feet) == len(case.model.contacts)
    states = counts[interfaces.JOINT_STATES]
    assert states > 500
    for topic in (*feet, interfaces.PUSH_APPLIED, interfaces.CLOCK):
        assert abs(counts[topic] - states) <= 1, (topic, counts[topic], states)
    # the estimator, scheduler and controller answer every state (the last may be cut by the
    # shutdown); the desired state is latched, with the same history of 1 s at 1 kHz, so a recorder
    # falling behind misses none of it either (a history of 100 lost 90 of 2929 at 1 kHz), and the
    # recorder reads it volatile (transient-local readers lost up to 20)
    for topic in (interfaces.PUSH_ESTIMATE, interfaces.DESIRED_STATE, interfaces.EFFORT_COMMANDS):
        assert states - 2 <= counts[topic] <= states + 2, (topic, counts[topic], states)
    assert offered_qos(interfaces.DESIRED_STATE).depth == LATCHED_QOS.depth


def test_estimator_meets_its_targets(case: Case) -> None:
    """Size within 5 %, height within 5 cm, direction within 5°, detection within 20 ms."""
    for episode in case.summary.episodes:
        assert episode.size_error < 0.05, episode
        assert episode.height_error < 0.05, episode
        assert episode.direction_error < math.radians(5.0), episode
        assert episode.detection_delay <= 0.020 + 1e-9, episode


def test_suite_matches_the_core_chain(case: Case) -> None:
    """
    Lockstep over DDS is deterministic and is exactly core.closed_loop's chain.

    Replaying the same bag offline (time zero where the player put it) gives the same joint
    trajectory.
    """
    assert_twin(case.run, case.model, case.loaded_tables(), case.bag)


def replay_start(run: object, bag: Path) -> float:
    """
    Sim time (s) at which the player put the bag's time zero.

    In a DDS run (from its first push).
    """
    first_push = run.push_time[np.flatnonzero(run.push_size > 0)[0]]
    return round(first_push - load_push_schedule(bag)[0].stamp_ns * 1e-9, 3)


def assert_twin(run: object, model: ContactRobot, tables: list[GainTable], bag: Path,
                profile: RobotProfile = NOMINAL) -> object:
    """
    Return the DDS run is core.closed_loop's replay.

    Of the same bag (time zero where the player put it, the same robot profile) to 1e-6: times,
    positions, and each joint state's effort, the command given 1 + actuation_delay periods before
    it. Returns the offline run.
    """
    from balance_ros.core.control.closed_loop import replay_bag

    offline = replay_bag(model, *tables, bag, start=replay_start(run, bag), tail=0.3,
                         profile=profile)
    common = min(len(offline.time), len(run.state_time))
    assert common > 0.9 * len(offline.time)
    np.testing.assert_allclose(run.state_time[:common], offline.time[:common], atol=1e-9)
    np.testing.assert_allclose(run.positions[:common], offline.positions[:common], atol=1e-6)
    shift = 1 + profile.actuation_delay
    np.testing.assert_allclose(run.efforts[shift:common], offline.torques[:common - shift],
                               atol=1e-6)
    return offline


def one_impulse_bag(directory: Path, name: str, start: float, recovery: float) -> Path:
    """
    Write a push bag of the sagittal model with one scenario.

    A 4 N·s forward head impulse at ``start``, then ``recovery`` s; returns its directory.
    """
    config = directory / f'{name}.yaml'
    push = {'kind': 'impulse', 'size': 4.0, 'height': 'head', 'direction': 'forward',
            'start': start}
    config.write_text(yaml.safe_dump({
        'model': str(model_file('sagittal')),
        'scenarios': {name: {'pushes': [push], 'recovery': recovery}},
    }))
    (scenario,) = load_scenarios(config)
    return write_scenario_bag(scenario, directory / name, config.name)


def test_realtime_mode_keeps_the_robot_up(tmp_path: Path) -> None:
    """
    Simulator and controller in real-time mode.

    (wall clock, no waiting: the controller commands every joint state at once with the newest
    schedule): a small head impulse is recovered, no node fails, and the simulator counts its
    periods and the late ones.  The physics is paced at a quarter of real time, so that the
    outcome does not hang on the machine keeping up with the loop (a CI run on a loaded machine
    fell at full speed; benchmarks/loop.py measures real time at full speed).
    """
    bag = one_impulse_bag(tmp_path, 'realtime_short', start=0.5, recovery=2.0)
    run, summary, problems = run_scenario(bag, tmp_path / 'run', tail=1.0, timeout=300.0,
                                          model='sagittal', mode='realtime',
                                          real_time_factor=0.25)
    assert problems == [] and not summary.fell, problems
    assert summary.loop[
        'periods'] > 100 and 0 <= summary.loop['late_periods'] <= summary.loop['periods']
    assert len(summary.episodes) == 1


def test_suite_matches_the_core_chain_under_the_realistic_profile(tmp_path: Path) -> None:
    """
    Under config/profiles/realistic.yaml.

    (noisy sensors, a delayed, rippling drive, a robot off its model) the lockstep suite is still
    exactly the offline twin run on the same profile, to 1e-6.
    """
    from balance_ros.core.control.closed_loop import replay_bag

    bag = one_impulse_bag(tmp_path, 'profiled_short', start=0.3, recovery=0.7)
    profile = REPO / 'config' / 'profiles' / 'realistic.yaml'
    tables = {kind: REPO / table_path('sagittal', kind) for kind in PushKind}
    run, _, problems = run_scenario(bag, tmp_path / 'run', tail=0.5, timeout=300.0,
                                    model='sagittal', tables=tables, profile=profile)
    assert not [p for p in problems if 'fell' not in p], problems
    model = load_robot(model_file('sagittal'))
    loaded = [load_table(tables[k], model) for k in (PushKind.IMPULSE, PushKind.CONSTANT)]
    offline = assert_twin(run, model, loaded, bag, load_profile(profile))
    ideal = replay_bag(model, *loaded, bag, start=replay_start(run, bag), tail=0.3)
    common = min(len(offline.time), len(ideal.time))
    assert np.max(np.abs(offline.positions[:common] -
                         ideal.positions[:common])) > 1e-4  # the profile matters


ESTIMATE, STATES = interfaces.PUSH_ESTIMATE, interfaces.JOINT_STATES
MATCHED = {
    'push_estimator': {MATCHED_SUBSCRIBERS + ESTIMATE: 2, MATCHED_PUBLISHERS + STATES: 0},
    'gain_scheduler': {MATCHED_PUBLISHERS + ESTIMATE: 1},
    'recorder': {MATCHED_PUBLISHERS + ESTIMATE: 1, MATCHED_PUBLISHERS + STATES: 0},
}
"""The estimate written to its two readers, both matched; no joint states written yet."""


@pytest.mark.parametrize(('name', 'key', 'count', 'problem'), [
    (None, None, None, None),
    ('push_estimator', MATCHED_SUBSCRIBERS + ESTIMATE, 1, 'push_estimator writes'),
    ('recorder', MATCHED_PUBLISHERS + ESTIMATE, 0, 'recorder reads'),
    ('recorder', None, None, 'no /diagnostics summary from recorder'),
])
def test_the_simulator_waits_for_both_sides_of_each_match(name: str | None, key: str | None,
                                                          count: int | None,
                                                          problem: str | None) -> None:
    """A writer short of its readers, a reader of no writer, or a silent node holds the start."""
    summaries = {node: dict(values) for node, values in MATCHED.items()}
    if key is not None:
        summaries[name][key] = count
    elif name is not None:
        del summaries[name]
    problems = unmatched({ESTIMATE: 2, STATES: 3}, summaries, list(MATCHED))
    if problem is None:
        assert problems == []
    else:
        assert len(problems) == 1 and problems[0].startswith(problem), problems
