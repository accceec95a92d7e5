"""
The inner solvers of optimize_entry.

SLSQP and SNOPT both improve on the seed within the bounds.
"""
from dataclasses import replace
from pathlib import Path

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.optimize import (
    gain_bounds, make_problem, optimize_entry, optimize_series, OptimizerSettings,
)
import numpy as np
import pytest


@pytest.mark.parametrize('solver', ['slsqp', 'snopt'])
def test_solver_improves_on_seed(solver: str, optimize_config_path: Path) -> None:
    """
    From the LQR seed of a 6 N·s head impulse, each solver's gains recover.

    Stay within the bounds and cost no more than the seed's.
    """
    config = load_optimize_config(optimize_config_path)
    problems = config.problems()
    head = problems.model.head_height()
    bounds = gain_bounds(problems.lqr(Push(PushKind.IMPULSE, 0.0, head, 0.0)),
                         config.optimizer.gain_bound_factor)
    push = Push(PushKind.IMPULSE, 6.0, head, 0.0)
    desired, effort, _ = problems.equilibrium(push)
    problem = make_problem(problems, push, desired, effort,
                           config.optimizer.constant_initial_states)
    seed = np.clip(problems.lqr(push), -bounds, bounds)
    seed_cost = problems.evaluate(problem, seed)[0]
    settings = replace(config.optimizer, solver=solver, trust_rounds=3)
    result = optimize_entry(problems, problem, seed, bounds, settings)
    assert result.verdict.paper and result.verdict.physical
    assert np.all(np.abs(result.gains) <= bounds * (1 + 1e-12))
    assert result.cost < seed_cost
    assert result.iterations > 0


def test_unknown_solver() -> None:
    """Settings name only solvers that exist."""
    with pytest.raises(ConfigError, match='solver'):
        OptimizerSettings(solver='ipopt')


@pytest.mark.parametrize('beyond', [False, True])
def test_beyond_the_fall_boundary(beyond: bool, optimize_config_path: Path) -> None:
    """
    Past two sizes in a row that fall, an entry keeps the last recovering gains.

    Evaluated for its own push and not optimised; with optimise_beyond_fall it is optimised from
    them.
    """
    config = load_optimize_config(optimize_config_path)
    problems = config.problems()
    head = problems.model.head_height()
    bounds = gain_bounds(problems.lqr(Push(PushKind.IMPULSE, 0.0, head, 0.0)),
                         config.optimizer.gain_bound_factor)
    settings = replace(config.optimizer, trust_rounds=2, max_iterations=5,
                       optimise_beyond_fall=beyond)
    entries = optimize_series(problems, PushKind.IMPULSE, [4.0, 30.0, 35.0, 40.0], head, 0.0,
                              bounds, settings)
    first, *falls = entries
    assert first.recovered_paper and not any(e.recovered_paper for e in falls)
    last = falls[-1]
    assert ('beyond the fall boundary' in last.note) is not beyond
    assert np.array_equal(last.gains, first.gains) is not beyond
    push = Push(PushKind.IMPULSE, 40.0, head, 0.0)
    problem = make_problem(problems, push, last.desired, last.u_desired,
                           settings.constant_initial_states)
    assert last.cost == problems.evaluate(problem, last.gains)[0]
    assert not any('beyond' in e.note for e in entries[:-1])
