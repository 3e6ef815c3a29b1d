"""``fdident fit``: identify parameters from a folder of rig traces."""

from __future__ import annotations

import sys
from pathlib import Path

from fdident.commands.common import (
    add_option_argument,
    add_parallel_arguments,
    fit_settings_from_args,
    free_names,
    measured_run_simulator,
    stroke_amplitude,
)
from fdident.errors import FitError
from fdident.outputs import check_interrupted, progress_printer, staged_output
from fdident.parallel import parse_scheduler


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
            "that does not converge exits with code 1 and writes no fitted.yaml unless --force. "
            "Several data folders make a batch: each is fitted on its own (an independent task, "
            "see --workers and --scheduler) into OUT/<folder name>/, and OUT/batch.csv and "
            "OUT/batch_report.md compare the dampers: per parameter the value and CI of each, "
            "the batch mean and spread, and the dampers that lie outside what their CIs and "
            "the others' spread explain."
        ),
    )
    parser.add_argument(
        "measurements", type=Path, nargs="+", metavar="MEASUREMENTS_DIR",
        help="canonical rig data folder; several folders: a batch fit, one output folder each",
    )  # fmt: skip
    parser.add_argument("--params", required=True, type=Path, help="start parameter YAML")
    parser.add_argument(
        "--free", required=True, help="comma-separated free parameters, e.g. g_PVR,A_CO"
    )
    parser.add_argument(
        "--per-group", default="", metavar="NAMES",
        help="comma-separated parameters fitted once per group of conditions.csv (beside the "
        "runs; its parameter columns set values per run), e.g. A_BVO; --free ones are shared",
    )  # fmt: skip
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
    parser.add_argument(
        "--bootstrap", type=int, default=0, metavar="N",
        help="also N bootstrap refits started at the fit (--bootstrap-scheme): percentile "
        "intervals beside the others in fitted.yaml and fit_report.md, the replicates in "
        "bootstrap/bootstrap.csv and a histogram per parameter",
    )  # fmt: skip
    parser.add_argument(
        "--bootstrap-scheme", choices=("runs", "cycles"), default="runs",
        help="runs: resample whole runs (default); cycles: the fitted force plus the "
        "residual with a random sign per cycle",
    )  # fmt: skip
    add_parallel_arguments(parser, "fits (multi-start starts, data sets of a batch, "
                                   "bootstrap refits)", 1)  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    parser.set_defaults(run=run)


def _fit_checked(*fit_args, **fit_kwargs):
    """:func:`fdident.identify.solve.fit`, then stop if a signal arrived during it: a solver
    may stop on a signal and return a failed result; do not go on from it. Module level, so
    that it pickles into worker processes (where no signal is recorded)."""
    from fdident.identify.solve import fit

    result = fit(*fit_args, **fit_kwargs)
    check_interrupted()
    return result


#: Side workers a single fit forks at its start for its heatmap report
#: (fdident.analysis.workers): one imports matplotlib while this process imports and reads,
#: and reads the noise floor while the problem is set up (one thread here); a second is
#: forked after the solve to draw beside it.
DRAWING_WORKERS = 1


def run(args) -> int:
    from fdident.analysis.report import drawing_workers

    single = len(args.measurements) == 1 and not args.no_heatmap
    with drawing_workers(DRAWING_WORKERS if single else 0) as side:
        return _run(args, side)


