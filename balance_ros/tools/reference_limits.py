"""
balance-reference-limits: the largest lateral pushes ANY controller.

Within the limits recovers from.

    balance-reference-limits MODEL [--output FILE] [--step S] [--horizon H] [--seed-step S]
    [--refine-step S | --no-refine]
                             [--refine-cases CASE ...] [--check-horizon H] [--workers N |
                             --scheduler ADDR] [--cases CASE ...]

For each case (head impulses and constant pushes to the left and right) and criterion
(``physical``: feet flat with every physical-foot condition; ``paper_bound``: feet bolted, an
upper bound of the paper criterion), trajectory optimisation (core.optimization.reference_limit)
bisects the largest feasible push; constant cases also get their static bound.  The result is
written as JSON (default: ``reference_limits_<model>.json`` in the directory above the model
file's, i.e. config/ for config/models/*.yaml) with the model's and URDF's checksums, the method,
its settings, a step-refinement check and the command that regenerates it.  A bad model file or
option is reported in one line, and the exit code is 2.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import math
import os
from pathlib import Path
import shlex
import sys
import time
from typing import Any

from balance_ros.core.errors import BalanceError
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.optimization import reference_limit as rl
from balance_ros.tools.parallel import check_scheduler, run_in_workers, SCHEDULER_HELP

PROG = 'balance-reference-limits'


def default_output(model: Path, name: str) -> Path:
    """``reference_limits_<name>.json`` in the directory above the model file's."""
    return model.resolve().parent.parent / f'reference_limits_{name}.json'


