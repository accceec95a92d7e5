"""The inner solvers of optimize_entry: SLSQP and SNOPT both improve on the seed within the bounds."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.optimize import OptimizerSettings, gain_bounds, make_problem, optimize_entry


@pytest.mark.parametrize('solver', ['slsqp', 'snopt'])
def test_solver_improves_on_seed(solver: str, optimize_config_path: Path) -> None:
    """From the LQR seed of a 6 N·s head impulse, each solver's gains recover, stay within the
    bounds and cost no more than the seed's."""
    config = load_optimize_config(optimize_config_path)
    problems = config.problems()
    head = problems.model.head_height()
    bounds = gain_bounds(problems.lqr(Push(PushKind.IMPULSE, 0.0, head, 0.0)), config.optimizer.gain_bound_factor)
    push = Push(PushKind.IMPULSE, 6.0, head, 0.0)
    desired, effort, _ = problems.equilibrium(push)
    problem = make_problem(problems, push, desired, effort, config.optimizer.constant_initial_states)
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
