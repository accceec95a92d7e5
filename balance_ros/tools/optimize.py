"""
balance-optimize: regenerate gain tables from a config file (``config/optimize_*.yaml``).

Each table row (a push kind, height and direction) is one continuation over push sizes;
rows run in parallel on Dask distributed (a local cluster, or ``--scheduler`` for an existing one),
with one progress bar over all entries.
"""

from __future__ import annotations

import argparse
import dataclasses
from datetime import datetime, timezone
import functools
import importlib.metadata
from pathlib import Path
import platform
import sys
import time

from balance_ros.core.control.gain_table import GainTable, load_table, ModelSpecFile, TableEntry
from balance_ros.core.errors import BalanceError
from balance_ros.core.model.mirror import mirror_gains, mirror_sources
from balance_ros.core.model.push import IMPULSE_DURATION, Push, PushKind
from balance_ros.core.model.robot import file_checksum
from balance_ros.core.optimization.config import load_optimize_config, OptimizeConfig, TableSpec
from balance_ros.core.optimization.optimize import (
    gain_bounds, GainProblems, optimize_series, repair_height_blends, repair_size_blends,
)
from balance_ros.tools.parallel import check_scheduler, run_in_workers, SCHEDULER_HELP
import casadi
import numpy as np
import pinocchio
import scipy

SOLVER_NAMES = {'slsqp': 'SLSQP (SciPy)', 'snopt': 'SNOPT (Drake)'}
BOUND_REASON = (
    "|K| <= gain_bound_factor x the upright LQR's largest gain of the same torque row and "
    'block (positions or velocities): at a 100 Hz loop higher gains turn encoder and '
    'velocity noise into torque chatter that saturates the actuators, and unbounded '
    'continuation runs away to 1e4-1e6 gains of nearly equal cost that no hardware could run.'
)


@functools.cache
def _setup(config_path: str) -> tuple[OptimizeConfig, GainProblems, np.ndarray, np.ndarray]:
    config = load_optimize_config(config_path)
    problems = config.problems()
    model = problems.model
    lqr = problems.lqr(Push(PushKind.IMPULSE, 0.0, model.head_height(), 0.0))
    return config, problems, lqr, gain_bounds(lqr, config.optimizer.gain_bound_factor)


def _mirrored(config: OptimizeConfig, spec: TableSpec) -> dict[tuple[float, float], float]:
    """
    Rows (height, direction) that are the mirror images of others (-> the source direction).

    Only the source rows (the larger direction) are optimised (:func:`mirror_sources`).
    """
    if config.model_file is None:
        return {}
    model = config.load_model()
    return {(height, direction): source for height in spec.heights
            for direction, source in mirror_sources(model, height, spec.directions).items()}


def _mirror_rows(config: OptimizeConfig, spec: TableSpec,
                 results: dict[tuple[PushKind, float, float], list[TableEntry]]) -> None:
    """Fill the mirrored directions' rows from their sources' (in place)."""
    model = config.load_model()
    for (height, direction), source in _mirrored(config, spec).items():
        rows = []
        for entry in results[(spec.kind, height, source)]:
            gains, desired, effort = mirror_gains(model, entry.gains, entry.desired,
                                                  entry.u_desired)
            rows.append(dataclasses.replace(
                entry, direction=direction, gains=gains, desired=desired, u_desired=effort,
                note=f'{entry.note}; mirror image of the {source:+.4f} rad entry'))
        results[(spec.kind, height, direction)] = rows


def _row(config_path: str, kind: str, height: float, direction: float, impulse_table: str | None,
         ticks: object) -> list[TableEntry]:
    config, problems, _, bounds = _setup(config_path)
    push_kind = PushKind(kind)
    spec = config.table(push_kind)
    if impulse_table is None:
        onset_gains = None
    else:
        table = load_table(impulse_table, problems.model)

        def onset_gains(push: Push) -> np.ndarray:
            """
            Return the scheduler's running-push gains.

            The impulse table at the force's 0.1 s impulse.
            """
            return table.lookup(push.force * IMPULSE_DURATION, push.height, push.direction).gains

    return optimize_series(
        problems, push_kind, list(spec.sizes), height, direction, bounds, config.optimizer,
        progress=lambda: ticks.put((1, None)), onset_gains=onset_gains,
    )


def _onset(config: OptimizeConfig, kind: PushKind, impulse_table: Path | None) -> str | None:
    """
    Return the impulse table a constant table's rows start.

    From (``OptimizerSettings.onset_prefix``), if any.
    """
    if (kind is PushKind.CONSTANT and config.optimizer.onset_prefix > 0
            and impulse_table is not None):
        return str(impulse_table)
    return None


