"""
Recovery benchmark: the largest head push each controller recovers from, against reference limits.

    python benchmarks/recovery.py [--json] [--model sagittal|lateral] [--config FILE]
                                  [--actuator-limited] [--profile NAME|FILE]
    python benchmarks/recovery.py --model 3d [--json] [--config FILE] [--directions N]
                                  [--columns C ...] [--workers N | --scheduler tcp://HOST:PORT]

Rows are push cases, columns controller × criterion ('paper': joint limits and at rest at the
end; 'physical': also the foot's friction, no pull and centre of pressure on the sole).  Each
figure is followed by its ratio to the reference limit.  With --profile (sagittal), a second
table: the fixed upright LQR, the oracle scheduled and the suite in the suite's own simulator,
each nominal beside the profile's robot.  The logic is balance_ros.core.optimization.benchmark.

The 3-D model's benchmark is its fall boundary (balance_ros.core.optimization.fall_boundary): per
push kind and direction (16 around the circle), the largest head push each controller recovers
from by the physical criterion, and the reference limit; as JSON, the lists
``fall_boundary_constant`` and ``fall_boundary_impulse`` of ``{direction, lqr_upright, scheduled,
suite, limit, mirrored_from}``.  Its jobs run on Dask (``--workers``, ``--scheduler``); draw it
with ``balance-report --fall-boundary FILE``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

from balance_ros.core.dynamics.profile import find_profile
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization import benchmark, contact_benchmark
from balance_ros.core.optimization import fall_boundary
from balance_ros.core.optimization.benchmark import CRITERIA
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.reference_limit import load_reference_limits
from balance_ros.tools.parallel import run_in_workers, SCHEDULER_HELP
from tqdm import tqdm

# Reference limits: the largest push any controller within the same joint and torque limits
# recovers from, push at the head, ending at rest; measured by trajectory optimisation by the
# issue author.  N·s for impulses, N for constant pushes.
REFERENCE_LIMITS: dict[str, dict[str, float]] = {
    'impulse_forward': {'paper': 18.2, 'physical': 15.4},
    'impulse_backward': {'paper': 13.8, 'physical': 13.2},
    'constant_forward': {'paper': 84.6, 'physical': 64.0},
    'constant_backward': {'paper': 40.2, 'physical': 38.4},
}
UNITS = {PushKind.IMPULSE: 'N·s', PushKind.CONSTANT: 'N'}
CONFIG_DIR = Path(__file__).resolve().parent.parent / 'config'
MODELS = {
    'sagittal': (benchmark, CONFIG_DIR / 'optimize_sagittal.yaml'),
    'lateral': (contact_benchmark, CONFIG_DIR / 'optimize_lateral.yaml'),
    '3d': (fall_boundary, CONFIG_DIR / 'optimize_3d.yaml'),
}
"""Each model's benchmark module (its CASES, CONTROLLERS, SUITE and runner) and config."""
LATERAL_LIMITS = CONFIG_DIR / 'reference_limits_lateral.json'
"""The lateral model's reference limits, computed by balance-reference-limits
(docs/reference_limit.md)."""
PROFILES = CONFIG_DIR / 'profiles'
CELL = 13


def reference_limits(model: str) -> dict[str, dict[str, float]]:
    """
    Per case and criterion, the largest push any controller within the same limits recovers from.

    Lateral: the shipped trajectory-optimisation figures, checked against the model file and URDF
    (a stale file is refused); its 'paper' figure is the feet-bolted bound, an upper bound, so a
    controller's 'paper' percentage of it is a lower bound.
    """
    if model == 'sagittal':
        return REFERENCE_LIMITS
    if not LATERAL_LIMITS.is_file():
        raise ConfigError(f'{LATERAL_LIMITS}: not found (make it with: balance-reference-limits '
                          f'config/models/lateral.yaml --output {LATERAL_LIMITS})')
    robot = load_robot(CONFIG_DIR / 'models' / 'lateral.yaml')
    document = load_reference_limits(LATERAL_LIMITS, robot)
    return {case: {'paper': float(entry['paper_bound']), 'physical': float(entry['physical'])}
            for case, entry in document['limits'].items()}


