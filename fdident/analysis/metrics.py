"""Force metrics of one run: peaks, relative error (Eq. 24), RMS error, dissipated energy.

Measured peaks for Eq. 24 are read robustly by default (:func:`robust_peak_forces`:
the recorded cycles phase-averaged, low-passed without lag, the force offset
removed); the maximum of the raw samples (:func:`peak_forces`) stays available.

Pure functions on arrays (SI, rebound positive), plus :func:`compare_run`,
which applies them to a measured run and a simulation of it, and the tables
built from many comparisons (``errors.csv``, the Tab. 4 layout).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
import pandas as pd

from fdident.errors import TraceError
from fdident.rig.signals import last_cycle_slice, run_frequency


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


#: How a peak force for Eq. 24 is read: ``robust`` (phase-averaged, zero-phase
#: low-passed, offset removed) or ``raw`` (the maximum of the last cycle's samples).
PEAK_METHODS = ("robust", "raw")

#: Harmonics of the excitation frequency kept by the robust peak estimate (the
#: zero-phase low-pass of :func:`phase_average`).
PEAK_HARMONICS = 12


def periodic_window(time: np.ndarray, frequency: float) -> slice:
    """Index slice of the whole periods at the end of a record: ``[t_end - m/f, t_end]``.

    ``m`` is the largest number of whole periods the record spans.
    """
    time = np.asarray(time, dtype=float)
    step = float(np.median(np.diff(time)))
    periods = max(int(np.floor((time[-1] - time[0] + step) * frequency + 1e-9)), 1)
    first = int(np.searchsorted(time, time[-1] + step - periods / frequency - 1e-9 * step))
    return slice(max(first, 0), len(time))


def harmonic_count(samples_per_period: float, harmonics: int = PEAK_HARMONICS) -> int:
    """Harmonics the low-pass keeps: ``harmonics``, but below a quarter of the sampling rate."""
    return max(1, min(int(harmonics), int(samples_per_period // 4)))


def harmonic_basis(phase: np.ndarray, harmonics: int) -> np.ndarray:
    """Columns 1, cos(k phase), sin(k phase) for k = 1..harmonics (phase [rad])."""
    k = np.arange(1, harmonics + 1)
    angles = np.outer(phase, k)
    return np.column_stack([np.ones_like(phase), np.cos(angles), np.sin(angles)])


def periodic_fit(
    time: np.ndarray, force: np.ndarray, frequency: float, harmonics: int = PEAK_HARMONICS
) -> tuple[np.ndarray, float, int]:
    """Least-squares periodic curve through every sample of the record's whole periods.

    Returns the coefficients of :func:`harmonic_basis` (phase measured from the
    first sample of :func:`periodic_window`), that sample's time [s] and the
    number of harmonics kept (:func:`harmonic_count`).
    """
    time = np.asarray(time, dtype=float)
    rows = periodic_window(time, frequency)
    t, f = time[rows], np.asarray(force, dtype=float)[rows]
    per_period = 1.0 / (frequency * float(np.median(np.diff(time))))
    count = harmonic_count(per_period, harmonics)
    basis = harmonic_basis(2 * np.pi * frequency * (t - t[0]), count)
    return _least_squares(basis, f), float(t[0]), count


#: The normal equations solve a periodic fit when the Gershgorin bound of the column-scaled
#: Gram matrix proves its condition number at most (1 + b) / (1 - b) = 3 for b = 0.5.
_GERSHGORIN_BOUND = 0.5


def _scaled_gram(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The Gram matrix of the unit-scaled columns and the column norms, if it is proven
    well conditioned (Gershgorin: every eigenvalue within 1 ± :data:`_GERSHGORIN_BOUND`)."""
    gram = basis.T @ basis
    scale = np.sqrt(np.diag(gram))
    if not np.all(scale > 0):
        return None
    scaled = gram / np.outer(scale, scale)
    if np.max(np.sum(np.abs(scaled), axis=1)) - 1.0 > _GERSHGORIN_BOUND:
        return None
    return scaled, scale


