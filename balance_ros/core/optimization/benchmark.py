"""Recovery benchmark: the largest push each controller recovers from, by both criteria.

Three controllers of the form τ = clip(−K(x − x_d)) are compared on sagittal pushes at the
head, starting from upright rest with the push beginning at t = 0:

- ``lqr_upright``: the upright LQR gains; x_d is upright for an impulse and the push's
  zero-torque lean for a constant push;
- ``lqr_equilibrium``: LQR designed at each push's own equilibrium (the upright LQR for an
  impulse, whose equilibrium is upright);
- ``scheduled``: the gain tables' K and x_d looked up for the push (paper II-C).

A controller that has no gains for a push (no equilibrium within the joint limits) counts
as not recovering from it.  Rollouts run over SETTLE_HORIZON so that "at rest at the end"
is judged well after the push response.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from balance_ros.core.control.closed_loop import run_closed_loop
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.errors import ConfigError, EquilibriumError, TableError
from balance_ros.core.optimization.evaluation import judge
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.model.push import Push, PushKind, force_profile
from balance_ros.core.io.recording import PushRequest
from balance_ros.core.optimization.rollout import RolloutFactory, Trajectory

SETTLE_HORIZON = 6.0
"""Rollout length (s) of the benchmark, long enough to judge that the robot came to rest."""
CASES: dict[str, tuple[PushKind, float]] = {
    "impulse_forward": (PushKind.IMPULSE, 0.0),
    "impulse_backward": (PushKind.IMPULSE, math.pi),
    "constant_forward": (PushKind.CONSTANT, 0.0),
    "constant_backward": (PushKind.CONSTANT, math.pi),
}
"""Benchmark cases: push kind and direction (0 forward, π backward), all at the head."""
CONTROLLERS = ("lqr_upright", "lqr_equilibrium", "scheduled")
SUITE = "suite"
"""The node suite's chain with the push estimator in the loop (core.closed_loop), reported beside
the three controllers: "scheduled" knows the push from its first instant, the suite must
detect and classify it first."""
CRITERIA = ("paper", "physical")
RESOLUTION = {PushKind.IMPULSE: 0.1, PushKind.CONSTANT: 0.5}
"""Bisection resolution: N·s for impulses, N for constant pushes."""
UPPER = {PushKind.IMPULSE: 30.0, PushKind.CONSTANT: 120.0}
"""Largest push size scanned; well above every reference limit."""
COARSE_STEPS = 10
"""The coarse scan steps by this many resolutions (1 N·s, 5 N)."""


class Controller(Protocol):
    """Gains and desired state for a push."""

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        """(K, x_d) for ``push``; raises EquilibriumError when the controller has none."""


def push_equilibrium(model: RobotModel, push: Push) -> tuple[np.ndarray, np.ndarray]:
    """Desired state and held force of a push: upright and no force for an impulse,
    the zero-torque lean under the push's force for a constant push."""
    if push.kind is PushKind.IMPULSE:
        return np.zeros(model.nx), np.zeros(3)
    force = push.world_force()
    lean = equilibrium(model, force, model.push_point(push.height))
    return np.concatenate([lean, np.zeros(model.nq)]), force


class UprightLqr:
    """Fixed upright LQR gains, aimed at the push's equilibrium."""

    def __init__(self, factory: RolloutFactory) -> None:
        self.factory = factory
        model = factory.model
        self.gains = lqr_gains(factory, np.zeros(model.nx), np.zeros(3), model.push_point(model.head_height()))

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        return self.gains, push_equilibrium(self.factory.model, push)[0]


class EquilibriumLqr(UprightLqr):
    """LQR designed at each push's equilibrium."""

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        if push.kind is PushKind.IMPULSE:
            return super().__call__(push)
        desired, force = push_equilibrium(self.factory.model, push)
        return lqr_gains(self.factory, desired, force, self.factory.model.push_point(push.height)), desired


class Scheduled:
    """Gain-table lookup: the impulse table for impulses, the constant table for constant pushes."""

    def __init__(self, tables: dict[PushKind, GainTable]) -> None:
        self.tables = tables

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        found = self.tables[push.kind].lookup(push.size, push.height, push.direction)
        return found.gains, found.desired


def run_push(factory: RolloutFactory, controller: Controller, push: Push) -> Trajectory:
    """Roll out ``controller`` over the factory's horizon from upright rest, the push moved to t = 0."""
    model, st = factory.model, factory.settings
    push = replace(push, start=0.0)
    gains, desired = controller(push)
    profile = force_profile([push], st.control_period, st.periods)
    return factory.simulate(gains, desired, np.zeros(model.nx), profile, model.push_point(push.height))


