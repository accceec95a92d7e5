"""balance-optimize: regenerate gain tables from a config file (``config/optimize_*.yaml``).

Each table row (a push kind, height and direction) is one continuation over push sizes;
rows run in parallel worker processes, with one progress bar over all entries.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import multiprocessing
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import datetime, timezone
from pathlib import Path

import casadi
import numpy as np
import pinocchio
import scipy
from tqdm import tqdm

from balance_ros.core.optimization.config import OptimizeConfig, TableSpec, load_optimize_config
from balance_ros.core.errors import BalanceError
from balance_ros.core.control.gain_table import GainTable, TableEntry, load_table
from balance_ros.core.optimization.lqr import lqr_gains
from balance_ros.core.model.robot import file_checksum
from balance_ros.core.optimization.optimize import gain_bounds, optimize_series, repair_height_blends
from balance_ros.core.model.push import IMPULSE_DURATION, Push, PushKind
from balance_ros.core.optimization.rollout import RolloutFactory

BOUND_REASON = (
    "|K| <= gain_bound_factor x the upright LQR's largest gain of the same torque row and "
    "block (positions or velocities): at a 100 Hz loop higher gains turn encoder and "
    "velocity noise into torque chatter that saturates the actuators, and unbounded "
    "continuation runs away to 1e4-1e6 gains of nearly equal cost that no hardware could run."
)


@functools.cache
def _setup(config_path: str) -> tuple[OptimizeConfig, RolloutFactory, np.ndarray, np.ndarray]:
    config = load_optimize_config(config_path)
    model = config.load_model()
    factory = RolloutFactory(model, config.rollout)
    head = model.push_point(model.head_height())
    lqr = lqr_gains(factory, np.zeros(model.nx), np.zeros(3), head)
    return config, factory, lqr, gain_bounds(lqr, config.optimizer.gain_bound_factor)


def _row(config_path: str, kind: str, height: float, direction: float, ticks: object,
         impulse_table: str | None) -> list[TableEntry]:
    config, factory, _, bounds = _setup(config_path)
    push_kind = PushKind(kind)
    spec = config.table(push_kind)
    onset_gains = None
    if impulse_table is not None:
        table = load_table(impulse_table, factory.model)

        def onset_gains(push: Push) -> np.ndarray:
            """The scheduler's running-push gains: the impulse table at the force's 0.1 s impulse."""
            return table.lookup(push.force * IMPULSE_DURATION, push.height, push.direction).gains

    return optimize_series(
        factory, push_kind, list(spec.sizes), height, direction, bounds, config.optimizer,
        progress=lambda: ticks.put(1), onset_gains=onset_gains,
    )


def build_table(config: OptimizeConfig, kind: PushKind, workers: int, impulse_table: Path | None) -> GainTable:
    """Optimise every row of one table (not yet saved).

    A constant table is optimised after the impulse table it starts from
    (``impulse_table``: see ``OptimizerSettings.onset_prefix``).
    """
    specs = [config.table(kind)]
    onset = str(impulse_table) if kind is PushKind.CONSTANT and config.optimizer.onset_prefix > 0 else None
    rows = [(spec, h, d) for spec in specs for h in spec.heights for d in spec.directions]
    total = sum(len(spec.sizes) for spec, _, _ in rows)
    results: dict[tuple[PushKind, float, float], list[TableEntry]] = {}
    started = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager, ProcessPoolExecutor(workers, mp_context=context) as pool:
        ticks = manager.Queue()
        futures = {
            pool.submit(_row, str(config.path), spec.kind.value, h, d, ticks, onset): (spec.kind, h, d)
            for spec, h, d in rows
        }
        with tqdm(total=total, unit="entry", desc="optimising gains", file=sys.stderr) as bar:
            pending = set(futures)
            while pending:
                while not ticks.empty():
                    ticks.get()
                    bar.update()
                done = {f for f in pending if f.done()}
                for future in done:
                    results[futures[future]] = future.result()
                pending -= done
                time.sleep(0.1)
            while not ticks.empty():
                ticks.get()
                bar.update()
    return _finish(config, specs[0], results, time.perf_counter() - started, onset)


def _finish(config: OptimizeConfig, spec: TableSpec, results: dict[tuple[PushKind, float, float], list[TableEntry]],
            seconds: float, onset: str | None) -> GainTable:
    """The last pass (gains between neighbouring rows must recover), then the table."""
    _, factory, _, bounds = _setup(str(config.path))
    started = time.perf_counter()
    with tqdm(total=len(spec.sizes) * (len(spec.heights) - 1) * len(spec.directions), unit="pair",
              desc="checking gains between rows", file=sys.stderr) as bar:
        for direction in spec.directions:
            rows = {h: results[(spec.kind, h, direction)] for h in spec.heights}
            repaired = repair_height_blends(factory, spec.kind, rows, bounds, config.optimizer, bar.update)
            results.update({(spec.kind, h, direction): entries for h, entries in repaired.items()})
    return _assemble(config, spec, results, seconds + time.perf_counter() - started, onset)


def rows_of(table: GainTable) -> dict[tuple[PushKind, float, float], list[TableEntry]]:
    """A table's entries by row (kind, height, direction), sizes ascending."""
    rows: dict[tuple[PushKind, float, float], list[TableEntry]] = {}
    for entry in sorted(table.entries, key=lambda e: e.size):
        rows.setdefault((table.kind, entry.height, entry.direction), []).append(entry)
    return rows


