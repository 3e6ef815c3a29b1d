"""``fdident fit``: identify parameters from a folder of rig traces."""

from __future__ import annotations

import sys
from pathlib import Path

from fdident.commands.common import (
    add_option_argument,
    free_names,
    measured_run_simulator,
    stroke_amplitude,
)
from fdident.errors import FitError
from fdident.model.damper import ModelOptions
from fdident.outputs import check_interrupted, progress_printer, staged_output


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "fit",
        help="fit damper parameters to rig traces (trust-region least squares or IPOPT)",
        description=(
            "Fit the free parameters to every run of a canonical rig data folder at once: "
            "least squares through the measured displacement on a converged Radau sample "
            "map, by trust region (default; solver: ipopt in --config for lifted multiple "
            "shooting). Writes fitted.yaml (a valid --params file, with standard errors, "
            "95 % CIs, correlations and the adequacy verdict), fit_report.md, the fitted "
            "traces, the solver's log (fit.log) and the relative-error heatmap report. A fit "
            "that does not converge exits with code 1 and writes no fitted.yaml unless --force."
        ),
    )
    parser.add_argument("measurements", type=Path, metavar="MEASUREMENTS_DIR")
    parser.add_argument("--params", required=True, type=Path, help="start parameter YAML")
    parser.add_argument(
        "--free", required=True, help="comma-separated free parameters, e.g. g_PVR,A_CO"
    )
    parser.add_argument("--config", type=Path, help="fit settings YAML (configs/fit.yaml)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    add_option_argument(parser, "; overrides model_options of --config")
    parser.add_argument(
        "--force", action="store_true", help="write fitted.yaml even if not converged"
    )
    parser.add_argument("--no-heatmap", action="store_true", help="skip the heatmap report")
    parser.add_argument(
        "--multistart", type=int, default=0, metavar="N",
        help="also fit from N seeded Latin-hypercube starts within --spread of the start; "
        "fitted.yaml is the converged fit of lowest cost, multistart.csv lists every optimum",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="seed of the multi-start starts")
    parser.add_argument(
        "--spread", type=float, default=2.0,
        help="multi-start box: factor around each start value (default 2)",
    )  # fmt: skip
    parser.add_argument(
        "--compare-options", action="append", default=[], metavar="NAME=V1,V2",
        help="fit every candidate reading (e.g. accumulator_reference=absolute,compression; "
        "repeatable: all combinations), rank them by BIC against the noise estimated from the "
        "data and keep the best; compare_options.csv lists them",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    parser.set_defaults(run=run)


def run(args) -> int:
    from fdident.analysis.report import heatmap_report
    from fdident.identify.multistart import latin_hypercube_starts, multistart
    from fdident.identify.select import compare_readings, parse_candidates
    from fdident.identify.solve import FitSettings, fit
    from fdident.parameters import load_parameters
    from fdident.rig import read_measurements
    from fdident.simulate import Simulator

    start = load_parameters(args.params)
    free = free_names(args.free)
    settings = FitSettings.load(args.config) if args.config else FitSettings()
    if args.option:  # options given on the command line win over the config's
        merged = {**settings.model_options, **ModelOptions.parse_pairs(args.option)}
        settings.model_options = ModelOptions.from_mapping(merged).as_dict()
    settings.validate()
    if args.multistart < 0:
        raise FitError(f"--multistart must be >= 0, got {args.multistart}")
    if args.multistart:  # refuse a bad spread before any fitting
        latin_hypercube_starts(start, free, 1, args.seed, args.spread, settings.scaling)
    candidates = parse_candidates(args.compare_options) if args.compare_options else None
    traces = read_measurements(args.measurements, stroke=stroke_amplitude(start))
    say = progress_printer(args.quiet)
    for warning in traces.warnings:
        say(f"warning: {warning}")
    say(f"fitting {len(free)} parameters to {len(traces)} runs ({', '.join(free)})")
    say(f"{'iter':>5} {'cost':>12} {'constr. viol.':>14} {'step':>10}")

    def progress(iteration, cost, violation, step):
        say(f"{iteration:5d} {cost:12.6g} {violation:14.3g} {step:10.3g}")

    def fit_unless_interrupted(*fit_args, **fit_kwargs):
        # A solver may stop on a signal and return a failed result; do not go on from it.
        result = fit(*fit_args, **fit_kwargs)
        check_interrupted()
        return result

    with staged_output(args.out) as staging:
        if candidates:
            selection = compare_readings(fit_unless_interrupted, traces, start, free, settings,
                                         candidates, message=say, progress=progress,
                                         log_file=staging / "fit.log")  # fmt: skip
            selection.table.to_csv(staging / "compare_options.csv", index=False,
                                   float_format="%.8g")  # fmt: skip
            result = selection.best
            settings = result.settings
            result.provenance["reading_selection"] = {
                "kept": str(selection.table.iloc[0]["reading"]), "margin": selection.margin(),
                "candidates": [
                    {k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
                    for row in selection.table.to_dict(orient="records")
                ],
            }  # fmt: skip
            say(f"kept {selection.table.iloc[0]['reading']} ({selection.margin()})")
        else:
            result = fit_unless_interrupted(traces, start, free, settings, progress=progress,
                                            log_file=staging / "fit.log", message=say)  # fmt: skip
        report = result.report() + (selection.report() if candidates else "")
        if args.multistart:
            starts = multistart(fit_unless_interrupted, traces, start, free, args.multistart,
                                args.seed, args.spread, settings, first=result,
                                message=say)  # fmt: skip
            starts.table().to_csv(staging / "multistart.csv", index=False, float_format="%.8g")
            result = starts.best
            report = result.report() + "\n" + starts.report()
            say(f"multi-start: {len(starts.converged)} of {len(starts.results)} converged; "
                f"best cost {result.final_cost:.6g}")  # fmt: skip
        (staging / "fit_report.md").write_text(report, encoding="utf-8")
        fitted_dir = staging / "fitted_traces"
        fitted_dir.mkdir()
        for name, frame in result.fitted_traces.items():
            frame.to_csv(fitted_dir / f"{name}.csv", index=False, float_format="%.8g")
        if result.success or args.force:
            result.write_yaml(staging / "fitted.yaml", traces.data_hash(), force=args.force)
            if not args.no_heatmap:
                simulator = Simulator(settings.model_options)
                simulate_run = measured_run_simulator(
                    simulator, result.parameters, settings.input_cutoff
                )
                heatmap_report(traces, result.parameters, staging / "heatmap", simulate_run,
                               offsets=result.offsets)  # fmt: skip
    for warning in result.warnings:
        say(f"warning: {warning}")
    if not result.success:
        print(
            f"fdident fit: the fit did not converge ({result.status}, {result.iterations} "
            f"iterations); "
            + ("fitted.yaml written with converged: false" if args.force else "no fitted.yaml")
            + f"; see {args.out / 'fit.log'}",
            file=sys.stderr,
        )
        return 1
    say(
        f"converged ({result.status}) in {result.iterations} iterations, {result.wall_time:.1f} s;"
        f" cost {result.initial_cost:.4g} -> {result.final_cost:.4g}; outputs in {args.out}"
    )
    return 0