def _relative(path: Path) -> str:
    """Return a path relative to the working directory when it lies below it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(Path(path).resolve())


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    parser.add_argument('model', type=Path,
                        help='contact model file (e.g. config/models/lateral.yaml)')
    parser.add_argument('--output', type=Path, help='JSON file to write (default: see above)')
    parser.add_argument('--step', type=float, default=rl.ReferenceSettings.step,
                        help='node spacing (s)')
    parser.add_argument('--horizon', type=float, default=rl.ReferenceSettings.horizon,
                        help='horizon (s)')
    parser.add_argument('--seed-step', type=float, default=rl.ReferenceSettings.seed_step,
                        help='step of the coarse searches that seed each case (s; 0: none)')
    refine = parser.add_mutually_exclusive_group()
    refine.add_argument('--refine-step', type=float,
                        help='step of the refinement check (default: step / 2)')
    refine.add_argument('--no-refine', action='store_true', help='skip the refinement check')
    parser.add_argument('--refine-cases', nargs='+', metavar='CASE',
                        help='cases of the refinement check (default: every case computed)')
    parser.add_argument('--check-horizon', type=float, metavar='H',
                        help='also check the refinement cases with this longer horizon (s)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument(
        '--workers', type=int,
        help='local Dask worker processes, one case each (default: one per core; 0: in this '
        'process)')
    engine.add_argument('--scheduler', metavar='tcp://HOST:PORT', help=SCHEDULER_HELP)
    parser.add_argument('--cases', nargs='+', metavar='CASE', default=list(rl.CASES),
                        help=f"cases to compute (default: all of {', '.join(rl.CASES)})")
    args = parser.parse_args(argv)
    try:
        return run(args, argv if argv is not None else sys.argv[1:])
    except BalanceError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"{PROG}: {getattr(exc, 'filename', None) or ''}"
            f"{': ' if getattr(exc, 'filename', None) else ''}"
            f'{exc.strerror or exc}', file=sys.stderr)
        return 2


def run(args: argparse.Namespace, argv: list[str]) -> int:
    """Compute and write the reference limits."""
    began = time.perf_counter()
    robot = load_robot(args.model)
    settings = rl.ReferenceSettings(step=args.step, horizon=args.horizon, seed_step=args.seed_step
                                    or None)
    settings.validate()
    if args.workers is not None and args.workers < 0:
        raise rl.ConfigError(f'--workers must be at least 0, not {args.workers}')
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    refine_step = None if args.no_refine else (args.refine_step or args.step / 2)
    refined_settings = None
    if refine_step is not None:
        refined_settings = replace(settings, step=refine_step, seed_step=None)
        refined_settings.validate()
    unknown = set(args.cases) - set(rl.CASES) | set(args.refine_cases or ()) - set(args.cases)
    if unknown:
        raise rl.ConfigError(f'unknown case(s) {sorted(unknown)}: cases are {list(rl.CASES)} '
                             '(refinement cases must be among --cases)')
    output = args.output or default_output(args.model, robot.name)
    output.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(output.parent, os.W_OK):
        raise PermissionError(13, 'cannot write there', str(output.parent))
    check_cases = list(args.refine_cases or args.cases)
    longer = None
    if args.check_horizon is not None:
        longer = replace(settings, horizon=args.check_horizon, seed_step=None)
        longer.validate()
    jobs = {case: (str(args.model), settings, refined_settings if case in check_cases else None,
                   longer if case in check_cases else None, case) for case in args.cases}
    estimate = sum(4 * len(rl.CRITERIA) * (2 if settings.seed_step else 1) for _ in args.cases)
    estimate += 4 * len(rl.CRITERIA) * len(check_cases) * ((refined_settings is not None) +
                                                           (longer is not None))
    workers = min(len(jobs), os.cpu_count() or 1) if args.workers is None else args.workers
    outcomes = run_in_workers(_case_job, jobs, workers, estimate, 'reference limits', 'solve',
                              args.scheduler)
    cases = [outcomes[case] for case in args.cases]
    result = rl.merge_runs(run for run, _, _ in cases)
    refinement = rl.merge_checks(check for _, check, _ in cases)
    horizon_check = rl.merge_checks(check for _, _, check in cases)
    document = rl.reference_document(robot, settings, result, refinement,
                                     time.perf_counter() - began, _command(args, output, argv),
                                     model_path=_relative(robot.spec.path),
                                     urdf_path=_relative(robot.spec.urdf),
                                     horizon_check=horizon_check)
    tmp = output.with_suffix(output.suffix + '.tmp')
    tmp.write_text(json.dumps(document, indent=2, ensure_ascii=False) + '\n')
    tmp.replace(output)
    print(rl.format_table(document))
    print(f"wrote {output} ({document['seconds']:.0f} s)")
    return 0


def _case_job(model: str, settings: rl.ReferenceSettings, refined: rl.ReferenceSettings | None,
              longer: rl.ReferenceSettings | None, case: str, ticks: Any
              ) -> tuple[dict[str, Any], dict[str, Any] | None, dict[str, Any] | None]:
    """One case in a worker: its run, refinement check and horizon check (None when not asked)."""
    def progress(label: str, solve: rl.Solve | None) -> None:
        if solve is None:
            ticks.put((0, label))
        else:
            ticks.put(
                (1, f"{label} {solve.size:.2f}: {'feasible' if solve.feasible else 'infeasible'}"))

    limits = rl.ReferenceLimits(load_robot(model), settings)
    result = limits.run([case], progress)
    checks = tuple(
        rl.refinement_check(limits, check, result, [case], progress, prefix) if check else None
        for check, prefix in ((refined, 'refine'), (longer, 'horizon')))
    return result, *checks


def _command(args: argparse.Namespace, output: Path, argv: list[str]) -> str:
    """Return the command that regenerates the file."""
    words = [PROG, _relative(args.model), '--output', _relative(output)]
    defaults = rl.ReferenceSettings()
    if not math.isclose(args.step, defaults.step):
        words += ['--step', f'{args.step:g}']
    if not math.isclose(args.horizon, defaults.horizon):
        words += ['--horizon', f'{args.horizon:g}']
    if (args.seed_step or None) != defaults.seed_step:
        words += ['--seed-step', f'{args.seed_step or 0:g}']
    if args.no_refine:
        words.append('--no-refine')
    elif args.refine_step:
        words += ['--refine-step', f'{args.refine_step:g}']
    if args.refine_cases:
        words += ['--refine-cases', *args.refine_cases]
    if args.check_horizon is not None:
        words += ['--check-horizon', f'{args.check_horizon:g}']
    if list(args.cases) != list(rl.CASES):
        words += ['--cases', *args.cases]
    return shlex.join(words)


if __name__ == '__main__':
    sys.exit(main())
