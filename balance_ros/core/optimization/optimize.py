"""
Per-push gain optimisation (paper II-B, II-C) with bounded, smooth continuation.

For one push, the 2n² … n·2n gains of τ = clip(−K(x − x_d)) minimise the paper's total cost over
the rollouts of that push (one from upright rest for an impulse; five from postures spread between
upright and the equilibrium for a constant push), plus penalties for leaving the joint limits and
for overloading the foot.  SciPy's SLSQP runs on gains scaled by their bounds with the exact
gradient of the compiled rollout, safeguarded by a box trust region (:func:`optimize_entry`): a
step is kept only if it does not rank worse (recovery first, then cost), so an optimum that
recovers is never traded for a lower-cost fall.  Plain SLSQP lost the recovering basin at constant
head pushes above ~35 N (its long first steps land on falls whose chaotic post-fall cost sends it
elsewhere); the trust region keeps the continuation on the basin up to ~48 N.  The foot penalty
weight is kept small (config): after a fall its terms reach ~1e6 and swamped the cost, stopping
continuation at 35 N.  Each push size is seeded with the previous size's optimum and pulled towards
it by a small smoothness term, so a table's gains are smooth curves in push size instead of a
scatter of nearly-equal local minima.  The inner solver of each trust-region burst is SciPy's SLSQP
or SNOPT (Drake's ``SnoptSolver``, the paper's optimiser), on the same objective, gradient and box
(``OptimizerSettings.solver``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from balance_ros.core.control.gain_table import TableEntry
from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import PushPoint
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.optimization.evaluation import judge, Verdict
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory
import casadi as ca
import numpy as np
import scipy.optimize


class GainProblems(Protocol):
    """
    What the optimiser needs of a model's rollouts.

    The fixed-base sagittal rollouts (:class:`FixedBaseProblems`) and the contact-model rollouts
    (:class:`~balance_ros.core.optimization.contact_rollout.ContactProblems`) both serve it.

    ``model`` has ``push_point(height)``, ``nx`` and ``nu``; a rollout start is whatever
    ``starts`` returns (one column per rollout), passed back unchanged to ``objective`` and
    ``evaluate``.
    """

    model: Any
    control_period: float
    periods: int

    def objective(self, push_joint: int, n_initial: int) -> ca.Function:
        """
        (K, x_d, u_d, starts, profile, point) ->.

        (J, dJ/dK, cost, limit penalty, foot penalty).
        """

    def equilibrium(self, push: Push) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired state x_d (nx,), desired efforts u_d (nu,) and the force (3,) held at x_d."""

    def lqr(self, push: Push, effort_scales: tuple[float, ...] | None = None) -> np.ndarray:
        """LQR gains (nu × nx) at the push's equilibrium (effort weights scaled per effort)."""

    def starts(self, push: Push, desired: np.ndarray, count: int,
               onset: tuple[np.ndarray, float] | None) -> np.ndarray:
        """Rollout starts: upright rest for an impulse, ``count`` postures for a constant push."""

    def evaluate(self, problem: 'Problem', gains: np.ndarray) -> tuple[float, Verdict]:
        """Paper cost over the problem's rollouts and the worst verdict among them."""