def _run(args, side) -> int:
    from fdident.analysis.report import read_floor_beside
    from fdident.identify.batch import FitRequest, batch_names
    from fdident.identify.multistart import latin_hypercube_starts
    from fdident.identify.select import parse_candidates
    from fdident.parameters import load_parameters
    from fdident.rig import read_measurements

    start = load_parameters(args.params)
    free = free_names(args.free)
    settings = fit_settings_from_args(args)
    if settings.held_tolerance or settings.held_sensitivity:  # refused before any fit
        from fdident.identify.held import check_against

        check_against(settings, free, start, file=args.config)
    if args.multistart < 0:
        raise FitError(f"--multistart must be >= 0, got {args.multistart}")
    if args.multistart:  # refuse a bad spread before any fitting
        latin_hypercube_starts(start, free, 1, args.seed, args.spread, settings.scaling)
    if args.workers < 1:
        raise FitError(f"--workers must be >= 1, got {args.workers}")
    if args.bootstrap == 1 or args.bootstrap < 0:
        raise FitError(f"--bootstrap must be 0 or >= 2, got {args.bootstrap}",
                       location="--bootstrap")  # fmt: skip
    scheduler = parse_scheduler(args.scheduler)
    candidates = parse_candidates(args.compare_options) if args.compare_options else None
    names = batch_names(args.measurements)
    say = progress_printer(args.quiet)
    per_group = [n.strip() for n in args.per_group.split(",") if n.strip()]
    requests = []
    for name, folder in zip(names, args.measurements, strict=True):  # every folder read first
        traces = read_measurements(folder, stroke=stroke_amplitude(start))
        options = _with_conditions(folder, traces, start, args, free, per_group,
                                   settings.model_options,
                                   say if len(names) == 1 else None)  # fmt: skip
        for warning in traces.warnings:
            say(f"warning: {name + ': ' if len(names) > 1 else ''}{warning}")
        out_dir = args.out if len(names) == 1 else args.out / name  # where _run_* write it
        requests.append(FitRequest(name, traces, start, free, settings, candidates,
                                   args.multistart, args.seed, args.spread,
                                   measurements=folder, out_dir=out_dir,
                                   fit_options=options))  # fmt: skip
    if len(requests) > 1:
        return _run_batch(args, requests, scheduler, say)
    read_floor_beside(side, requests[0].traces)  # the report's, read while the fit sets up
    return _run_single(args, requests[0], scheduler, say, side)


def _with_conditions(folder, traces, start, args, free, per_group, model_options, say):
    """The fit options of one data folder: its own ``conditions.csv`` and ``--per-group``
    (empty when there are neither); every refusal comes before anything is fitted or
    written. ``say`` (None in a batch) reports the conditions."""
    from fdident.identify.conditions import ParameterMapping
    from fdident.parameter_groups import group_values
    from fdident.rig.conditions import find_conditions

    conditions = find_conditions(folder, traces.names)
    if conditions is None and not per_group:
        return {}
    ParameterMapping.build(traces.names, start, free, per_group, conditions)  # refuses early
    if args.bootstrap:  # its refits simulate the resampled runs without their rows
        raise FitError(f"{folder}: --bootstrap does not take conditions.csv or --per-group "
                       "(its refits would simulate every run without its own row)",
                       location="--bootstrap")  # fmt: skip
    if args.compare_options:  # each reading must use every per-group parameter
        _check_readings(args.compare_options, model_options, per_group)
    if conditions is not None and say is not None:
        say(f"conditions: {conditions.describe()}")
    return {"conditions": conditions, "per_group": per_group,
            "group_start": group_values(args.params)}  # fmt: skip


def _check_readings(pairs, options, per_group) -> None:
    """Refuse a --compare-options reading that leaves out a --per-group parameter or frees
    one for the comparison (it would be shared and per group at once)."""
    import itertools

    from fdident.identify.select import parse_candidates
    from fdident.model.damper import ModelOptions

    candidates = parse_candidates(pairs)
    for values in itertools.product(*candidates.values()):
        reading = dict(zip(candidates, values, strict=True))
        model = ModelOptions.from_mapping({**options, **reading})
        unused, freed = set(model.unused_parameters()), set(model.compared_free())
        left = [n for n in per_group if n in unused or n in freed]
        if left:
            raise FitError(f"--per-group {','.join(left)}: not in the model, or freed shared "
                           f"for the comparison, with "
                           f"{', '.join(f'{k}={v}' for k, v in reading.items())} "
                           "(--compare-options)", location="--compare-options")  # fmt: skip


class _ReportBeside:
    """The report's simulations of a single fit started in a side worker as soon as its last
    solve succeeded (``fit(on_solved=...)``), while this process computes the covariance,
    the Newton check and the fitted traces; that worker then draws beside the one that read
    the noise floor. The report takes them only for the parameters it reports, bit for bit
    (:func:`fdident.analysis.report.same_parameters`); else it simulates its runs itself."""

    def __init__(self, side, traces, settings):
        self.side, self.traces, self.settings = side, traces, settings
        self.parameters = self.ticket = None

    def start(self, parameters) -> None:
        from fdident.analysis.report import simulate_records
        from fdident.identify.radau import stop_threads
        from fdident.simulate import Simulator

        settings = self.settings
        simulate_run = measured_run_simulator(Simulator(settings.model_options), parameters,
                                              settings.input_cutoff)  # fmt: skip
        stop_threads()  # the solve's idle threads: a process of one thread forks
        index = self.side.add((simulate_records, (simulate_run, self.traces)))
        if index is not None:
            self.parameters, self.ticket = parameters, self.side.first[index]

    def simulations(self, parameters, settings) -> dict | None:
        """The runs simulated beside, if with these ``parameters``, model options and input
        conditioning (``settings``)."""
        from fdident.analysis.report import same_parameters

        ours = self.settings
        if (self.ticket is None or not same_parameters(self.parameters, parameters)
                or settings.model_options != ours.model_options
                or settings.input_cutoff != ours.input_cutoff):  # fmt: skip
            return None
        return self.side.result(self.ticket)


