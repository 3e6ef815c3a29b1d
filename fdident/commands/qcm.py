"""``fdident qcm``: quarter-car ride study, FD against conventional damper (Sec. 3.2)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fdident.commands.common import (
    add_band_arguments,
    add_option_argument,
    add_parallel_arguments,
)
from fdident.errors import ConfigError
from fdident.outputs import progress_printer, staged_output
from fdident.parallel import parse_scheduler
from fdident.parameter_groups import GROUP_HELP, load_group_parameters

#: Default study settings and quarter car, relative to the repository root.
_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "qcm",
        help="quarter-car ride study: ISO 8608 roads, FD vs conventional damper",
        description=(
            "Drive the Tab. 2 quarter car over seeded ISO 8608 road profiles with the FD and "
            "the conventional damper, for every road x speed x seed, and write qcm.csv (one row "
            "per case with all metrics and Eq. 26/28 reductions), summary.md (mean and spread "
            "over seeds: the Fig. 16 table), a Fig. 15 time-history plot and Fig. 16 bar charts."
        ),
    )
    parser.add_argument("--params", required=True, type=Path, help="damper parameter YAML")
    parser.add_argument("--group", help=GROUP_HELP)
    parser.add_argument("--roads", help="ISO 8608 classes or boundaries, e.g. A-B,C-D,E-F")
    parser.add_argument("--speeds", help="vehicle speeds [m/s], e.g. 10,20,30")
    parser.add_argument("--seeds", help="road seeds, e.g. 0-4 or 0,3,7")
    parser.add_argument("--distance", type=float, help="distance driven per case [m]")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument(
        "--qcm", type=Path, default=_CONFIGS / "qcm_tab2.yaml", help="quarter-car YAML (Tab. 2)"
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=_CONFIGS / "qcm_study.yaml",
        help="study settings YAML (defaults for everything the flags do not set)",
    )
    add_option_argument(
        parser, " (not variant: both dampers are driven); overrides model_options of --config"
    )
    add_parallel_arguments(parser, "road cases")
    add_band_arguments(parser, "every Fig. 16 number (bands.csv)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(run=run)


def study_inputs(args: argparse.Namespace):
    """Read and check every input before anything runs or is written."""
    from fdident.model.damper import ModelOptions
    from fdident.ride.config import load_quarter_car
    from fdident.ride.study import (
        load_study_settings,
        model_option_pairs,
        parse_roads,
        parse_seeds,
        parse_speeds,
        settings_with,
    )

    settings = load_study_settings(args.config)
    if args.distance is not None and not args.distance > 0:
        raise ConfigError(
            f"distance must be positive, got {args.distance} m", location="--distance"
        )
    if args.workers < 1:
        raise ConfigError(f"workers must be >= 1, got {args.workers}", location="--workers")
    args.scheduler = parse_scheduler(args.scheduler)
    settings = settings_with(
        settings,
        roads=None if args.roads is None else parse_roads(args.roads),
        speeds=None if args.speeds is None else parse_speeds(args.speeds),
        seeds=None if args.seeds is None else parse_seeds(args.seeds),
        distance=args.distance,
        model_options=model_option_pairs(
            {**dict(settings.model_options), **ModelOptions.parse_pairs(args.option)}
        )
        if args.option
        else None,
    )
    return load_group_parameters(args.params, args.group), settings, load_quarter_car(args.qcm)


def run(args: argparse.Namespace) -> int:
    from fdident.ride.study import run_study, write_study

    params, settings, quarter_car = study_inputs(args)
    say = progress_printer(args.quiet)

    def progress(done, total, case, row):
        say(
            f"[{done}/{total}] {case.label}: RMS z̈1 {row['body_acceleration_rms']:.3f} m/s², "
            f"RMS ΔF_t {row['dynamic_tyre_force_rms']:.0f} N, "
            f"end stops {100 * row['end_stop_fraction']:.1f} % of time ({row['wall_time']:.1f} s)"
        )

    result = run_study(
        params,
        settings,
        quarter_car,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=progress,
    )
    bands, band_note = None, None
    if args.band:
        from fdident.bands import command_uncertainty
        from fdident.ride.bands import study_bands

        uncertainty, band_note = command_uncertainty(args)
        if uncertainty is not None:
            say(f"band: {args.band} propagation of the {uncertainty.method} covariance")
            bands = study_bands(params, uncertainty, settings, quarter_car,
                                propagation=args.band, workers=args.workers,
                                scheduler=args.scheduler)  # fmt: skip
        else:
            say(f"note: {band_note}")
    with staged_output(args.out) as staging:
        written = write_study(
            result, staging, str(args.params), str(args.qcm), plots=not args.no_plots
        )
        if bands is not None:
            from fdident.ride.bands import write_bands

            written += write_bands(*bands, staging)
        elif band_note:
            with (staging / "summary.md").open("a", encoding="utf-8") as fh:
                fh.write(f"\n{band_note}.\n")
    names = ", ".join(path.name for path in written)
    say(f"wrote {names} to {args.out} in {result.wall_time:.1f} s")
    return 0