class FixedBaseProblems:
    """
    The optimiser's view of the fixed-base rollouts.

    (:class:`RolloutFactory`, one bolted foot).
    """

    def __init__(self, factory: RolloutFactory) -> None:
        self.factory = factory
        self.model = factory.model
        self.control_period = factory.settings.control_period
        self.periods = factory.settings.periods

    def objective(self, push_joint: int, n_initial: int) -> ca.Function:
        return self.factory.objective(push_joint, n_initial)

    def equilibrium(self, push: Push) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        model = self.model
        if push.kind is PushKind.IMPULSE:
            return np.zeros(model.nx), np.zeros(model.nu), np.zeros(3)
        force = push.world_force()
        lean = equilibrium(model, force, model.push_point(push.height))
        return np.concatenate([lean, np.zeros(model.nu)]), np.zeros(model.nu), force

    def lqr(self, push: Push, effort_scales: tuple[float, ...] | None = None) -> np.ndarray:
        desired, _, force = self.equilibrium(push)
        factory = self.factory
        if effort_scales is not None:
            weights = tuple(w * k for w, k in zip(factory.settings.torque_weight, effort_scales))
            factory = RolloutFactory(factory.model, replace(factory.settings,
                                                            torque_weight=weights))
        return lqr_gains(factory, desired, force, self.model.push_point(push.height))

    def starts(self, push: Push, desired: np.ndarray, count: int,
               onset: tuple[np.ndarray, float] | None) -> np.ndarray:
        """
        Return controller states (nx × starts).

        Upright rest, or fractions of the lean and, after an onset prefix, the state the
        scheduler's running-push gains leave the robot in.
        """
        model = self.model
        if push.kind is PushKind.IMPULSE:
            return np.zeros((model.nx, 1))
        starts = np.outer(desired, np.linspace(0.0, 1.0, count, endpoint=False))
        starts[model.nu:] = 0.0
        if onset is not None and onset[1] > 0:
            profile = force_profile([push], self.control_period, self.periods)
            before = self.factory.simulate(onset[0], np.zeros(model.nx), np.zeros(model.nx),
                                           profile, model.push_point(push.height))
            starts = np.column_stack(
                [starts, before.states[:, int(round(onset[1] / self.control_period))]])
        return starts

    def evaluate(self, problem: 'Problem', gains: np.ndarray) -> tuple[float, Verdict]:
        total, worst = 0.0, Verdict(True, True, 'recovered')
        for start in problem.starts.T:
            trajectory = self.factory.simulate(gains, problem.desired, start, problem.profile,
                                               problem.point)
            total += trajectory.cost
            verdict = judge(self.model, trajectory)
            if (verdict.paper, verdict.physical) < (worst.paper, worst.physical):
                worst = verdict
        return total, worst


Objective = Callable[[np.ndarray], tuple[float, np.ndarray]]
"""Scaled gains θ (n,) -> (objective, gradient (n,))."""


@dataclass(frozen=True)
class Burst:
    """One inner solve within a trust box: the point reached and how the solver ended."""

    x: np.ndarray
    iterations: int
    success: bool
    message: str


def slsqp_burst(fun: Objective, start: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                iterations: int, tolerance: float) -> Burst:
    """
    Return SciPy SLSQP from ``start`` (n,) within the box [lower, upper] (n,); ``iterations``.

    Its maxiter.
    """
    result = scipy.optimize.minimize(fun, start, jac=True, method='SLSQP',
                                     bounds=list(zip(lower, upper)),
                                     options={'maxiter': iterations, 'ftol': tolerance})
    return Burst(result.x, int(result.nit), bool(result.success), str(result.message))


def snopt_burst(fun: Objective, start: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                iterations: int, tolerance: float) -> Burst:
    """
    SNOPT (Drake's ``SnoptSolver``) from ``start`` (n,) within the box [lower, upper] (n,).

    ``iterations`` is its major iterations limit and ``tolerance`` its major optimality
    tolerance; the gradient is ``fun``'s, passed to SNOPT through Drake's autodiff type.
    ``Burst.iterations`` counts objective evaluations (SNOPT does not report its iterations).
    """
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
    from pydrake.solvers import MathematicalProgram, SnoptSolver

    evaluations = 0

    def cost(x: np.ndarray) -> float | AutoDiffXd:
        nonlocal evaluations
        evaluations += 1
        if x.dtype != object:
            return fun(x)[0]
        value, grad = fun(ExtractValue(x).ravel())
        return AutoDiffXd(value, grad @ ExtractGradient(x))

    program = MathematicalProgram()
    theta = program.NewContinuousVariables(start.size, 'theta')
    program.AddCost(cost, theta)
    program.AddBoundingBoxConstraint(lower, upper, theta)
    solver = SnoptSolver()
    program.SetSolverOption(solver.solver_id(), 'Major iterations limit', iterations)
    program.SetSolverOption(solver.solver_id(), 'Major optimality tolerance', tolerance)
    program.SetSolverOption(solver.solver_id(), 'Verify level', -1)
    result = solver.Solve(program, np.clip(start, lower, upper), None)
    info = result.get_solver_details().info
    return Burst(np.clip(result.GetSolution(theta), lower, upper), evaluations,
                 bool(result.is_success()),
                 f'SNOPT info {info}: {result.get_solution_result().name}')


