"""Signal helpers shared by validation and analysis: derivative, cycles, frequency, amplitude,
peak velocity, decimation.

Pure functions on numpy arrays (SI units). ``scipy.signal`` (which imports ``scipy.stats``,
0.5-1 s) is imported only inside the Savitzky-Golay derivative, not with the module; the
decimation filters with :mod:`fdident.rig.butterworth` (SciPy's numbers without it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: Savitzky-Golay derivative: polynomial order and the window as a fraction of the period.
DERIVATIVE_POLYORDER = 3
DERIVATIVE_WINDOW_PERIODS = 1.0 / 20.0
DERIVATIVE_MIN_WINDOW = 5

#: Hysteresis of the cycle detector, as a fraction of the signal's half range.
CROSSING_HYSTERESIS = 0.3


def derivative_window(sample_time: float, frequency: float) -> int:
    """Savitzky-Golay window [samples]: the odd number nearest 1/20 of the period, >= 5.

    Parameters
    ----------
    sample_time
        Sampling interval [s].
    frequency
        Excitation frequency [Hz].
    """
    samples = int(round(DERIVATIVE_WINDOW_PERIODS / (frequency * sample_time)))
    samples = max(samples, DERIVATIVE_MIN_WINDOW)
    return samples if samples % 2 == 1 else samples + 1


def derive_velocity(time: np.ndarray, displacement: np.ndarray, frequency: float) -> np.ndarray:
    """Velocity [m/s] from displacement [m] by a Savitzky-Golay derivative.

    A cubic (``polyorder=3``) least-squares fit over a window of
    :func:`derivative_window` samples (1/20 of the period, at least 5), ``mode="interp"``
    at the ends. On a sine this is exact to better than 0.1 % and does not lag.

    Parameters
    ----------
    time
        Uniformly sampled times [s].
    displacement
        Displacement [m].
    frequency
        Excitation frequency [Hz], which sets the window.
    """
    from scipy.signal import savgol_filter

    sample_time = float(np.median(np.diff(time)))
    window = min(derivative_window(sample_time, frequency), len(displacement) // 2 * 2 - 1)
    polyorder = min(DERIVATIVE_POLYORDER, window - 1)
    return savgol_filter(displacement, window, polyorder, deriv=1, delta=sample_time, mode="interp")


def moving_centre(signal: np.ndarray, samples: int) -> np.ndarray:
    """Centred moving average over ``samples`` samples (the local mean).

    Within half a window of either end, the mean of the first (last) full
    window is held, so the ends are not biased by padding.
    """
    samples = max(1, min(int(samples), len(signal)))
    valid = np.convolve(signal, np.ones(samples) / samples, mode="valid")
    before = samples // 2
    return np.pad(valid, (before, len(signal) - len(valid) - before), mode="edge")


def zero_crossings(time: np.ndarray, signal: np.ndarray, hysteresis: float) -> np.ndarray:
    """Times [s] where ``signal`` crosses zero, with a Schmitt-trigger hysteresis.

    A crossing counts only when the signal goes from below ``-hysteresis`` to
    above ``+hysteresis`` (or back); its time is the linear interpolation of the
    last sign change in between. Crossings alternate in direction; noise at rest
    gives none.
    """
    time = np.asarray(time, dtype=float)
    signal = np.asarray(signal, dtype=float)
    if signal.size < 2:
        return np.array([])
    previous, current = signal[:-1], signal[1:]
    # Every sign change (sample index >= 1) and its interpolated time.
    changes = np.flatnonzero((previous < 0) != (current < 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        fraction = -previous[changes] / (current[changes] - previous[changes])
    zeros = time[changes] + fraction * (time[changes + 1] - time[changes])
    # The trigger's state moves at each sample beyond the hysteresis on the other side from
    # the last such sample; each move after the first is a crossing, timed by the last sign
    # change up to that sample.
    side = np.where(current > hysteresis, 1, np.where(current < -hysteresis, -1, 0))
    beyond = np.flatnonzero(side)
    moves = beyond[1:][side[beyond[1:]] != side[beyond[:-1]]]
    last = np.searchsorted(changes, moves, side="right") - 1
    return np.where(last >= 0, zeros[np.maximum(last, 0)] if zeros.size else np.nan, np.nan)


@dataclass(frozen=True)
class CycleEstimate:
    """What the displacement signal shows.

    Attributes
    ----------
    cycles
        Number of full cycles found (from zero crossing to the next but one).
    frequency
        Mean frequency over the half cycles between the first and last zero
        crossing [Hz] (NaN if fewer than one full cycle).
    amplitude
        Median over the cycles of half the peak-to-peak displacement after
        removing the local centre (moving average over one plan period) [m]
        (NaN if fewer than one).
    start, end
        Time of the first and last zero crossing [s].
    """

    cycles: int
    frequency: float
    amplitude: float
    start: float
    end: float


def estimate_cycles(time: np.ndarray, displacement: np.ndarray, frequency: float) -> CycleEstimate:
    """Count cycles and estimate frequency and amplitude of a (near-)sine displacement.

    The local centre (moving average over one plan period) is removed so that
    drift does not hide crossings; crossings use a hysteresis of 30 % of the
    half range (1st to 99th percentile), so a rest period and sensor noise do
    not count. Rest periods, drift and non-sine motion (flat spots near
    reversal) are tolerated.

    Parameters
    ----------
    time
        Sample times [s].
    displacement
        Displacement [m].
    frequency
        Expected (plan) frequency [Hz]: only sets the centring window.
    """
    sample_time = float(np.median(np.diff(time)))
    window = int(round(1.0 / (frequency * sample_time)))
    centred = displacement - moving_centre(displacement, window)
    low, high = np.percentile(centred, [1, 99])
    hysteresis = CROSSING_HYSTERESIS * (high - low) / 2
    crossings = zero_crossings(time, centred, hysteresis) if high > low else np.array([])
    half_cycles = max(len(crossings) - 1, 0)
    if half_cycles < 2:
        return CycleEstimate(0, float("nan"), float("nan"), float("nan"), float("nan"))
    start, end = float(crossings[0]), float(crossings[-1])
    halves = []
    for begin, finish in zip(crossings[:-2], crossings[2:], strict=True):
        cycle = centred[(time >= begin) & (time <= finish)]
        halves.append((cycle.max() - cycle.min()) / 2)
    frequency = half_cycles / 2 / (end - start)
    return CycleEstimate(half_cycles // 2, frequency, float(np.median(halves)), start, end)


#: A measured frequency further than this from the plan's is not taken (relative).
MEASURED_FREQUENCY_RANGE = 0.2


def _crossings(time: np.ndarray, displacement: np.ndarray, frequency: float):
    """Crossings [s] of the displacement's local centre (alternating, hysteresis as
    :func:`estimate_cycles`) and whether the first is upward; centred over the plan's
    period, then over the period the crossings show."""
    time, displacement = np.asarray(time, dtype=float), np.asarray(displacement, dtype=float)
    sample_time = float(np.median(np.diff(time)))
    crossings, upward_first = np.array([]), True
    for _ in range(2):
        window = int(round(1.0 / (frequency * sample_time)))
        centred = displacement - moving_centre(displacement, window)
        low, high = np.percentile(centred, [1, 99])
        if not high > low:
            return np.array([]), True
        crossings = zero_crossings(time, centred, CROSSING_HYSTERESIS * (high - low) / 2)
        if crossings.size < 3:
            break
        before = centred[time < crossings[0]]
        upward_first = before.size == 0 or float(np.mean(before[-max(1, window // 8) :])) < 0
        shown = (crossings.size - 1) / 2 / float(crossings[-1] - crossings[0])
        if abs(shown / frequency - 1) > MEASURED_FREQUENCY_RANGE:
            break
        frequency = shown
    return crossings, upward_first


def cycle_times(time: np.ndarray, displacement: np.ndarray, frequency: float) -> np.ndarray:
    """Times [s] where the displacement starts each whole cycle it shows: its upward
    crossings of the local centre, so that slider crank or scotch yoke, a frequency off the
    plan's and a slow drift all count as they come. ``frequency`` [Hz] (the plan's) only
    sets the first centring window."""
    crossings, upward_first = _crossings(time, displacement, frequency)
    if crossings.size < 2:
        return crossings[:0]
    return crossings[0 if upward_first else 1 :: 2]


def shown_frequency(time: np.ndarray, displacement: np.ndarray, frequency: float) -> float:
    """The frequency [Hz] the displacement shows: over its whole cycles (first to last
    upward crossing, :func:`cycle_times`) when it shows two upward crossings, else over its
    half cycles (a record of one or two cycles); NaN without a whole half cycle."""
    crossings, upward_first = _crossings(time, displacement, frequency)
    starts = crossings[0 if upward_first else 1 :: 2] if crossings.size >= 2 else crossings[:0]
    if starts.size >= 2:
        return (starts.size - 1) / float(starts[-1] - starts[0])
    if crossings.size >= 2:
        return (crossings.size - 1) / 2 / float(crossings[-1] - crossings[0])
    return math.nan


def cycle_frequency(time: np.ndarray, displacement: np.ndarray, frequency: float) -> float:
    """:func:`shown_frequency`, or ``frequency`` (the plan's) if the displacement shows
    none or one further than :data:`MEASURED_FREQUENCY_RANGE` from it (validation refuses
    those records: :func:`fdident.rig.validate.check_plan`)."""
    shown = shown_frequency(time, displacement, frequency)
    return shown if abs(shown / frequency - 1) <= MEASURED_FREQUENCY_RANGE else float(frequency)


def run_frequency(run) -> float:
    """:func:`cycle_frequency` of a run's displacement (its plan frequency as the guess)."""
    return cycle_frequency(run.time, run.displacement, run.frequency)


def last_cycle_slice(time: np.ndarray, frequency: float) -> slice:
    """Index slice of the last full period ``[t_end - 1/f, t_end]`` of a time series.

    Parameters
    ----------
    time
        Sample times [s], increasing.
    frequency
        Excitation frequency [Hz].
    """
    period = 1.0 / frequency
    tolerance = 1e-9 * max(abs(time[-1]), period)
    first = int(np.searchsorted(time, time[-1] - period - tolerance, side="left"))
    return slice(first, len(time))


#: Harmonics of the excitation frequency in the least-squares fit behind
#: :func:`estimate_peak_velocity` (enough for distorted motion, few enough to
#: average the noise out).
PEAK_VELOCITY_HARMONICS = 3


def harmonic_design(time: np.ndarray, frequency: float, harmonics: int) -> np.ndarray:
    """Columns 1, t - mean t, then sin(k w t), cos(k w t) for k = 1..harmonics (w = 2 pi f)."""
    omega = 2 * np.pi * frequency
    columns = [np.ones_like(time), time - time.mean()]
    for k in range(1, harmonics + 1):
        columns += [np.sin(k * omega * time), np.cos(k * omega * time)]
    return np.column_stack(columns)


def harmonic_peak(
    time: np.ndarray, signal: np.ndarray, frequency: float, *, derivative: bool, harmonics: int
) -> float:
    """Peak |.| over a period of the periodic part of a least-squares harmonic fit.

    Fits a constant, a linear trend and ``harmonics`` harmonics of ``frequency``
    to ``signal``; returns the largest magnitude of the harmonic part (or of its
    time derivative if ``derivative``) on a fine grid over one period. Constant
    and trend are fitted (so drift does not bias the harmonics) but not counted.
    """
    design = harmonic_design(time, frequency, harmonics)
    coefficients, *_ = np.linalg.lstsq(design, signal, rcond=None)
    omega = 2 * np.pi * frequency
    phase = np.linspace(0.0, 2 * np.pi, 64 * harmonics, endpoint=False)
    series = np.zeros_like(phase)
    for k in range(1, harmonics + 1):
        a, b = coefficients[2 * k], coefficients[2 * k + 1]  # sin, cos
        if derivative:
            series += k * omega * (a * np.cos(k * phase) - b * np.sin(k * phase))
        else:
            series += a * np.sin(k * phase) + b * np.cos(k * phase)
    return float(np.max(np.abs(series)))


def estimate_peak_velocity(
    time: np.ndarray,
    displacement: np.ndarray,
    velocity: np.ndarray | None,
    frequency: float,
    harmonics: int = PEAK_VELOCITY_HARMONICS,
    cycles: CycleEstimate | None = None,
) -> float:
    """Peak velocity [m/s] of a (near-)sine run, robust to noise in either channel.

    The maximum of noisy samples lies several noise standard deviations above
    the true peak; a velocity derived from a noisy displacement (2 kHz, small
    amplitude) is far noisier still. Instead a constant, a trend and
    ``harmonics`` harmonics of the frequency the displacement shows
    (:func:`estimate_cycles`, falling back to ``frequency``) are fitted by least
    squares over the full cycles between its first and last zero crossing, and
    the peak is read from the fitted periodic part: from the derivative of the
    displacement fit when ``velocity`` is None (a derived velocity: a pure sine
    gives 2 pi f A), else from the fit of the measured velocity (so a velocity
    channel that disagrees with the motion still shows).

    Parameters
    ----------
    time
        Sample times [s].
    displacement
        Displacement [m].
    velocity
        Measured velocity [m/s], or None to use the displacement.
    frequency
        Plan frequency [Hz].
    harmonics
        Harmonics fitted (1: a pure sine fit).
    cycles
        :func:`estimate_cycles` of the displacement, if already known.
    """
    estimate = cycles or estimate_cycles(time, displacement, frequency)
    shown = estimate.frequency if np.isfinite(estimate.frequency) else frequency
    rows = (
        (time >= estimate.start) & (time <= estimate.end)
        if estimate.cycles >= 1
        else np.ones(len(time), dtype=bool)
    )
    signal = displacement if velocity is None else velocity
    return harmonic_peak(
        time[rows], signal[rows], shown, derivative=velocity is None, harmonics=harmonics
    )


def decimate_run(run, factor: int):
    """``run`` at every ``factor``-th sample, each channel low-passed first so that nothing
    above the new Nyquist frequency folds back: zero-phase Butterworth of order 8 at 0.8 ×
    the new Nyquist frequency (maximally flat, so the passband gain is 1: a Chebyshev
    filter's 0.05 dB ripple would scale the force by 1 %). ``factor`` 1 returns ``run``."""
    if factor <= 1:
        return run
    from fdident.rig.butterworth import butter_lowpass, sosfiltfilt

    sos = butter_lowpass(8, 0.8 / factor, 2.0)  # scipy.signal.butter(8, 0.8 / factor, output="sos")
    channels = {
        name: sosfiltfilt(sos, np.asarray(getattr(run, name)), padtype="odd")[::factor]
        for name in ("displacement", "velocity", "force")
    }
    return replace(run, time=np.asarray(run.time)[::factor], **channels)