def _least_squares(basis: np.ndarray, values: np.ndarray, gram=False) -> np.ndarray:
    """Least-squares coefficients of ``basis`` for ``values`` (a vector, or one per column).

    Samples of whole periods make the harmonic columns nearly orthogonal (condition
    number 1.4-1.6 for the records at 1 kHz), so the normal equations of the
    unit-scaled columns lose no accuracy and cost a matrix product and a small solve,
    several times less than the SVD of :func:`numpy.linalg.lstsq` for hundreds of
    harmonics. They are used when the scaled Gram matrix is proven well conditioned
    (:func:`_scaled_gram`: condition number ≤ 3); otherwise the SVD. ``gram``: the
    :func:`_scaled_gram` of ``basis`` if already known.
    """
    gram = _scaled_gram(basis) if gram is False else gram
    if gram is None:
        coefficients, *_ = np.linalg.lstsq(basis, values, rcond=None)
        return coefficients
    scaled, scale = gram
    right = basis.T @ values
    right = right / (scale if right.ndim == 1 else scale[:, None])
    coefficients = np.linalg.solve(scaled, right)
    return coefficients / (scale if coefficients.ndim == 1 else scale[:, None])


class PeriodicReading:
    """The robust peak reading (:func:`phase_average`) of forces on one time grid, built once.

    The periodic fit is linear in the force: its basis over the record's whole periods
    (:func:`periodic_window`) and the basis at the output phases depend only on the time
    grid and the frequency. Built once, they read any number of forces on that grid, e.g.
    a run and its simulation, or the clean force and every noisy draw of
    :func:`noise_floor` in one least-squares solve, with the same numbers as reading each
    force on its own.

    Parameters
    ----------
    time
        Uniformly sampled times [s].
    frequency
        Excitation frequency [Hz].
    harmonics
        Harmonics kept (fewer at low sampling rates, :func:`harmonic_count`).
    """

    def __init__(self, time: np.ndarray, frequency: float, harmonics: int = PEAK_HARMONICS):
        time = np.asarray(time, dtype=float)
        self.time, self.frequency, self.harmonics = time, float(frequency), int(harmonics)
        self.rows = periodic_window(time, frequency)
        t = time[self.rows]
        per_period = 1.0 / (frequency * float(np.median(np.diff(time))))
        self.count = harmonic_count(per_period, harmonics)
        self.start = float(t[0])
        self.basis = harmonic_basis(2 * np.pi * frequency * (t - t[0]), self.count)
        self.phase, self.phase_basis = _phase_basis(int(16 * np.ceil(per_period)), self.count)
        self._gram = False  # the basis' scaled Gram matrix, formed on first use

    def reads(self, time: np.ndarray, frequency: float,
              harmonics: int = PEAK_HARMONICS) -> bool:  # fmt: skip
        """Whether this is the reading of ``time`` at ``frequency`` (and ``harmonics``)."""
        return (float(frequency) == self.frequency and int(harmonics) == self.harmonics
                and np.array_equal(np.asarray(time, dtype=float), self.time))  # fmt: skip

    def coefficients(self, force: np.ndarray) -> np.ndarray:
        """Least-squares coefficients of :func:`harmonic_basis` for a force of the grid's
        length, or for each column of a (samples, k) array (:func:`_least_squares`; the
        Gram matrix of the basis formed once for every force read)."""
        if self._gram is False:
            self._gram = _scaled_gram(self.basis)
        return _least_squares(self.basis, np.asarray(force, dtype=float)[self.rows], self._gram)

    def peaks(self, force: np.ndarray, offset: float = 0.0) -> tuple[Any, Any]:
        """Peak rebound and compression force [N] of the phase-averaged curve, the offset
        removed: floats for one force, arrays for the columns of a (samples, k) array."""
        curve = self.phase_basis @ self.coefficients(force) - offset
        rebound, compression = curve.max(axis=0), -curve.min(axis=0)
        if curve.ndim == 1:
            return float(rebound), float(compression)
        return rebound, compression


