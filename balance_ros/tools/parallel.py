"""
Jobs on Dask distributed behind one progress bar, for the offline tools.

Each job is ``function(*args, ticks)``; it reports progress by putting ``(advance, label)`` on
``ticks`` (``advance`` ticks of the bar, ``label`` its postfix or None).  Jobs run on a
``distributed.LocalCluster`` of ``workers`` processes with one thread each (workers are spawned:
CasADi and Pinocchio objects are built inside them, never inherited), on an existing cluster
(``scheduler``: ``tcp://HOST:PORT``; its scheduler and workers need balance_ros installed, the
workers the same paths), or, with ``workers=0``, one after the other in this process.  On a cluster
ticks go through a ``distributed.Queue`` the bar drains as the futures complete.  Every job runs
with one BLAS thread wherever it runs: OpenBLAS's results change in the last bits with its thread
count, and this way a cluster's results are bit for bit the in-process ones.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
import contextlib
import logging
import re
import sys
from typing import Any
import uuid

from balance_ros.core.errors import ConfigError
from threadpoolctl import threadpool_limits
from tqdm import tqdm

SCHEDULER_HELP = (
    'address of an existing Dask scheduler, tcp://HOST:PORT (default: a local cluster of '
    '--workers processes; --workers 0 runs in this process)')
CONNECT_TIMEOUT = 10.0  # s to reach an existing scheduler
_ADDRESS = re.compile(r'(tcp|tls)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):(\d{1,5})')


def check_scheduler(address: str) -> str:
    """``address`` if it has the form ``tcp://HOST:PORT`` (or ``tls://``), else a ConfigError."""
    match = _ADDRESS.fullmatch(address)
    if match is None or not 0 < int(match.group(3)) < 65536:
        raise ConfigError(f'--scheduler {address!r}: expected tcp://HOST:PORT')
    return address


def _advance(bar: tqdm, advance: int, label: str | None) -> None:
    if bar.n + advance > bar.total:
        bar.total = bar.n + advance
    bar.update(advance)
    if label is not None:
        bar.set_postfix_str(label)


def _single_threaded(function: Callable[..., Any], *args: Any) -> Any:
    """``function(*args)`` with BLAS and OpenMP limited to one thread."""
    with threadpool_limits(limits=1):
        return function(*args)


class _BarTicks:
    """The ``ticks`` of in-process jobs: each put advances the bar at once."""

    def __init__(self, bar: tqdm) -> None:
        self.bar = bar

    def put(self, tick: tuple[int, str | None]) -> None:
        _advance(self.bar, *tick)


class _QueueTicks:
    """
    The ``ticks`` of cluster jobs: a put goes to the ``distributed.Queue`` of that name.

    Only the name travels with the job (a Queue object in a job's arguments is unpickled by the
    scheduler too, which deadlocks a scheduler running in the submitting process); the queue is
    opened on the worker at the first put.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.queue: Any = None

    def put(self, tick: tuple[int, str | None]) -> None:
        if self.queue is None:
            from distributed import Queue, get_client

            self.queue = Queue(self.name, client=get_client())
        self.queue.put(tick)


def _client(stack: contextlib.ExitStack, workers: int, scheduler: str | None) -> Any:
    """
    Return a Dask client of the existing ``scheduler``.

    Or of a new local cluster (closed with ``stack``).
    """
    from distributed import Client, LocalCluster

    if scheduler is None:
        cluster = stack.enter_context(LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
            memory_limit=0, silence_logs=logging.ERROR))
        return stack.enter_context(Client(cluster))
    try:
        return stack.enter_context(Client(check_scheduler(scheduler), timeout=CONNECT_TIMEOUT))
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f'--scheduler {scheduler}: no Dask scheduler reachable there '
                          f'within {CONNECT_TIMEOUT:g} s') from exc


def run_in_workers(function: Callable[..., Any], jobs: dict[Hashable, tuple[Any, ...]],
                   workers: int, total: int, desc: str, unit: str,
                   scheduler: str | None = None) -> dict[Hashable, Any]:
    """
    ``{key: function(*args, ticks)}`` over ``jobs`` (key -> args), in submission order.

    ``workers``: local cluster size (0: in this process; ignored with ``scheduler``).
    ``total`` is the bar's expected number of ticks (it grows if jobs report more).  The first
    job that raises cancels the rest, and its exception propagates.
    """
    if workers < 0:
        raise ConfigError(f'--workers must be at least 0, not {workers}')
    with tqdm(total=total, unit=unit, desc=desc, file=sys.stderr) as bar:
        if workers == 0 and scheduler is None:
            ticks = _BarTicks(bar)
            return {key: _single_threaded(function, *args, ticks) for key, args in jobs.items()}
        with contextlib.ExitStack() as stack:
            return _run_on_cluster(_client(stack, workers, scheduler), function, jobs, bar)


def _run_on_cluster(client: Any, function: Callable[..., Any],
                    jobs: dict[Hashable, tuple[Any, ...]], bar: tqdm) -> dict[Hashable, Any]:
    from distributed import Queue, wait

    tag = uuid.uuid4().hex
    ticks = Queue(f'ticks-{tag}', client=client)
    worker_ticks = _QueueTicks(ticks.name)

    def drain() -> None:
        for tick in ticks.get(batch=True):
            _advance(bar, *tick)

    futures = {
        client.submit(_single_threaded, function, *args, worker_ticks, key=f'job-{i}-{tag}',
                      pure=False): key
        for i, (key, args) in enumerate(jobs.items())
    }
    results: dict[Hashable, Any] = {}
    pending = set(futures)
    try:
        while pending:
            with contextlib.suppress(TimeoutError):
                wait(list(pending), timeout=0.2, return_when='FIRST_COMPLETED')
            drain()
            for future in [f for f in pending if f.done()]:
                pending.discard(future)
                results[futures[future]] = future.result()
    except BaseException:
        client.cancel(list(pending))
        raise
    drain()
    ticks.close()
    return {key: results[key] for key in jobs}
