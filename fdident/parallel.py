"""Run independent cases: serially, on a local process pool, or on a Dask cluster.

Every case is a call ``function(item)`` whose result depends only on ``item``, so the
three ways give identical results; only the order in which cases *finish* differs, and
:func:`run_tasks` always returns the results in the order of ``items``.

CasADi Functions do not pickle. Functions and items must therefore be plain picklable
data (settings, parameter values, names), and each worker builds its models itself and
caches them per process (see :func:`fdident.ride.study.run_case`).

Dask is optional: ``distributed`` is imported only when a scheduler is given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from fdident.errors import ConfigError

#: Progress callback: (number finished so far, total, index of the finished item, result).
Progress = Callable[[int, int, int, Any], None]


def run_tasks(
    function: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    workers: int = 2,
    scheduler: Any = None,
    progress: Progress | None = None,
) -> list[Any]:
    """Evaluate ``function`` on every item and return the results in item order.

    Parameters
    ----------
    function
        A picklable (module-level) function of one item.
    items
        Picklable inputs.
    workers
        Local worker processes; 1 runs serially in this process. Ignored when a
        scheduler is given.
    scheduler
        Address of a Dask distributed scheduler (``"tcp://host:8786"``), or a
        ``distributed.Client`` to use as it is.
    progress
        Called once per finished item.

    Returns
    -------
    list
        ``[function(item) for item in items]``.

    Raises
    ------
    ConfigError
        For a worker count below 1, or when Dask is requested but not installed.
    """
    if int(workers) != workers or workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers}")
    items = list(items)
    if scheduler is not None:
        return _run_dask(function, items, scheduler, progress)
    if workers == 1 or len(items) <= 1:
        return _run_serial(function, items, progress)
    return _run_pool(function, items, int(workers), progress)


def _report(progress: Progress | None, done: int, total: int, index: int, result: Any) -> None:
    if progress is not None:
        progress(done, total, index, result)


def _run_serial(function, items, progress) -> list[Any]:
    results = []
    for index, item in enumerate(items):
        results.append(function(item))
        _report(progress, index + 1, len(items), index, results[-1])
    return results


def _run_pool(function, items, workers, progress) -> list[Any]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # "spawn": a fresh interpreter per worker; forking a process that holds CasADi
    # objects or threads is not safe.
    context = multiprocessing.get_context("spawn")
    results: list[Any] = [None] * len(items)
    with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=context) as pool:
        futures = {pool.submit(function, item): index for index, item in enumerate(items)}
        try:
            for done, future in enumerate(as_completed(futures), start=1):
                index = futures[future]
                results[index] = future.result()
                _report(progress, done, len(items), index, results[index])
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results


def _run_dask(function, items, scheduler, progress) -> list[Any]:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is in the test extra
        raise ConfigError(
            "--scheduler needs dask[distributed] (pip install 'fdident[dask]')"
        ) from None
    own_client = not isinstance(scheduler, Client)
    client = Client(scheduler) if own_client else scheduler
    try:
        futures = client.map(function, items, pure=False)
        index_of = {future.key: index for index, future in enumerate(futures)}
        results: list[Any] = [None] * len(items)
        for done, future in enumerate(as_completed(futures), start=1):
            index = index_of[future.key]
            results[index] = future.result()
            _report(progress, done, len(items), index, results[index])
        return results
    finally:
        if own_client:
            client.close()
