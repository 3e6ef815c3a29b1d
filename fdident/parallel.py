"""Run independent cases: serially, on a local process pool, or on a Dask cluster.

Every case is a call ``function(item)`` whose result depends only on ``item``, so the
three ways give identical results; only the order in which cases *finish* differs, and
:func:`run_tasks` always returns the results in the order of ``items``.

CasADi Functions do not pickle. Functions and items must therefore be plain picklable
data (settings, parameter values, traces, names), and each worker builds its models itself
and caches them per process (see :func:`fdident.ride.study.run_case`).

Where the cases run is chosen by one option, parsed in one place (:func:`parse_scheduler`)
for every command that has it:

- absent: ``workers`` local processes (``spawn`` process pool), or this process if
  ``workers`` is 1 or there is a single case;
- ``local``: a Dask ``LocalCluster`` of ``workers`` processes with one thread each, started
  for the command and closed after it (:func:`scheduler_session`);
- ``tcp://host:port`` (or ``tls://``): the Dask cluster whose scheduler listens there. Its
  workers must have fdident installed; files are read and written by the command, never by
  the workers, so they need not share a file system with it.

Dask is optional: ``distributed`` is imported only when a scheduler is given.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from fdident.errors import ConfigError

#: Progress callback: (number finished so far, total, index of the finished item, result).
Progress = Callable[[int, int, int, Any], None]

#: The ``--scheduler`` value that starts a Dask ``LocalCluster`` for the command.
LOCAL = "local"
#: A Dask scheduler address: protocol, host, optional port (``inproc://`` for in-process tests).
_ADDRESS = re.compile(
    r"^(?:tcp|tls|ucx|ws|wss)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+)(?::(\d{1,5}))?$"
    r"|^inproc://\S+$"
)
#: Seconds to wait for a remote scheduler before giving up (Dask's default is 30 s).
CONNECT_TIMEOUT = 20.0


def parse_scheduler(text: str | None, location: str = "--scheduler") -> str | None:
    """Check a ``--scheduler`` value.

    Parameters
    ----------
    text
        ``None`` or empty (no Dask), ``"local"`` (a ``LocalCluster``), or a scheduler
        address ``tcp://host[:port]`` / ``tls://host[:port]``.
    location
        Where the value came from, for the error message.

    Returns
    -------
    str or None
        The value, stripped; ``None`` when absent.

    Raises
    ------
    ConfigError
        For any other text.
    """
    if text is None or not str(text).strip():
        return None
    value = str(text).strip()
    if value.lower() == LOCAL:
        return LOCAL
    match = _ADDRESS.match(value)
    if match is None or (match.group(2) and not 0 < int(match.group(2)) < 65536):
        raise ConfigError(
            f"scheduler {value!r} is neither 'local' nor a Dask scheduler address tcp://host:port",
            location=location,
        )
    return value


def _check_workers(workers) -> int:
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ConfigError(
            f"workers must be a positive integer, got {workers}", location="--workers"
        )
    return int(workers)


@contextmanager
def scheduler_session(scheduler: Any, workers: int = 2) -> Iterator[Any]:
    """Hold one scheduler open over several :func:`run_tasks` calls.

    Parameters
    ----------
    scheduler
        ``None``, ``"local"``, a scheduler address or a ``distributed.Client``.
    workers
        Worker processes of a ``LocalCluster`` (``"local"`` only).

    Yields
    ------
    None or distributed.Client
        ``None`` without a scheduler (pass it on: ``run_tasks`` then uses ``workers``
        local processes); otherwise a client, closed on exit together with the
        ``LocalCluster`` it was started on. A client passed in is yielded as it is and
        left open.

    Raises
    ------
    ConfigError
        For a bad scheduler value or worker count, an unreachable scheduler, or when
        Dask is not installed.
    """
    workers = _check_workers(workers)
    if scheduler is None:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask is in the test extra
        raise ConfigError(
            "--scheduler needs dask[distributed] (pip install 'fdident[dask]')"
        ) from None
    if isinstance(scheduler, Client):
        yield scheduler
        return
    address = parse_scheduler(scheduler)
    if address is None:
        yield None
        return
    cluster = None
    try:
        if address == LOCAL:
            # One thread per worker: the fit and the integrators are not thread-safe
            # across tasks, and one process per core is what a 2-core machine can give.
            # No memory limit: a worker paused at Dask's 80 % mark would stall a fit.
            # The scheduler's HTTP server starts even without a dashboard, on port 8787
            # (dask/distributed#7207): a free port instead, so that a second cluster on the
            # machine does not warn that 8787 is taken.
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", memory_limit=0)  # fmt: skip
            client = Client(cluster)
        else:
            client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise ConfigError(
            f"cannot reach the Dask scheduler at {address}: {exc}", location="--scheduler"
        ) from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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
        A picklable (module-level) function of one item; a ``functools.partial`` of one
        is fine.
    items
        Picklable inputs.
    workers
        Local worker processes; 1 runs serially in this process. With
        ``scheduler="local"`` the number of ``LocalCluster`` workers; ignored for a
        remote scheduler.
    scheduler
        ``None``, ``"local"`` (a ``LocalCluster`` for this call), the address of a Dask
        distributed scheduler (``"tcp://host:8786"``), or a ``distributed.Client`` to use
        as it is (see :func:`scheduler_session` to share one cluster between calls).
    progress
        Called once per finished item.

    Returns
    -------
    list
        ``[function(item) for item in items]``.

    Raises
    ------
    ConfigError
        For a worker count below 1, a bad scheduler value, an unreachable scheduler, or
        when Dask is requested but not installed.
    """
    workers = _check_workers(workers)
    items = list(items)
    if scheduler is not None:
        with scheduler_session(scheduler, workers) as client:
            if client is not None:
                return _run_dask(function, items, client, progress)
    if workers == 1 or len(items) <= 1:
        return _run_serial(function, items, progress)
    return _run_pool(function, items, workers, progress)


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


def _run_dask(function, items, client, progress) -> list[Any]:
    from distributed import as_completed

    futures = client.map(function, items, pure=False)
    index_of = {future.key: index for index, future in enumerate(futures)}
    results: list[Any] = [None] * len(items)
    try:
        for done, future in enumerate(as_completed(futures), start=1):
            index = index_of[future.key]
            results[index] = future.result()
            _report(progress, done, len(items), index, results[index])
    except BaseException:
        client.cancel(futures)
        raise
    return results