SOLVERS: dict[str, Callable[..., Burst]] = {'slsqp': slsqp_burst, 'snopt': snopt_burst}


@dataclass(frozen=True)
class OptimizerSettings:
    """
    How gains are optimised and bounded.

    (``solver``: the inner solver, a key of :data:`SOLVERS`; ``optimise_beyond_fall``: see
    :func:`optimize_series`).
    """

    gain_bound_factor: float = 10.0
    smoothness_weight: float = 1.0e-3
    max_iterations: int = 25
    tolerance: float = 1.0e-9
    trust_radius: float = 0.2
    trust_rounds: int = 10
    trust_growth: float = 1.5
    trust_shrink: float = 0.4
    min_trust_radius: float = 0.005
    stall_tolerance: float = 1.0e-6
    constant_initial_states: int = 5
    seed_torque_scales: tuple[tuple[float, ...], ...] = ()
    onset_prefix: float = 0.0
    solver: str = 'slsqp'
    optimise_beyond_fall: bool = False

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ConfigError(f'solver must be one of {sorted(SOLVERS)}, not {self.solver!r}')


@dataclass(frozen=True)
class Problem:
    """One push to optimise for: its rollouts' start states, desired state and force profile."""

    push: Push
    point: PushPoint
    desired: np.ndarray
    desired_effort: np.ndarray
    starts: np.ndarray
    profile: np.ndarray


@dataclass(frozen=True)
class EntryResult:
    """An optimised table entry."""

    gains: np.ndarray
    cost: float
    converged: bool
    iterations: int
    verdict: Verdict
    message: str


def gain_bounds(lqr: np.ndarray, factor: float) -> np.ndarray:
    """
    Elementwise bound on |K|: ``factor`` × the upright LQR's largest gain in each block.

    Blocks are (torque row) × (positions | velocities), so every gain mapping joint angles
    to one joint's torque shares one bound, and likewise for velocities.
    """
    n = lqr.shape[1] // 2
    bounds = np.empty_like(lqr)
    for block in (slice(0, n), slice(n, 2 * n)):
        bounds[:, block] = factor * np.max(np.abs(lqr[:, block]), axis=1, keepdims=True)
    return bounds


def make_problem(problems: GainProblems, push: Push, desired: np.ndarray,
                 desired_effort: np.ndarray, n_constant_starts: int,
                 onset: tuple[np.ndarray, float] | None = None,
                 ) -> Problem:
    """
    Return the rollouts that define a push's cost (paper II-C).

    ``onset`` = (K, seconds): for a constant push, one more start joins the upright one and the
    fractions of the lean: the state the robot reaches when the push has acted that long under
    τ = −K x (upright target).  That is what happens in the node suite: until the push has lasted
    longer than an impulse, the scheduler cannot know it is constant and schedules the impulse
    table's gains; the upright start stays for a push known at once.
    """
    point = problems.model.push_point(push.height)
    profile = force_profile([push], problems.control_period, problems.periods)
    starts = problems.starts(push, desired, n_constant_starts, onset)
    return Problem(push, point, np.asarray(desired, dtype=float),
                   np.asarray(desired_effort, dtype=float), starts, profile)


