"""
Optimizer benchmark: SciPy SLSQP against SNOPT on the same sagittal table entries.

    python benchmarks/optimizer.py [--json] [--config FILE] [--solvers slsqp snopt]

Each entry (push kind, size, height, direction) is optimised by ``optimize_entry`` once per
solver (``OptimizerSettings.solver``): the same trust-region safeguard, objective, exact CasADi
gradient, box bounds and settings from the config, from the same seed (the LQR at the push's
equilibrium).  Printed per entry and solver: the paper cost of the result, its wall time, and
whether it recovers by the paper's and the physical criterion.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys
import time
from typing import Any

from balance_ros.core.errors import BalanceError
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.optimize import (
    gain_bounds, make_problem, optimize_entry, SOLVERS,
)

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'optimize_sagittal.yaml'
HEAD = 'head'
ENTRIES: tuple[tuple[PushKind, float, str | float, float], ...] = (
    (PushKind.IMPULSE, 4.0, HEAD, 0.0),
    (PushKind.IMPULSE, 10.0, HEAD, 0.0),
    (PushKind.IMPULSE, 15.0, HEAD, 0.0),
    (PushKind.IMPULSE, 10.0, 1.1, 3.141592653589793),
    (PushKind.CONSTANT, 20.0, HEAD, 0.0),
    (PushKind.CONSTANT, 40.0, HEAD, 0.0),
    (PushKind.CONSTANT, 30.0, 1.1, 3.141592653589793),
)
"""(kind, size in N·s or N, height in m or the head, direction in rad) of the entries compared."""


def run(config_path: Path, solvers: list[str]) -> list[dict[str, Any]]:
    """One row per entry and solver: cost, seconds, verdicts (in ENTRIES order)."""
    config = load_optimize_config(config_path)
    problems = config.problems()
    model = problems.model
    head = model.head_height()
    bounds = gain_bounds(problems.lqr(Push(PushKind.IMPULSE, 0.0, head, 0.0)),
                         config.optimizer.gain_bound_factor)
    rows = []
    for kind, size, height, direction in ENTRIES:
        push = Push(kind, size, head if height == HEAD else float(height), direction)
        desired, effort, _ = problems.equilibrium(push)
        problem = make_problem(problems, push, desired, effort,
                               config.optimizer.constant_initial_states)
        seed = problems.lqr(push)
        problems.objective(problem.point.joint_id,
                           problem.starts.shape[1])  # warm the compiled rollout
        for solver in solvers:
            started = time.perf_counter()
            result = optimize_entry(problems, problem, seed, bounds,
                                    replace(config.optimizer, solver=solver))
            rows.append({
                'kind': kind.value, 'size': size, 'height': round(push.height,
                                                                  4), 'direction': direction,
                'solver': solver, 'cost': result.cost, 'seconds': time.perf_counter() - started,
                'paper': result.verdict.paper, 'physical': result.verdict.physical,
            })
    return rows


def summary(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per solver: total seconds, total cost and entries recovered by each criterion."""
    totals: dict[str, dict[str, float]] = {}
    for row in rows:
        total = totals.setdefault(row['solver'],
                                  {'seconds': 0.0, 'cost': 0.0, 'paper': 0, 'physical': 0})
        for key in total:
            total[key] += row[key]
    return totals


def format_table(rows: list[dict[str, Any]], solvers: list[str]) -> str:
    """Entries down, solvers across: cost, seconds and recovered (P: paper, F: physical foot)."""
    head = f"{'kind':<9}{'size':>6}{'height':>8}{'dir':>6}  " + ''.join(f'{s:<28}'
                                                                        for s in solvers)
    lines = [head, ' ' * 31 + 'cost      time    recovers  ' * len(solvers)]
    for i in range(0, len(rows), len(solvers)):
        group = rows[i:i + len(solvers)]
        first = group[0]
        cells = ''.join(f"{r['cost']:<10.3f}{r['seconds']:5.2f} s  {'P' if r['paper'] else '-'}"
                        f"{'F' if r['physical'] else '-'}{'':8}" for r in group)
        lines.append(
            f"{first['kind']:<9}{first['size']:>6g}{first['height']:>8.3f}"
            f"{first['direction']:>6.2f}  {cells}"
        )
    totals = summary(rows)
    lines.append(f"{'total':<29}  " + ''.join(
        f"{totals[s]['cost']:<10.3f}{totals[s]['seconds']:5.1f} s  {totals[s]['paper']:.0f}P "
        f"{totals[s]['physical']:.0f}F{'':5}"
        for s in solvers))
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object instead of a table')
    parser.add_argument('--config', type=Path, default=CONFIG,
                        help='optimisation config (default: the sagittal one)')
    parser.add_argument('--solvers', nargs='+', choices=sorted(SOLVERS), default=sorted(SOLVERS),
                        help='solvers to compare (default: all)')
    args = parser.parse_args(argv)
    try:
        rows = run(args.config, args.solvers)
    except BalanceError as exc:
        print(f'optimizer.py: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({'entries': rows, 'totals': summary(rows)}, indent=2))
    else:
        print(format_table(rows, args.solvers))
    return 0


if __name__ == '__main__':
    sys.exit(main())
