"""Force metrics of one run: peaks, relative error (Eq. 24), RMS error, dissipated energy.

Pure functions on arrays (SI, rebound positive), plus :func:`compare_run`,
which applies them to a measured run and a simulation of it, and the tables
built from many comparisons (``errors.csv``, the Tab. 4 layout).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

from fdident.errors import TraceError
from fdident.rig.signals import last_cycle_slice


@dataclass(frozen=True)
class Cycle:
    """One period of a run or simulation (SI, rebound positive).

    Attributes
    ----------
    time [s], displacement [m], velocity [m/s], force [N]
        The samples of the period.
    frequency
        Its frequency [Hz].
    """

    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    frequency: float


def last_cycle(series: Any, frequency: float) -> Cycle:
    """The last full period of anything with ``time``, ``displacement``, ``velocity``, ``force``.

    Works on a :class:`fdident.rig.Run` and on a simulation result alike.

    Parameters
    ----------
    series
        Object with the four arrays on one time grid.
    frequency
        Excitation frequency [Hz].

    Raises
    ------
    TraceError
        If the series is shorter than one period.
    """
    time = np.asarray(series.time, dtype=float)
    if time[-1] - time[0] < (1.0 - 1e-9) / frequency:
        raise TraceError(
            f"series of {time[-1] - time[0]:g} s is shorter than one period ({1 / frequency:g} s)"
        )
    rows = last_cycle_slice(time, frequency)
    return Cycle(
        time[rows],
        np.asarray(series.displacement, dtype=float)[rows],
        np.asarray(series.velocity, dtype=float)[rows],
        np.asarray(series.force, dtype=float)[rows],
        float(frequency),
    )


def peak_forces(force: np.ndarray) -> tuple[float, float]:
    """Peak rebound force (max) and compression force (min, as a positive magnitude) [N].

    Pass the force of one cycle (:func:`last_cycle`).
    """
    force = np.asarray(force, dtype=float)
    return float(force.max()), float(-force.min())


def relative_error(measured: Any, simulated: Any) -> Any:
    """Relative error, Eq. 24: delta = |F_exp - F_sim| / |F_exp| * 100 [%].

    Parameters
    ----------
    measured
        Measured (experimental) force F_exp [N], scalar or array; compression
        peaks as positive magnitudes.
    simulated
        Simulated force F_sim [N], same shape.

    Returns
    -------
    float or numpy.ndarray
        delta [%]; NaN where F_exp is zero (the error is undefined there).
    """
    measured = np.asarray(measured, dtype=float)
    simulated = np.asarray(simulated, dtype=float)
    denominator = np.where(measured == 0, np.nan, np.abs(measured))
    result = np.abs(measured - simulated) / denominator * 100.0
    return float(result) if result.ndim == 0 else result


def rms_error(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Root-mean-square difference of two forces on the same samples [N] (no peaks involved)."""
    difference = np.asarray(measured, dtype=float) - np.asarray(simulated, dtype=float)
    return float(np.sqrt(np.mean(difference**2)))


def dissipated_energy(displacement: np.ndarray, force: np.ndarray) -> float:
    """Energy dissipated over one closed loop, the loop area of F dx [J].

    Trapezoidal rule over the samples, closed from the last sample back to the
    first. Positive for a passive damper in the rebound-positive convention.

    Parameters
    ----------
    displacement
        Displacement over one cycle [m].
    force
        Force over the same cycle [N].
    """
    x = np.append(np.asarray(displacement, dtype=float), displacement[0])
    f = np.append(np.asarray(force, dtype=float), force[0])
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


@dataclass(frozen=True)
class RunComparison:
    """Model against measurement for one run (forces [N], errors [%], energies [J])."""

    name: str
    frequency: float
    peak_velocity: float
    measured_rebound: float
    measured_compression: float
    simulated_rebound: float
    simulated_compression: float
    delta_rebound: float
    delta_compression: float
    rms_error: float
    measured_energy: float
    simulated_energy: float


