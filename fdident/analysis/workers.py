"""The heatmap report's side work (noise floor, figures) in forked processes beside its own.

The report's figures (matplotlib's import, then four PNGs) and its noise floor do not need
the simulations the main process computes meanwhile. On a machine with more than one core,
:class:`SideWorkers` forks processes that import matplotlib at once, take tasks through a
pipe (module-level functions and their arguments, pickled) and send back each result, or
the exception it raised. A forked process starts with the parent's memory (its imports, the
records), so its first task, given when it is forked, needs no pickling.

A fork copies only the calling thread: a lock another thread held at that moment would stay
locked in the child. The workers are forked only from a process that runs one thread (on
Linux, ``/proc/self/task``) and with the ``fork`` start method; otherwise, and with
``count=0``, every task runs in this process when it is handed in, with the same results
and exceptions. A worker ignores SIGINT (its parent stops it); :meth:`SideWorkers.close`
ends and reaps every worker, also after an error (SIGTERM ends a worker at once).
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from fdident.errors import FdidentError

#: Workers the heatmap report forks: its side work fills one more core, the main process
#: the other.
DEFAULT_WORKERS = 2

#: What a worker imports before its first task (what the figures need), while the parent
#: simulates.
WARM_IMPORTS = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.image",
                "matplotlib.collections", "fdident.analysis.plots")  # fmt: skip


def single_threaded(settle: float = 0.1) -> bool:
    """Whether this process runs one thread (Linux: ``/proc/self/task``; elsewhere False).
    A thread just joined may still be listed while it ends: looked at again for up to
    ``settle`` seconds."""
    import time

    deadline = time.monotonic() + settle
    while True:
        try:
            if len(os.listdir("/proc/self/task")) == 1:
                return True
        except OSError:
            return False
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)


def can_fork() -> bool:
    """Whether workers may be forked here: the ``fork`` start method, more than one core,
    and one thread in this process."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods() or (os.cpu_count() or 1) < 2:
        return False
    return single_threaded()


class WorkerError(FdidentError, RuntimeError):
    """A side worker ended before its task was done, or its task's result or exception
    could not be sent back as it was (the command stops, nothing is written)."""


class _Inline:
    """A task run in this process: its result, or the exception it raised."""

    def __init__(self, function, args, kwargs):
        try:
            self.value, self.error = function(*args, **kwargs), None
        except Exception as error:  # noqa: BLE001 - raised again by result()
            self.value, self.error = None, error


class SideWorkers:
    """Forked processes that run tasks beside this one, or this process when none can fork.

    Parameters
    ----------
    count
        Processes to fork (0: run every task here).
    first
        Optional task per worker, ``(function, args)``, run first with the memory the worker
        was forked with (nothing pickled); its result comes back as any other.

    Use it as a context manager; :meth:`submit` hands a task to a worker (by index, or the
    one with the fewest tasks), :meth:`result` waits for one. Results come back in the order
    each worker was given its tasks.
    """

    def __init__(self, count: int = DEFAULT_WORKERS,
                 first: Sequence[tuple[Callable, tuple] | None] = ()) -> None:  # fmt: skip
        self._workers: list[tuple[Any, Any]] = []  # (process, connection)
        self._pending: list[list[int]] = []
        self._done: dict[int, Any] = {}
        self._next = 0
        self.first: list[int | None] = []
        #: ``(traces, peaks, worker index, ticket)`` of a worker's first task that reads the
        #: noise floor (set by :func:`fdident.analysis.report.start_side_workers`).
        self.floor: tuple | None = None
        if count > 0 and can_fork():
            for index in range(count):
                self._fork(first[index] if index < len(first) else None)
        else:
            for task in first:
                self.first.append(None if task is None else self._inline(task[0], task[1], {}))

    @property
    def count(self) -> int:
        """Workers forked (0: every task runs here)."""
        return len(self._workers)

    def _fork(self, task) -> int:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        index = len(self._workers)
        parent, child = context.Pipe()
        process = context.Process(target=_serve, args=(child, task), daemon=True,
                                  name=f"fdident-side-{index}")  # fmt: skip
        # forked with the stop signals blocked: a SIGTERM sent before the worker has reset
        # the handlers it was forked with waits until it has (it would raise the parent's
        # Interrupted there and print a traceback beside the parent's error message)
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, _stop_signals())
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        child.close()
        self._workers.append((process, parent))
        self._pending.append([])
        self.first.append(self._ticket(index) if task else None)
        return index

    def add(self, first: tuple[Callable, tuple] | None) -> int | None:
        """Fork one more worker whose first task is ``first`` (run with the memory it is
        forked with; None: none), if workers were forked and this process still can; its
        index."""
        if not self._workers or not can_fork():
            return None
        return self._fork(first)

    def floor_ticket(self, traces, peaks: str) -> int | None:
        """The ticket of the worker's first task that reads the noise floor of these
        ``traces`` (the same object) with ``peaks``, else None."""
        if self.floor is None:
            return None
        known, known_peaks, _, ticket = self.floor
        return ticket if known is traces and known_peaks == peaks else None

    @property
    def floor_worker(self) -> int:
        """Index of the worker that reads the noise floor (0 when none does)."""
        return 0 if self.floor is None else self.floor[2]

    def __enter__(self) -> SideWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close(error=exc[0] is not None)

    def _ticket(self, index: int) -> int:
        ticket = self._next
        self._next += 1
        self._pending[index].append(ticket)
        return ticket

    def _inline(self, function, args, kwargs) -> int:
        ticket = self._next
        self._next += 1
        self._done[ticket] = _Inline(function, args, kwargs)
        return ticket

    def submit(self, function: Callable, *args, worker: int | None = None, **kwargs) -> int:
        """Hand ``function(*args, **kwargs)`` to a worker (``worker``: its index, modulo the
        count; default the one with the fewest tasks waiting); return its ticket."""
        if not self._workers:
            return self._inline(function, args, kwargs)
        if worker is None:
            worker = min(range(self.count), key=lambda i: len(self._pending[i]))
        worker %= self.count
        self._workers[worker][1].send((function, args, kwargs))
        return self._ticket(worker)

    def result(self, ticket: int) -> Any:
        """The value of the task ``ticket``; its exception raised here if it raised one."""
        while ticket not in self._done:
            index = next(i for i, tickets in enumerate(self._pending) if ticket in tickets)
            process, connection = self._workers[index]
            try:
                kind, value = connection.recv()
            except EOFError:
                process.join(timeout=5)
                raise WorkerError(f"worker {process.name} ended (exit code {process.exitcode})"
                                  " before its task was done") from None  # fmt: skip
            except Exception as error:  # a reply that does not unpickle here
                raise WorkerError(f"worker {process.name}: its reply could not be read "
                                  f"({type(error).__name__}: {error})") from error  # fmt: skip
            self._done[self._pending[index].pop(0)] = (kind, value)
        done = self._done.pop(ticket)
        if isinstance(done, _Inline):
            if done.error is not None:
                raise done.error
            return done.value
        kind, value = done
        if kind == "error":
            raise value
        if kind == "unpicklable":
            raise WorkerError(value)
        return value

    def close(self, error: bool = False) -> None:
        """End every worker: asked to stop after its tasks, or stopped at once after an
        ``error`` here; reaped either way."""
        for (process, connection), pending in zip(self._workers, self._pending, strict=True):
            # a worker with a reply not read (a report not written) may be blocked sending it
            stop = error or bool(pending)
            try:
                if not stop:
                    connection.send(None)
            except OSError:
                stop = True
            if stop:
                process.terminate()
        for process, connection in self._workers:
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
                process.join()
            connection.close()
        self._workers = []


