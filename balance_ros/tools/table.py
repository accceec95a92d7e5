"""
balance-table: describe gain tables, and rewrite version-1 tables as version 2.

    balance-table info FILE               kind, model, efforts, states, axes, entries, recoveries
    balance-table migrate FILE [FILE ...] rewrite version-1 files as version 2, in place

A file that cannot be read or is not a valid table is reported in one line naming it, and
the exit code is 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
import sys

from balance_ros.core.control.gain_table import (
    GainTable, read_document, SIZE_UNITS, table_from_json, VERSION,
)
from balance_ros.core.errors import BalanceError

PROG = 'balance-table'
AXIS_UNITS = {'height': 'm', 'direction': 'rad'}


def _read(path: Path) -> tuple[int, GainTable]:
    """Return the file's format version and its (validated) table."""
    doc = read_document(path)
    table = table_from_json(doc, str(path), path)
    return doc['version'], table


def info(path: Path) -> None:
    """Print what a table holds."""
    version, table = _read(path)
    model = f'{table.model_name} ({table.urdf}, sha256 {table.urdf_sha256[:12]}…'
    if table.model_spec is not None:
        model += f'; spec {table.model_spec.path}, sha256 {table.model_spec.sha256[:12]}…'
    units = {'size': SIZE_UNITS[table.kind], **AXIS_UNITS}
    n_s, n_h, n_d = table.shape
    print(f'{path}: gain table, format version {version}' +
          ('' if version ==
           VERSION else f' (loads migrated; `{PROG} migrate` rewrites it as version {VERSION})'))
    print(f'  kind: {table.kind.value}')
    print(f'  model: {model})')
    print(f"  efforts ({len(table.efforts)}): {', '.join(table.efforts)}")
    print(f"  states ({len(table.states)}): {', '.join(table.states)}")
    for name, axis in (('size', table.sizes), ('height', table.heights), ('direction',
                                                                          table.directions)):
        print(f"  axis {name} ({axis.size}, {units[name]}): {', '.join(f'{v:g}' for v in axis)}")
    print(f'  entries: {len(table.entries)} ({n_s} sizes × {n_h} heights × {n_d} directions)')
    for criterion in ('paper', 'physical'):
        recovered = sum(getattr(e, f'recovered_{criterion}') for e in table.entries)
        print(f'  recover ({criterion} criterion): {recovered} of {len(table.entries)}')


def migrate(path: Path) -> None:
    """Rewrite a version-1 file as version 2 (atomically); a version-2 file is left as it is."""
    version, table = _read(path)
    if version == VERSION:
        print(f'{path}: already version {VERSION}, left unchanged')
        return
    table.save(path)
    print(f'{path}: version {version} -> {VERSION}, {len(table.entries)} entries')


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    described = commands.add_parser('info', help='describe a table')
    described.add_argument('files', type=Path, nargs=1, metavar='FILE', help='a gain table file')
    migrated = commands.add_parser('migrate',
                                   help='rewrite version-1 tables as version 2, in place')
    migrated.add_argument('files', type=Path, nargs='+', metavar='FILE', help='gain table files')
    args = parser.parse_args(argv)
    action: Callable[[Path], None] = {'info': info, 'migrate': migrate}[args.command]
    status = 0
    for path in args.files:
        try:
            action(path)
        except BalanceError as exc:
            print(f'{PROG}: {exc}', file=sys.stderr)
            status = 2
        except OSError as exc:
            print(f'{PROG}: {path}: {exc.strerror or exc}', file=sys.stderr)
            status = 2
    return status


if __name__ == '__main__':
    sys.exit(main())
