"""The whole node suite over real DDS, one process per node: the shipped sagittal push bags and a
short lateral scenario (upright-LQR tables, built here) are recovered, the run bag reads back with
the independent rosbags reader, the estimator meets its accuracy targets on every push, and the
suite reproduces the offline twin (core.control.closed_loop) to 1e-6."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.io import interfaces
from balance_ros.core.io.recording import load_push_schedule, load_scenarios, offered_qos, write_scenario_bag
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.push import PushKind
from balance_ros.core.parameters import foot_topics, table_path
from balance_ros.tools.demo import REPO, model_file, run_scenario

SAGITTAL_BAGS = ("impulse_series", "constant_series", "mixed_sequence")
LATERAL_SHORT = {  # a few seconds of 1 kHz lockstep: both kinds of push, sideways, at the head and the leg
    "scenarios": {"lateral_short": {
        "pushes": [{"kind": "impulse", "size": 5.0, "height": "head", "direction": "left", "start": 0.1},
                   {"kind": "constant", "size": 15.0, "height": 0.5, "direction": "right", "start": 0.5,
                    "duration": 0.5}],
        "recovery": 0.3}},
}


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
        """The tables the suite ran on (impulse, constant)."""
        return [load_table(self.tables[kind], self.model) for kind in (PushKind.IMPULSE, PushKind.CONSTANT)]


def _lateral_inputs(directory: Path) -> tuple[Path, dict[PushKind, Path]]:
    """The short lateral bag and upright-LQR tables (the optimised tables may not exist yet)."""
    robot = load_robot(model_file("lateral"))
    config = directory / "lateral_short.yaml"
    config.write_text(yaml.safe_dump({**LATERAL_SHORT, "model": str(robot.spec.path)}))
    (scenario,) = load_scenarios(config)
    bag = write_scenario_bag(scenario, directory / "lateral_short", config.name)
    tables = {}
    for kind, table in upright_lqr_tables(robot).items():
        tables[kind] = directory / f"lateral_{kind.value}_lqr.json"
        table.save(tables[kind])
    return bag, tables


@pytest.fixture(scope="module", params=[("sagittal", b) for b in SAGITTAL_BAGS] + [("lateral", "lateral_short")],
                ids=[*SAGITTAL_BAGS, "lateral_short"])
def case(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Case:
    """Run the suite of a model on one bag (lockstep)."""
    model_name, bag_name = request.param
    output = tmp_path_factory.mktemp(bag_name)
    if model_name == "lateral":
        bag, tables = _lateral_inputs(output)
        tail = 0.5
    else:
        bag, tables = REPO / "bags" / bag_name, {kind: REPO / table_path("sagittal", kind) for kind in PushKind}
        tail = 2.0
    run, summary, problems = run_scenario(bag, output, tail=tail, timeout=600.0, model=model_name, tables=tables)
    return Case(load_robot(model_file(model_name)), bag, tables, output / "run_bag", run, summary, problems)


def test_the_robot_recovers_and_nothing_fails(case: Case) -> None:
    """No fall, every node ran and stopped cleanly, every push of the bag was seen."""
    assert case.problems == [], case.problems
    assert not case.summary.fell
    requests = load_push_schedule(case.bag)
    assert len(case.summary.episodes) == sum(1 for r in requests if any(r.force))


def test_run_bag_reads_back_with_rosbags(case: Case) -> None:
    """Every suite topic with its type, one wrench topic per foot; one state, wrench per foot,
    truth and estimate per period."""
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
    # the estimator and controller answer every state (the last may be cut by the shutdown)
    for topic in (interfaces.PUSH_ESTIMATE, interfaces.EFFORT_COMMANDS):
        assert states - 2 <= counts[topic] <= states + 2, (topic, counts[topic], states)
    # the scheduler too, but its desired state is latched with a history of one (a late controller
    # gets the current one): a recorder falling behind may miss some, at most 20 ms of sim time's
    # worth (2 at 100 Hz, as the other topics; 20 at 1 kHz)
    lost = round(0.02 / case.model.spec.control_period)
    assert states - lost <= counts[interfaces.DESIRED_STATE] <= states + 2, (counts[interfaces.DESIRED_STATE], states)
    assert offered_qos(interfaces.DESIRED_STATE).depth == 1


def test_estimator_meets_its_targets(case: Case) -> None:
    """Size within 5 %, height within 5 cm, detection within 20 ms, on every push."""
    for episode in case.summary.episodes:
        assert episode.size_error < 0.05, episode
        assert episode.height_error < 0.05, episode
        assert episode.detection_delay <= 0.020 + 1e-9, episode


def test_suite_matches_the_core_chain(case: Case) -> None:
    """Lockstep over DDS is deterministic and is exactly core.closed_loop's chain: replaying the
    same bag offline (time zero where the player put it) gives the same joint trajectory."""
    from balance_ros.core.control.closed_loop import replay_bag

    run = case.run
    first_request = load_push_schedule(case.bag)[0].stamp_ns * 1e-9
    first_push = run.push_time[np.flatnonzero(run.push_size > 0)[0]]
    start = round(first_push - first_request, 3)
    offline = replay_bag(case.model, *case.loaded_tables(), case.bag, start=start, tail=0.3)
    common = min(len(offline.time), len(run.state_time))
    assert common > 0.9 * len(offline.time)
    np.testing.assert_allclose(run.state_time[:common], offline.time[:common], atol=1e-9)
    np.testing.assert_allclose(run.positions[:common], offline.positions[:common], atol=1e-6)
    np.testing.assert_allclose(run.efforts[1:common], offline.torques[:common - 1], atol=1e-6)


def test_realtime_mode_keeps_the_robot_up(tmp_path: Path) -> None:
    """Simulator and controller in real-time mode (wall clock, no waiting: the controller commands
    every joint state at once with the newest schedule): a small head impulse is recovered, no
    node fails, and the simulator counts its periods and the late ones."""
    config = tmp_path / "realtime.yaml"
    config.write_text(yaml.safe_dump({"model": str(model_file("sagittal")), "scenarios": {"realtime_short": {
        "pushes": [{"kind": "impulse", "size": 4.0, "height": "head", "direction": "forward", "start": 0.5}],
        "recovery": 2.0}}}))
    (scenario,) = load_scenarios(config)
    bag = write_scenario_bag(scenario, tmp_path / "realtime_short", config.name)
    run, summary, problems = run_scenario(bag, tmp_path / "run", tail=1.0, timeout=300.0, model="sagittal",
                                          mode="realtime")
    assert problems == [] and not summary.fell, problems
    assert summary.loop["periods"] > 100 and 0 <= summary.loop["late_periods"] <= summary.loop["periods"]
    assert len(summary.episodes) == 1
