"""Where the runs execute: serially, on local processes, or on Dask — same records either way.

Every run is an independent :class:`~gdgaco_mav.experiments.runs.Task`; the
:class:`~gdgaco_mav.experiments.runs.Bundle` (scenarios with their loaded terrain) reaches each
worker once: as the initializer argument of a local process, or by one ``Client.scatter(...,
broadcast=True)`` on Dask, whose future every task then refers to. Records come back in
completion order and are put in task order by the caller (:func:`execute`), so ``--jobs 1``,
``--jobs N`` and ``--dask`` write the same ``results.json`` up to the wall-clock fields.
"""

from __future__ import annotations

import logging
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from gdgaco_mav.experiments.runs import Bundle, Task, run_one

log = logging.getLogger(__name__)

_BUNDLE: Bundle | None = None
#: loggers that report every run's expected events (a baseline finding no route, a re-plan
#: rejected): the records hold them, so a sweep of thousands of runs keeps them out of the terminal
CHATTY = ("gdgaco_mav.companion", "gdgaco_mav.experiments.flight", "gdgaco_mav.sim")


def quiet_chatty_loggers(level: int = logging.ERROR) -> None:
    for name in CHATTY:
        logging.getLogger(name).setLevel(level)


def _init_worker(bundle: Bundle, chatty_level: int | None = None) -> None:
    global _BUNDLE
    _BUNDLE = bundle
    if chatty_level is not None:
        quiet_chatty_loggers(chatty_level)


def _run_in_worker(index: int, task: Task) -> tuple[int, dict]:
    assert _BUNDLE is not None, "worker not initialised"
    return index, run_one(_BUNDLE, task)


def _run_on_dask(bundle: Bundle, index: int, task: Task) -> tuple[int, dict]:
    return index, run_one(bundle, task)


def _serial(bundle: Bundle, tasks: Sequence[Task]) -> Iterator[tuple[int, dict]]:
    for i, t in enumerate(tasks):
        yield i, run_one(bundle, t)


def _processes(bundle: Bundle, tasks: Sequence[Task], jobs: int) -> Iterator[tuple[int, dict]]:
    ctx = multiprocessing.get_context("spawn")  # no inherited locks or numba threads
    chatty = logging.getLogger(CHATTY[0]).level or None
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(bundle, chatty)) as pool:
        futures = [pool.submit(_run_in_worker, i, t) for i, t in enumerate(tasks)]
        for f in as_completed(futures):
            yield f.result()


def _dask(bundle: Bundle, tasks: Sequence[Task], address: str, jobs: int) -> Iterator[tuple[int, dict]]:
    from distributed import Client, LocalCluster, as_completed as dask_completed

    cluster = None
    if address in ("local", "inprocess"):
        cluster = LocalCluster(n_workers=1 if address == "inprocess" else max(1, jobs),
                               threads_per_worker=max(1, jobs) if address == "inprocess" else 1,
                               processes=address != "inprocess", dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        chatty = logging.getLogger(CHATTY[0]).level
        if chatty and cluster is not None and address != "inprocess":
            client.run(quiet_chatty_loggers, chatty)  # our own workers only, not a shared cluster's
        shipped = client.scatter(bundle, broadcast=True)  # once per worker, not per task
        futures = [client.submit(_run_on_dask, shipped, i, t, pure=False) for i, t in enumerate(tasks)]
        for f in dask_completed(futures):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(bundle: Bundle, tasks: Sequence[Task], *, jobs: int = 1, dask: str | None = None,
            progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every task; records in task order. ``dask``: a scheduler address (``tcp://host:8786``),
    ``"local"`` (a LocalCluster of ``jobs`` processes) or ``"inprocess"`` (one in-process worker
    with ``jobs`` threads, for tests); else ``jobs`` local processes (1: serial, in this process)."""
    if dask:
        it = _dask(bundle, tasks, dask, jobs)
    elif jobs > 1:
        it = _processes(bundle, tasks, jobs)
    else:
        it = _serial(bundle, tasks)
    out: list[dict | None] = [None] * len(tasks)
    for i, rec in it:
        out[i] = rec
        if progress is not None:
            progress(rec)
    return [r for r in out if r is not None]
