"""
balance-make-bags: write one push bag per scenario.

Of the scenario files (``config/push_scenarios*.yaml``).

Each scenario becomes ``<output-dir>/<name>/``, replacing a bag already there (a directory
that is not a bag is refused). Run from the repository root to refresh the shipped ``bags/``
(every model's scenario file by default; ``--config`` picks files).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from balance_ros.core.errors import BalanceError
from balance_ros.core.io.recording import load_scenarios, write_scenario_bag

SCENARIO_FILES = 'config/push_scenarios*.yaml'
"""The shipped scenario files, one per model, relative to the repository."""


def main(argv: list[str] | None = None) -> int:
    """Write the bags; exit 2 with a message on a bad scenario file or an unwritable bag."""
    parser = argparse.ArgumentParser(prog='balance-make-bags',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--config', type=Path, action='append',
                        help=f'scenario file, repeatable (default: every {SCENARIO_FILES})')
    parser.add_argument('--output-dir', type=Path, default=Path('bags'),
                        help='directory of the bags (default: %(default)s)')
    args = parser.parse_args(argv)
    configs = args.config or sorted(Path().glob(SCENARIO_FILES))
    try:
        for config in configs:
            for scenario in load_scenarios(config):
                bag = write_scenario_bag(scenario, args.output_dir / scenario.name, config.name,
                                         overwrite=True)
                print(
                    f'{bag}: {len(scenario.requests())} requests, {len(scenario.pushes)} pushes, '
                    f'{scenario.duration:g} s')
    except BalanceError as exc:
        print(f'balance-make-bags: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