def compare_run(run: Any, simulated: Any) -> RunComparison:
    """Compare a measured run with its simulation over the last full cycle.

    Parameters
    ----------
    run
        A :class:`fdident.rig.Run`.
    simulated
        A simulation of it on the same time grid (``time``, ``displacement``,
        ``velocity``, ``force``).

    Raises
    ------
    TraceError
        If the simulation is not on the run's time grid.
    """
    if len(simulated.time) != len(run.time) or not np.allclose(simulated.time, run.time):
        raise TraceError(
            "simulation is not on the time grid of the measurement", location=f"run {run.name!r}"
        )
    measured_cycle = last_cycle(run, run.frequency)
    simulated_cycle = last_cycle(simulated, run.frequency)
    measured = peak_forces(measured_cycle.force)
    model = peak_forces(simulated_cycle.force)
    return RunComparison(
        name=run.name,
        frequency=run.frequency,
        peak_velocity=run.peak_velocity,
        measured_rebound=measured[0],
        measured_compression=measured[1],
        simulated_rebound=model[0],
        simulated_compression=model[1],
        delta_rebound=relative_error(measured[0], model[0]),
        delta_compression=relative_error(measured[1], model[1]),
        rms_error=rms_error(measured_cycle.force, simulated_cycle.force),
        measured_energy=dissipated_energy(measured_cycle.displacement, measured_cycle.force),
        simulated_energy=dissipated_energy(simulated_cycle.displacement, simulated_cycle.force),
    )


#: Column names of ``errors.csv`` (units in brackets) for the fields of :class:`RunComparison`.
ERROR_COLUMNS = {
    "name": "run",
    "frequency": "frequency [Hz]",
    "peak_velocity": "peak_velocity [m/s]",
    "measured_rebound": "measured_rebound [N]",
    "measured_compression": "measured_compression [N]",
    "simulated_rebound": "simulated_rebound [N]",
    "simulated_compression": "simulated_compression [N]",
    "delta_rebound": "delta_rebound [%]",
    "delta_compression": "delta_compression [%]",
    "rms_error": "rms_error [N]",
    "measured_energy": "measured_energy [J]",
    "simulated_energy": "simulated_energy [J]",
}


def comparison_frame(comparisons: Iterable[RunComparison]) -> pd.DataFrame:
    """One row per run with the columns of :data:`ERROR_COLUMNS` (the ``errors.csv`` table)."""
    frame = pd.DataFrame([asdict(c) for c in comparisons], columns=list(ERROR_COLUMNS))
    return frame.rename(columns=ERROR_COLUMNS)


def error_table(
    frame: pd.DataFrame, value: str = "delta_rebound [%]", decimals: int = 4
) -> pd.DataFrame:
    """The Tab. 4 layout: peak velocity rows x frequency columns, with row and column averages.

    Parameters
    ----------
    frame
        A :func:`comparison_frame` (or any frame with ``frequency [Hz]`` and
        ``peak_velocity [m/s]`` columns).
    value
        The column to tabulate, e.g. ``"delta_compression [%]"``.
    decimals
        Plan values are rounded to this many decimals to group runs.

    Returns
    -------
    pandas.DataFrame
        Index ``v [m/s]`` (ascending) plus a last row ``"Avg"``; columns
        ``f [Hz]`` (ascending) plus a last column ``"Avg"``. Missing
        combinations are NaN; averages skip them; the corner is the mean of all runs.
    """
    velocity = frame["peak_velocity [m/s]"].round(decimals)
    frequency = frame["frequency [Hz]"].round(decimals)
    table = pd.pivot_table(
        pd.DataFrame({"v": velocity, "f": frequency, "value": frame[value]}),
        index="v",
        columns="f",
        values="value",
        aggfunc="mean",
    )
    table = table.sort_index().sort_index(axis=1)
    row_average = table.mean(axis=1, skipna=True)
    column_average = table.mean(axis=0, skipna=True)
    table["Avg"] = row_average
    table.loc["Avg"] = [*column_average.tolist(), float(frame[value].mean())]
    table.index.name = "v [m/s]"
    table.columns.name = "f [Hz]"
    return table


def peak_table(items: Iterable[tuple[float, float, Any]]) -> pd.DataFrame:
    """Peak forces of many sine runs, for the falloff plot (force vs frequency per velocity).

    Parameters
    ----------
    items
        ``(frequency [Hz], peak_velocity [m/s], series)`` with ``series``
        having a ``force`` (and ``time``) over at least its last cycle, e.g. the
        settled cycle returned by ``Simulator.run_sine`` or a measured run.

    Returns
    -------
    pandas.DataFrame
        Columns ``frequency [Hz]``, ``peak_velocity [m/s]``, ``rebound [N]``,
        ``compression [N]`` (a positive magnitude).
    """
    rows = []
    for frequency, peak_velocity, series in items:
        force = np.asarray(series.force, dtype=float)
        time = getattr(series, "time", None)
        if time is not None and time[-1] - time[0] >= (1.0 - 1e-9) / frequency:
            force = force[last_cycle_slice(np.asarray(time, dtype=float), frequency)]
        rebound, compression = peak_forces(force)
        rows.append((float(frequency), float(peak_velocity), rebound, compression))
    return pd.DataFrame(
        rows, columns=["frequency [Hz]", "peak_velocity [m/s]", "rebound [N]", "compression [N]"]
    )