def _run_single(args, request, scheduler, say, side=None) -> int:
    from functools import partial

    from fdident.identify.batch import fit_request
    from fdident.identify.conditions import fitted_count

    traces = request.traces
    per_group = request.fit_options.get("per_group") or ()
    groups = request.fit_options["conditions"].group_names if per_group else ()
    say(f"fitting {fitted_count(request.free, per_group, groups)} to {len(traces)} runs")
    say(f"{'iter':>5} {'cost':>12} {'constr. viol.':>14} {'step':>10}")

    def progress(iteration, cost, violation, step):
        say(f"{iteration:5d} {cost:12.6g} {violation:14.3g} {step:10.3g}")

    # a plain fit (no readings compared, no multi-start, no conditions): its report's runs
    # simulated beside its covariance
    plain = not (request.candidates or request.starts or request.fit_options)
    beside = (
        _ReportBeside(side, traces, request.settings) if plain and side and side.count else None
    )
    fit_function = _fit_checked if beside is None else partial(_fit_checked,
                                                               on_solved=beside.start)  # fmt: skip
    with staged_output(args.out) as staging:
        outcome = fit_request(request, fit_function, progress=progress,
                              log_file=staging / "fit.log", message=say, workers=args.workers,
                              scheduler=scheduler)  # fmt: skip
        if args.bootstrap and outcome.result.success:
            outcome = _bootstrap(outcome, request, args, staging, scheduler, say)
        _write_fit_folder(outcome, traces, staging, args, side, beside)
    result = outcome.result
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


def _bootstrap(outcome, request, args, folder, scheduler, say):
    """The bootstrap refits of a converged fit: its intervals added to the result (and so to
    fitted.yaml and the report), the replicates and histograms into ``folder/bootstrap``."""
    from dataclasses import replace

    from fdident.identify.bootstrap import bootstrap

    result = outcome.result
    before = request.report(result)
    extra = outcome.report[len(before) :] if outcome.report.startswith(before) else ""
    say(f"bootstrap: {args.bootstrap} refits, resampling {args.bootstrap_scheme}")
    boot = bootstrap(result, request.traces, args.bootstrap, scheme=args.bootstrap_scheme,
                     seed=args.seed, workers=args.workers, scheduler=scheduler,
                     progress=lambda done, total, *_: say(f"bootstrap {done}/{total}"))  # fmt: skip
    check_interrupted()
    boot.write(folder / "bootstrap")
    if boot.converged < 2:
        say(f"warning: only {boot.converged} of {boot.replicates} bootstrap refits converged: "
            "no bootstrap interval")  # fmt: skip
        return outcome
    result.intervals[f"bootstrap-{boot.scheme}"] = boot.percentile_intervals()
    result.provenance["bootstrap"] = {"scheme": boot.scheme, "replicates": boot.replicates,
                                      "converged": boot.converged, "seed": args.seed}  # fmt: skip
    return replace(outcome, report=request.report(result) + extra)


