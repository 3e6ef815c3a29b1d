"""Command-line interface: ``fdident <command> ...``.

Each command lives in its own module under :mod:`fdident.commands` with two
functions, ``add_parser(subparsers)`` and ``run(args) -> int``. Errors from
:mod:`fdident.errors` are printed on one line and give exit code 2; nothing is
written by a command that fails on bad input. A command stopped by Ctrl-C
(SIGINT) or SIGTERM leaves no staging folder and no partial output, says that
it was interrupted and exits with 130 or 143 (:func:`fdident.outputs.interruptible`).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from fdident import __version__
from fdident.errors import FdidentError
from fdident.outputs import Interrupted, interruptible

#: Command modules, in the order ``fdident --help`` lists them.
COMMANDS = (
    "simulate", "synth", "fit", "fit_peaks", "heatmap", "qcm", "export_fmu", "design", "profile",
)  # fmt: skip


def _available_commands():
    for name in COMMANDS:
        try:
            yield importlib.import_module(f"fdident.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"fdident.commands.{name}":
                raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fdident",
        description="Model, simulate and identify passive frequency-dependent (FD) dampers.",
    )
    parser.add_argument("--version", action="version", version=f"fdident {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _available_commands():
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with interruptible():
            return int(args.run(args) or 0)
    except FdidentError as exc:
        print(f"fdident {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        interrupted = exc if isinstance(exc, Interrupted) else Interrupted(signal.SIGINT)
        print(
            f"fdident {args.command}: interrupted by {interrupted}; no output written",
            file=sys.stderr,
        )
        return interrupted.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
