"""The whole node suite over real DDS, one process per node: the shipped push bags are
recovered, the run bag reads back with the independent rosbags reader, and the estimator
meets its accuracy targets on every push."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from balance_ros.core.io import interfaces
from balance_ros.core.io.recording import load_push_schedule
from balance_ros.tools.demo import REPO, run_scenario

BAGS = ("impulse_series", "constant_series", "mixed_sequence")
FOOT = interfaces.foot_wrench_topic("foot")


@pytest.fixture(scope="module", params=BAGS)
def scenario(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    """Run the suite on one shipped bag (lockstep)."""
    output = tmp_path_factory.mktemp(request.param)
    run, summary, problems = run_scenario(REPO / "bags" / request.param, output, tail=2.0, timeout=600.0)
    return request.param, output / "run_bag", run, summary, problems


def test_the_robot_recovers_and_nothing_fails(scenario: tuple) -> None:
    """No fall, every node ran and stopped cleanly, every push of the bag was seen."""
    name, _, _, summary, problems = scenario
    assert problems == [], problems
    assert not summary.fell
    requests = load_push_schedule(REPO / "bags" / name)
    assert len(summary.episodes) == sum(1 for r in requests if any(r.force))


def test_run_bag_reads_back_with_rosbags(scenario: tuple) -> None:
    """Every suite topic with its type; one state, wrench, truth and estimate per period."""
    _, bag, _, _, _ = scenario
    with Reader(Path(bag)) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert topics == interfaces.suite_topics([FOOT])
    states = counts[interfaces.JOINT_STATES]
    assert states > 500
    for topic in (FOOT, interfaces.PUSH_APPLIED, interfaces.CLOCK):
        assert abs(counts[topic] - states) <= 1, (topic, counts[topic], states)
    # the estimator and controller answer every state (the last may be cut by the shutdown)
    for topic in (interfaces.PUSH_ESTIMATE, interfaces.EFFORT_COMMANDS, interfaces.DESIRED_STATE):
        assert states - 2 <= counts[topic] <= states + 2, (topic, counts[topic], states)


def test_estimator_meets_its_targets(scenario: tuple) -> None:
    """Size within 5 %, height within 5 cm, detection within 20 ms, on every push."""
    _, _, _, summary, _ = scenario
    for episode in summary.episodes:
        assert episode.size_error < 0.05, episode
        assert episode.height_error < 0.05, episode
        assert episode.detection_delay <= 0.020 + 1e-9, episode


def test_suite_matches_the_core_chain(scenario: tuple) -> None:
    """Lockstep over DDS is deterministic and is exactly core.closed_loop's chain: replaying the
    same bag offline (time zero where the player put it) gives the same joint trajectory."""
    import numpy as np

    from balance_ros.core.control.closed_loop import replay_bag
    from balance_ros.core.control.gain_table import load_table
    from balance_ros.core.model.contact_robot import load_robot
    from balance_ros.core.model.robot import load_model

    name, _, run, summary, _ = scenario
    model = load_model(REPO / "urdf" / "sagittal.urdf")
    robot = load_robot(REPO / "config" / "models" / "sagittal.yaml")
    tables = [load_table(REPO / "gain_tables" / f"sagittal_{k}.json", model) for k in ("impulse", "constant")]
    first_request = load_push_schedule(REPO / "bags" / name)[0].stamp_ns * 1e-9
    first_push = run.push_time[np.flatnonzero(np.abs(run.push_force) > 0)[0]]
    start = round(first_push - first_request, 2)
    offline = replay_bag(robot, *tables, REPO / "bags" / name, start=start, tail=1.0)
    common = min(len(offline.time), len(run.state_time))
    np.testing.assert_allclose(run.state_time[:common], offline.time[:common], atol=1e-9)
    np.testing.assert_allclose(run.positions[:common], offline.positions[:common], atol=1e-6)
