"""One place that sends independent tasks to local processes or to a Dask cluster.

``run_tasks(fn, tasks)`` calls ``fn(task)`` for every task and returns the results in the order
of the tasks, whatever the order in which they finish: on ``workers`` local processes
(:class:`concurrent.futures.ProcessPoolExecutor`; ``workers=1`` runs in this process), or, with
``scheduler="tcp://host:8786"``, on the workers of a Dask distributed cluster the user started
(``dask scheduler`` / ``dask worker tcp://host:8786``). A rich progress bar counts the finished
tasks either way (on stderr; off with ``progress=False``).

Tasks must carry everything they need, their seeds included (derived from the task's identity,
never from the order of execution), so a run gives the same numbers on any engine.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from tmmkit.errors import InputError


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _progress(total: int, description: str, enabled: bool):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    return Progress("[progress.description]{task.description}", BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(),
                    console=Console(stderr=True), disable=not enabled, transient=False)


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], *, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True,
              description: str = "tasks") -> list[Any]:
    """``[fn(t) for t in tasks]``, in parallel (module docstring). An exception raised by a task
    is raised here, after the other tasks are cancelled."""
    tasks = list(tasks)
    results: list[Any] = [None] * len(tasks)
    if not tasks:
        return results
    # connect before the bar is drawn, so that a bad address is one line and nothing else
    client = _connect(scheduler) if scheduler else None
    with _progress(len(tasks), description, progress) as bar:
        job = bar.add_task(description, total=len(tasks))
        if client is not None:
            _run_dask(fn, tasks, client, results, lambda: bar.advance(job))
            return results
        n = min(workers or default_workers(), len(tasks))
        if n <= 1:
            for i, t in enumerate(tasks):
                results[i] = fn(t)
                bar.advance(job)
            return results
        with ProcessPoolExecutor(max_workers=n) as pool:
            futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
            try:
                for f in as_completed(futures):
                    results[futures[f]] = f.result()
                    bar.advance(job)
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    return results


def _connect(scheduler: str):
    """A Dask client of the cluster at ``scheduler``; InputError when it cannot be reached."""
    from distributed import Client

    try:
        return Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:  # ValueError: not an address
        raise InputError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({e})") from None


def _run_dask(fn, tasks, client, results: list, advance: Callable[[], None]) -> None:
    from distributed import as_completed as dask_completed

    try:
        futures = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for f in dask_completed(futures):
            results[index[f.key]] = f.result()
            advance()
    finally:
        client.close()
