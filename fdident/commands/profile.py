"""``fdident profile``: profile likelihood of fitted parameters (what the data determine)."""

from __future__ import annotations

import math
from pathlib import Path

from fdident.commands.common import (
    add_option_argument,
    add_parallel_arguments,
    fit_settings_from_args,
    free_names,
    stroke_amplitude,
)
from fdident.errors import ConfigError, ConvergenceError
from fdident.outputs import check_interrupted, progress_printer, staged_output


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "profile",
        help="profile likelihood: likelihood-based 95 %% intervals and identifiability",
        description=(
            "Fit the free parameters from --params (normally a fitted.yaml), then, for each "
            "parameter of --profile, fix it on a grid walking outward from the optimum and "
            "re-fit the other free parameters and the force offsets at every point, each from "
            "its neighbour. Each side stops where Δ(2·NLL) = 2·Δcost/s² crosses 3.84 (χ² with "
            "one degree of freedom, 95 %; s² the fit's residual variance, as in its Wald "
            "covariance), at the parameter's bound, or after --max-points. Writes "
            "profiles.csv (every point), profile_summary.csv and profile_report.md (Wald and "
            "profile intervals, verdict: identifiable, practically non-identifiable or "
            "structurally non-identifiable) and profile_<name>.png per parameter. With "
            "--per-group every group's value can be profiled (NAME@GROUP), each point "
            "re-fitting the shared values and every group's; the report lists the shared ones "
            "once and the per-group ones per group, with profile_groups_<NAME>.png. The two "
            "sides of each parameter are independent tasks (--workers, --scheduler)."
        ),
    )
    parser.add_argument("measurements", type=Path, metavar="MEASUREMENTS_DIR")
    parser.add_argument(
        "--params", required=True, type=Path, help="fitted parameter YAML (the fit's start)"
    )
    parser.add_argument("--free", required=True, help="comma-separated free parameters of the fit")
    parser.add_argument(
        "--per-group", default="", metavar="NAMES",
        help="comma-separated parameters the fit takes once per group of conditions.csv (as "
        "for fdident fit); their start values per group from the groups of --params",
    )  # fmt: skip
    parser.add_argument(
        "--profile", required=True,
        help="comma-separated fitted values to profile, e.g. A_CO,k_a; after --per-group "
        "A_BVO@click_12 for one group's value and A_BVO for every group's",
    )  # fmt: skip
    parser.add_argument("--config", type=Path, help="fit settings YAML (configs/fit.yaml)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    add_option_argument(parser, "; overrides model_options of --config")
    parser.add_argument(
        "--max-points", type=int, default=20, metavar="N",
        help="fits per side of each profile at most (default 20)",
    )  # fmt: skip
    parser.add_argument(
        "--max-step", type=float, default=1.0, metavar="U",
        help="largest grid step in the fit's scaled coordinate: ln(P/P̂) for log-scaled "
        "parameters (default 1, a factor e)",
    )  # fmt: skip
    add_parallel_arguments(parser, "profile sides")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(run=run)


def run(args) -> int:
    from fdident.identify.conditions import ParameterMapping, fitted_count
    from fdident.identify.groups import fitted_values, start_values
    from fdident.identify.profile import (
        ProfileSettings,
        check_profiled,
        profile_likelihood,
        write_profiles,
    )
    from fdident.identify.solve import fit
    from fdident.parallel import parse_scheduler
    from fdident.parameter_groups import group_values
    from fdident.parameters import load_parameters
    from fdident.rig import read_measurements
    from fdident.rig.conditions import find_conditions

    # Every input is checked before anything is fitted or written.
    start = load_parameters(args.params)
    free = free_names(args.free)
    per_group = [n.strip() for n in args.per_group.split(",") if n.strip()]
    asked = [n.strip() for n in args.profile.split(",") if n.strip()]
    if not per_group:
        check_profiled(asked, free)
    settings = fit_settings_from_args(args)
    if not (math.isfinite(args.max_step) and args.max_step > 0):
        raise ConfigError(f"--max-step must be positive, got {args.max_step}",
                          location="--max-step")  # fmt: skip
    profile_settings = ProfileSettings(max_points=args.max_points, max_step=args.max_step)
    profile_settings.validate()
    if args.workers < 1:
        raise ConfigError(f"workers must be >= 1, got {args.workers}", location="--workers")
    scheduler = parse_scheduler(args.scheduler)
    traces = read_measurements(args.measurements, stroke=stroke_amplitude(start))
    conditions = find_conditions(args.measurements, traces.names)  # each run with its own row
    mapping = ParameterMapping.build(traces.names, start, free, per_group, conditions)  # refuses
    names = check_profiled(asked, free, per_group, mapping.groups)
    group_start = group_values(args.params) if per_group else None
    say = progress_printer(args.quiet)
    for warning in traces.warnings:
        say(f"warning: {warning}")

    say(f"fitting {fitted_count(free, per_group, mapping.groups)} to {len(traces)} runs from "
        f"{args.params} (the optimum the profiles start from)")  # fmt: skip
    result = fit(traces, start, free, settings, message=say, conditions=conditions,
                 per_group=per_group, group_start=group_start)  # fmt: skip
    check_interrupted()
    if not result.success:
        raise ConvergenceError(
            f"the fit from {args.params} did not converge ({result.status}): no profile around "
            "it; fit first with fdident fit",
            file=args.params,
        )
    starts = start_values(result)  # each group's its own
    values = fitted_values(result)
    moved = max(abs(values[n] / starts[n] - 1) if starts[n] else 0.0 for n in result.free)
    say(f"optimum: cost {result.final_cost:.8g} (largest change from --params {100 * moved:.2g} "
        f"%); profiling {', '.join(names)}")  # fmt: skip

    def progress(done, total, name, side, outcome):
        say(f"[{done}/{total}] {name} {side} side: {len(outcome.points)} points, {outcome.end}")

    profiles = profile_likelihood(traces, result, names, profile_settings, workers=args.workers,
                                  scheduler=scheduler, progress=progress)  # fmt: skip
    check_interrupted()
    with staged_output(args.out) as staging:
        write_profiles(profiles, staging)
    for profile in profiles:
        for warning in profile.warnings:
            say(f"warning: {warning}")
        say(f"{profile.name}: {profile.verdict}")
    say(f"outputs in {args.out}")
    return 0