def _run_batch(args, requests, scheduler, say) -> int:
    from functools import partial

    from fdident.identify.batch import compare_batch, fit_in_worker
    from fdident.parallel import run_tasks

    if scheduler == "local":
        where = f"on a Dask LocalCluster of {args.workers} workers"
    else:
        where = f"on {scheduler}" if scheduler else f"{args.workers} at a time"
    say(f"fitting {len(requests[0].free)} parameters to each of {len(requests)} data sets, "
        f"{where} ({', '.join(requests[0].free)})")  # fmt: skip

    def progress(done, total, index, outcome):
        r = outcome.result
        state = "converged" if r.success else f"NOT converged ({r.status})"
        say(f"[{done}/{total}] {outcome.name}: {state}, {r.iterations} iterations, "
            f"cost {r.final_cost:.6g}, {r.wall_time:.1f} s")  # fmt: skip
        check_interrupted()

    task = partial(fit_in_worker, fit_function=_fit_checked)
    outcomes = run_tasks(task, requests, workers=args.workers, scheduler=scheduler,
                         progress=progress)  # fmt: skip
    comparison = compare_batch({outcome.name: outcome.result for outcome in outcomes})
    with staged_output(args.out) as staging:
        for outcome, request in zip(outcomes, requests, strict=True):
            folder = staging / outcome.name
            folder.mkdir()
            (folder / "fit.log").write_text(outcome.log, encoding="utf-8")
            _write_fit_folder(outcome, request.traces, folder, args)
        comparison.table.to_csv(staging / "batch.csv", index=False, float_format="%.8g")
        (staging / "batch_report.md").write_text(comparison.report(), encoding="utf-8")
    for outcome in outcomes:
        for warning in outcome.result.warnings:
            say(f"warning: {outcome.name}: {warning}")
    for name, parameters in comparison.flagged.items():
        say(f"{name} lies outside the batch spread in {', '.join(parameters)}")
    if comparison.not_converged:
        print(
            f"fdident fit: {len(comparison.not_converged)} of {len(outcomes)} fits did not "
            f"converge ({', '.join(comparison.not_converged)}); "
            + (
                "their fitted.yaml written with converged: false"
                if args.force
                else "no fitted.yaml for them"
            )  # fmt: skip
            + f"; see {args.out / 'batch_report.md'}",
            file=sys.stderr,
        )
        return 1
    say(f"{len(outcomes)} fits converged; outputs in {args.out}")
    return 0


def write_float_csv(frame, path: Path, float_format: str = "%.8g") -> None:
    """``frame.to_csv(path, index=False, float_format=float_format)``, the same bytes, and
    several times faster for a table of finite floats under plain column names (each value
    formatted by the same ``%`` operator pandas uses; anything else goes to pandas)."""
    import os

    import numpy as np

    names = [str(column) for column in frame.columns]
    plain = all(not any(c in name for c in ',"\r\n') and name.strip() == name for name in names)
    values = frame.to_numpy()
    if not (plain and names and values.dtype == np.float64 and np.isfinite(values).all()):
        frame.to_csv(path, index=False, float_format=float_format)
        return
    row = ",".join([float_format] * len(names))
    lines = [",".join(names), *(row % tuple(cells) for cells in values.tolist()), ""]
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(os.linesep.join(lines))


def _write_fit_folder(outcome, traces, folder, args, side=None, beside=None) -> None:
    """One data set's outputs, as a single fit writes them: fit_report.md, fitted traces,
    the reading and multi-start tables if any, fitted.yaml and the heatmap report if it
    converged (or --force). ``side``: the report's side workers forked at the start (one
    reading the noise floor of ``traces``), or None (the report forks its own); ``beside``:
    the :class:`_ReportBeside` whose worker simulated the report's runs, if any."""
    from fdident.analysis.report import heatmap_report
    from fdident.simulate import Simulator

    result = outcome.result
    if outcome.readings is not None:
        outcome.readings.to_csv(folder / "compare_options.csv", index=False, float_format="%.8g")
    if outcome.multistart is not None:
        outcome.multistart.to_csv(folder / "multistart.csv", index=False, float_format="%.8g")
    (folder / "fit_report.md").write_text(outcome.report, encoding="utf-8")
    fitted_dir = folder / "fitted_traces"
    fitted_dir.mkdir()
    for name, frame in result.fitted_traces.items():
        write_float_csv(frame, fitted_dir / f"{name}.csv")
    if result.success or args.force:
        result.write_yaml(folder / "fitted.yaml", traces.data_hash(), force=args.force)
        if hasattr(result, "write_outputs"):  # per-group table and plot
            result.write_outputs(folder)
        if not args.no_heatmap:
            settings = result.settings
            simulator = Simulator(settings.model_options)
            # each run with its own condition (and group) after a fit with conditions
            run_params = getattr(result, "run_parameters", result.parameters)
            simulate_run = measured_run_simulator(simulator, run_params, settings.input_cutoff)
            from fdident.identify.radau import stop_threads

            stop_threads()  # the solve's idle threads: the report forks its side workers
            early = side if side is not None and side.count else None  # else: forked here
            simulations = (
                None if beside is None else beside.simulations(result.parameters, settings)
            )
            if simulations is not None:  # its worker draws beside the one that read the floor
                from fdident.analysis.report import with_simulations

                simulate_run = with_simulations(simulate_run, simulations)
            elif early is not None and early.count < 2:
                early.add(None)  # a second drawing worker, beside the one that read the floor
            heatmap_report(traces, result.parameters, folder / "heatmap", simulate_run,
                           offsets=result.offsets, workers=early)  # fmt: skip
