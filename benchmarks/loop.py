"""Closed-loop benchmark of the node suite over DDS.

Prints (or with --json gives as one object):
  * latency from a /joint_states message to its effort command, p50 and p99, measured by the
    simulator (publish to receipt), at 100 Hz and 1 kHz: for the full lockstep suite (the
    controller waits for the schedule of the same stamp, so three nodes are in the loop) and
    for the torque controller alone (fixed startup gains, no estimator or scheduler);
  * the lockstep real-time factor of the full suite (sim time over wall time);
  * the estimator's accuracy on the three shipped push bags: constant push size error (%),
    height error (m), impulse error (%), detection delay (ms), each the worst over the bag.

    python benchmarks/loop.py [--json] [--quick]

Targets: p99 < 2 ms at 1 kHz, real-time factor >= 1, size error < 5 %, height error < 5 cm,
detection within 20 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from balance_ros.core.io.run_analysis import RunSummary
from balance_ros.tools.demo import REPO, run_scenario

BAGS = ("impulse_series", "constant_series", "mixed_sequence")
TARGETS = {"latency_p99_ms_1khz": 2.0, "real_time_factor": 1.0, "constant_size_error_pct": 5.0,
           "height_error_m": 0.05, "impulse_error_pct": 5.0, "detection_delay_ms": 20.0}


def _worst(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


def estimator_accuracy(summary: RunSummary) -> dict[str, float]:
    """Worst errors of the estimator over a run's pushes."""
    constant = [e for e in summary.episodes if not e.impulsive]
    impulses = [e for e in summary.episodes if e.impulsive]
    return {
        "constant_size_error_pct": 100 * _worst([e.size_error for e in constant]),
        "impulse_error_pct": 100 * _worst([e.size_error for e in impulses]),
        "height_error_m": _worst([e.height_error for e in summary.episodes]),
        "detection_delay_ms": 1000 * _worst([e.detection_delay for e in summary.episodes]),
        "pushes": len(summary.episodes),
        "fell": summary.fell,
    }


def loop_figures(summary: RunSummary) -> dict[str, float]:
    """Latency and real-time factor from the simulator's loop statistics."""
    keys = ("latency_p50_ms", "latency_p99_ms", "latency_max_ms", "real_time_factor")
    return {k: summary.loop.get(k, math.nan) for k in keys}


def run(quick: bool, workdir: Path) -> dict[str, object]:
    """Every measurement; returns the result object."""
    result: dict[str, object] = {"latency": {}, "estimator": {}}
    rates = {"100hz": 0.01, "1khz": 0.001}
    latency_bag = REPO / "bags" / "mixed_sequence"
    for name, period in rates.items():
        for scheduled in (True, False):
            label = f"{'suite' if scheduled else 'controller_only'}_{name}"
            print(f"latency run: {label}", file=sys.stderr)
            _, summary, problems = run_scenario(
                latency_bag, workdir / label, tail=0.5, timeout=600.0,
                common={"control_period": period}, scheduled=scheduled)
            result["latency"][label] = {**loop_figures(summary), "problems": problems}
    result["real_time_factor"] = result["latency"]["suite_100hz"]["real_time_factor"]
    for bag in BAGS[-1:] if quick else BAGS:
        print(f"estimator run: {bag}", file=sys.stderr)
        _, summary, problems = run_scenario(REPO / "bags" / bag, workdir / bag, tail=3.0, timeout=900.0)
        result["estimator"][bag] = {**estimator_accuracy(summary), "problems": problems}
    result["targets"] = TARGETS
    return result


def print_table(result: dict[str, object]) -> None:
    """Readable tables of the result."""
    print(f"\n{'loop':<26}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'RTF':>7}")
    for label, row in result["latency"].items():
        print(f"{label:<26}{row['latency_p50_ms']:9.2f}{row['latency_p99_ms']:9.2f}"
              f"{row['latency_max_ms']:9.2f}{row['real_time_factor']:7.2f}")
    print(f"\n{'estimator':<18}{'pushes':>7}{'const %':>9}{'impulse %':>10}{'height m':>10}{'delay ms':>9}  fell")
    for bag, row in result["estimator"].items():
        print(f"{bag:<18}{row['pushes']:7d}{row['constant_size_error_pct']:9.2f}{row['impulse_error_pct']:10.2f}"
              f"{row['height_error_m']:10.4f}{row['detection_delay_ms']:9.1f}  {row['fell']}")
    print("\ntargets: " + ", ".join(f"{k} {v}" for k, v in TARGETS.items()))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    parser.add_argument("--quick", action="store_true", help="estimator accuracy on the mixed bag only")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="balance_loop_") as workdir:
        result = run(args.quick, Path(workdir))
    if args.json:
        print(json.dumps(result, default=float))
    else:
        print_table(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
