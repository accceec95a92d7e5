"""
Recovery benchmark of a contact model (the lateral model).

The largest head push each controller recovers from, by both criteria, beside the model's reference
limits.

Controllers of the form u = clip(u_d − K(x − x_d)), from upright rest with the push at t = 0,
run on the simulation where feet lift and land (:func:`run_contact_loop`) over SETTLE_HORIZON,
each with the torque controller's clip (its ``predict_foot_load`` as the model's parameters give
it):

- ``lqr_upright``: the upright LQR on the constraint manifold, aimed at the push's equilibrium
  (upright for an impulse, the lean under a constant push);
- ``scheduled``: the gain tables' K, x_d and u_d for the push (the paper's setting: the push is
  known from its first instant);
- ``suite``: the node suite's chain with the push estimator in the loop (``closed_loop``).

Cases are sideways pushes at the head: ``impulse_left`` (α = −π/2, towards +y), ``impulse_right``
(α = +π/2), ``constant_left``, ``constant_right``.  Sizes are bisected as in the sagittal
benchmark (:func:`largest_passing`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.safety import ControllerSettings, foot_clip
from balance_ros.core.errors import EquilibriumError
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.optimization.benchmark import (
    CRITERIA, largest_passing, RESOLUTION, SETTLE_HORIZON, table_build_seconds, UPPER,
)
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.contact_rollout import ContactProblems
from balance_ros.core.parameters import node_settings
import numpy as np

CASES: dict[str, tuple[PushKind, float]] = {
    'impulse_left': (PushKind.IMPULSE, -math.pi / 2),
    'impulse_right': (PushKind.IMPULSE, math.pi / 2),
    'constant_left': (PushKind.CONSTANT, -math.pi / 2),
    'constant_right': (PushKind.CONSTANT, math.pi / 2),
}
"""Benchmark cases of the lateral model: push kind and direction, at the head."""
CONTROLLERS = ('lqr_upright', 'scheduled')
SUITE = 'suite'

Controller = Callable[[Push], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""(K, x_d, u_d) for a push; raises EquilibriumError when the controller has none."""


@dataclass(frozen=True, eq=False)
class ContactBench:
    """A contact model's rollouts, tables and controllers for the benchmark."""

    problems: ContactProblems
    tables: dict[PushKind, GainTable]
    controllers: dict[str, Controller]
    cop_margin: float | None
    load_response: np.ndarray | None
    """The torque controller's (``safety.foot_clip``: its ``predict_foot_load`` for this model)."""

    @property
    def head(self) -> float:
        """Height (m) of the head, where every benchmark push acts."""
        return self.problems.model.head_height()


def load_contact_bench(config_path: str | Path, cop_margin: float | None | str = 'config',
                       with_tables: bool = True) -> ContactBench:
    """
    Return the config's contact model, its shipped tables and the controllers.

    ``cop_margin``: the torque clip's margin ('config': the config's; None: actuator limits only).
    Without ``with_tables`` the tables are not loaded (they may not exist yet) and only
    ``lqr_upright`` is offered.
    """
    config = load_optimize_config(config_path)
    problems = config.problems()
    robot = problems.model
    tables = ({kind: load_table(config.table(kind).output, robot) for kind in PushKind}
              if with_tables else {})
    upright = problems.lqr(Push(PushKind.IMPULSE, 0.0, robot.head_height(), 0.0))

    def lqr_upright(push: Push) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        desired, effort, _ = problems.equilibrium(push)
        return upright, desired, effort

    def scheduled(push: Push) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        found = tables[push.kind].lookup(push.size, push.height, push.direction)
        return found.gains, found.desired, found.u_desired

    controllers: dict[str, Controller] = {'lqr_upright': lqr_upright}
    if with_tables:
        controllers['scheduled'] = scheduled
    margin = config.rollout.cop_margin if cop_margin == 'config' else cop_margin
    predict = node_settings(ControllerSettings, 'torque_controller', robot,
                            str(robot.spec.path)).predict_foot_load
    return ContactBench(problems, tables, controllers, margin,
                        foot_clip(problems.statics, margin, predict).load_response)