def optimize_entry(
    problems: GainProblems, problem: Problem, seed: np.ndarray, bounds: np.ndarray,
    settings: OptimizerSettings,
) -> EntryResult:
    """
    Safeguarded SLSQP (or SNOPT: ``settings.solver``) on K/bounds from ``seed``.

    Regularised towards it.

    Plain SLSQP on this objective often jumps out of the set of recovering gains: the torque
    clip and falls make the cost non-smooth, and one long quasi-Newton step lands where the
    robot falls and the post-fall cost (huge, chaotic) sends the search elsewhere.  So SLSQP
    runs in short bursts inside a box trust region of half-width ``trust_radius`` (scaled
    gains) around the incumbent; a burst's result is accepted only if it ranks better
    (recovers by the paper's criterion, then the physical foot's, then a lower objective),
    growing the region, else the region shrinks.  Once the incumbent recovers it can only
    be replaced by recovering gains.
    """
    objective = problems.objective(problem.point.joint_id, problem.starts.shape[1])
    args = (problem.desired, problem.desired_effort, problem.starts, problem.profile,
            problem.point.local_point)
    theta_seed = np.clip(seed / bounds, -1.0, 1.0).ravel()
    scale = max(float(objective(seed, *args)[0]), 1e-9)
    weight = settings.smoothness_weight

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        gains = theta.reshape(bounds.shape) * bounds
        value, grad = (np.array(v) for v in objective(gains, *args)[:2])
        delta = theta - theta_seed
        return (
            value.item() / scale + weight * float(delta @ delta),
            (grad * bounds).ravel() / scale + 2.0 * weight * delta,
        )

    def rank(theta: np.ndarray) -> tuple[tuple[bool, bool, float], float, Verdict]:
        cost, verdict = problems.evaluate(problem, theta.reshape(bounds.shape) * bounds)
        return (verdict.paper, verdict.physical, -fun(theta)[0]), cost, verdict

    burst = SOLVERS[settings.solver]
    theta, (key, cost, verdict) = theta_seed, rank(theta_seed)
    radius, iterations, converged, message = settings.trust_radius, 0, False, 'trust region shrank'
    for _ in range(settings.trust_rounds):
        result = burst(fun, theta, np.maximum(-1.0,
                                              theta - radius), np.minimum(1.0, theta + radius),
                       settings.max_iterations, settings.tolerance)
        iterations += result.iterations
        candidate = rank(result.x)
        if candidate[0] > key:
            gain = candidate[0][2] - key[2]
            theta, (key, cost, verdict) = result.x, candidate
            converged, message = bool(result.success), str(result.message)
            if result.success and gain < settings.stall_tolerance:
                break
            radius = min(settings.trust_growth * radius, 1.0)
        else:
            radius *= settings.trust_shrink
            if radius < settings.min_trust_radius:
                break
    return EntryResult(
        theta.reshape(bounds.shape) * bounds, cost, converged, iterations, verdict, message)


def _rank(result: EntryResult) -> tuple[bool, bool, float]:
    return (result.verdict.paper, result.verdict.physical, -result.cost)


def lqr_seeds(problems: GainProblems, push: Push, settings: OptimizerSettings) -> list[np.ndarray]:
    """
    LQR gains at a push's equilibrium.

    For the paper's R and each scaled R (alternative basins).
    """
    return [problems.lqr(push)
            ] + [problems.lqr(push, scales) for scales in settings.seed_torque_scales]


