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
from typing import Any

import yaml

from fdident.errors import ConfigError


def _scalar(text: str) -> Any:
    """``"3"`` -> 3, ``"1e-3"`` -> 0.001, ``"true"`` -> True, anything else stays text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    value = yaml.safe_load(text) if text else text
    return value if isinstance(value, bool) else text


def parse_options(items: list[str] | None) -> dict[str, Any]:
    """Turn ``["variant=fd", "smoothing=1e-3"]`` into a mapping of int, float, bool or text.

    Raises
    ------
    ConfigError
        For an item without ``=`` or a name given twice.
    """
    options: dict[str, Any] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"option {item!r} is not of the form name=value", location="--option")
        if name in options:
            raise ConfigError(f"option {name!r} given twice", location="--option")
        options[name] = _scalar(text.strip())
    return options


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
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="name=value",
        help="model option (repeatable), e.g. --option variant=fd",
    )
    parser.add_argument(
        "--stroke",
        type=float,
        default=None,
        metavar="M",
        help="usable displacement amplitude about mid-stroke [m]; runs beyond it are rejected",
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
    from fdident.simulate import SimulationSettings, Simulator

    options = parse_options(args.option)
    traces = read_measurements(args.measurements, stroke=args.stroke)
    params = load_parameters(args.params)
    for name in args.loops or []:
        if name not in traces.names:
            raise ConfigError(
                f"unknown run {name!r}; runs are {list(traces.names)}", location="--loops"
            )
    simulator = Simulator(options=options or None, settings=SimulationSettings())

    def simulate_run(measured_run):
        return simulator.run_measured(
            params, measured_run.time, measured_run.displacement, frequency=measured_run.frequency
        )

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
