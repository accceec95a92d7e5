"""
Scoring the estimator on a run (core/io/run_analysis.push_episodes), on a synthetic record.

A push the estimator missed is reported missed: neither the next push's detection nor the held
size of the impulse before it is credited to it.
"""

from __future__ import annotations

import math

from pathlib import Path

from balance_ros.core.io.interfaces import ESTIMATE_FIELDS, KIND_CODES
from balance_ros.core.io.run_analysis import push_episodes, RunRecord, RunSummary, summarize
from balance_ros.core.model.push import PushKind
from balance_ros.tools.demo import print_summary
from factory import robot
import numpy as np
import pytest

PERIOD = 0.01
DURATION = 8.0


def _record(pushes: list[tuple[float, float, float]],
            estimates: list[tuple[float, float, PushKind, float, float]]) -> RunRecord:
    """
    Return a run of DURATION s at PERIOD with true head pushes and the estimator's answers.

    ``pushes``: (start, end, force N) forward; ``estimates``: (from, to, kind, size, force), each
    over [from, to), its onset at ``from`` (none elsewhere).
    """
    time = np.arange(0.0, DURATION, PERIOD)
    force = np.zeros((time.size, 3))
    for start, end, size in pushes:
        force[(time >= start - 1e-9) & (time < end - 1e-9), 0] = size
    field = ESTIMATE_FIELDS.index
    estimate = np.zeros((time.size, len(ESTIMATE_FIELDS)))
    estimate[:, field('stamp')] = time
    estimate[:, field('height')] = 1.4918
    for start, end, kind, size, current in estimates:
        rows = (time >= start - 1e-9) & (time < end - 1e-9)
        estimate[rows, field('kind')] = KIND_CODES[kind]
        estimate[rows, field('size')] = size
        estimate[rows, field('force')] = current
        estimate[rows, field('elapsed')] = time[rows] - start
    joints = np.zeros((time.size, 2))
    return RunRecord(('ankle', 'hip'), time, joints, joints, joints, time, force,
                     np.full(time.size, 1.4918), time, estimate, ())


def test_a_missed_push_is_not_credited_with_the_next_detection() -> None:
    """
    A 10 N push that is never seen has an infinite delay, not the 2.02 s to the next detection.

    The impulse after it, seen 20 ms in, is scored on its own estimate.
    """
    run = _record([(1.0, 2.0, 10.0), (3.0, 3.1, 30.0)],
                  [(3.02, 3.12, PushKind.IMPULSE, 3.0, 30.0),
                   (3.12, DURATION, PushKind.IMPULSE, 3.0, 0.0)])
    missed, seen = push_episodes(run)
    assert missed.detection_delay == math.inf
    assert missed.estimated_size == 0.0  # the estimated force over the push
    assert seen.detection_delay == np.float64(3.02) - 3.0
    assert seen.estimated_size == 3.0


def test_a_missed_impulse_is_not_scored_with_the_held_one() -> None:
    """
    The estimator still holds a 3 N·s impulse when a second one, unseen, comes: no size for it.

    Before, the held impulse's 3 N·s was reported as the second one's estimate (its true 5 N·s
    then 40 % off, instead of missed).
    """
    run = _record([(1.0, 1.1, 30.0), (4.0, 4.1, 50.0)],
                  [(1.02, 1.12, PushKind.IMPULSE, 3.0, 30.0),
                   (1.12, DURATION, PushKind.IMPULSE, 3.0, 0.0)])
    first, second = push_episodes(run)
    assert first.estimated_size == 3.0 and first.detection_delay < 0.05
    assert second.detection_delay == math.inf
    assert math.isnan(second.estimated_size) and math.isnan(second.size_error)


def test_the_demo_summary_says_missed(capsys: pytest.CaptureFixture) -> None:
    """balance-demo's summary prints a missed push as missed, a seen one with its delay."""
    run = _record([(1.0, 2.0, 10.0), (3.0, 3.1, 30.0)],
                  [(3.02, DURATION, PushKind.IMPULSE, 3.0, 30.0)])
    summary = RunSummary(DURATION, False, '', {}, {}, push_episodes(run), {}, [])
    print_summary(summary, robot('sagittal'), 'shipped', Path('run_bag'), Path('run.png'))
    rows = [line.split() for line in capsys.readouterr().out.splitlines()
            if line.strip().startswith(('1.00', '3.00'))]
    assert [row[1] for row in rows] == ['constant', 'impulse']
    assert rows[0][-1] == 'missed' and rows[1][-1] == '20.0ms'


def test_a_push_is_scored_until_the_robot_falls() -> None:
    """
    The estimates of a falling robot do not count for the push it fell under.

    A 20 N push read as 20 N until the ankle leaves its limits at 6.5 s, as 300 N after: sized
    20 N, not the 92 N of the whole push.  A push after the fall is no episode: it pushed a fallen
    robot (over DDS, the 25 and 30 N pushes of constant_series after the realistic robot fell were
    read 1391 % off, on the estimates of a robot on the ground).
    """
    run = _record([(5.0, 7.0, 20.0), (7.5, 7.6, 30.0)],
                  [(5.04, 6.5, PushKind.CONSTANT, 20.0, 20.0),
                   (6.5, 7.0, PushKind.CONSTANT, 300.0, 300.0)])
    run.positions[run.state_time >= 6.5 - 1e-9, 0] = -0.6
    summary = summarize(run, robot('sagittal'))
    assert summary.fell and '6.50' in summary.fall_reason
    (fell_under,) = summary.episodes
    assert fell_under.estimated_size == pytest.approx(20.0)
    assert push_episodes(run)[0].estimated_size == pytest.approx(91.8, abs=0.1)
    assert len(push_episodes(run)) == 2