def recovers(bench: ContactBench, controller: Controller, push: Push, criterion: str) -> bool:
    """
    Whether the controller recovers from the push (at t = 0, from upright rest).

    By ``criterion``.
    """
    problems = bench.problems
    robot = problems.model
    try:
        gains, desired, effort = controller(push)
    except EquilibriumError:
        return False
    periods = int(round(SETTLE_HORIZON / robot.spec.control_period))
    profile = force_profile([push], robot.spec.control_period, periods)
    run = run_contact_loop(problems.statics.dynamics, gains, desired, effort, profile,
                           robot.push_point(push.height), problems.statics.upright.state,
                           bench.cop_margin, bench.load_response)
    return getattr(judge_contact_run(robot, run), criterion)


def suite_recovers(bench: ContactBench, push: Push, criterion: str) -> bool:
    """
    Whether the node suite's chain (estimator, scheduler, controller) recovers from the push.

    Started 1 s into the run and followed for SETTLE_HORIZON s.
    """
    from balance_ros.core.control.closed_loop import run_closed_loop
    from balance_ros.core.io.interfaces import PushWrench
    from balance_ros.core.io.recording import PushRequest
    start = 1.0
    requests = [
        PushRequest.of(int(start * 1e9), PushWrench(push.force, push.height, push.direction))
    ]
    if math.isfinite(push.length):
        requests.append(
            PushRequest.of(int(round((start + push.length) * 1e9)), PushWrench(0.0, 0.0, 0.0)))
    run = run_closed_loop(bench.problems.model,
                          bench.tables[PushKind.IMPULSE], bench.tables[PushKind.CONSTANT],
                          tuple(requests), start + SETTLE_HORIZON, bench.cop_margin)
    return run.recovered if criterion == 'paper' else run.recovered and run.foot_ok


def push_limit(bench: ContactBench, kind: PushKind, direction: float, controller: str,
               criterion: str, resolution: float) -> float:
    """
    Return the largest head push of ``kind`` in ``direction`` that one controller recovers from.

    ``controller`` is one of ``bench.controllers`` or SUITE; bisected to ``resolution`` (N·s, N)
    by :func:`largest_passing` up to UPPER.
    """
    def ok(size: float) -> bool:
        push = Push(kind, size, bench.head, direction)
        if controller == SUITE:
            return suite_recovers(bench, push, criterion)
        return recovers(bench, bench.controllers[controller], push, criterion)

    return largest_passing(ok, resolution, UPPER[kind])


def case_limits(bench: ContactBench, case: str, controller: str) -> dict[str, float]:
    """Largest recovered head push of one case by one controller (or SUITE), by each criterion."""
    kind, direction = CASES[case]
    return {
        criterion: push_limit(bench, kind, direction, controller, criterion, RESOLUTION[kind])
        for criterion in CRITERIA
    }


def run_contact_benchmark(
    config_path: str | Path, cases: Iterable[str] = tuple(CASES),
    controllers: Iterable[str] = (*CONTROLLERS, SUITE),
    progress: Callable[[], None] = lambda: None, cop_margin: float | None | str = 'config',
) -> dict[str, Any]:
    """
    ``{case: {controller: {criterion: size}}, "table_build_seconds": s}``.

    For a contact model.
    """
    cases, controllers = list(cases), list(controllers)
    unknown = (set(cases) - set(CASES)) | (set(controllers) - {*CONTROLLERS, SUITE})
    if unknown:
        raise ValueError(f'unknown case(s) or controller(s) {sorted(unknown)}')
    bench = load_contact_bench(config_path, cop_margin)
    result: dict[str, Any] = {}
    for case in cases:
        result[case] = {}
        for controller in controllers:
            result[case][controller] = case_limits(bench, case, controller)
            progress()
    result['table_build_seconds'] = table_build_seconds(bench.tables.values())
    return result
