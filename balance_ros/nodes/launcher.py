"""
Entry points of the node executables.

(``CONSOLE_SCRIPTS`` in setup.py; ``python -m balance_ros.nodes <executable>`` does the same):
shutdown signals are caught first (:class:`~balance_ros.nodes.signals.ShutdownOnSignal`), then the
node's module is imported and run.
"""

from __future__ import annotations

from collections.abc import Callable
import importlib
import logging
import os
import sys
from typing import NoReturn

from balance_ros.nodes.signals import ShutdownOnSignal

EXECUTABLES = ('simulator', 'push_estimator', 'gain_scheduler', 'torque_controller', 'recorder',
               'push_player', 'suite')
"""The node executables, each the ``main`` of the module of its name in balance_ros.nodes."""


def run_executable(name: str, argv: list[str] | None = None) -> NoReturn:
    """
    Catch shutdown signals, run ``balance_ros.nodes.<name>.main``, end the process with its code.

    Once ``main`` has returned (its nodes closed, their endpoints released:
    ``common.run_nodes``), the output is flushed and the process ends at once (:func:`end_process`;
    so do the modules run as ``python -m balance_ros.nodes.<name>``),
    without the interpreter's teardown, which would destroy the nodes and the DDS participant
    (``common.release_endpoints`` says why not).  An exception from ``main`` propagates as usual.
    """
    if name not in EXECUTABLES:
        raise SystemExit(
            f"balance_ros.nodes: no executable {name!r} (have {', '.join(EXECUTABLES)})")
    ShutdownOnSignal.install()
    end_process(importlib.import_module(f'balance_ros.nodes.{name}').main(argv))


def end_process(code: int) -> NoReturn:
    """Flush the output and end the process at once with ``code`` (see :func:`run_executable`)."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _entry_point(name: str) -> Callable[[], NoReturn]:
    """Return the console-script function of an executable."""
    def main() -> NoReturn:
        run_executable(name)
    main.__name__ = main.__qualname__ = name
    main.__doc__ = f'The ``{name}`` executable.'
    return main


simulator = _entry_point('simulator')
push_estimator = _entry_point('push_estimator')
gain_scheduler = _entry_point('gain_scheduler')
torque_controller = _entry_point('torque_controller')
recorder = _entry_point('recorder')
push_player = _entry_point('push_player')
suite = _entry_point('suite')