def _assemble(
    config: OptimizeConfig, spec: TableSpec, results: dict[tuple[PushKind, float, float], list[TableEntry]],
    seconds: float, onset_table: str | None,
) -> GainTable:
    _, factory, lqr, bounds = _setup(str(config.path))
    model = factory.model
    entries = [e for h in spec.heights for d in spec.directions for e in results[(spec.kind, h, d)]]
    provenance = {
        "command": "balance-optimize " + config.path.name,
        "config": config.path.name,
        "config_sha256": file_checksum(config.path),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "build_seconds": round(seconds, 1),
        "machine": platform.platform(),
        "versions": {"casadi": casadi.__version__, "pinocchio": pinocchio.__version__, "scipy": scipy.__version__},
        "rollout": dataclasses.asdict(config.rollout),
        "optimizer": dataclasses.asdict(config.optimizer),
        "method": "trust-region-safeguarded SLSQP on K / bound with exact CasADi gradients; "
                  "continuation over size; LQR seeds at the equilibrium where continuation does not recover",
        "onset_table": None if onset_table is None else {
            "file": Path(onset_table).name, "sha256": file_checksum(Path(onset_table))},
        "lqr_upright": lqr.tolist(),
        "gain_bounds": bounds.tolist(),
        "gain_bound_reason": BOUND_REASON,
    }
    return GainTable(
        kind=spec.kind, model_name=model.name, urdf=model.urdf_path.name, urdf_sha256=model.checksum,
        joints=model.joint_names, states=model.state_names, sizes=np.array(spec.sizes),
        heights=np.array(spec.heights), directions=np.array(spec.directions),
        control_period=config.rollout.control_period, state_weight=config.rollout.state_weight,
        torque_weight=config.rollout.torque_weight, provenance=provenance, entries=tuple(entries),
    )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", type=Path, help="optimisation config, e.g. config/optimize_sagittal.yaml")
    parser.add_argument("--kind", choices=[k.value for k in PushKind], action="append",
                        help="build only this table (repeatable; default: all configured)")
    parser.add_argument("--workers", type=int, help="worker processes (default: the config's)")
    parser.add_argument("--output-dir", type=Path, help="write tables here instead of the config's paths")
    parser.add_argument("--from-tables", type=Path, metavar="DIR",
                        help="skip the per-push optimisation: take the entries of the tables in DIR (made "
                             "with this config) and run only the final pass between rows")
    args = parser.parse_args(argv)
    try:
        config = load_optimize_config(args.config)
        kinds = [PushKind(k) for k in args.kind] if args.kind else [s.kind for s in config.tables]
        outputs = {spec.kind: spec.output for spec in config.tables}
        if args.output_dir:
            args.output_dir.mkdir(parents=True, exist_ok=True)
            outputs = {kind: args.output_dir / path.name for kind, path in outputs.items()}
        for kind in sorted(kinds, key=lambda k: k is PushKind.CONSTANT):  # impulses first
            impulse = outputs.get(PushKind.IMPULSE)
            if kind is PushKind.CONSTANT and impulse is not None and not impulse.is_file():
                impulse = config.table(PushKind.IMPULSE).output
            if args.from_tables:
                done = load_table(args.from_tables / outputs[kind].name, config.load_model())
                onset = done.provenance.get("onset_table")
                table = _finish(config, config.table(kind), rows_of(done), float(done.provenance["build_seconds"]),
                                None if onset is None else str(args.from_tables / onset["file"]))
            else:
                table = build_table(config, kind, args.workers or config.workers, impulse)
            output = outputs[kind]
            table.save(output)
            recovered = sum(e.recovered_paper for e in table.entries)
            print(f"{output}: {len(table.entries)} entries, {recovered} recover (paper criterion), "
                  f"built in {table.provenance['build_seconds']} s")
    except BalanceError as exc:
        print(f"balance-optimize: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
