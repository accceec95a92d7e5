"""Recovery benchmark: the largest head push each controller recovers from, against reference limits.

    python benchmarks/recovery.py [--json] [--config config/optimize_sagittal.yaml]

Rows are push cases, columns controller × criterion ('paper': joint limits and at rest at the
end; 'physical': also the foot's friction, no pull and centre of pressure on the sole).  Each
figure is followed by its ratio to the reference limit.  The logic is balance_ros.core.optimization.benchmark.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from balance_ros.core.optimization.benchmark import CASES, CONTROLLERS, CRITERIA, SUITE, run_benchmark
from balance_ros.core.errors import BalanceError
from balance_ros.core.model.push import PushKind

# Reference limits: the largest push any controller within the same joint and torque limits
# recovers from, push at the head, ending at rest; measured by trajectory optimisation by the
# issue author.  N·s for impulses, N for constant pushes.
REFERENCE_LIMITS: dict[str, dict[str, float]] = {
    "impulse_forward": {"paper": 18.2, "physical": 15.4},
    "impulse_backward": {"paper": 13.8, "physical": 13.2},
    "constant_forward": {"paper": 84.6, "physical": 64.0},
    "constant_backward": {"paper": 40.2, "physical": 38.4},
}
UNITS = {PushKind.IMPULSE: "N·s", PushKind.CONSTANT: "N"}
DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "config" / "optimize_sagittal.yaml"
CELL = 13


def format_table(result: dict[str, Any]) -> str:
    """The result as a text table: each limit with its ratio to the reference limit."""
    columns = [(c, k) for c in (*CONTROLLERS, SUITE, "reference") for k in CRITERIA]
    lines = [
        f"{'case':<18}{'unit':<5}" + "".join(f"{c:<{2 * CELL}}" for c in (*CONTROLLERS, SUITE, "reference")),
        " " * 23 + "".join(f"{k:<{CELL}}" for _, k in columns),
    ]
    for case in (c for c in CASES if c in result):
        reference = REFERENCE_LIMITS[case]
        cells = [
            f"{result[case][c][k]:5.1f} ({result[case][c][k] / reference[k]:4.0%})" for c, k in columns[:-2]
        ] + [f"{reference[k]:5.1f}" for k in CRITERIA]
        lines.append(f"{case:<18}{UNITS[CASES[case][0]]:<5}" + "".join(f"{c:<{CELL}}" for c in cells))
    lines.append(f"gain tables built in {result['table_build_seconds']:.1f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table (or one JSON object with --json)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="optimisation config with the tables")
    args = parser.parse_args(argv)
    try:
        with tqdm(total=len(CASES) * (len(CONTROLLERS) + 1), unit="job", desc="benchmark", file=sys.stderr) as bar:
            result = run_benchmark(args.config, progress=bar.update)
    except BalanceError as exc:
        print(f"recovery: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({**result, "limits": REFERENCE_LIMITS}, indent=1) if args.json else format_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
