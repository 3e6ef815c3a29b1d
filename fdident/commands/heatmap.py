"""``fdident heatmap``: model vs measurement, relative-error heatmaps, loops and falloff.

    fdident heatmap MEASUREMENTS_DIR --params FITTED.yaml --out DIR [--option name=value ...]

Simulates every run of the measurement folder through its measured
displacement with the given parameters and writes ``DIR/errors.csv``,
``DIR/heatmap_rebound.png``, ``DIR/heatmap_compression.png``, ``DIR/loops.png``,
``DIR/falloff.png`` and ``DIR/report.md``. The data and parameters are
validated before anything is simulated; on any error nothing is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fdident.commands.common import (
    add_model_arguments,
    measured_run_simulator,
    simulator_from_args,
    stroke_amplitude,
)
from fdident.errors import ConfigError


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "heatmap",
        help="simulate measured runs and write relative-error heatmaps, loops and a report",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("measurements", type=Path, metavar="MEASUREMENTS_DIR")
    parser.add_argument(
        "--params", type=Path, required=True, metavar="FITTED.yaml", help="parameter set"
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    add_model_arguments(parser)
    parser.add_argument(
        "--stroke",
        type=float,
        default=None,
        metavar="M",
        help=(
            "usable displacement amplitude about mid-stroke [m]; runs beyond it are rejected "
            "(default: from the parameter set's chamber volumes and areas)"
        ),
    )
    parser.add_argument(
        "--loops",
        nargs="+",
        default=None,
        metavar="RUN",
        help="run names whose loops are plotted (default: lowest, middle, highest frequency)",
    )
    parser.set_defaults(run=run)
    return parser


def run(args: argparse.Namespace) -> int:
    from fdident.analysis.report import heatmap_report
    from fdident.parameters import load_parameters
    from fdident.rig import read_measurements

    params = load_parameters(args.params)
    simulator = simulator_from_args(args)
    stroke = args.stroke if args.stroke is not None else stroke_amplitude(params)
    traces = read_measurements(args.measurements, stroke=stroke)
    for name in args.loops or []:
        if name not in traces.names:
            raise ConfigError(
                f"unknown run {name!r}; runs are {list(traces.names)}", location="--loops"
            )
    simulate_run = measured_run_simulator(simulator, params)
    report = heatmap_report(traces, params, args.out, simulate_run, loop_runs=args.loops)
    for warning in traces.warnings:
        print(f"warning: {warning}")
    rebound = report.errors["delta_rebound [%]"].mean()
    compression = report.errors["delta_compression [%]"].mean()
    print(
        f"{len(traces)} runs: mean δ rebound {rebound:.2f} %, compression {compression:.2f} %; "
        f"wrote {args.out}"
    )
    return 0
