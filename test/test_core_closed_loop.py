"""The suite's chain without DDS (core.closed_loop): the shipped bags are recovered, and a
push far beyond the tables is not (so the check can fail)."""

from __future__ import annotations

from pathlib import Path

import pytest

from balance_ros.core.control.closed_loop import replay_bag, run_closed_loop
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.io.interfaces import PushWrench
from factory import robot
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.io.recording import PushRequest


@pytest.fixture(scope="module")
def tables(repo_root: Path, sagittal_model: RobotModel) -> tuple[GainTable, GainTable]:
    """The shipped impulse and constant tables."""
    return tuple(load_table(repo_root / "gain_tables" / f"sagittal_{k}.json", sagittal_model)
                 for k in ("impulse", "constant"))


@pytest.mark.parametrize("bag", ["impulse_series", "constant_series", "mixed_sequence"])
def test_shipped_bags_are_recovered(repo_root: Path, sagittal_model: RobotModel, tables: tuple, bag: str) -> None:
    """No fall, at rest at the end, and the push the estimator saw follows the true one."""
    run = replay_bag(robot('sagittal'), *tables, repo_root / "bags" / bag, tail=4.0)
    assert run.fall is None and run.recovered
    active = abs(run.push_force) > 5.0
    assert active.any()
    # the estimate lags by at most a period or two, so compare where the push has lasted a while
    steady = active & (abs(run.push_force - run.estimated_force) < 0.05 * abs(run.push_force) + 1.0)
    assert steady.sum() > 0.7 * active.sum()


def test_a_push_beyond_the_tables_topples_the_robot(sagittal_model: RobotModel, tables: tuple) -> None:
    """80 N at the head is beyond what any entry recovers: the run must report the fall."""
    requests = (PushRequest.of(int(1e9), PushWrench(80.0, sagittal_model.head_height(), 0.0)),)
    run = run_closed_loop(robot('sagittal'), *tables, requests, 5.0)
    assert run.fall is not None and not run.recovered
