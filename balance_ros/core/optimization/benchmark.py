"""
Recovery benchmark: the largest push each controller recovers from, by both criteria.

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

In the node suite's own simulator (core.control.closed_loop, where a robot profile applies) the
controllers of CLOSED_LOOP are measured too: the fixed upright LQR, the oracle scheduled and the
suite (:func:`closed_loop_limits`); :func:`mass_error_sweep` measures them against a signed
error of every link's mass.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
import functools
import math
from pathlib import Path
from typing import Any, Protocol

from balance_ros.core.control.closed_loop import (
    FixedGains, Oracle, run_policy_loop, SchedulePolicy, suite_scheduler,
)
from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.dynamics.profile import NOMINAL, RobotProfile, with_mass_error
from balance_ros.core.errors import ConfigError, EquilibriumError, TableError
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.io.recording import PushRequest
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.optimization.evaluation import judge
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory, Trajectory
import numpy as np

SETTLE_HORIZON = 6.0
"""Rollout length (s) of the benchmark, long enough to judge that the robot came to rest."""
CASES: dict[str, tuple[PushKind, float]] = {
    'impulse_forward': (PushKind.IMPULSE, 0.0),
    'impulse_backward': (PushKind.IMPULSE, math.pi),
    'constant_forward': (PushKind.CONSTANT, 0.0),
    'constant_backward': (PushKind.CONSTANT, math.pi),
}
"""Benchmark cases: push kind and direction (0 forward, π backward), all at the head."""
CONTROLLERS = ('lqr_upright', 'lqr_equilibrium', 'scheduled')
SUITE = 'suite'
"""The node suite's chain with the push estimator in the loop (core.closed_loop), reported beside
the three controllers: "scheduled" knows the push from its first instant, the suite must
detect and classify it first."""
CLOSED_LOOP = ('lqr_upright', 'scheduled', SUITE)
"""Controllers measured in the suite's simulator: the fixed upright LQR (x_d upright whatever the
push, :meth:`FixedGains.upright_lqr`), the oracle scheduled (the tables' lookup for the true push
from its start, :class:`Oracle`) and the suite (the estimator's push)."""
CRITERIA = ('paper', 'physical')
RESOLUTION = {PushKind.IMPULSE: 0.1, PushKind.CONSTANT: 0.5}
"""Bisection resolution: N·s for impulses, N for constant pushes."""
SWEEP_RESOLUTION = {PushKind.IMPULSE: 0.5, PushKind.CONSTANT: 2.5}
"""The mass-error sweep's coarser resolution (N·s, N): about 7 closed-loop runs (7 s simulated, 1
to 3 s on an idle core each) per limit."""
MASS_ERRORS = (-0.1, -0.05, 0.0, 0.05, 0.1)
"""Signed link-mass errors (fractions) of the sweep."""
SWEEP_CASES = ('impulse_forward', 'constant_forward')
"""Cases of the sweep."""
PUSH_START = 1.0
"""When (s) a closed-loop benchmark push starts: the estimator has settled on the standing
robot."""
UPPER = {PushKind.IMPULSE: 30.0, PushKind.CONSTANT: 120.0}
"""Largest push size scanned; well above every reference limit."""
COARSE_STEPS = 10
"""The coarse scan steps by this many resolutions (1 N·s, 5 N)."""


class Controller(Protocol):
    """Gains and desired state for a push."""

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        """(K, x_d) for ``push``; raises EquilibriumError when the controller has none."""


def push_equilibrium(model: RobotModel, push: Push) -> tuple[np.ndarray, np.ndarray]:
    """
    Desired state and held force of a push.

    Upright and no force for an impulse, the zero-torque lean under the push's force for a constant
    push.
    """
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
        self.gains = lqr_gains(factory, np.zeros(model.nx), np.zeros(3),
                               model.push_point(model.head_height()))

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        return self.gains, push_equilibrium(self.factory.model, push)[0]


class EquilibriumLqr(UprightLqr):
    """LQR designed at each push's equilibrium."""

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        if push.kind is PushKind.IMPULSE:
            return super().__call__(push)
        desired, force = push_equilibrium(self.factory.model, push)
        return lqr_gains(self.factory, desired, force,
                         self.factory.model.push_point(push.height)), desired


class Scheduled:
    """
    Gain-table lookup: the impulse table for impulses.

    The constant table for constant pushes.
    """

    def __init__(self, tables: dict[PushKind, GainTable]) -> None:
        self.tables = tables

    def __call__(self, push: Push) -> tuple[np.ndarray, np.ndarray]:
        found = self.tables[push.kind].lookup(push.size, push.height, push.direction)
        return found.gains, found.desired


def run_push(factory: RolloutFactory, controller: Controller, push: Push) -> Trajectory:
    """
    Roll out ``controller`` over the factory's horizon from upright rest.

    The push moved to t = 0.
    """
    model, st = factory.model, factory.settings
    push = replace(push, start=0.0)
    gains, desired = controller(push)
    profile = force_profile([push], st.control_period, st.periods)
    return factory.simulate(gains, desired, np.zeros(model.nx), profile,
                            model.push_point(push.height))


def recovers(factory: RolloutFactory, controller: Controller, push: Push, criterion: str) -> bool:
    """Whether the robot recovers from ``push`` by ``criterion`` ('paper' or 'physical')."""
    if criterion not in CRITERIA:
        raise ValueError(f'criterion must be one of {CRITERIA}, not {criterion!r}')
    try:
        trajectory = run_push(factory, controller, push)
    except EquilibriumError:
        return False
    return getattr(judge(factory.model, trajectory), criterion)


def largest_recovered(factory: RolloutFactory, controller: Controller, kind: PushKind,
                      height: float, direction: float, criterion: str, resolution: float,
                      upper: float,
                      ) -> float:
    """
    Return the largest recovered push size, to ``resolution``.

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


def closed_loop_policy(bench: Bench, controller: str, push: Push,
                       profile: RobotProfile = NOMINAL) -> SchedulePolicy:
    """
    Return the scheduling step of a CLOSED_LOOP controller for a run.

    With ``push`` (its start in s), the scheduler set for ``profile``'s sensors.
    """
    if controller == 'lqr_upright':
        return bench.fixed_lqr
    scheduler = suite_scheduler(bench.robot, bench.tables[PushKind.IMPULSE],
                                bench.tables[PushKind.CONSTANT], profile=profile)
    if controller == 'scheduled':
        return Oracle(scheduler, push)
    if controller == SUITE:
        return scheduler
    raise ValueError(f'closed-loop controller must be one of {CLOSED_LOOP}, not {controller!r}')


def closed_loop_verdict(bench: Bench, controller: str, push: Push,
                        profile: RobotProfile = NOMINAL) -> dict[str, bool]:
    """
    Whether a CLOSED_LOOP controller recovers from the push by each criterion.

    In the suite's simulator on ``profile``'s robot, the estimator set for its sensors
    (``closed_loop.run_policy_loop``): the push starts PUSH_START s into the run (from standing
    rest), which is followed for SETTLE_HORIZON s more.
    """
    push = replace(push, start=PUSH_START)
    requests = [
        PushRequest.of(int(PUSH_START * 1e9), PushWrench(push.force, push.height, push.direction))
    ]
    if math.isfinite(push.length):
        requests.append(
            PushRequest.of(int(round((PUSH_START + push.length) * 1e9)), PushWrench(0.0, 0.0,
                                                                                    0.0)))
    run = run_policy_loop(bench.robot, closed_loop_policy(bench, controller, push, profile),
                          tuple(requests), PUSH_START + SETTLE_HORIZON,
                          bench.factory.settings.cop_margin, profile=profile)
    return {'paper': run.recovered, 'physical': run.recovered and run.foot_ok}


def closed_loop_limits(
    bench: Bench, case: str, controller: str, profile: RobotProfile = NOMINAL,
    resolution: dict[PushKind, float] = RESOLUTION, criteria: Sequence[str] = CRITERIA,
) -> dict[str, float]:
    """
    Largest recovered head push of one case by a CLOSED_LOOP controller on ``profile``'s robot.

    By each criterion (:func:`largest_passing`; the criteria share the runs of equal sizes).
    """
    kind, direction = CASES[case]
    verdict = functools.cache(lambda size: closed_loop_verdict(
        bench, controller, Push(kind, size, bench.head, direction), profile))
    return {
        criterion:
        largest_passing(lambda size: verdict(size)[criterion], resolution[kind], UPPER[kind])
        for criterion in criteria
    }


@dataclass(frozen=True, eq=False)
class Bench:
    """
    What a benchmark run needs.

    The long-horizon rollout factory, the tables, the controllers.
    """

    factory: RolloutFactory
    tables: dict[PushKind, GainTable]
    controllers: dict[str, Controller]
    robot: ContactRobot
    """The same robot as the node suite runs it (its model file), for the closed-loop columns."""

    @functools.cached_property
    def fixed_lqr(self) -> FixedGains:
        """Return the suite robot's upright LQR (a few seconds to make, made once)."""
        return FixedGains.upright_lqr(self.robot)

    @property
    def head(self) -> float:
        """Height (m) of the head, where every benchmark push acts."""
        return self.factory.model.head_height()


def load_bench(config_path: str | Path) -> Bench:
    """Return the config's model, rollout settings (horizon SETTLE_HORIZON) and shipped tables."""
    config = load_optimize_config(config_path)
    model = config.load_model()
    factory = RolloutFactory(model, replace(config.rollout, horizon=SETTLE_HORIZON))
    tables = {kind: load_table(config.table(kind).output, model) for kind in PushKind}
    controllers: dict[str, Controller] = {
        'lqr_upright': UprightLqr(factory), 'lqr_equilibrium': EquilibriumLqr(factory),
        'scheduled': Scheduled(tables),
    }
    return Bench(factory, tables, controllers, _suite_robot(config.path, model))


def _suite_robot(config_path: Path, model: RobotModel) -> ContactRobot:
    """
    Return the node suite's model file of the config's robot.

    ``models/<robot name>.yaml`` beside the config.
    """
    robot = load_robot(Path(config_path).parent / 'models' / f'{model.name}.yaml')
    if robot.checksum != model.checksum:
        raise ConfigError(
            f"{robot.spec.path}: its URDF {robot.spec.urdf} is not the config's {model.urdf_path}")
    return robot


def case_limits(bench: Bench, case: str, controller: str) -> dict[str, float]:
    """Largest recovered head push of one case by one controller (or SUITE), by each criterion."""
    kind, direction = CASES[case]
    if controller == SUITE:
        return closed_loop_limits(bench, case, SUITE)
    return {
        criterion: largest_recovered(
            bench.factory, bench.controllers[controller], kind, bench.head, direction, criterion,
            RESOLUTION[kind], UPPER[kind],
        )
        for criterion in CRITERIA
    }


def table_build_seconds(tables: Iterable[GainTable]) -> float:
    """
    How long the tables took to build: the sum of their provenance 'build_seconds'.

    One balance-optimize run building several tables records its whole wall time in each
    of them, so each run (config checksum and build time) is counted once.
    """
    runs = {}
    for table in tables:
        if 'build_seconds' not in table.provenance:
            raise TableError(f"{table.path}: provenance has no 'build_seconds'")
        seconds = float(table.provenance['build_seconds'])
        runs[(table.provenance.get('config_sha256'), seconds)] = seconds
    return round(sum(runs.values()), 1)


def checked_cases(cases: Iterable[str]) -> list[str]:
    """Return the cases as a list; ValueError naming any that is not in CASES."""
    cases = list(cases)
    unknown = set(cases) - set(CASES)
    if unknown:
        raise ValueError(f'unknown benchmark case(s) {sorted(unknown)}; known: {list(CASES)}')
    return cases


def benchmark_jobs(cases: int, profile: RobotProfile | None) -> int:
    """How many times :func:`run_benchmark` calls its ``progress`` for this many cases."""
    return cases * (len(CONTROLLERS) + 1 +
                    (len(CLOSED_LOOP) - 1 + len(CLOSED_LOOP) if profile else 0))


def run_benchmark(
    config_path: str | Path, cases: Iterable[str] = tuple(CASES),
    progress: Callable[[], None] = lambda: None, profile: RobotProfile | None = None,
) -> dict[str, Any]:
    """
    Return the benchmark result.

    ``{case: {controller: {criterion: size}}, "table_build_seconds": s}``.

    ``cases`` picks a subset of CASES; ``progress`` is called once per (case, controller)
    (:func:`benchmark_jobs` times).  With a ``profile``, also ``"closed_loop": {"profile": name,
    "nominal": {case: {controller: {criterion: size}}}, "profiled": {…}}``: each CLOSED_LOOP
    controller in the suite's simulator on the ideal and on the profile's robot (the nominal
    suite is the SUITE column).
    """
    cases = checked_cases(cases)
    bench = load_bench(config_path)
    result: dict[str, Any] = {}
    for case in cases:
        result[case] = {}
        for controller in (*CONTROLLERS, SUITE):
            result[case][controller] = case_limits(bench, case, controller)
            progress()
    if profile is not None:
        closed: dict[str, Any] = {'profile': profile.name, 'nominal': {}, 'profiled': {}}
        for case in cases:
            closed['nominal'][case] = {SUITE: result[case][SUITE]}
            for controller in CLOSED_LOOP:
                if controller != SUITE:
                    closed['nominal'][case][controller] = closed_loop_limits(
                        bench, case, controller)
                    progress()
                closed['profiled'].setdefault(case, {})[controller] = closed_loop_limits(
                    bench, case, controller, profile)
                progress()
        result['closed_loop'] = closed
    result['table_build_seconds'] = table_build_seconds(bench.tables.values())
    return result


def mass_error_sweep(bench: Bench, errors: Sequence[float] = MASS_ERRORS,
                     cases: Sequence[str] = SWEEP_CASES, controllers: Sequence[str] = CLOSED_LOOP,
                     base: RobotProfile = NOMINAL, resolution: dict[PushKind,
                                                                    float] = SWEEP_RESOLUTION,
                     progress: Callable[[], None] = lambda: None,
                     ) -> dict[str, Any]:
    """
    Return the physical-criterion recovery limit of each closed-loop controller and case.

    Against a signed error of every link's mass (:func:`profile.with_mass_error` of ``base``).

    Returns ``{"errors": [e…], "criterion": "physical", "profile": base's name, "resolution":
    {kind: step}, "limits": {case: {controller: [limit per error]}}}``; ``progress`` is called
    once per (error, case, controller).
    """
    cases = checked_cases(cases)
    profiles = [with_mass_error(base, error) for error in errors]
    limits: dict[str, dict[str,
                           list[float]]] = {case: {c: []
                                                   for c in controllers}
                                            for case in cases}
    for profile in profiles:
        for case in cases:
            for controller in controllers:
                found = closed_loop_limits(bench, case, controller, profile, resolution,
                                           ('physical', ))
                limits[case][controller].append(found['physical'])
                progress()
    return {
        'errors': [float(e) for e in errors], 'criterion': 'physical', 'profile': base.name,
        'resolution': {kind.value: step
                       for kind, step in resolution.items()}, 'limits': limits
    }
