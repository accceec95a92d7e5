"""
Shutdown on SIGINT and SIGTERM for the node executables, from the process's first instant.

Standard library only, so :mod:`balance_ros.nodes.launcher` can install it before the node's
heavy imports (rclpy, Pinocchio): a signal that arrives while they load is not lost either.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
from typing import ClassVar

SHUTDOWN_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that end a node process cleanly, however many arrive and whenever."""
STACK_SIGNAL = signal.SIGUSR1
"""The signal that makes a node process write every thread's stack to stderr and go on (what a
supervisor asks for before it kills a node that does not stop)."""


class ShutdownOnSignal:
    """
    Turns every SIGINT and SIGTERM into one orderly shutdown request.

    rclpy's own handlers are not used (``common.run_nodes`` initialises rclpy with
    ``SignalHandlerOptions.NO``): they raise KeyboardInterrupt wherever the main thread happens to
    be (a second signal interrupted the recorder finalising its bag) and the EventsExecutor does
    not wake for them.  Here the C level handler only writes the signal number to a pipe
    (``signal.set_wakeup_fd``, whichever thread the signal hits); a watcher thread reads it and
    sets :attr:`requested` on the first one; later ones are logged and ignored.  The spinning loop
    of ``common.run_nodes`` sees the flag within its SPIN_TIMEOUT, closes its nodes and exits 0.
    (The watcher does not shut the rclpy context down itself: the EventsExecutor's wake-up from
    another thread deadlocks with its spinning thread.)  One per process: :meth:`install`.
    """

    _installed: ClassVar[ShutdownOnSignal | None] = None

    def __init__(self) -> None:
        self.received: list[int] = []
        """The signals received, in order."""
        self.requested = threading.Event()
        """Set by the first signal."""
        self._read, write = os.pipe()
        os.set_blocking(write, False)
        for number in SHUTDOWN_SIGNALS:
            signal.signal(number, self._noted)
        signal.set_wakeup_fd(write, warn_on_full_buffer=False)
        faulthandler.register(STACK_SIGNAL, all_threads=True)  # a C handler: never in the pipe
        threading.Thread(target=self._watch, name='shutdown-on-signal', daemon=True).start()

    @classmethod
    def install(cls) -> ShutdownOnSignal:
        """Return the process's instance, installed on the first call (from the main thread)."""
        if cls._installed is None:
            cls._installed = cls()
        return cls._installed

    def ignore_further(self) -> None:
        """
        Ignore shutdown signals from now on.

        The nodes are closed, and the interpreter's own finalisation would otherwise restore the
        default disposition, so that a signal during the exit (the second of a Ctrl-C, say) killed
        the process instead of letting it exit 0.
        """
        for number in SHUTDOWN_SIGNALS:
            signal.signal(number, signal.SIG_IGN)

    @staticmethod
    def _noted(number: int, frame: object) -> None:
        """Handle the signal at Python level: nothing to do, the watcher has the signal already."""

    def _watch(self) -> None:
        while True:
            for number in os.read(self._read, 64):
                self.received.append(number)
                name = signal.Signals(number).name
                if len(self.received) == 1:
                    print(f'[balance_ros] {name}: shutting down', file=sys.stderr, flush=True)
                    self.requested.set()
                else:
                    print(f'[balance_ros] {name} again: already shutting down', file=sys.stderr,
                          flush=True)
