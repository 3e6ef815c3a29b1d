"""Output folders that appear whole or not at all.

A command writes into a temporary folder beside its output folder; only when
everything succeeded are the files moved into place. A command that fails on
bad input therefore leaves no partial output behind.

The same holds for a command stopped by Ctrl-C (SIGINT) or SIGTERM: inside
:func:`interruptible` both signals raise :class:`Interrupted`, so the stack
unwinds and every staging folder is removed. Compiled code that catches the
exception (IPOPT stops and returns a failed result) cannot hide the signal:
it is remembered, and :func:`check_interrupted` and :func:`staged_output`
raise it again before anything is moved into place.
"""

from __future__ import annotations

import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


class Interrupted(KeyboardInterrupt):
    """The process received SIGINT or SIGTERM (``signum``) while a command ran."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports it: 130 (SIGINT), 143 (SIGTERM)."""
        return 128 + self.signum


_received: list[int] = []  # signals received inside interruptible(), first one first


def _on_signal(signum, frame):
    _received.append(signum)
    raise Interrupted(signum)


def check_interrupted() -> None:
    """Raise :class:`Interrupted` if a signal arrived inside :func:`interruptible`."""
    if _received:
        raise Interrupted(_received[0])


@contextmanager
def interruptible() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into :class:`Interrupted` (main thread only; else no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = {signum: signal.signal(signum, _on_signal) for signum in _SIGNALS}
    try:
        yield
    except Exception as exc:
        if _received:  # the signal surfaced as another error (raised inside a C extension)
            raise Interrupted(_received[0]) from exc
        raise
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _received.clear()


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a temporary folder; on success move its content into ``out_dir``.

    On an exception, or if :func:`check_interrupted` finds a signal, the
    temporary folder is removed and ``out_dir`` is left as it was.
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        yield staging
        check_interrupted()
        out_dir.mkdir(exist_ok=True)
        for item in staging.iterdir():
            target = out_dir / item.name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
            item.replace(target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def progress_printer(quiet: bool):
    """A ``print``-like callable for progress lines on stderr (silent when ``quiet``)."""
    if quiet:
        return lambda *args, **kwargs: None
    return lambda *args, **kwargs: print(*args, file=sys.stderr, flush=True, **kwargs)
