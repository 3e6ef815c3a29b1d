"""``fdident simulate``: run a sine test plan (Tab. 3) to periodic steady state."""

from __future__ import annotations

import time
from pathlib import Path

from fdident.commands.common import (
    add_band_arguments,
    add_model_arguments,
    simulator_from_args,
)
from fdident.outputs import progress_printer, staged_output
from fdident.parameter_groups import GROUP_HELP

#: Runs shown in the loop plots (paper Figs. 12-13): frequencies [Hz] x peak velocities [m/s].
LOOP_FREQUENCIES = (1.0, 6.0, 12.0)
LOOP_VELOCITIES = (0.25, 0.5)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a sine test plan to periodic steady state",
        description=(
            "Simulate every run of a sine test plan with a parameter set, to periodic steady "
            "state, and write peak forces (peaks.csv), the settled cycle of each run "
            "(traces/*.csv) and loop and falloff plots (PNG)."
        ),
    )
    parser.add_argument("--params", required=True, type=Path, help="parameter YAML file")
    parser.add_argument("--group", help=GROUP_HELP)
    parser.add_argument(
        "--plan", required=True, type=Path, help="test plan YAML (e.g. configs/tab3_plan.yaml)"
    )
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    add_model_arguments(parser)
    add_band_arguments(parser, "every peak (peaks.csv, falloff.png)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(run=run)


def run(args) -> int:
    from fdident.parameter_groups import load_group_parameters
    from fdident.plan import load_plan
    from fdident.simulate import peaks_table

    params = load_group_parameters(args.params, args.group)
    plan = load_plan(args.plan)
    simulator = simulator_from_args(args)
    say = progress_printer(args.quiet)

    def progress(done, total, sine_run, status):
        say(f"[{done:3d}/{total}] {sine_run.name:22s} {status}")

    start = time.perf_counter()
    results = simulator.run_plan(params, plan, progress=progress)
    elapsed = time.perf_counter() - start
    table = peaks_table(results)
    band, band_note = None, None
    if args.band:
        from fdident.analysis.prediction import plan_bands
        from fdident.bands import command_uncertainty

        uncertainty, band_note = command_uncertainty(args)
        if uncertainty is not None:
            band, band_note = plan_bands(simulator, params, plan, uncertainty,
                                         propagation=args.band)  # fmt: skip
            table = table.join(band.drop(columns=["frequency [Hz]", "peak_velocity [m/s]"]))
        say(f"{'band' if band is not None else 'note'}: {band_note}")
    with staged_output(args.out) as staging:
        table.to_csv(staging / "peaks.csv", index=False, float_format="%.6g")
        traces = staging / "traces"
        traces.mkdir()
        for entry in results:
            if entry.result is not None:
                entry.result.to_frame().to_csv(
                    traces / f"{entry.run.name}.csv", index=False, float_format="%.8g"
                )
        if not args.no_plots:
            write_plots(results, staging, band, band_note)
    ok = int((table["status"] == "ok").sum())
    say(f"simulated {ok} of {len(table)} runs in {elapsed:.2f} s; outputs in {args.out}")
    return 0


def write_plots(results, out_dir: Path, band=None, band_note=None) -> None:
    """Loop plots (Figs. 12-13) and the force falloff (Fig. 14b) of a simulated plan, the
    falloff with the 95 % band of :func:`fdident.analysis.prediction.plan_bands` if given."""
    from fdident.analysis import plots
    from fdident.analysis.metrics import peak_table

    by_key = {(e.run.frequency, e.run.peak_velocity): e.result for e in results if e.result}
    for velocity in LOOP_VELOCITIES:
        chosen = {
            f"{f:g} Hz": by_key[(f, velocity)] for f in LOOP_FREQUENCIES if (f, velocity) in by_key
        }
        if chosen:
            plots.plot_loops(
                out_dir / f"loops_v{velocity:g}.png",
                chosen,
                title=f"Simulated loops, peak velocity {velocity:g} m/s",
            )
    falloff = peak_table((f, v, result) for (f, v), result in by_key.items())
    shade = None
    if band is not None:  # the band's rows in the falloff's order
        rows = band.set_index(["frequency [Hz]", "peak_velocity [m/s]"])
        shade = rows.loc[list(by_key)].reset_index(drop=True)
    plots.plot_falloff(out_dir / "falloff.png", falloff, title="Simulated force falloff",
                       band=shade, band_note=band_note)  # fmt: skip
