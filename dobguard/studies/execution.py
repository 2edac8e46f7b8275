"""Where a study's work runs: in this process, or on Dask worker processes.

- :func:`dask_client`: a client of a running scheduler, or of a ``distributed.LocalCluster`` of worker
  processes started (and stopped, quietly) here; Ctrl-C cancels what is left.
- :func:`map_on_dask`: ``on_result(fn(*args))`` for a list of independent calls, as they finish.
- :func:`run_plan`: a plan of *preparations* (work shared by several tasks: a calibration, computed
  once in the whole study) and *tasks* that depend on one preparation each, serially or on Dask, each
  task's result handed to ``on_result`` as it finishes.

Worker processes, not threads: pythonfmu FMUs share the interpreter lock and the module cache.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence


@dataclass
class Plan:
    """Work in two levels.

    Attributes
    ----------
    prepare : callable
        ``prepare(*args)`` -> a preparation (picklable, small).
    preparations : list of tuple
        The arguments of each preparation.
    run : callable
        ``run(preparation, *args)`` -> a task's result (a list of rows).
    tasks : list of (int, tuple)
        Per task, the index of its preparation and its own arguments.
    """

    prepare: Callable[..., Any]
    preparations: list[tuple] = field(default_factory=list)
    run: Callable[..., Any] = None
    tasks: list[tuple[int, tuple]] = field(default_factory=list)


def run_plan(plan: Plan, on_result: Callable[[Any], None], serial: bool, scheduler: str | None = None,
             workers: int | None = None) -> None:
    """Run ``plan``: every preparation once, every task after its own preparation.

    Serially: task by task, each preparation where its first task needs it (kept while later tasks
    use it).  On Dask: the preparations as tasks of their own, each task depending on its
    preparation's future (so a preparation shared by tasks on two workers is computed once and its
    result sent to both), results handed over as tasks finish.
    """
    if serial:
        last_use = {p: i for i, (p, _) in enumerate(plan.tasks)}
        done: dict[int, Any] = {}
        for i, (p, args) in enumerate(plan.tasks):
            if p not in done:
                done[p] = plan.prepare(*plan.preparations[p])
            on_result(plan.run(done[p], *args))
            if last_use[p] == i:
                del done[p]
        return
    with dask_client(scheduler, workers) as (client, poll):
        prepared = [client.submit(plan.prepare, *args, pure=False) for args in plan.preparations]
        futures = [client.submit(plan.run, prepared[p], *args, pure=False) for p, args in plan.tasks]
        _gather_as_completed(client, futures, on_result, poll, extra=prepared)


def map_on_dask(fn, calls: list[tuple], on_result, scheduler: str | None = None, workers: int | None = None) -> None:
    """``on_result(fn(*args))`` for every ``args`` of ``calls``, on Dask, in the order they finish.

    ``scheduler``: a running scheduler's address, else a ``distributed.LocalCluster`` of ``workers``
    worker processes (default: one per CPU) started and stopped here.  Ctrl-C cancels what is left
    and stops the cluster quietly (KeyboardInterrupt is raised here); what ``on_result`` wrote stays.
    """
    with dask_client(scheduler, workers) as (client, poll):
        futures = [client.submit(fn, *args, pure=False) for args in calls]
        _gather_as_completed(client, futures, on_result, poll)


def _gather_as_completed(client, futures, on_result, poll, extra=()) -> None:
    from distributed import as_completed

    try:
        finished = as_completed(futures)
        while not finished.is_empty():
            poll()
            batch = finished.next_batch(block=False)
            if not batch:
                time.sleep(0.02)
            for fut in batch:
                on_result(fut.result())
                fut.release()  # its rows are written: the worker may forget them
        poll()
    except KeyboardInterrupt:
        client.cancel(list(futures) + list(extra))
        raise


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[tuple[Any, Callable]]:
    """``(client, poll)``: a Dask client and a function that raises KeyboardInterrupt once Ctrl-C was
    pressed (our own SIGINT handler sets a flag: Dask's threads and handlers never see the signal).

    On leaving, the client closes and an embedded cluster stops, with Dask's loggers quieted in every
    process first: the heartbeats and comms that a closing cluster cuts are logged with tracebacks
    (``CommClosedError``), which say nothing about a study that has finished or was interrupted.
    """
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        # a Ctrl-C reaches every process of the terminal's group: the workers leave it to this
        # one, which stops them (else each prints its own traceback)
        client.run(_ignore_interrupts)
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(1)) if _main_thread() else None

    def poll() -> None:
        if interrupted:
            raise KeyboardInterrupt

    try:
        yield client, poll
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        levels = None
        if cluster is not None:
            with contextlib.suppress(Exception):  # a worker already gone: nothing to quiet
                client.run(_quiet_logs)
            levels = _quiet_logs()
        client.close()
        if cluster is not None:
            cluster.close()
            _restore_logs(levels)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


_LOGGERS = ("distributed", "tornado")


def _quiet_logs() -> dict[str, int]:
    """Dask's loggers at CRITICAL (in a worker, or in this process); their levels before."""
    import logging

    before = {}
    for name in _LOGGERS:
        before[name] = logging.getLogger(name).level
        logging.getLogger(name).setLevel(logging.CRITICAL)
    return before


def _restore_logs(levels: dict[str, int] | None) -> None:
    import logging

    for name, level in (levels or {}).items():
        logging.getLogger(name).setLevel(level)


def _ignore_interrupts() -> None:
    """In a Dask worker: SIGINT ignored (the client's process handles Ctrl-C and stops the cluster)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def batches(items: Sequence[Any], size: int) -> list[list[Any]]:
    """``items`` in consecutive lists of at most ``size``."""
    return [list(items[i:i + size]) for i in range(0, len(items), max(1, size))]