def recovers(factory: RolloutFactory, controller: Controller, push: Push, criterion: str) -> bool:
    """Whether the robot recovers from ``push`` by ``criterion`` ('paper' or 'physical')."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, not {criterion!r}")
    try:
        trajectory = run_push(factory, controller, push)
    except EquilibriumError:
        return False
    return getattr(judge(factory.model, trajectory), criterion)


def largest_recovered(
    factory: RolloutFactory, controller: Controller, kind: PushKind, height: float, direction: float,
    criterion: str, resolution: float, upper: float,
) -> float:
    """The largest recovered push size, to ``resolution``.

    Sizes are scanned upward on a coarse grid (the resolution, then every COARSE_STEPS
    resolutions: 1 N·s / 5 N at the default resolutions) up to ``upper`` until the first
    push that does not recover by ``criterion``; the last success and that failure are then
    bisected on multiples of the resolution.  The result v is the largest push such that
    every coarse-grid push below it recovered and the bisection bracket closes: v recovers,
    v + resolution does not.  Recovery need not be monotonic in size, so a larger push
    above the first failure may recover too; it is not counted.  Returns 0 when the
    smallest push fails and the largest grid size when nothing up to ``upper`` fails.
    """
    return largest_passing(
        lambda size: recovers(factory, controller, Push(kind, size, height, direction), criterion),
        resolution, upper,
    )


def largest_passing(ok: Callable[[float], bool], resolution: float, upper: float) -> float:
    """Coarse upward scan, then bisection, of a size predicate (see :func:`largest_recovered`)."""
    def size(units: int) -> float:
        return round(units * resolution, 9)

    top = int(math.floor(upper / resolution + 1e-9))
    grid = sorted({1, *range(COARSE_STEPS, top + 1, COARSE_STEPS), top})
    success = 0
    for units in grid:
        if not ok(size(units)):
            failure = units
            break
        success = units
    else:
        return size(success)
    while failure - success > 1:
        middle = (success + failure) // 2
        if ok(size(middle)):
            success = middle
        else:
            failure = middle
    return size(success)


def suite_recovers(bench: Bench, push: Push, criterion: str) -> bool:
    """Whether the node suite's chain (estimator, scheduler, controller; core.closed_loop)
    recovers from the push, started 1 s into the run and followed for SETTLE_HORIZON s."""
    start = 1.0
    requests = [PushRequest.of(int(start * 1e9), PushWrench(push.force, push.height, push.direction))]
    if math.isfinite(push.length):
        requests.append(PushRequest.of(int(round((start + push.length) * 1e9)), PushWrench(0.0, 0.0, 0.0)))
    run = run_closed_loop(bench.robot, bench.tables[PushKind.IMPULSE], bench.tables[PushKind.CONSTANT],
                          tuple(requests), start + SETTLE_HORIZON, bench.factory.settings.cop_margin)
    return run.recovered if criterion == "paper" else run.recovered and run.foot_ok


@dataclass(frozen=True, eq=False)
class Bench:
    """What a benchmark run needs: the long-horizon rollout factory, the tables, the controllers."""

    factory: RolloutFactory
    tables: dict[PushKind, GainTable]
    controllers: dict[str, Controller]
    robot: ContactRobot
    """The same robot as the node suite runs it (its model file), for the suite column."""

    @property
    def head(self) -> float:
        """Height (m) of the head, where every benchmark push acts."""
        return self.factory.model.head_height()


def load_bench(config_path: str | Path) -> Bench:
    """The config's model, rollout settings (horizon SETTLE_HORIZON) and shipped tables."""
    config = load_optimize_config(config_path)
    model = config.load_model()
    factory = RolloutFactory(model, replace(config.rollout, horizon=SETTLE_HORIZON))
    tables = {kind: load_table(config.table(kind).output, model) for kind in PushKind}
    controllers: dict[str, Controller] = {
        "lqr_upright": UprightLqr(factory), "lqr_equilibrium": EquilibriumLqr(factory), "scheduled": Scheduled(tables),
    }
    return Bench(factory, tables, controllers, _suite_robot(config.path, model))


def _suite_robot(config_path: Path, model: RobotModel) -> ContactRobot:
    """The node suite's model file of the config's robot: ``models/<robot name>.yaml`` beside the config."""
    robot = load_robot(Path(config_path).parent / "models" / f"{model.name}.yaml")
    if robot.checksum != model.checksum:
        raise ConfigError(f"{robot.spec.path}: its URDF {robot.spec.urdf} is not the config's {model.urdf_path}")
    return robot


def case_limits(bench: Bench, case: str, controller: str) -> dict[str, float]:
    """Largest recovered head push of one case by one controller (or SUITE), by each criterion."""
    kind, direction = CASES[case]
    if controller == SUITE:
        return {
            criterion: largest_passing(
                lambda size: suite_recovers(bench, Push(kind, size, bench.head, direction), criterion),
                RESOLUTION[kind], UPPER[kind],
            )
            for criterion in CRITERIA
        }
    return {
        criterion: largest_recovered(
            bench.factory, bench.controllers[controller], kind, bench.head, direction, criterion,
            RESOLUTION[kind], UPPER[kind],
        )
        for criterion in CRITERIA
    }


def table_build_seconds(tables: Iterable[GainTable]) -> float:
    """How long the tables took to build: the sum of their provenance 'build_seconds'.

    One balance-optimize run building several tables records its whole wall time in each
    of them, so each run (config checksum and build time) is counted once.
    """
    runs = {}
    for table in tables:
        if "build_seconds" not in table.provenance:
            raise TableError(f"{table.path}: provenance has no 'build_seconds'")
        seconds = float(table.provenance["build_seconds"])
        runs[(table.provenance.get("config_sha256"), seconds)] = seconds
    return round(sum(runs.values()), 1)


def run_benchmark(
    config_path: str | Path, cases: Iterable[str] = tuple(CASES), progress: Callable[[], None] = lambda: None,
) -> dict[str, Any]:
    """The benchmark result: ``{case: {controller: {criterion: size}}, "table_build_seconds": s}``.

    ``cases`` picks a subset of CASES; ``progress`` is called once per (case, controller).
    """
    cases = list(cases)
    unknown = set(cases) - set(CASES)
    if unknown:
        raise ValueError(f"unknown benchmark case(s) {sorted(unknown)}; known: {list(CASES)}")
    bench = load_bench(config_path)
    result: dict[str, Any] = {}
    for case in cases:
        result[case] = {}
        for controller in (*CONTROLLERS, SUITE):
            result[case][controller] = case_limits(bench, case, controller)
            progress()
    result["table_build_seconds"] = table_build_seconds(bench.tables.values())
    return result
