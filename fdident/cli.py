"""Command-line interface: ``fdident <command> ...`` (also ``python -m fdident``).

Each command lives in its own module under :mod:`fdident.commands` with two
functions, ``add_parser(subparsers)`` and ``run(args) -> int``. Only the module of
the command named on the command line is imported: the others appear in
``fdident --help`` by their one-line help in :data:`COMMANDS`, so the help and a
command's start-up do not pay for every other command's imports (CasADi, SciPy,
matplotlib). Errors from :mod:`fdident.errors` are printed on one line and give
exit code 2; nothing is written by a command that fails on bad input. A command
stopped by Ctrl-C (SIGINT) or SIGTERM leaves no staging folder and no partial output,
says that it was interrupted and exits with 130 or 143
(:func:`fdident.outputs.interruptible`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence

from fdident.errors import FdidentError
from fdident.outputs import Interrupted, interruptible

#: The commands in the order ``fdident --help`` lists them: command name, module in
#: :mod:`fdident.commands`, the one-line help (the same text as the module's ``help=``;
#: ``tests/test_cli.py`` checks that they agree).
COMMANDS = (
    ("simulate", "simulate", "simulate a sine test plan to periodic steady state"),
    ("synth", "synth", "make a synthetic rig data set from the model"),
    ("fit", "fit",
     "fit damper parameters to rig traces (trust-region least squares or IPOPT)"),
    ("fit-peaks", "fit_peaks",
     "fit parameters to peak rebound/compression forces vs frequency and velocity"),
    ("heatmap", "heatmap",
     "simulate measured runs and write relative-error heatmaps, loops and a report"),
    ("qcm", "qcm", "quarter-car ride study: ISO 8608 roads, FD vs conventional damper"),
    ("export-fmu", "export_fmu",
     "export the damper model as an FMU (FMI 2.0 or 3.0, Model Exchange and Co-Simulation)"),
    ("design", "design",
     "design the next rig tests (D/A/E-optimal sine tests within the rig limits)"),
    ("profile", "profile",
     "profile likelihood: likelihood-based 95 %% intervals and identifiability"),
)  # fmt: skip


def command_module(name: str):
    """The module of command ``name`` (``"fit-peaks"``: :mod:`fdident.commands.fit_peaks`)."""
    module = {command: module for command, module, _ in COMMANDS}[name]
    return importlib.import_module(f"fdident.commands.{module}")


def _command_word(argv: Sequence[str]) -> str | None:
    """The command named in ``argv``: its first word that is not a flag (the top-level
    flags, ``--help`` and ``--version``, take no value), or None."""
    for word in argv:
        if not word.startswith("-"):
            return word
    return None


class _Version(argparse.Action):
    """``--version``: ``fdident X.Y.Z``, the package metadata read only when asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        from fdident import __version__

        print(f"fdident {__version__}")  # on stdout, as argparse's version action
        parser.exit()


def build_parser(command: str | None = None, *, every: bool = False) -> argparse.ArgumentParser:
    """The ``fdident`` parser.

    Parameters
    ----------
    command
        The command whose module is imported and whose flags are declared in full; the
        other commands are declared by name and one-line help only.
    every
        Declare every command in full (imports every command module).
    """
    parser = argparse.ArgumentParser(
        prog="fdident",
        description="Model, simulate and identify passive frequency-dependent (FD) dampers.",
    )
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="show the version and exit")  # fmt: skip
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, _, text in COMMANDS:
        if every or name == command:
            command_module(name).add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=text, add_help=False)
    return parser


#: OpenBLAS threads of a command's process unless ``OPENBLAS_NUM_THREADS`` is set: the
#: commands' numpy work is many small products, on which a threaded OpenBLAS spins (the
#: heatmap's noise floor took 0.6 s of CPU with one thread and 4.0 s with two, at a load of
#: 1.5-1.9 on 2 cores; README "Performance"). The compiled simulation has threads of its own.
BLAS_THREADS = "1"


def main(argv: list[str] | None = None) -> int:
    if "numpy" not in sys.modules:  # a fresh command process: before numpy loads OpenBLAS
        os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    argv = sys.argv[1:] if argv is None else list(argv)
    word = _command_word(argv)
    known = {name for name, _, _ in COMMANDS}
    parser = build_parser(word if word in known else None)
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


def console() -> None:
    """The ``fdident`` executable (and ``python -m fdident``): :func:`main`, then exit.

    After an interruption the staging folders are already gone (the stack unwound), so the
    process ends at once instead of joining the worker threads of the interrupted
    computation (the sample map's, a plan's): that join took 0.3-5 s under load while they
    finished their runs, and once did not end at all.
    """
    code = main()
    if code in _INTERRUPTION_CODES:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


_INTERRUPTION_CODES = {128 + signum for signum in (signal.SIGINT, signal.SIGTERM)}


if __name__ == "__main__":  # pragma: no cover
    console()
