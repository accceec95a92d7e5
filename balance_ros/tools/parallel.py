"""Jobs in worker processes behind one progress bar, for the offline tools.

Each job is ``function(*args, ticks)``; a worker reports progress by putting ``(advance, label)``
on ``ticks`` (``advance`` ticks of the bar, ``label`` its postfix or None).  Workers are spawned
(CasADi and Pinocchio objects are built inside them, never inherited).
"""

from __future__ import annotations

import multiprocessing
import queue
import sys
from collections.abc import Callable, Hashable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from tqdm import tqdm


def run_in_workers(function: Callable[..., Any], jobs: dict[Hashable, tuple[Any, ...]], workers: int,
                   total: int, desc: str, unit: str) -> dict[Hashable, Any]:
    """``{key: function(*args, ticks)}`` over ``jobs`` (key -> args), ``workers`` at a time.

    ``total`` is the bar's expected number of ticks (it grows if workers report more).  The first
    job that raises cancels the rest, and its exception propagates.
    """
    context = multiprocessing.get_context("spawn")
    results: dict[Hashable, Any] = {}
    with context.Manager() as manager, ProcessPoolExecutor(max(1, workers), mp_context=context) as pool, \
            tqdm(total=total, unit=unit, desc=desc, file=sys.stderr) as bar:
        ticks = manager.Queue()

        def drain() -> None:
            while True:
                try:
                    advance, label = ticks.get_nowait()
                except queue.Empty:
                    return
                if bar.n + advance > bar.total:
                    bar.total = bar.n + advance
                bar.update(advance)
                if label is not None:
                    bar.set_postfix_str(label)

        futures = {pool.submit(function, *args, ticks): key for key, args in jobs.items()}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                drain()
                for future in done:
                    results[futures[future]] = future.result()
        except BaseException:
            for future in pending:
                future.cancel()
            raise
        drain()
    return results
