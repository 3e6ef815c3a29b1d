"""The heatmap report: simulate every measured run, compare, write tables, plots and a summary.

Used by ``fdident heatmap`` and at the end of ``fdident fit``.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from fdident import __version__
from fdident.analysis.metrics import (
    compare_run,
    comparison_frame,
    error_table,
    last_cycle,
)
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
    files
        Paths written, by file name.
    """

    errors: pd.DataFrame
    rebound_table: pd.DataFrame
    compression_table: pd.DataFrame
    files: dict[str, Path]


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
        ``lambda run: simulator.run_measured(params, run.time, run.displacement)``.
    loop_runs
        Names of the runs whose loops are plotted (default: :func:`default_loop_runs`).
    title
        Title of ``report.md`` (default: the data-set name).
    """
    from fdident.analysis.plots import plot_error_heatmap, plot_falloff, plot_loops

    out_dir = Path(out_dir)
    loop_runs = list(loop_runs) if loop_runs is not None else default_loop_runs(traces)
    for name in loop_runs:
        traces[name]  # raises KeyError early for an unknown run
    simulations = {run.name: simulate_run(run) for run in traces}
    comparisons = [compare_run(run, simulations[run.name]) for run in traces]
    errors = comparison_frame(comparisons)
    rebound_table = error_table(errors, "delta_rebound [%]")
    compression_table = error_table(errors, "delta_compression [%]")

    def peaks(kind: str) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "frequency [Hz]": errors["frequency [Hz]"],
                "peak_velocity [m/s]": errors["peak_velocity [m/s]"],
                "rebound [N]": errors[f"{kind}_rebound [N]"],
                "compression [N]": errors[f"{kind}_compression [N]"],
            }
        )

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        errors.to_csv(staging / "errors.csv", index=False, float_format="%.6g")
        plot_error_heatmap(
            rebound_table, staging / "heatmap_rebound.png", title="δ rebound (Eq. 24)"
        )
        plot_error_heatmap(
            compression_table, staging / "heatmap_compression.png", title="δ compression (Eq. 24)"
        )
        model_loops = {
            _label(traces[n]): last_cycle(simulations[n], traces[n].frequency) for n in loop_runs
        }
        measured_loops = {
            _label(traces[n]): last_cycle(traces[n], traces[n].frequency) for n in loop_runs
        }
        plot_loops(staging / "loops.png", model_loops, measured_loops, title="Model vs measurement")
        plot_falloff(staging / "falloff.png", peaks("simulated"), peaks("measured"))
        summary = _summary(traces, params, errors, rebound_table, compression_table, title)
        (staging / "report.md").write_text(summary, encoding="utf-8")
        out_dir.mkdir(parents=True, exist_ok=True)
        files = {}
        for name in REPORT_FILES:
            target = out_dir / name
            (staging / name).replace(target)
            files[name] = target
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return Report(errors, rebound_table, compression_table, files)


def _summary(traces, params, errors, rebound_table, compression_table, title) -> str:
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
        "Peaks are taken from the last full cycle of each run; "
        "δ = |F_exp − F_sim| / F_exp · 100 % (Eq. 24).",
        "",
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
