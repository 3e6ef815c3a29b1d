"""``fdident heatmap``: model vs measurement, relative-error heatmaps, loops and falloff.

    fdident heatmap MEASUREMENTS_DIR --params FITTED.yaml --out DIR [--option name=value ...]
                    [--peaks robust|raw]

Simulates every run of the measurement folder through its measured
displacement with the given parameters and writes ``DIR/errors.csv``,
``DIR/heatmap_rebound.png``, ``DIR/heatmap_compression.png``, ``DIR/loops.png``,
``DIR/falloff.png`` and ``DIR/report.md``. The data and parameters are
validated before anything is simulated; on any error nothing is written.

Peaks for Eq. 24 are read robustly by default (every recorded cycle
phase-averaged, low-passed without lag); ``--peaks raw`` takes the maximum of
the last cycle's samples. The per-run force offsets a fit estimated
(``fit.force_offsets_N`` of a fitted YAML) are removed from the measured force
when the YAML's ``fit.data_hash`` matches the data (or it records none).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fdident.commands.common import (
    add_band_arguments,
    add_input_cutoff_argument,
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
    parser.add_argument(
        "--group", help="group of a fitted.yaml with per-group values: its runs (with a "
        "conditions.csv beside them) or every run with its values; default: each run its own",
    )  # fmt: skip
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
    add_input_cutoff_argument(parser)
    parser.add_argument(
        "--peaks",
        choices=("robust", "raw"),
        default="robust",
        help="how measured and simulated peaks are read for Eq. 24 (default robust)",
    )
    add_band_arguments(parser, "the model's peaks and loops")
    parser.set_defaults(run=run)
    return parser


def prediction_bands(args, traces, params, simulator, simulate_run, per_run: bool):
    """The report's :class:`~fdident.analysis.prediction.ReportBands` and ``None``, or
    ``None`` and why there is no band (``--band`` not given: neither). Every parameter set
    is simulated through the inputs ``simulate_run`` conditioned (its ``conditioned``: each
    run once, for the band and the report)."""
    if args.band is None:
        return None, None
    if per_run or args.group:
        return None, "no prediction band: the band covers one parameter set, not groups"
    from fdident.analysis.prediction import report_bands
    from fdident.analysis.report import default_loop_runs
    from fdident.bands import read_uncertainty

    uncertainty, reason = read_uncertainty(args.params, args.band_method)
    if uncertainty is None:
        return None, reason

    def simulate_with(parameters):
        def simulate_run_with(run):
            c = simulate_run.conditioned(run)
            return simulator.run_measured(parameters, run.time, c.displacement,
                                          frequency=c.frequency)  # fmt: skip

        return simulate_run_with

    loops = args.loops or default_loop_runs(traces)
    return report_bands(traces, params, uncertainty, simulate_with, loops, peaks=args.peaks,
                        propagation=args.band), None  # fmt: skip


def fitted_offsets(path: Path, data_hash: str) -> tuple[dict[str, float], str | None]:
    """Per-run force offsets [N] recorded in a fitted YAML, and a note if they are not used.

    Read from ``fit.force_offsets_N``; used only when ``fit.data_hash`` is absent
    or equals ``data_hash`` (the offsets belong to the data they were fitted to).
    """
    from fdident.parameters import read_yaml_mapping

    fit = read_yaml_mapping(path, error=ConfigError).get("fit") or {}
    offsets = fit.get("force_offsets_N") or {}
    if not isinstance(offsets, dict) or not offsets:
        return {}, None
    recorded = fit.get("data_hash")
    if recorded and recorded != data_hash:
        return {}, f"{path}: force offsets not used, they were fitted to other data (data hash)"
    return {str(name): float(value) for name, value in offsets.items()}, None


#: Side workers forked at the command's start to draw its figures (a second one, for the
#: three figures drawn after the simulations at once, took more CPU and no less time at
#: load 2-2.5: benchmarks/results/commands.md).
DRAWING_WORKERS = 1


def run(args: argparse.Namespace) -> int:
    from fdident.analysis.report import drawing_workers

    # a side worker imports matplotlib while this process imports and reads (the second
    # core is idle meanwhile), the report adds the one that reads the noise floor
    # (fdident.analysis.workers)
    with drawing_workers(DRAWING_WORKERS) as side:
        return _run(args, side)


def _run(args: argparse.Namespace, side) -> int:
    from fdident.analysis.report import heatmap_report
    from fdident.parameter_groups import load_group_parameters, run_parameters
    from fdident.rig import Traces, read_measurements
    from fdident.rig.conditions import find_conditions

    params = load_group_parameters(args.params, args.group)
    simulator = simulator_from_args(args)
    stroke = args.stroke if args.stroke is not None else stroke_amplitude(params)
    traces = read_measurements(args.measurements, stroke=stroke)
    for name in args.loops or []:
        if name not in traces.names:
            raise ConfigError(
                f"unknown run {name!r}; runs are {list(traces.names)}", location="--loops"
            )
    offsets, note = fitted_offsets(args.params, traces.data_hash())
    conditions = find_conditions(args.measurements, traces.names)
    runs, per_run = run_parameters(args.params, traces, conditions, args.group)
    if len(runs) < len(traces):
        traces = Traces(tuple(runs), traces.name, traces.metadata, traces.warnings)
    offsets = {name: value for name, value in offsets.items() if name in traces.names}
    from fdident.rig.conditioning import check_setting

    cutoff = check_setting(args.input_cutoff)
    # each run with its own condition (and group) when the folder has conditions.csv
    run_params = params if conditions is None else per_run.__getitem__
    simulate_run = measured_run_simulator(simulator, run_params, cutoff)
    bands, band_note = prediction_bands(args, traces, params, simulator, simulate_run,
                                        conditions is not None)  # fmt: skip
    report = heatmap_report(
        traces, params, args.out, simulate_run, loop_runs=args.loops, peaks=args.peaks,
        offsets=offsets, bands=bands, band_note=band_note, workers=side,
    )  # fmt: skip
    if band_note:
        print(f"note: {band_note}")
    for warning in [*traces.warnings, *([note] if note else [])]:
        print(f"warning: {warning}")
    rebound = report.errors["delta_rebound [%]"].mean()
    compression = report.errors["delta_compression [%]"].mean()
    floor = report.floor
    print(
        f"{len(traces)} runs ({args.peaks} peaks): mean δ rebound {rebound:.2f} %, compression "
        f"{compression:.2f} % (noise floor {floor['floor_rebound [%]'].mean():.2f} % / "
        f"{floor['floor_compression [%]'].mean():.2f} %); wrote {args.out}"
    )
    return 0
