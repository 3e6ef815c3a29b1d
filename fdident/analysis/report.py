"""The heatmap report: simulate every measured run, compare, write tables, plots and a summary.

Used by ``fdident heatmap`` and at the end of ``fdident fit``.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdident import __version__
from fdident.analysis.metrics import (
    PEAK_METHODS,
    Cycle,
    PeriodicReading,
    compare_run,
    comparison_frame,
    error_table,
    last_cycle,
    noise_floor,
)
from fdident.analysis.noise import estimate_noise
from fdident.errors import ConfigError
from fdident.rig.signals import cycle_times, run_frequency
from fdident.rig.traces import Run, Traces

#: Files a report folder holds.
REPORT_FILES = (
    "errors.csv",
    "heatmap_rebound.png",
    "heatmap_compression.png",
    "loops.png",
    "falloff.png",
    "report.md",
)


@dataclass(frozen=True)
class Report:
    """What :func:`heatmap_report` produced.

    Attributes
    ----------
    errors
        One row per run (the ``errors.csv`` table).
    rebound_table, compression_table
        The Tab. 4 layout of δ rebound and δ compression [%].
    floor
        One row per run: ``noise_sigma [N]`` (estimated from the data),
        ``noise_method``, and ``floor_rebound [%]``, ``floor_compression [%]``:
        the mean δ (Eq. 24) the noise alone gives with the peak reading used.
    peaks
        How the peaks were read (``robust`` or ``raw``).
    files
        Paths written, by file name.
    """

    errors: pd.DataFrame
    rebound_table: pd.DataFrame
    compression_table: pd.DataFrame
    files: dict[str, Path]
    floor: pd.DataFrame | None = None
    peaks: str = "robust"


def default_loop_runs(traces: Traces, count: int = 3) -> list[str]:
    """Up to ``count`` run names spread over the plan (lowest, middle, highest frequency)."""
    ordered = sorted(traces, key=lambda run: (run.frequency, run.peak_velocity))
    if len(ordered) <= count:
        return [run.name for run in ordered]
    step = (len(ordered) - 1) / (count - 1)
    return [ordered[round(i * step)].name for i in range(count)]


def _label(run: Run) -> str:
    return f"{run.name} ({run.frequency:.3g} Hz, {run.peak_velocity:.3g} m/s)"


def _markdown_table(table: pd.DataFrame) -> str:
    columns = [str(c) for c in table.columns]
    lines = [
        "| v [m/s] \\ f [Hz] | " + " | ".join(columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for index, row in table.iterrows():
        cells = ["" if pd.isna(v) else f"{v:.1f}" for v in row]
        lines.append(f"| {index} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def heatmap_report(
    traces: Traces,
    params: Any,
    out_dir: str | Path,
    simulate_run: Callable[[Run], Any],
    *,
    loop_runs: Sequence[str] | None = None,
    title: str | None = None,
    peaks: str = "robust",
    offsets: Mapping[str, float] | None = None,
    bands: Any = None,
    band_note: str | None = None,
    workers: Any = None,
) -> Report:
    """Simulate each run through its measured displacement, compare and write the report.

    Everything is computed first and written to a temporary folder next to
    ``out_dir``; the files are moved into ``out_dir`` only at the end, so a
    failure writes nothing.

    Parameters
    ----------
    traces
        Validated measurements.
    params
        The :class:`~fdident.parameters.ParameterSet` used (for the report's provenance).
    out_dir
        Folder to write ``errors.csv``, ``heatmap_rebound.png``,
        ``heatmap_compression.png``, ``loops.png``, ``falloff.png`` and ``report.md`` to.
    simulate_run
        ``simulate_run(run)`` returns a result with ``time``, ``displacement``,
        ``velocity`` and ``force`` arrays on the run's time grid, e.g.
        ``lambda run: simulator.run_measured(params, run.time, run.displacement)``. If it
        has a ``conditioning`` mapping (run name -> an object with ``describe()``, as
        :func:`fdident.commands.common.measured_run_simulator` gives), the report lists what
        drove the model per run.
    loop_runs
        Names of the runs whose loops are plotted (default: :func:`default_loop_runs`).
    title
        Title of ``report.md`` (default: the data-set name).
    peaks
        How peaks are read for Eq. 24 (:func:`fdident.analysis.metrics.series_peaks`):
        ``"robust"`` (default: all recorded cycles phase-averaged, low-passed
        without lag) or ``"raw"`` (maximum of the last cycle's samples).
    offsets
        Force offset per run name [N] (F_recorded = F + offset), e.g. the
        offsets a fit estimated; removed from the measured force. Runs not
        named have none.
    bands
        Optional :class:`fdident.analysis.prediction.ReportBands` of these runs: the model's
        peaks (errors.csv, falloff.png, report.md) and loops (loops.png) get their 95 %
        prediction band.
    band_note
        Why there is no band (drawn on the plots instead), when ``bands`` is None.
    workers
        Processes forked for the noise floor and the figures beside the simulations
        (:mod:`fdident.analysis.workers`; default ``DEFAULT_WORKERS``, 0: all in this
        process), or the :class:`~fdident.analysis.workers.SideWorkers` of
        :func:`start_side_workers` started earlier (their owner closes them). The files are
        the same either way; where this process cannot fork (more than one thread, one
        core, no ``fork``), everything runs here.
    """
    from contextlib import nullcontext

    from fdident.analysis.plots import plot_error_heatmap, plot_falloff, plot_loops
    from fdident.analysis.workers import SideWorkers

    out_dir = Path(out_dir)
    loop_runs = list(loop_runs) if loop_runs is not None else default_loop_runs(traces)
    for name in loop_runs:
        traces[name]  # raises KeyError early for an unknown run
    if peaks not in PEAK_METHODS:
        raise ConfigError(f"peaks {peaks!r} is not one of {list(PEAK_METHODS)}", location="peaks")
    offsets = dict(offsets or {})
    unknown = sorted(set(offsets) - set(traces.names))
    if unknown:
        raise ConfigError(f"offsets name unknown runs {unknown}", location="offsets")
    # Beside this process (where it can fork): one worker reads the noise floor and then
    # draws, the other draws; each imports matplotlib while the runs are simulated here.
    given = isinstance(workers, SideWorkers)
    # none given, or drawing workers given: forked (or added) here, one to read the floor
    if not given or (workers.count and workers.floor is None):
        started = start_side_workers(traces, peaks, workers)
    else:
        started = workers
    floor_ticket = started.floor_ticket(traces, peaks)
    # who draws what: the floor's reader a heatmap after the floor, the others the loops
    # (first), the falloff (needs no floor) and the other heatmap
    reader = started.floor_worker
    others = [i for i in range(started.count) if i != reader] or [reader]
    with nullcontext(started) if given else started as side:
        # the loop runs first: their loops are drawn while the others are simulated
        simulations = {name: simulate_run(traces[name]) for name in loop_runs}
        # The last whole cycle as the displacement shows it, not as the plan says.
        model_loops = {_label(traces[n]): loop_cycle(simulations[n], traces[n]) for n in loop_runs}
        measured_loops = {_label(traces[n]): loop_cycle(traces[n], traces[n]) for n in loop_runs}
        loop_bands = None if bands is None else {
            _label(traces[n]): bands.loops[n] for n in loop_runs if n in bands.loops
        }  # fmt: skip
        note = band_note if bands is None else bands.description
        pngs = {"loops.png": side.submit(png, plot_loops, worker=others[-1], model=model_loops,
                                         measured=measured_loops, title="Model vs measurement",
                                         bands=loop_bands, band_note=note)}  # fmt: skip
        simulations = {run.name: simulations[run.name] if run.name in simulations
                       else simulate_run(run) for run in traces}  # fmt: skip
        comparisons, rows = [], []
        for run in traces:  # each run read once for its peaks (and here its noise floor)
            frequency = run_frequency(run)
            reading = PeriodicReading(run.time, frequency) if peaks == "robust" else None
            offset = offsets.get(run.name, 0.0)
            comparisons.append(compare_run(run, simulations[run.name], peaks=peaks,
                                           offset=offset, reading=reading,
                                           frequency=frequency))  # fmt: skip
            if floor_ticket is None:
                rows.append(_floor_row(run, peaks, reading))
        errors = comparison_frame(comparisons)
        band_frame = None
        if bands is not None:
            band_frame = bands.peaks.drop(columns="run").add_prefix("simulated_")
            errors = pd.concat([errors, band_frame], axis=1)
            band_frame = bands.peaks.drop(columns="run")
        rebound_table = error_table(errors, "delta_rebound [%]")
        compression_table = error_table(errors, "delta_compression [%]")

        def peak_frame(kind: str) -> pd.DataFrame:
            return pd.DataFrame(
                {
                    "frequency [Hz]": errors["frequency [Hz]"],
                    "peak_velocity [m/s]": errors["peak_velocity [m/s]"],
                    "rebound [N]": errors[f"{kind}_rebound [N]"],
                    "compression [N]": errors[f"{kind}_compression [N]"],
                }
            )

        # falloff.png needs no floor: drawn while the floor is read
        pngs["falloff.png"] = side.submit(png, plot_falloff, worker=others[0],
                                          model=peak_frame("simulated"),
                                          measured=peak_frame("measured"), band=band_frame,
                                          band_note=note)  # fmt: skip
        floor = _floor_table(rows if floor_ticket is None else side.result(floor_ticket))
        heatmaps = (("rebound", rebound_table, reader),
                    ("compression", compression_table, others[-1]))  # fmt: skip
        for kind, table, worker in heatmaps:
            pngs[f"heatmap_{kind}.png"] = side.submit(
                png, plot_error_heatmap, worker=worker, table=table,
                title=f"δ {kind} (Eq. 24, {peaks} peaks; noise floor "
                f"{floor[f'floor_{kind} [%]'].mean():.2f} %)",
            )  # fmt: skip
        summary = _summary(
            traces, params, errors, rebound_table, compression_table, title, floor, peaks, offsets
        ) + _band_section(errors, bands, note) + _conditioning_section(
            getattr(simulate_run, "conditioning", None), traces.names)  # fmt: skip
        drawn = {name: side.result(ticket) for name, ticket in pngs.items()}
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        errors.to_csv(staging / "errors.csv", index=False, float_format="%.6g")
        for name, data in drawn.items():
            (staging / name).write_bytes(data)
        (staging / "report.md").write_text(summary, encoding="utf-8")
        out_dir.mkdir(parents=True, exist_ok=True)
        files = {}
        for name in REPORT_FILES:
            target = out_dir / name
            (staging / name).replace(target)
            files[name] = target
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return Report(errors, rebound_table, compression_table, files, floor, peaks)


def loop_cycle(series, run: Run) -> Cycle:
    """The last whole cycle of ``series`` (the run or its simulation, on the run's time grid)
    between the last two upward crossings of the run's measured displacement
    (:func:`fdident.rig.signals.cycle_times`); the last period at the measured frequency if
    it shows fewer than two."""
    starts = cycle_times(run.time, run.displacement, run.frequency)
    if starts.size < 2:
        return last_cycle(series, run_frequency(run))
    time = np.asarray(series.time, dtype=float)
    step = float(np.median(np.diff(time)))
    rows = slice(int(np.searchsorted(time, starts[-2] - 0.5 * step)),
                 int(np.searchsorted(time, starts[-1] + 0.5 * step)))  # fmt: skip
    return Cycle(time[rows], np.asarray(series.displacement, dtype=float)[rows],
                 np.asarray(series.velocity, dtype=float)[rows],
                 np.asarray(series.force, dtype=float)[rows],
                 float(1.0 / (starts[-1] - starts[-2])))  # fmt: skip


def _band_section(errors: pd.DataFrame, bands, note: str | None) -> str:
    """The report's section on the model peaks' 95 % prediction band."""
    if bands is None:
        return "" if not note else f"## Prediction band\n\n{note}.\n\n"
    lines = ["## Prediction band", "",
             f"{bands.description} ({bands.evaluations} simulations of every run; "
             "fdident.bands): the model's peaks the fit's parameter uncertainty allows, in N "
             "and as ± % of the model peak. Shaded in falloff.png and loops.png.", "",
             "| run | rebound [N] | 95 % band [N] | ± [%] | compression [N] | 95 % band [N] "
             "| ± [%] |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for _, row in errors.iterrows():
        cells = []
        for kind in ("rebound", "compression"):
            value = row[f"simulated_{kind} [N]"]
            low, high = row[f"simulated_{kind}_low [N]"], row[f"simulated_{kind}_high [N]"]
            cells.append(f"{value:.1f} | [{low:.1f}, {high:.1f}] | "
                         f"{50 * (high - low) / max(abs(value), 1e-12):.2f}")  # fmt: skip
        lines.append(f"| {row['run']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n"


def _conditioning_section(conditioning, names: Sequence[str] = ()) -> str:
    """What drove the model per run, in the order of ``names`` (the records), whatever order
    the runs were simulated in."""
    if not conditioning:
        return ""
    order = {name: index for index, name in enumerate(names)}
    conditioning = dict(
        sorted(conditioning.items(), key=lambda item: order.get(item[0], len(order)))
    )
    lines = ["## Input conditioning", "",
             "What drove the model per run (fdident.rig.conditioning): the cutoff and any line "
             "removed from the displacement.", ""]  # fmt: skip
    lines += [f"- {name}: {item.describe()}" for name, item in conditioning.items()]
    return "\n".join(lines) + "\n"


def start_side_workers(traces: Traces, peaks: str = "robust", workers: Any = None):
    """The :class:`~fdident.analysis.workers.SideWorkers` of a heatmap report of ``traces``
    (``workers`` processes, default ``DEFAULT_WORKERS``; or the ``SideWorkers`` of
    :func:`drawing_workers` forked earlier, to which one is added): forked now, where this
    process can fork, the first reading the noise floor at once (with ``peaks``), each
    importing matplotlib. Started before other work (e.g. the simulations), they have it
    done by the time the report is written; hand them to :func:`heatmap_report` as
    ``workers``, for one report, and close them after."""
    from fdident.analysis.workers import DEFAULT_WORKERS, SideWorkers, can_fork

    task = (floor_rows, (traces, peaks))
    if isinstance(workers, SideWorkers):
        index = workers.add(task)
        if index is not None:
            workers.floor = (traces, peaks, index, workers.first[index])
        return workers
    count = DEFAULT_WORKERS if workers is None else workers
    if count > 0 and can_fork():
        side = SideWorkers(count, first=[task])
        side.floor = (traces, peaks, 0, side.first[0])
        return side
    return SideWorkers(0)


def read_floor_beside(workers, traces: Traces, peaks: str = "robust"):
    """Hand the noise floor of ``traces`` (with ``peaks``) to the first of ``workers`` (the
    :class:`~fdident.analysis.workers.SideWorkers` of :func:`drawing_workers`) now, as its
    next task; :func:`heatmap_report` of the same ``traces`` object takes it from there
    (the records are pickled to it: 1 MB for 74 runs). E.g. a fit reads the floor while it
    sets up its problem (one thread), long before its report. Nothing is handed without a
    forked worker (the report then reads the floor itself)."""
    if workers.count and workers.floor is None:
        ticket = workers.submit(floor_rows, traces, peaks, worker=0)
        workers.floor = (traces, peaks, 0, ticket)
    return workers


def simulate_records(simulate_run: Callable[[Run], Any], traces: Traces) -> dict[str, Any]:
    """``simulate_run(run)`` of every run of ``traces``, by run name: a side worker's first
    task (it runs with the memory it was forked with), e.g. the report's simulations of a
    fit started beside its covariance (:func:`with_simulations`)."""
    return {run.name: simulate_run(run) for run in traces}


def same_parameters(first, second) -> bool:
    """Whether two parameter sets hold the same names and values, bit for bit."""
    if first.keys() != second.keys():
        return False
    return all(np.float64(first[k]).tobytes() == np.float64(second[k]).tobytes() for k in first)


def with_simulations(simulate_run, simulations: Mapping[str, Any]):
    """``simulate_run`` (of :func:`fdident.commands.common.measured_run_simulator`) that
    returns the given ``simulations`` of the runs they hold (by name; computed beside, with
    the same parameters and inputs) and simulates the others; each run conditioned here all
    the same (``conditioning`` lists what drove each, as ``simulate_run`` does)."""

    def simulate(run):
        if run.name not in simulations:
            return simulate_run(run)
        simulate_run.conditioned(run)  # recorded (the record's conditioning is kept)
        return simulations[run.name]

    simulate.conditioning = simulate_run.conditioning
    simulate.conditioned = simulate_run.conditioned
    return simulate


def drawing_workers(count: int = 1):
    """``count`` side workers that only import matplotlib for now, forked at a command's
    start (its imports and reading then fill the second core); :func:`heatmap_report` adds
    the one that reads the noise floor (``workers=`` these)."""
    from fdident.analysis.workers import SideWorkers

    return SideWorkers(count)


def png(plot: Callable, **arguments) -> bytes:
    """The PNG bytes ``plot(path=..., **arguments)`` writes (a plot of
    :mod:`fdident.analysis.plots`), drawn in memory."""
    from io import BytesIO

    buffer = BytesIO()
    plot(path=buffer, **arguments)
    return buffer.getvalue()


def floor_rows(traces: Traces, peaks: str = "robust") -> list[tuple]:
    """The rows of :func:`floor_frame`, one per run."""
    return [_floor_row(run, peaks) for run in traces]


def floor_frame(traces: Traces, peaks: str = "robust") -> pd.DataFrame:
    """Per run: force noise estimated from the data and the noise floor of Eq. 24 [%].

    The floor is the mean δ a perfect model would show, given that noise and
    the peak reading ``peaks`` (:func:`fdident.analysis.metrics.noise_floor`).
    """
    return _floor_table(floor_rows(traces, peaks))


def _floor_row(run: Run, peaks: str, reading: PeriodicReading | None = None) -> tuple:
    """One row of :func:`floor_frame` (``reading``: the run's robust reading if built)."""
    frequency = run_frequency(run)
    noise = estimate_noise(run, frequency)
    rebound, compression = noise_floor(run.time, run.force, frequency, noise.sigma, peaks,
                                       reading=reading)  # fmt: skip
    return (run.name, run.frequency, run.peak_velocity, noise.sigma, noise.method, rebound,
            compression)  # fmt: skip


def _floor_table(rows: list[tuple]) -> pd.DataFrame:
    columns = ["run", "frequency [Hz]", "peak_velocity [m/s]", "noise_sigma [N]",
               "noise_method", "floor_rebound [%]", "floor_compression [%]"]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def _floor_lines(errors: pd.DataFrame, floor: pd.DataFrame, peaks: str, offsets) -> list[str]:
    fast = floor["peak_velocity [m/s]"] >= 0.15
    how = {
        "robust": "every recorded cycle phase-averaged at the plan frequency and low-passed "
        "without lag (harmonic least-squares fit), the same reading for model and measurement",
        "raw": "the maximum and minimum of the last full cycle's samples",
    }[peaks]
    lines = [
        f"Peaks ({peaks}): {how}; force offsets removed: "
        + (f"{len(offsets)} runs (from the fit)" if offsets else "none given")
        + ".",
        "",
        f"- force noise estimated from the data: median σ "
        f"{floor['noise_sigma [N]'].median():.3g} N "
        f"({', '.join(sorted(set(floor['noise_method'])))})",
        f"- noise floor of δ (a perfect model, this noise, {peaks} peaks): rebound "
        f"{floor['floor_rebound [%]'].mean():.2f} %, compression "
        f"{floor['floor_compression [%]'].mean():.2f} % (mean over runs)",
    ]
    if fast.any():
        lines.append(
            f"- for v ≥ 0.15 m/s: floor rebound "
            f"{floor.loc[fast, 'floor_rebound [%]'].mean():.2f} %, compression "
            f"{floor.loc[fast, 'floor_compression [%]'].mean():.2f} %; measured "
            f"mean δ rebound {errors.loc[fast.to_numpy(), 'delta_rebound [%]'].mean():.2f} %, "
            f"compression {errors.loc[fast.to_numpy(), 'delta_compression [%]'].mean():.2f} %"
        )
    return lines + [""]


def _summary(traces, params, errors, rebound_table, compression_table, title, floor, peaks,
             offsets) -> str:  # fmt: skip
    source = getattr(params, "source", None)
    synthetic = traces.metadata.get("synthetic")
    kind = {True: "synthetic", False: "measured"}.get(synthetic, "not stated")
    lines = [
        f"# {title or traces.name}: model vs measurement",
        "",
        f"- data set: `{traces.name}` ({len(traces)} runs, {kind})",
        f"- data hash: `{traces.data_hash()}`",
        f"- provenance: {traces.metadata.get('provenance_line') or 'not stated'}",
        f"- force: {traces.metadata.get('force_kind')} "
        f"(gas force removed: {traces.metadata.get('gas_force')} N)",
        f"- parameters: {source or 'not stated'}",
        f"- fdident {__version__}",
        "",
        "δ = |F_exp − F_sim| / F_exp · 100 % (Eq. 24).",
        "",
        *_floor_lines(errors, floor, peaks, offsets),
        f"- mean δ rebound: {errors['delta_rebound [%]'].mean():.2f} %, "
        f"max {errors['delta_rebound [%]'].max():.2f} %",
        f"- mean δ compression: {errors['delta_compression [%]'].mean():.2f} %, "
        f"max {errors['delta_compression [%]'].max():.2f} %",
        f"- mean RMS force error over the last cycle: {errors['rms_error [N]'].mean():.4g} N",
        "",
        "## δ rebound [%]",
        "",
        _markdown_table(rebound_table),
        "",
        "## δ compression [%]",
        "",
        _markdown_table(compression_table),
        "",
        "Files: " + ", ".join(f"`{name}`" for name in REPORT_FILES if name != "report.md"),
        "",
    ]
    if traces.warnings:
        lines += ["## Warnings from reading the data", ""]
        lines += [f"- {w}" for w in traces.warnings] + [""]
    return "\n".join(lines)
