"""``fdident design``: the next rig tests that determine the free parameters best."""

from __future__ import annotations

from pathlib import Path

from fdident.commands.common import (
    add_option_argument,
    fit_settings_from_args,
    free_names,
    stroke_amplitude,
)
from fdident.errors import ConfigError
from fdident.outputs import progress_printer, staged_output

#: The comparison plan of the report (paper Tab. 3), relative to the repository root.
_TAB3 = Path(__file__).resolve().parents[2] / "configs" / "tab3_plan.yaml"


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "design",
        help="design the next rig tests (D/A/E-optimal sine tests within the rig limits)",
        description=(
            "Choose the N sine tests (frequency, peak velocity) that would determine the free "
            "parameters best in the next fit: Fisher information from the fit's sensitivities "
            "at the periodic cycle of each candidate, noise 1 % of the peak force plus a floor "
            "(or estimated from --existing), chosen by Fedorov exchange on the D-, A- or "
            "E-criterion, within the rig's stroke, force and velocity limits (amplitude-limited "
            "tests where the stroke binds). With --existing the tests augment data already "
            "measured. Writes plan.csv (canonical plan form, rig-ready), design_report.md "
            "(predicted standard errors of the designed plan, the existing data and Tab. 3), "
            "design.png and candidates.csv."
        ),
    )
    parser.add_argument(
        "--params",
        required=True,
        type=Path,
        help="parameter YAML of the damper as known now (e.g. a fitted.yaml)",
    )
    parser.add_argument(
        "--free",
        required=True,
        help="comma-separated parameters the next fit estimates, e.g. A_CO,p_max",
    )
    parser.add_argument("--runs", required=True, type=int, metavar="N", help="tests to design")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    add_option_argument(parser, "; overrides model_options of --config")
    parser.add_argument(
        "--config", type=Path, help="fit settings YAML of the fit to follow (configs/fit.yaml)"
    )
    parser.add_argument(
        "--existing",
        type=Path,
        metavar="DATA_DIR",
        help="canonical rig data already measured: the design adds to it",
    )
    parser.add_argument(
        "--criterion",
        choices=("D", "A", "E"),
        default="D",
        help="D: volume of the confidence ellipsoid (default); A: weighted sum "
        "of variances; E: worst weighted direction",
    )
    parser.add_argument(
        "--weights",
        metavar="NAME=W,...",
        help="weights of the free parameters (default 1; 0 = nuisance, not "
        "targeted; D uses only which weights are 0)",
    )
    parser.add_argument(
        "--frequencies",
        default="0.5:25",
        help="candidate frequencies [Hz]: LO:HI (12 log-spaced), LO:HI:N or a "
        "list A,B,C (default 0.5:25)",
    )
    parser.add_argument(
        "--velocities",
        default="0.02:1.2",
        help="candidate peak velocities [m/s]: LO:HI (10 log-spaced), LO:HI:N "
        "or a list (default 0.02:1.2)",
    )
    parser.add_argument(
        "--stroke",
        default="70mm",
        help="largest displacement amplitude ± the rig may drive (default 70mm; "
        "a bare number is in mm); the damper's own stroke also applies",
    )
    parser.add_argument(
        "--max-force",
        default="8kN",
        help="largest peak force of the rig (default 8kN; bare number in N)",
    )
    parser.add_argument(
        "--max-velocity", default="1.2m/s", help="largest peak velocity of the rig (default 1.2m/s)"
    )
    parser.add_argument(
        "--sample-rate",
        help="sample rate of a new test (default: as --existing, else 1kHz; bare number in Hz)",
    )
    parser.add_argument(
        "--cycles", type=float, help="cycles recorded per new test (default: as --existing, else 2)"
    )
    parser.add_argument(
        "--noise",
        type=float,
        help="force noise of a new test as a fraction of its peak force "
        "(default 0.01, or estimated from --existing)",
    )
    parser.add_argument(
        "--noise-floor",
        default="1N",
        help="force noise that does not scale with the force (default 1N)",
    )
    parser.add_argument(
        "--compare",
        type=Path,
        default=_TAB3,
        help="plan YAML to predict for comparison (default configs/tab3_plan.yaml)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="local worker processes for the candidates (default 1: serial)",
    )
    parser.add_argument(
        "--scheduler", help="Dask scheduler address: evaluate the candidates on that cluster"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.set_defaults(run=run)  # fmt: skip


def design_inputs(args):
    """Read and check every input before anything is evaluated or written."""
    from fdident.design import Criterion, NoiseModel, RigLimits, parse_weights
    from fdident.design.candidates import parse_quantity
    from fdident.parallel import parse_scheduler
    from fdident.parameters import load_parameters
    from fdident.plan import load_plan

    if args.runs < 1:
        raise ConfigError(f"the number of runs must be >= 1, got {args.runs}", location="--runs")
    if args.workers < 1:
        raise ConfigError(f"workers must be >= 1, got {args.workers}", location="--workers")
    params = load_parameters(args.params)
    free = free_names(args.free)
    settings = fit_settings_from_args(args)
    limits = RigLimits.parse(args.frequencies, args.velocities, args.stroke, args.max_force,
                             args.max_velocity)  # fmt: skip
    criterion = Criterion(args.criterion, parse_weights(args.weights, free))
    floor = parse_quantity(args.noise_floor, "N", "N", "--noise-floor")
    if floor < 0:
        raise ConfigError(f"must be >= 0, got {floor:g} N", location="--noise-floor")
    noise = None
    if args.noise is not None:
        if not 0 <= args.noise < 1:
            raise ConfigError(f"must be in [0, 1), got {args.noise:g}", location="--noise")
        noise = NoiseModel(args.noise, floor, "as given")
    elif args.existing is None:
        noise = NoiseModel(0.01, floor, "assumed: 1 % of the peak force")
    rate = None if args.sample_rate is None else parse_quantity(args.sample_rate, "Hz", "Hz",
                                                                 "--sample-rate")  # fmt: skip
    compare = load_plan(args.compare) if args.compare else None
    args.scheduler = parse_scheduler(args.scheduler)
    return params, free, settings, limits, criterion, noise, rate, compare


def run(args) -> int:
    from fdident.design import design_tests
    from fdident.design.report import write_design
    from fdident.rig import read_measurements

    params, free, settings, limits, criterion, noise, rate, compare = design_inputs(args)
    existing = existing_parameters = None
    if args.existing is not None:
        existing = read_measurements(args.existing, stroke=stroke_amplitude(params))
        existing_parameters = existing_run_parameters(args.params, args.existing, existing, free)
    say = progress_printer(args.quiet)
    say(f"designing {args.runs} tests for {len(free)} free parameters ({', '.join(free)})")

    def progress(done, total):
        if done == total or done % 20 == 0:
            say(f"[{done}/{total}] tests evaluated")

    design = design_tests(params, free, args.runs, limits, criterion,
                          damper_stroke=stroke_amplitude(params), settings=settings,
                          sample_rate=rate, cycles=args.cycles, noise=noise, existing=existing,
                          existing_parameters=existing_parameters, compare=compare,
                          workers=args.workers, scheduler=args.scheduler,
                          progress=progress)  # fmt: skip
    with staged_output(args.out) as staging:
        write_design(design, staging, str(args.params))
    value = design.result.value
    say(f"{criterion.kind}-criterion {value:.6g} with {len(design.chosen)} tests; plan.csv, "
        f"design_report.md, design.png in {args.out}")  # fmt: skip
    return 0


def existing_run_parameters(params_path, folder, existing, free):
    """Each existing run's parameter set when its folder has ``conditions.csv`` (else None).

    A run's information is evaluated where it was measured: the shared values of
    ``params_path`` with the run's group values (when the file has ``groups``, as a
    ``fitted.yaml`` of ``fit --per-group``) and the run's own row of ``conditions.csv``
    (e.g. its ``p_g0 [psi]``) on top (:func:`fdident.parameter_groups.run_parameters`).

    Raises
    ------
    ConditionsError
        A free parameter that the table sets per run, or that the parameter file holds per
        group: the design treats its free parameters as shared by every run.
    """
    from fdident.errors import ConditionsError
    from fdident.parameter_groups import group_values, run_parameters
    from fdident.rig.conditions import find_conditions

    conditions = find_conditions(folder, existing.names)
    if conditions is None:
        return None
    conditions.check_fit(free, [])
    if conditions.groups is not None:
        for group, values in group_values(params_path).items():
            shared_free = [name for name in free if name in values]
            if shared_free:
                raise ConditionsError(
                    f"{', '.join(shared_free)} is fitted per group in {params_path} (group "
                    f"{group}); the design estimates its free parameters once for every run: "
                    "leave it out of --free",
                    file=conditions.path,
                    location="column 'group'",
                )
    _, per_run = run_parameters(params_path, existing, conditions)
    return per_run