def _stop_signals() -> set[signal.Signals]:
    """The signals that stop a worker (SIGINT ignored, the others by default), blocked
    from its fork until its handlers are reset."""
    names = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
    return {getattr(signal, name) for name in names if hasattr(signal, name)}


def _serve(connection, first) -> None:
    """A worker's loop: warm the imports, run the first task, then each task received until
    ``None``; send back ``("ok", value)``, ``("error", exception)`` or, if that does not
    pickle, ``("unpicklable", text)``."""
    import gc
    import importlib

    # the parent's objects left out of this process's garbage collections: walking them
    # (a fit's whole heap) would cost time and copy the pages it touches
    gc.freeze()
    # The parent handles an interrupt and stops its workers; a worker ends on SIGTERM
    # without the handlers it was forked with (fdident.outputs' staged output is the
    # parent's).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in _stop_signals() - {signal.SIGINT}:
        signal.signal(signum, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _stop_signals())  # blocked since the fork
    if first is not None:
        _answer(connection, *first, {})
    if "matplotlib" not in sys.modules:
        _without_property_lists()
    for name in WARM_IMPORTS:
        importlib.import_module(name)
    while True:
        try:
            task = connection.recv()
        except EOFError:
            break
        if task is None:
            break
        _answer(connection, *task)
    connection.close()
    sys.stdout.flush()


def _without_property_lists() -> None:
    """matplotlib without the property lists and signatures of its ``set`` methods: at
    import it writes them for every artist class (``matplotlib.artist.kwdoc`` and
    ``Artist._update_set_signature_and_docstring``: 0.38 of 0.87 s of CPU measured here);
    a worker that only draws never shows a docstring or a signature, and ``set`` works the
    same (each class's calls ``Artist.set``). The drawing is the same, byte for byte
    (``tests/analysis/test_report.py``)."""
    import matplotlib.artist

    if callable(getattr(matplotlib.artist, "kwdoc", None)):
        matplotlib.artist.kwdoc = lambda artist: ""
    artist = getattr(matplotlib.artist, "Artist", None)
    if artist is not None and hasattr(artist, "_update_set_signature_and_docstring"):
        artist._update_set_signature_and_docstring = classmethod(lambda cls: None)


def _answer(connection, function, args, kwargs) -> None:
    import pickle
    import traceback

    try:
        reply = ("ok", function(*args, **kwargs))
    except Exception as error:  # noqa: BLE001 - sent to the parent, which raises it
        reply = ("error", error)
    try:
        connection.send(reply)
    except OSError:  # the parent is gone (stopped, or ended without waiting): nothing to say
        return
    except (pickle.PicklingError, TypeError, AttributeError):
        text = "".join(traceback.format_exception(reply[1])) if reply[0] == "error" else (
            f"the result of {getattr(function, '__name__', function)} does not pickle")  # fmt: skip
        connection.send(("unpicklable", text))