def format_table(result: dict[str, Any], module: Any, limits: dict[str, dict[str, float]]) -> str:
    """Return the result as a text table: each limit with its ratio to the reference limit."""
    names = [
        c for c in (*module.CONTROLLERS, module.SUITE)
        if any(c in result[k] for k in module.CASES if k in result)
    ]
    columns = [(c, k) for c in (*names, 'reference') for k in CRITERIA]
    lines = [
        f"{'case':<18}{'unit':<5}" + ''.join(f'{c:<{2 * CELL}}' for c in (*names, 'reference')),
        ' ' * 23 + ''.join(f'{k:<{CELL}}' for _, k in columns),
    ]
    for case in (c for c in module.CASES if c in result):
        reference = limits[case]
        cells = [
            f'{result[case][c][k]:5.1f} ({result[case][c][k] / reference[k]:4.0%})'
            for c, k in columns[:-2]
        ] + [f'{reference[k]:5.1f}' for k in CRITERIA]
        lines.append(f'{case:<18}{UNITS[module.CASES[case][0]]:<5}' + ''.join(f'{c:<{CELL}}'
                                                                              for c in cells))
    lines.append(f"gain tables built in {result['table_build_seconds']:.1f} s")
    return '\n'.join(lines)


def format_closed_loop(closed: dict[str, Any], module: Any) -> str:
    """
    Return the closed-loop limits as a text table.

    Per controller and criterion, nominal / profiled.
    """
    names = module.CLOSED_LOOP
    lines = [
        f"in the suite's simulator, nominal / {closed['profile']} robot",
        f"{'case':<18}{'unit':<5}" + ''.join(f'{c:<{2 * CELL}}' for c in names),
        ' ' * 23 + ''.join(f'{k:<{CELL}}' for _ in names for k in CRITERIA),
    ]
    for case in (c for c in module.CASES if c in closed['nominal']):
        cells = [f"{closed['nominal'][case][c][k]:5.1f} /{closed['profiled'][case][c][k]:5.1f}"
                 for c in names for k in CRITERIA]
        lines.append(f'{case:<18}{UNITS[module.CASES[case][0]]:<5}' + ''.join(f'{c:<{CELL}}'
                                                                              for c in cells))
    return '\n'.join(lines)


def run_fall_boundary(config: Path, directions: int, columns: list[str], workers: int,
                      scheduler: str | None) -> dict[str, Any]:
    """Return the fall-boundary document of a contact model's config, its jobs run on Dask."""
    robot = load_optimize_config(config).load_model()
    angles = fall_boundary.boundary_directions(directions)
    kinds = list(PushKind)
    jobs = fall_boundary.boundary_jobs(robot, angles, kinds, columns)
    began = time.perf_counter()
    results = run_in_workers(fall_boundary.run_boundary_job,
                             {job: (str(config), 'config', job) for job in jobs}, workers,
                             len(jobs), 'fall boundary', 'job', scheduler)
    document = fall_boundary.assemble_boundary(robot, angles, kinds, results)
    document['run'] = {'seconds': round(time.perf_counter() - began, 1), 'jobs': len(jobs),
                       'workers': workers if scheduler is None else scheduler,
                       'config': str(config)}
    return document