def optimize_series(
    problems: GainProblems, kind: PushKind, sizes: list[float], height: float, direction: float,
    bounds: np.ndarray, settings: OptimizerSettings, progress: Callable[[], None] = lambda: None,
    onset_gains: Callable[[Push], np.ndarray] | None = None,
) -> list[TableEntry]:
    """
    Optimise one table row (fixed height and direction) over increasing push sizes.

    For constant pushes, ``onset_gains`` gives the gains the scheduler uses while the push is
    still unclassified (``settings.onset_prefix`` seconds; see :func:`make_problem`).

    Each size starts from the previous size's optimum; where that does not recover, the LQR
    seeds at the push's equilibrium are tried too and the best recovering result is kept.
    Past two sizes in a row that nothing recovers (the fall boundary) the continuation seed
    (the last recovering gains) is only evaluated, and optimised from only where it recovers
    by the paper's criterion; ``settings.optimise_beyond_fall`` optimises from it anyway (the
    builds before 2026-12: about 70 % of a constant table's time went into optimising falls).
    Size 0 gets the smallest optimised push's gains: with nothing to recover from its cost
    is zero for any gains, and for small pushes the optimum does not depend on the size.
    """
    entries: list[TableEntry] = []
    previous: np.ndarray | None = None
    failures = 0
    for size in sorted(sizes):
        if size == 0:
            progress()
            continue
        push = Push(kind, size, height, direction)
        desired, desired_effort, _ = problems.equilibrium(push)
        onset = None
        if kind is PushKind.CONSTANT and onset_gains is not None:
            onset = (onset_gains(push), settings.onset_prefix)
        problem = make_problem(problems, push, desired, desired_effort,
                               settings.constant_initial_states, onset)
        if failures >= 2 and previous is not None and not settings.optimise_beyond_fall:
            cost, verdict = problems.evaluate(problem, previous)
            if not verdict.paper:
                entries.append(
                    TableEntry(
                        size, height, direction, previous, desired, cost, False, False, False,
                        f'{verdict.reason}; beyond the fall boundary: the last recovering '
                        'gains, not optimised', u_desired=desired_effort))
                failures += 1
                progress()
                continue
        seeds = lqr_seeds(problems, push, settings)
        best = optimize_entry(problems, problem, seeds[0] if previous is None else previous,
                              bounds, settings)
        if not best.verdict.physical and failures < 2:
            for seed in seeds if previous is not None else seeds[1:]:
                candidate = optimize_entry(problems, problem, seed, bounds, settings)
                best = max(best, candidate, key=_rank)
        entries.append(
            TableEntry(size, height, direction, best.gains, desired, best.cost, best.converged,
                       best.verdict.paper, best.verdict.physical, best.verdict.reason,
                       u_desired=desired_effort)
        )
        if best.verdict.paper:
            previous, failures = best.gains, 0
        else:
            failures += 1
        progress()
    if 0 in sizes and entries:
        first = entries[0]
        upright, upright_effort, _ = problems.equilibrium(
            Push(PushKind.IMPULSE, 0.0, height, direction))
        entries.insert(0, TableEntry(
            0.0, height, direction, first.gains, upright, 0.0, True, True, True,
            f'no push: gains of the {first.size:g} push (small-push optimum is size-independent)',
            u_desired=upright_effort,
        ))
    return entries


def blend_recovers(problems: GainProblems, lower: TableEntry, upper: TableEntry,
                   kind: PushKind, settings: OptimizerSettings) -> bool:
    """
    Whether the gains halfway between two neighbouring entries.

    (heights or sizes) recover the halfway push (the scheduler interpolates linearly between them):
    by the paper's criterion, and by the physical one too where both entries meet it.
    """
    push = Push(kind, 0.5 * (lower.size + upper.size), 0.5 * (lower.height + upper.height),
                lower.direction)
    desired = 0.5 * (lower.desired + upper.desired)
    desired_effort = 0.5 * (lower.u_desired + upper.u_desired)
    problem = make_problem(problems, push, desired, desired_effort,
                           settings.constant_initial_states)
    verdict = problems.evaluate(problem, 0.5 * (lower.gains + upper.gains))[1]
    return verdict.paper and (verdict.physical
                              or not (lower.recovered_physical and upper.recovered_physical))


def _reoptimised(problems: GainProblems, kind: PushKind, entry: TableEntry, seed: np.ndarray,
                 bounds: np.ndarray, settings: OptimizerSettings, why: str) -> TableEntry:
    """
    Return an entry optimised again for its own push from ``seed`` gains.

    Its verdicts and note (``why``) replaced, its flags kept.
    """
    push = Push(kind, entry.size, entry.height, entry.direction)
    problem = make_problem(problems, push, entry.desired, entry.u_desired,
                           settings.constant_initial_states)
    result = optimize_entry(problems, problem, seed, bounds, settings)
    return replace(entry, gains=result.gains, cost=result.cost, converged=result.converged,
                   recovered_paper=result.verdict.paper,
                   recovered_physical=result.verdict.physical,
                   note=f'{result.verdict.reason}; {why}')


