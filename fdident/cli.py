"""Command-line interface: ``fdident <command> ...``.

Each command lives in its own module under :mod:`fdident.commands` with two
functions, ``add_parser(subparsers)`` and ``run(args) -> int``. Errors from
:mod:`fdident.errors` are printed on one line and give exit code 2; nothing is
written by a command that fails on bad input.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from fdident import __version__
from fdident.errors import FdidentError

#: Command modules, in the order ``fdident --help`` lists them.
COMMANDS = ("simulate", "synth", "fit", "fit_peaks", "heatmap", "qcm")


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
        return int(args.run(args) or 0)
    except FdidentError as exc:
        print(f"fdident {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fdident {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
