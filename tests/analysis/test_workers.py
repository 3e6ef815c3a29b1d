"""Side workers: forked processes give the results (and exceptions) of the same tasks run here."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from fdident.analysis import workers
from fdident.analysis.workers import SideWorkers, WorkerError, can_fork, single_threaded
from fdident.errors import ConfigError


@pytest.fixture(autouse=True)
def _one_thread():
    """The process as a command's: an earlier test's fit leaves its sample map's threads."""
    from fdident.identify.radau import stop_threads

    stop_threads()


#: pytest-xdist's workers run execnet's threads: there nothing is forked (by design), and
#: these tests run serially (``pytest tests/analysis/test_workers.py``);
#: ``tests/analysis/test_report.py`` checks the forked report in a fresh interpreter anyway.
XDIST = bool(os.environ.get("PYTEST_XDIST_WORKER"))
forks = pytest.mark.skipif(XDIST or (os.cpu_count() or 1) < 2,
                           reason="a process of several threads (pytest-xdist) or one core: "
                           "nothing is forked")  # fmt: skip


def square_sum(values, power=2):
    return float(np.sum(np.asarray(values) ** power))


def whose_pid():
    return os.getpid()


def refuse(text):
    raise ConfigError(text, location="here")


class Unpicklable:
    def __reduce__(self):
        raise TypeError("not to be pickled")


def unpicklable():
    return Unpicklable()


@pytest.mark.skipif(XDIST, reason="pytest-xdist's worker runs execnet's threads")
def test_the_test_process_can_fork():
    # the forked path is what the commands run: it must be the one these tests exercise
    assert single_threaded()
    assert can_fork() == ((os.cpu_count() or 1) >= 2)


@forks
def test_forked_workers_return_what_the_tasks_return_here(tmp_path):
    data = np.arange(10.0)
    with SideWorkers(2, first=[(square_sum, (data,)), None]) as side:
        assert side.count == 2
        tickets = [side.submit(square_sum, data, power=p) for p in (1, 3)]
        pids = {side.result(side.submit(whose_pid, worker=w)) for w in (0, 1)}
        assert side.result(side.first[0]) == square_sum(data)
        assert [side.result(t) for t in tickets] == [square_sum(data, 1), square_sum(data, 3)]
    assert side.first[1] is None
    assert len(pids) == 2 and os.getpid() not in pids  # two other processes did the work


def test_without_forking_the_tasks_run_here():
    with SideWorkers(0, first=[(square_sum, ([1.0, 2.0],))]) as side:
        assert side.count == 0
        assert side.result(side.first[0]) == 5.0
        assert side.result(side.submit(whose_pid)) == os.getpid()
        ticket = side.submit(refuse, "bad key")
        with pytest.raises(ConfigError, match="bad key"):
            side.result(ticket)


def test_a_second_thread_keeps_the_work_here():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not can_fork()
        with SideWorkers(2) as side:
            assert side.count == 0
            assert side.result(side.submit(whose_pid)) == os.getpid()
    finally:
        stop.set()
        thread.join()


@forks
def test_a_workers_exception_is_raised_here_and_the_worker_goes_on():
    with SideWorkers(1) as side:
        failing = side.submit(refuse, "no such run")
        after = side.submit(square_sum, [3.0])
        with pytest.raises(ConfigError, match="no such run"):
            side.result(failing)
        assert side.result(after) == 9.0


@forks
def test_an_unpicklable_result_is_a_worker_error():
    with SideWorkers(1) as side:
        with pytest.raises(WorkerError, match="does not pickle"):
            side.result(side.submit(unpicklable))


@forks
def test_workers_are_reaped_after_an_error_here():
    with pytest.raises(RuntimeError, match="stop"):
        with SideWorkers(2) as side:
            processes = [process for process, _ in side._workers]
            side.submit(square_sum, [1.0])
            raise RuntimeError("stop")
    assert all(not process.is_alive() and process.exitcode is not None for process in processes)


@forks
def test_a_worker_that_dies_is_a_worker_error():
    with SideWorkers(1) as side:
        process = side._workers[0][0]
        ticket = side.submit(os._exit, 3)
        with pytest.raises(WorkerError, match="exit code 3"):
            side.result(ticket)
    assert process.exitcode == 3


def test_the_workers_import_what_the_figures_need():
    assert "fdident.analysis.plots" in workers.WARM_IMPORTS


#: A fresh interpreter (one thread, so it forks even under pytest-xdist) that stops a worker
#: at once while the worker still runs with the parent's SIGTERM handler (its start slowed
#: by a patched ``gc.freeze``, which it calls before resetting the handlers).
STOPPED_AT_ONCE = """
import gc, sys, time
from fdident.analysis.workers import SideWorkers
from fdident.outputs import interruptible
gc.freeze = lambda: time.sleep(0.5)
with interruptible():
    side = SideWorkers(1)
    assert side.count == 1, "not forked"
    process = side._workers[0][0]
    side.close(error=True)
print("exit", process.exitcode)
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: nothing is forked")
def test_a_worker_stopped_before_its_handlers_are_reset_ends_quietly():
    """A command that fails at once (e.g. a missing file) stops the worker it forked at its
    start; the worker still has the parent's handlers then, and with them it raised the
    parent's Interrupted and printed a traceback beside the command's error message."""
    import signal
    import subprocess
    import sys

    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", STOPPED_AT_ONCE], capture_output=True,
                          text=True, timeout=60, env=env)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["exit", str(-signal.SIGTERM)]
    assert done.stderr == ""
