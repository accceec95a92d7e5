"""
balance-bag: what `ros2 bag info` and `ros2 bag reindex` do, for pip and colcon users alike.

    balance-bag info DIR      files, size, storage, duration, start, end, messages and topics
                              (the format of `ros2 bag info` on Jazzy)
    balance-bag reindex DIR   rebuild metadata.yaml (and complete an MCAP file cut short, e.g. by
                              a killed recorder) from the complete records on disk

A directory that is not a bag, has no MCAP file or is corrupt beyond repair is reported in one
line naming it and the problem, and the exit code is 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from balance_ros.core.errors import BalanceError
from balance_ros.core.io.bag_io import bag_info, reindex

PROG = 'balance-bag'


def _reindex(directory: Path) -> None:
    result = reindex(directory)
    counts = ', '.join(f'{topic} {count}'
                       for topic, count in result.message_counts.items()) or 'no topics'
    print(f'{directory}: {result.message_total} messages ({counts}); metadata.yaml rebuilt')
    for name in result.rewritten:
        print(f'{directory}: {name} had no summary or footer: rewritten complete')
    if result.dropped_bytes:
        print(f'{directory}: left out the last {result.dropped_bytes} bytes: a record cut short '
              '(being written when the recording stopped)')


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name, text in (('info', 'print what `ros2 bag info` prints'),
                       ('reindex', 'rebuild metadata.yaml from the MCAP files on disk')):
        command = commands.add_parser(name, help=text)
        command.add_argument('directory', type=Path, metavar='DIR', help='a rosbag2 bag directory')
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            print(bag_info(args.directory))
        else:
            _reindex(args.directory)
    except BalanceError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