@lru_cache(maxsize=32)
def _phase_basis(points: int, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """The output phases of a :class:`PeriodicReading` (``points`` on 0..2 pi) and their
    :func:`harmonic_basis`, read-only: the runs of one plan frequency share them (the same
    arrays as computing them for each)."""
    phase = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    basis = harmonic_basis(phase, harmonics)
    phase.setflags(write=False)
    basis.setflags(write=False)
    return phase, basis


def phase_average(
    time: np.ndarray, force: np.ndarray, frequency: float, harmonics: int = PEAK_HARMONICS
) -> tuple[np.ndarray, np.ndarray]:
    """The recorded cycles averaged at the same phase, low-passed without lag.

    A least-squares fit of a constant and the first ``harmonics`` harmonics of
    ``frequency`` (fewer at low sampling rates, :func:`harmonic_count`) to every
    sample of the whole periods at the end of the record
    (:func:`periodic_window`, :func:`periodic_fit`). Fitting one periodic curve
    to all cycles averages them at equal phase, whatever the number of samples
    per period; dropping the higher harmonics is a low-pass that is symmetric in
    time (zero phase, no lag, the peak stays where it is).

    Returns
    -------
    phase, curve
        ``phase`` [rad] on 0..2 pi (16 points per sample of a period) and the
        fitted force there [N].
    """
    reading = PeriodicReading(time, frequency, harmonics)
    return reading.phase.copy(), reading.phase_basis @ reading.coefficients(force)


def robust_peak_forces(
    time: np.ndarray,
    force: np.ndarray,
    frequency: float,
    *,
    offset: float = 0.0,
    harmonics: int = PEAK_HARMONICS,
) -> tuple[float, float]:
    """Peak rebound and compression force [N] for Eq. 24, robust to noise.

    The maximum of noisy samples lies 2-3 noise standard deviations above the
    true peak, and further out the more samples there are. Here the peaks are
    read from :func:`phase_average` (all recorded cycles averaged at equal
    phase, low-passed without lag) after removing the sensor's force ``offset``
    [N] (e.g. the per-run offset a fit estimated): F = F_recorded - offset.
    """
    return PeriodicReading(time, frequency, harmonics).peaks(force, offset)


def series_peaks(
    series: Any, frequency: float, method: str = "robust", offset: float = 0.0
) -> tuple[float, float]:
    """Peak rebound and compression force [N] of a run or simulation, read by ``method``.

    ``"robust"``: :func:`robust_peak_forces` over the whole periods at the end of
    the record; ``"raw"``: :func:`peak_forces` of the last full cycle (offset
    removed too).
    """
    if method not in PEAK_METHODS:
        raise ValueError(f"peak method {method!r} is not one of {list(PEAK_METHODS)}")
    if method == "raw":
        rebound, compression = peak_forces(last_cycle(series, frequency).force)
        return rebound - offset, compression + offset
    return robust_peak_forces(series.time, series.force, frequency, offset=offset)


def noise_floor(
    time: np.ndarray,
    force: np.ndarray,
    frequency: float,
    sigma: float,
    method: str = "robust",
    *,
    draws: int = 20,
    seed: int = 0,
    reading: PeriodicReading | None = None,
) -> tuple[float, float]:
    """Mean Eq. 24 error [%] (rebound, compression) that noise alone gives, by simulation.

    The δ of a perfect model: a noise-free force (the periodic fit of the
    record with every harmonic the sampling resolves) is compared, peak for peak,
    with itself plus white noise of ``sigma`` [N] (e.g.
    :func:`fdident.analysis.noise.estimate_noise`), each peak read by ``method``
    as in :func:`series_peaks`; the mean over ``draws`` seeded draws. ``reading``: the
    :class:`PeriodicReading` of ``time`` at ``frequency`` if already built (used when it is
    that reading, e.g. the one :func:`compare_run` read the run with).
    """
    if method not in PEAK_METHODS:
        raise ValueError(f"peak method {method!r} is not one of {list(PEAK_METHODS)}")
    time = np.asarray(time, dtype=float)
    per_period = 1.0 / (frequency * float(np.median(np.diff(time))))
    # periodic_fit with every harmonic resolved, its basis built once for the whole record
    rows = periodic_window(time, frequency)
    count = harmonic_count(per_period, int(per_period // 2))
    basis = harmonic_basis(2 * np.pi * frequency * (time - time[rows.start]), count)
    clean = basis @ _least_squares(basis[rows], np.asarray(force, dtype=float)[rows])
    rng = np.random.default_rng(seed)
    # One (draws, samples) array: the same numbers as one draw of `samples` after another.
    noisy = clean + rng.normal(0.0, sigma, (draws, time.size))
    if method == "robust":  # one basis and one solve for the clean force and every draw
        if reading is None or not reading.reads(time, frequency):
            reading = PeriodicReading(time, frequency)
        rebound, compression = reading.peaks(np.column_stack([clean, noisy.T]))
        truth = np.array([rebound[0], compression[0]])
        peaks = np.column_stack([rebound[1:], compression[1:]])
    else:
        truth = np.array(series_peaks(_Series(time, clean), frequency, method))
        peaks = np.array([series_peaks(_Series(time, row), frequency, method) for row in noisy])
    mean = np.mean(relative_error(truth, peaks), axis=0)  # (draws, 2) -> mean per peak
    return float(mean[0]), float(mean[1])


@dataclass(frozen=True)
class _Series:
    """A force record for :func:`series_peaks` (displacement and velocity unused)."""

    time: np.ndarray
    force: np.ndarray

    @property
    def displacement(self) -> np.ndarray:
        return np.zeros_like(self.time)

    velocity = displacement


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


def compare_run(
    run: Any,
    simulated: Any,
    *,
    peaks: str = "robust",
    offset: float = 0.0,
    reading: PeriodicReading | None = None,
    frequency: float | None = None,
) -> RunComparison:
    """Compare a measured run with its simulation: peaks (Eq. 24), RMS and energy.

    Parameters
    ----------
    run
        A :class:`fdident.rig.Run`.
    simulated
        A simulation of it on the same time grid (``time``, ``displacement``,
        ``velocity``, ``force``).
    peaks
        How the peaks are read (:func:`series_peaks`), the same way for the
        measurement and the simulation: ``"robust"`` (default; every recorded
        cycle phase-averaged, low-passed without lag) or ``"raw"`` (the maximum
        of the last full cycle's samples).
    offset
        Force offset of the measurement [N] (F_recorded = F + offset), removed
        from its peaks, RMS error and energy.
    reading
        The :class:`PeriodicReading` of the run's time grid at the frequency its
        displacement shows, if already built (used when it is that reading).
    frequency
        That frequency [Hz] (:func:`fdident.rig.signals.run_frequency` of ``run``), if
        already known.

    Raises
    ------
    TraceError
        If the simulation is not on the run's time grid.
    """
    if len(simulated.time) != len(run.time) or not np.allclose(simulated.time, run.time):
        raise TraceError(
            "simulation is not on the time grid of the measurement", location=f"run {run.name!r}"
        )
    if frequency is None:  # the cycles the displacement shows, not the plan's
        frequency = run_frequency(run)
    measured_cycle = last_cycle(run, frequency)
    measured_cycle = replace(measured_cycle, force=measured_cycle.force - offset)
    simulated_cycle = last_cycle(simulated, frequency)
    if peaks == "robust" and np.array_equal(simulated.time, run.time):  # one reading for both
        if reading is None or not reading.reads(run.time, frequency):
            reading = PeriodicReading(run.time, frequency)
        measured, model = reading.peaks(run.force, offset), reading.peaks(simulated.force)
    else:
        measured = series_peaks(run, frequency, peaks, offset)
        model = series_peaks(simulated, frequency, peaks)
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


#: High-frequency content: what lies above this multiple of the test frequency.
HIGH_FREQUENCY_MULTIPLE = 8.0


def high_frequency_rms(time: np.ndarray, force: np.ndarray, frequency: float,
                       multiple: float = HIGH_FREQUENCY_MULTIPLE) -> float:  # fmt: skip
    """RMS [N] of a force's content above ``multiple`` × ``frequency`` [Hz].

    Over the whole periods at the end of the record (:func:`periodic_window`), brought to a
    uniform grid (linear interpolation, for jittered time stamps), its mean removed; the
    energy of the discrete Fourier transform above the threshold (Parseval).
    """
    time, force = np.asarray(time, dtype=float), np.asarray(force, dtype=float)
    rows = periodic_window(time, frequency)
    t, f = time[rows], force[rows]
    grid = np.linspace(t[0], t[-1], t.size)
    uniform = np.interp(grid, t, f)
    uniform = uniform - uniform.mean()
    spectrum = np.fft.rfft(uniform)
    freqs = np.fft.rfftfreq(uniform.size, (grid[-1] - grid[0]) / max(uniform.size - 1, 1))
    weights = np.full(spectrum.size, 2.0)
    weights[0] = 1.0
    if uniform.size % 2 == 0:
        weights[-1] = 1.0
    above = freqs > multiple * frequency
    energy = float(np.sum(weights[above] * np.abs(spectrum[above]) ** 2)) / uniform.size**2
    return float(np.sqrt(energy))


def high_frequency_ratio(
    time: np.ndarray,
    fitted: np.ndarray,
    measured: np.ndarray,
    frequency: float,
    multiple: float = HIGH_FREQUENCY_MULTIPLE,
) -> float:
    """Content above ``multiple`` × the test frequency of a fitted (or simulated) force over
    that of the measured force on the same samples (:func:`high_frequency_rms`; the measured
    content holds its noise): above 1, the model rings where the damper did not."""
    measured_rms = high_frequency_rms(time, measured, frequency, multiple)
    return high_frequency_rms(time, fitted, frequency, multiple) / max(measured_rms, 1e-300)


def through_lowpass(time: np.ndarray, force: np.ndarray, frequency: float, cutoff: float,
                    order: int = 2) -> np.ndarray:  # fmt: skip
    """A force [N] as a force channel with a zero-phase Butterworth low-pass records it.

    The channel's filter (order ``order``, cut-off ``cutoff`` [Hz], run forward and back:
    gain 1 / (1 + (f / cutoff)^(2·order)), no phase) applied to the whole periods at the
    end of the record (:func:`periodic_window`), on the uniform grid and periodic as
    :func:`high_frequency_rms` takes them, and brought back to the samples' time stamps.
    Samples before that window are NaN: compare a model's force with a filtered
    measurement through this, e.g. ``high_frequency_ratio(t, through_lowpass(t, fitted, f,
    fc), measured, f)``. ``cutoff`` 0: the force unchanged. On jittered time stamps the
    linear interpolations to the grid and back lose a few % of content near the Nyquist
    frequency (3.7 % of a 130 Hz tone at 300 Hz with 2 % jitter; exact on uniform stamps).
    """
    time, force = np.asarray(time, dtype=float), np.asarray(force, dtype=float)
    if not cutoff:
        return force.copy()
    rows = periodic_window(time, frequency)
    t, f = time[rows], force[rows]
    grid = np.linspace(t[0], t[-1], t.size)
    spectrum = np.fft.rfft(np.interp(grid, t, f))
    freqs = np.fft.rfftfreq(t.size, (grid[-1] - grid[0]) / max(t.size - 1, 1))
    gain = 1.0 / (1.0 + (freqs / cutoff) ** (2 * order))
    filtered = np.fft.irfft(spectrum * gain, n=t.size)
    out = np.full(force.shape, np.nan)
    out[rows] = np.interp(t, grid, filtered)
    return out