def format_boundary(document: dict[str, Any]) -> str:
    """Return a fall-boundary document as one text table per push kind."""
    columns = (*fall_boundary.COLUMNS, fall_boundary.LIMIT)
    lines = [f"fall boundary of the {document['model']} model: largest head push recovered, "
             f"{document['criterion']} criterion"]
    for kind in PushKind:
        rows = fall_boundary.boundary_rows(document, kind)
        lines += ['', f'{kind.value} ({UNITS[kind]})',
                  f"{'direction':<12}" + ''.join(f'{c:<{CELL}}' for c in columns)]
        for row in rows:
            cells = ['-' if row[c] is None else f'{row[c]:.2f}' for c in columns]
            mirrored = '' if row['mirrored_from'] is None else (
                f"  (mirror of {math.degrees(row['mirrored_from']):+.1f}°)")
            lines.append(f"{math.degrees(row['direction']):+7.1f}°    "
                         + ''.join(f'{c:<{CELL}}' for c in cells) + mirrored)
    run = document['run']
    lines += ['', f"{run['jobs']} jobs in {run['seconds']:.0f} s on {run['workers']} worker(s)"]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table (or one JSON object with --json)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object instead of a table')
    parser.add_argument('--model', choices=sorted(MODELS), default='sagittal',
                        help='which model (default sagittal)')
    parser.add_argument('--config', type=Path,
                        help="optimisation config with the tables (default: the model's)")
    parser.add_argument(
        '--actuator-limited', action='store_true',
        help="contact models: clip efforts to the actuator limits only, not to each foot's load")
    parser.add_argument(
        '--profile', metavar='NAME|FILE',
        help='sagittal: also measure the closed-loop controllers on this robot profile (a file, '
        f'or a name in {PROFILES}: nominal, realistic, ...) beside the ideal robot; several '
        f'times longer')
    boundary = parser.add_argument_group('the 3-D fall boundary')
    boundary.add_argument('--directions', type=int, default=fall_boundary.COUNT,
                          help='push directions around the circle (default %(default)s)')
    boundary.add_argument(
        '--columns', nargs='+', default=[*fall_boundary.COLUMNS, fall_boundary.LIMIT],
        choices=[*fall_boundary.COLUMNS, fall_boundary.LIMIT],
        help='what to measure (default: all; lqr_upright and limit need no gain tables)')
    boundary.add_argument('--workers', type=int, default=2,
                          help='local Dask workers (default %(default)s; 0: in this process)')
    boundary.add_argument('--scheduler', metavar='tcp://HOST:PORT', help=SCHEDULER_HELP)
    args = parser.parse_args(argv)
    module, default_config = MODELS[args.model]
    config = args.config or default_config
    if module is fall_boundary:
        try:
            if args.profile is not None or args.actuator_limited:
                raise ConfigError('--profile and --actuator-limited are not options of the 3-D '
                                  'fall boundary')
            document = run_fall_boundary(config, args.directions, args.columns, args.workers,
                                         args.scheduler)
        except BalanceError as exc:
            print(f'recovery: {exc}', file=sys.stderr)
            return 2
        print(json.dumps(document, indent=1) if args.json else format_boundary(document))
        return 0
    try:
        limits = reference_limits(args.model)
        if args.profile is not None and args.model != 'sagittal':
            raise ConfigError(
                '--profile is for the sagittal model (the lateral benchmark has no closed-loop '
                'columns)'
            )
        profile = None if args.profile is None else find_profile(args.profile, PROFILES)
        jobs = (module.benchmark_jobs(len(module.CASES), profile) if args.model == 'sagittal'
                else len(module.CASES) * (len(module.CONTROLLERS) + 1))
        with tqdm(total=jobs, unit='job', desc='benchmark', file=sys.stderr) as bar:
            if args.model == 'sagittal':
                if args.actuator_limited:
                    raise ConfigError(
                        '--actuator-limited is for contact models (the sagittal clip is the '
                        "paper's)"
                    )
                result = module.run_benchmark(config, progress=bar.update, profile=profile)
            else:
                result = module.run_contact_benchmark(
                    config, progress=bar.update,
                    cop_margin=None if args.actuator_limited else 'config')
    except BalanceError as exc:
        print(f'recovery: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(
            json.dumps({**result, 'limits': limits, 'actuator_limited': args.actuator_limited},
                       indent=1))
    else:
        print(format_table(result, module, limits))
        if 'closed_loop' in result:
            print()
            print(format_closed_loop(result['closed_loop'], module))
    return 0


if __name__ == '__main__':
    sys.exit(main())