def build_tables(config: OptimizeConfig, kinds: list[PushKind], workers: int,
                 impulse_table: Path | None,
                 scheduler: str | None = None) -> dict[PushKind, GainTable]:
    """
    Optimise every row of the tables of ``kinds`` (not yet saved).

    One job per row, the rows of all the tables at once (constant rows, then the highest pushes,
    first: the longest jobs start first), then the last pass, one job per table and direction (see
    :func:`run_in_workers` for ``workers`` and ``scheduler``). Each table records the wall time of
    the whole build.

    A constant table that starts from the impulse table (``impulse_table``: see
    ``OptimizerSettings.onset_prefix``) must be built in a later call than that table.
    """
    started = time.perf_counter()
    specs = [config.table(kind) for kind in kinds]
    onsets = {spec.kind: _onset(config, spec.kind, impulse_table) for spec in specs}
    rows = sorted(((spec, h, d) for spec in specs for h in spec.heights for d in spec.directions
                   if (h, d) not in _mirrored(config, spec)),
                  key=lambda row: (row[0].kind is PushKind.IMPULSE, -row[1]))
    total = sum(len(spec.sizes) for spec, _, _ in rows)
    results = run_in_workers(
        _row, {(spec.kind, h, d): (str(config.path), spec.kind.value, h, d, onsets[spec.kind])
               for spec, h, d in rows}, workers, total, 'optimising gains', 'entry', scheduler)
    for spec in specs:
        _mirror_rows(config, spec, results)
    return _finish(config, specs, results,
                   time.perf_counter() - started, onsets, workers, scheduler)


def _repair(config_path: str, kind: str, rows: dict[float, list[TableEntry]],
            ticks: object) -> dict[float, list[TableEntry]]:
    """
    One direction's rows (by height) with the gains between rows, then sizes.

    Made to recover.
    """
    config, problems, _, bounds = _setup(config_path)
    push_kind = PushKind(kind)

    def tick() -> None:
        ticks.put((1, None))

    rows = repair_height_blends(problems, push_kind, rows, bounds, config.optimizer, tick)
    return repair_size_blends(problems, push_kind, rows, bounds, config.optimizer, tick)


def _finish(config: OptimizeConfig, specs: list[TableSpec],
            results: dict[tuple[PushKind, float, float],
                          list[TableEntry]], seconds: float, onsets: dict[PushKind, str | None],
            workers: int, scheduler: str | None) -> dict[PushKind, GainTable]:
    """
    Return the last pass (gains between neighbouring rows, then sizes, must recover).

    Then the tables (``seconds``: the build's time so far).

    Mirrored directions are not checked again: they are the mirror images of checked rows.
    """
    started = time.perf_counter()
    jobs, total = {}, 0
    for spec in specs:
        mirrored = _mirrored(config, spec)
        pairs = len(spec.sizes) * (len(spec.heights) - 1) + (len(spec.sizes) - 1) * len(
            spec.heights)
        for direction in spec.directions:
            if not all((h, direction) in mirrored for h in spec.heights):
                jobs[(spec.kind,
                      direction)] = (str(config.path), spec.kind.value,
                                     {h: results[(spec.kind, h, direction)]
                                      for h in spec.heights})
                total += pairs
    repaired = run_in_workers(_repair, jobs, workers, total,
                              'checking gains between rows and sizes', 'pair', scheduler)
    for (kind, direction), rows in repaired.items():
        results.update({(kind, h, direction): entries for h, entries in rows.items()})
    seconds += time.perf_counter() - started
    tables = {}
    for spec in specs:
        _mirror_rows(config, spec, results)
        tables[spec.kind] = _assemble(config, spec, results, seconds, onsets[spec.kind])
    return tables


def _versions(solver: str) -> dict[str, str]:
    """Versions of the libraries a build's figures depend on (Drake's too when SNOPT optimised)."""
    versions = {
        'casadi': casadi.__version__, 'pinocchio': pinocchio.__version__, 'scipy':
        scipy.__version__
    }
    if solver == 'snopt':
        versions['drake'] = importlib.metadata.version('drake')
    return versions


def rows_of(table: GainTable) -> dict[tuple[PushKind, float, float], list[TableEntry]]:
    """Return a table's entries by row (kind, height, direction), sizes ascending."""
    rows: dict[tuple[PushKind, float, float], list[TableEntry]] = {}
    for entry in sorted(table.entries, key=lambda e: e.size):
        rows.setdefault((table.kind, entry.height, entry.direction), []).append(entry)
    return rows