def repair_size_blends(
    problems: GainProblems, kind: PushKind, rows: dict[float, list[TableEntry]],
    bounds: np.ndarray, settings: OptimizerSettings, progress: Callable[[], None] = lambda: None,
) -> dict[float, list[TableEntry]]:
    """
    Make gains interpolated between neighbouring sizes recover (one direction's rows, by height).

    Continuation restarts from an LQR seed where it stops recovering, so two neighbouring sizes
    can lie in different basins whose halfway blend falls.  Where it does, the larger entry is
    optimised again seeded with the smaller one's gains, and kept if it recovers by the same
    criteria as before and both its size blends and its height blends still recover; otherwise
    the smaller entry is marked ``blend_larger_recovers = False`` (lookups between those sizes
    report the push as not recovering).  Every other entry is marked True: false marks only a
    pair of recovering entries whose blend falls.
    """
    heights = sorted(rows)
    rows = {h: list(entries) for h, entries in rows.items()}

    def height_blends_recover(j: int, i: int, entry: TableEntry) -> bool:
        pairs = []
        if j > 0 and rows[heights[j - 1]][i].blend_above_recovers:
            pairs.append((rows[heights[j - 1]][i], entry))
        if j + 1 < len(heights) and entry.blend_above_recovers:
            pairs.append((entry, rows[heights[j + 1]][i]))
        return all(blend_recovers(problems, low, high, kind, settings) for low, high in pairs
                   if low.recovered_paper and high.recovered_paper)

    for j, height in enumerate(heights):
        row = rows[height] = [replace(entry, blend_larger_recovers=True) for entry in rows[height]]
        for i in range(len(row) - 1):
            progress()
            small, large = row[i], row[i + 1]
            if not (small.recovered_paper and large.recovered_paper):
                continue
            if blend_recovers(problems, small, large, kind, settings):
                continue
            repaired = _reoptimised(
                problems, kind, large, small.gains, bounds, settings,
                f're-optimised from the {small.size:g} entry so that gains between the sizes '
                'recover'
            )
            kept = (repaired.recovered_paper
                    and (repaired.recovered_physical or not large.recovered_physical)
                    and blend_recovers(problems, small, repaired, kind, settings)
                    and (i + 2 >= len(row) or not row[i + 2].recovered_paper
                         or blend_recovers(problems, repaired, row[i + 2], kind, settings))
                    and height_blends_recover(j, i + 1, repaired))
            if kept:
                row[i + 1] = repaired
            else:
                row[i] = replace(small, blend_larger_recovers=False)
    return rows


def repair_height_blends(
    problems: GainProblems, kind: PushKind, rows: dict[float, list[TableEntry]],
    bounds: np.ndarray, settings: OptimizerSettings, progress: Callable[[], None] = lambda: None,
) -> dict[float, list[TableEntry]]:
    """
    Make gains interpolated between neighbouring rows recover (one direction's rows).

    Rows are optimised independently and can settle in different basins, whose halfway blend
    falls although both ends recover.  Where that happens, the lower row's entry is optimised
    again for its own push, seeded with the upper row's gains, and kept if it still recovers
    and its blend does too (rows are taken from the head down, so an entry is only changed
    before it becomes the upper end of a pair).  Where that fails the lower entry is marked
    ``blend_above_recovers = False``, so lookups between those rows report the push as not
    recovering; every other entry is marked True.
    """
    heights = sorted(rows)
    rows = {
        h: [replace(entry, blend_above_recovers=True) for entry in entries]
        for h, entries in rows.items()
    }
    for below, above in reversed(list(zip(heights, heights[1:]))):  # from the head down
        for i, (low, high) in enumerate(zip(rows[below], rows[above])):
            progress()
            if low.size == 0 or not (low.recovered_paper and high.recovered_paper):
                continue
            if blend_recovers(problems, low, high, kind, settings):
                continue
            repaired = _reoptimised(
                problems, kind, low, high.gains, bounds, settings,
                f're-optimised from the {high.height:g} m entry so that gains between the rows '
                'recover'
            )
            if repaired.recovered_paper and blend_recovers(problems, repaired, high, kind,
                                                           settings):
                rows[below][i] = repaired
            else:
                rows[below][i] = replace(low, blend_above_recovers=False)
    return rows
