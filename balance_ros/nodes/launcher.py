"""
Entry points of the node executables.

(``CONSOLE_SCRIPTS`` in setup.py; ``python -m balance_ros.nodes <executable>`` does the same):
shutdown signals are caught first (:class:`~balance_ros.nodes.signals.ShutdownOnSignal`), then the
node's module is imported and run.
"""

from __future__ import annotations

from collections.abc import Callable
import importlib

from balance_ros.nodes.signals import ShutdownOnSignal

EXECUTABLES = ('simulator', 'push_estimator', 'gain_scheduler', 'torque_controller', 'recorder',
               'push_player', 'suite')
"""The node executables, each the ``main`` of the module of its name in balance_ros.nodes."""


def run_executable(name: str, argv: list[str] | None = None) -> int:
    """Catch shutdown signals, then run ``balance_ros.nodes.<name>.main``."""
    if name not in EXECUTABLES:
        raise SystemExit(
            f"balance_ros.nodes: no executable {name!r} (have {', '.join(EXECUTABLES)})")
    ShutdownOnSignal.install()
    return importlib.import_module(f'balance_ros.nodes.{name}').main(argv)


def _entry_point(name: str) -> Callable[[], int]:
    """Return the console-script function of an executable."""
    def main() -> int:
        return run_executable(name)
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