def _assemble(config: OptimizeConfig, spec: TableSpec, results: dict[tuple[PushKind, float, float],
                                                                     list[TableEntry]],
              seconds: float, onset_table: str | None,
              ) -> GainTable:
    _, problems, lqr, bounds = _setup(str(config.path))
    model = problems.model
    entries = [
        e for h in spec.heights for d in spec.directions for e in results[(spec.kind, h, d)]
    ]
    provenance = {
        'command':
        'balance-optimize ' + config.path.name, 'config':
        config.path.name, 'config_sha256':
        file_checksum(config.path), 'created':
        datetime.now(timezone.utc).isoformat(timespec='seconds'), 'build_seconds':
        round(seconds, 1), 'machine':
        platform.platform(), 'versions':
        _versions(config.optimizer.solver), 'rollout':
        dataclasses.asdict(config.rollout), 'model_file':
        None if config.model_file is None else Path(config.model_file).name, 'optimizer':
        dataclasses.asdict(config.optimizer), 'method':
        f'trust-region-safeguarded {SOLVER_NAMES[config.optimizer.solver]} on K / bound with '
        'exact CasADi gradients; '
        'continuation over size; LQR seeds at the equilibrium where continuation does not recover'
        + ('' if config.model_file is None else
           '; rollouts with every foot welded, penalising what a unilateral foot could not do; '
           'verdicts from the simulation where feet lift and land; mirrored rows are the mirror '
           'images of optimised ones'), 'onset_table':
        None if onset_table is None else
        {'file': Path(onset_table).name, 'sha256': file_checksum(Path(onset_table))},
        'lqr_upright':
        lqr.tolist(), 'gain_bounds':
        bounds.tolist(), 'gain_bound_reason':
        BOUND_REASON,
    }
    if config.model_file is None:
        period, state_weight, effort_weight = (config.rollout.control_period,
                                               config.rollout.state_weight,
                                               config.rollout.torque_weight)
        model_spec = None
    else:
        period, state_weight, effort_weight = (model.spec.control_period, model.spec.state_weight,
                                               model.spec.effort_weight)
        provenance['mirrored_rows'] = [{'height': h, 'direction': d, 'mirror_of_direction': src}
                                       for (h, d), src in _mirrored(config, spec).items()]
        model_spec = ModelSpecFile(model.spec.path.name, model.spec_checksum)
    return GainTable(kind=spec.kind, model_name=model.name, urdf=Path(config.urdf).name,
                     urdf_sha256=model.checksum, joints=model.joint_names,
                     states=model.state_names, sizes=np.array(spec.sizes),
                     heights=np.array(spec.heights), directions=np.array(spec.directions),
                     control_period=period, state_weight=tuple(state_weight),
                     torque_weight=tuple(effort_weight), provenance=provenance,
                     entries=tuple(entries), model_spec=model_spec,
                     )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('config', type=Path,
                        help='optimisation config, e.g. config/optimize_sagittal.yaml')
    parser.add_argument('--kind', choices=[k.value for k in PushKind], action='append',
                        help='build only this table (repeatable; default: all configured)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument(
        '--workers', type=int,
        help="local Dask worker processes (default: the config's; 0: no Dask, in this process)")
    engine.add_argument('--scheduler', metavar='tcp://HOST:PORT', help=SCHEDULER_HELP)
    parser.add_argument('--output-dir', type=Path,
                        help="write tables here instead of the config's paths")
    parser.add_argument(
        '--from-tables', type=Path, metavar='DIR',
        help='skip the per-push optimisation: take the entries of the tables in DIR (made '
        'with this config) and run only the final pass between rows')
    args = parser.parse_args(argv)
    try:
        if args.scheduler is not None:
            check_scheduler(args.scheduler)
        config = load_optimize_config(args.config)
        kinds = [PushKind(k) for k in args.kind] if args.kind else [s.kind for s in config.tables]
        outputs = {spec.kind: spec.output for spec in config.tables}
        if args.output_dir:
            args.output_dir.mkdir(parents=True, exist_ok=True)
            outputs = {kind: args.output_dir / path.name for kind, path in outputs.items()}
        workers = config.workers if args.workers is None else args.workers
        stages = [kinds]
        if (PushKind.IMPULSE in kinds and PushKind.CONSTANT in kinds
                and config.optimizer.onset_prefix > 0):
            stages = [[PushKind.IMPULSE],
                      [PushKind.CONSTANT]]  # the constant rows start from the impulse table
        for stage in stages:
            impulse = outputs.get(PushKind.IMPULSE)
            if PushKind.CONSTANT in stage and impulse is not None and not impulse.is_file():
                impulse = config.table(PushKind.IMPULSE).output
            if args.from_tables:
                tables = {}
                for kind in stage:
                    done = load_table(args.from_tables / outputs[kind].name, config.load_model())
                    onset = None if done.provenance.get('onset_table') is None else impulse
                    tables.update(
                        _finish(config, [config.table(kind)], rows_of(done),
                                float(done.provenance['build_seconds']),
                                {kind: _onset(config, kind, onset)}, workers, args.scheduler))
            else:
                tables = build_tables(config, stage, workers, impulse, args.scheduler)
            for kind in sorted(tables, key=lambda k: k is PushKind.CONSTANT):
                table, output = tables[kind], outputs[kind]
                table.save(output)
                recovered = sum(e.recovered_paper for e in table.entries)
                print(
                    f'{output}: {len(table.entries)} entries, {recovered} recover (paper '
                    f"criterion), built in {table.provenance['build_seconds']} s")
    except BalanceError as exc:
        print(f'balance-optimize: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
