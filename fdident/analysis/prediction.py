"""Prediction bands of the heatmap report: the model's peaks (heatmap, falloff) and loops.

The band is the fit's parameter uncertainty (:mod:`fdident.bands`) carried through the
simulation of every measured run: each run's simulated rebound and compression peak, read
as the report reads it (:func:`fdident.analysis.metrics.compare_run`), and the force over
the last whole cycle of the runs whose loops are plotted. All forces [N].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from fdident.analysis.metrics import compare_run
from fdident.bands import ParameterUncertainty, propagate


@dataclass(frozen=True)
class ReportBands:
    """95 % bands of the model's peaks and loops.

    Attributes
    ----------
    peaks
        One row per run: ``run``, ``rebound_low [N]``, ``rebound_high [N]``,
        ``compression_low [N]``, ``compression_high [N]`` (compression as a magnitude).
    loops
        Run name -> (low, high) force [N] over the loop cycle's samples.
    description
        Which interval method and propagation the band comes from (for plots and report).
    evaluations
        Simulations of the whole set the band took.
    """

    peaks: pd.DataFrame
    loops: dict[str, tuple[np.ndarray, np.ndarray]]
    description: str
    evaluations: int


def report_bands(traces, params, uncertainty: ParameterUncertainty,
                 simulate_with: Callable[[Any], Callable], loop_runs: Sequence[str], *,
                 peaks: str = "robust", propagation: str = "delta",
                 samples: int = 64) -> ReportBands:  # fmt: skip
    """Bands of every run's simulated peaks and of the ``loop_runs``' loop forces.

    ``simulate_with(parameters)`` returns the ``simulate_run`` of :func:`heatmap_report`
    for that parameter set.
    """
    from fdident.analysis.report import loop_cycle

    runs = list(traces)
    sizes: dict[str, int] = {}

    def quantity(parameters):
        simulate_run = simulate_with(parameters)
        rebound, compression, loops = [], [], []
        for run in runs:
            simulated = simulate_run(run)
            comparison = compare_run(run, simulated, peaks=peaks)
            rebound.append(comparison.simulated_rebound)
            compression.append(comparison.simulated_compression)
            if run.name in loop_runs:
                force = np.asarray(loop_cycle(simulated, run).force, dtype=float)
                sizes[run.name] = force.size
                loops.append(force)
        return np.concatenate([rebound, compression, *loops])

    band = propagate(quantity, params, uncertainty, propagation, samples=samples)
    n = len(runs)
    table = pd.DataFrame({
        "run": [run.name for run in runs],
        "rebound_low [N]": band.low[:n], "rebound_high [N]": band.high[:n],
        "compression_low [N]": band.low[n : 2 * n], "compression_high [N]": band.high[n : 2 * n],
    })  # fmt: skip
    loops, first = {}, 2 * n
    for run in runs:
        if run.name in sizes:
            size = sizes[run.name]
            loops[run.name] = (band.low[first : first + size], band.high[first : first + size])
            first += size
    widest = float(np.max(band.half_width)) if band.half_width.size else 0.0
    return ReportBands(table, loops, f"{band.description}; half-width up to {widest:.3g} N",
                       band.evaluations)  # fmt: skip


def plan_bands(simulator, params, plan, uncertainty: ParameterUncertainty, *,
               propagation: str = "delta",
               samples: int = 64) -> tuple[pd.DataFrame, str]:  # fmt: skip
    """The 95 % band of the steady-state peak forces of every run of a sine plan (the falloff
    curve): one row per run with ``frequency [Hz]``, ``peak_velocity [m/s]``,
    ``rebound_low [N]``, ``rebound_high [N]``, ``compression_low [N]``,
    ``compression_high [N]`` (compression as a magnitude; NaN where a run failed), and the
    line that says where the band comes from."""

    def quantity(parameters):
        out = []
        for entry in simulator.run_plan(parameters, plan):
            r = entry.result
            out += [r.peak_rebound_force, r.peak_compression_force] if r else [np.nan, np.nan]
        return np.array(out)

    band = propagate(quantity, params, uncertainty, propagation, samples=samples)
    frame = pd.DataFrame({
        "frequency [Hz]": [run.frequency for run in plan.runs],
        "peak_velocity [m/s]": [run.peak_velocity for run in plan.runs],
        "rebound_low [N]": band.low[0::2], "rebound_high [N]": band.high[0::2],
        "compression_low [N]": band.low[1::2], "compression_high [N]": band.high[1::2],
    })  # fmt: skip
    widest = float(np.nanmax(band.half_width)) if band.half_width.size else 0.0
    return frame, f"{band.description}; half-width up to {widest:.3g} N"
