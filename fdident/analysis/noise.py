"""The force noise level of a run, estimated from the data alone.

Two estimators of the standard deviation σ [N] of white force noise:

- **cycle spread** (when the run holds at least two full cycles): the force of
  each cycle minus the force one period earlier. A periodic signal cancels and
  the noise of two samples remains. The period is rarely a whole number of
  samples, so the earlier cycle is interpolated linearly at the same phase; the
  difference then has variance σ² (1 + w² + (1 − w)²) for the interpolation
  weight w, and each difference is scaled by that factor.
- **high-pass** (fewer than two cycles): the residual of a Savitzky–Golay
  smoother (quintic over 7 samples, a local polynomial fit). It follows the
  smooth force, so only the noise remains, with variance σ² (1 − h₀), where h₀ is
  the smoother's central weight (the filter is a projection).

Both take the RMS of the residuals within 4 robust standard deviations (1.4826
× the median absolute deviation) of their median, corrected for the cut tail:
the few samples at a sharp valve corner (where the cubic, or the linear
interpolation, cannot follow) are outliers of the residual, not noise, and
the RMS of the rest is nearly as efficient as the plain RMS.

Pure functions on arrays and :class:`fdident.rig.Run`; SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Gaussian consistency factor of the median absolute deviation.
MAD_TO_SIGMA = 1.482602218505602

#: Savitzky-Golay high-pass: window [samples] and polynomial order.
HIGHPASS_WINDOW = 7
HIGHPASS_POLYORDER = 5

#: Residuals beyond this many robust standard deviations are left out of the RMS.
TRIM = 4.0

#: At least this many full cycles for the cycle-spread estimator.
MIN_CYCLES = 2


@dataclass(frozen=True)
class NoiseEstimate:
    """Force noise of one run.

    Attributes
    ----------
    sigma
        Standard deviation of the force noise [N].
    method
        ``"cycle-spread"`` or ``"high-pass"``.
    samples
        Number of residuals the estimate rests on.
    relative_error
        Approximate relative standard error of ``sigma``, 1 / sqrt(2 n) for the
        ``samples`` = n residuals kept.
    """

    sigma: float
    method: str
    samples: int
    relative_error: float


def robust_sigma(values: np.ndarray) -> float:
    """1.4826 × the median absolute deviation from the median (σ of Gaussian values)."""
    values = np.asarray(values, dtype=float)
    return float(MAD_TO_SIGMA * np.median(np.abs(values - np.median(values))))


def trimmed_sigma(values: np.ndarray, cut: float = TRIM) -> tuple[float, int]:
    """RMS of the values within ``cut`` robust σ of the median, and how many there are.

    One step from the robust scale (:func:`robust_sigma`) to the more efficient
    RMS: values beyond ``cut`` × the robust σ (a valve corner, a spike) are
    left out; the RMS of the rest is corrected for the Gaussian tail it cut off.
    """
    values = np.asarray(values, dtype=float)
    centre, scale = float(np.median(values)), robust_sigma(values)
    if scale == 0:
        return 0.0, int(values.size)
    kept = values[np.abs(values - centre) <= cut * scale]
    return float(np.sqrt(np.mean((kept - centre) ** 2) / truncated_variance(cut))), int(kept.size)


def truncated_variance(cut: float) -> float:
    """Variance of a unit Gaussian truncated to ±``cut``: 1 − 2c·φ(c) / (2Φ(c) − 1), with
    φ(c) = exp(−c²/2)/√(2π) and 2Φ(c) − 1 = erf(c/√2) (``scipy.stats.norm``'s ``pdf`` and
    ``cdf`` without importing ``scipy.stats``, 0.4 s of a command's start): the same number
    at the default cut :data:`TRIM`, within 1e-15 of SciPy's for any cut >= 1 (below it,
    SciPy's 2Φ − 1 loses digits to cancellation that erf does not)."""
    cut = float(cut)
    density = math.exp(-(cut**2) / 2.0) / math.sqrt(2 * math.pi)
    return 1.0 - 2.0 * cut * density / math.erf(cut / math.sqrt(2.0))


def _estimate(residuals: np.ndarray, method: str) -> NoiseEstimate:
    sigma, n = trimmed_sigma(residuals)
    return NoiseEstimate(sigma, method, n, 1.0 / np.sqrt(2.0 * max(n, 1)))


def cycle_spread_residuals(time: np.ndarray, force: np.ndarray, frequency: float) -> np.ndarray:
    """Force minus the force one period earlier, scaled to unit noise gain.

    ``F(t) − F̃(t − T)`` with ``F̃`` linearly interpolated between the samples
    around ``t − T``, for every sample at least one period after the first;
    divided by ``sqrt(1 + w² + (1 − w)²)`` so that white noise of σ gives
    residuals of σ.

    Parameters
    ----------
    time
        Uniformly sampled times [s].
    force
        Force [N].
    frequency
        Excitation frequency [Hz].
    """
    time = np.asarray(time, dtype=float)
    force = np.asarray(force, dtype=float)
    earlier = time - 1.0 / frequency
    rows = earlier >= time[0]
    position = np.interp(earlier[rows], time, np.arange(time.size))
    lower = np.minimum(np.floor(position).astype(int), time.size - 2)
    weight = position - lower  # weight of the upper sample
    previous = (1 - weight) * force[lower] + weight * force[lower + 1]
    gain = np.sqrt(1.0 + weight**2 + (1.0 - weight) ** 2)
    return (force[rows] - previous) / gain


def highpass_residuals(force: np.ndarray) -> np.ndarray:
    """Force minus its Savitzky-Golay smoothing, scaled to unit noise gain.

    Quintic over 7 samples (interior samples only); divided by ``sqrt(1 − h₀)``,
    with h₀ the central weight of the smoother, so white noise of σ gives
    residuals of σ. The numbers of ``force − scipy.signal.savgol_filter(force, 7, 5,
    mode="interp")`` on the interior, bit for bit (:func:`savgol_coefficients`,
    :func:`savgol_interior`), without importing ``scipy.signal`` (it imports
    ``scipy.stats`` and ``scipy.ndimage``: 0.5-1 s of a command).
    """
    force = np.asarray(force, dtype=float)
    window, order = HIGHPASS_WINDOW, HIGHPASS_POLYORDER
    coefficients = savgol_coefficients(window, order)
    central = float(coefficients[window // 2])
    half = window // 2
    smooth = savgol_interior(force, coefficients)
    return (force[half : force.size - half] - smooth) / np.sqrt(1.0 - central)


def savgol_coefficients(window: int, order: int) -> np.ndarray:
    """``scipy.signal.savgol_coeffs(window, order)`` (smoothing, odd ``window``, centred,
    for a convolution), computed as it does: the least-squares solution of the Vandermonde
    system of the flipped sample offsets by ``scipy.linalg.lstsq`` with the same cutoff."""
    from scipy.linalg import lstsq

    if window % 2 != 1 or not 0 <= order < window:
        raise ValueError(f"an odd window above the order is needed, got {window}, {order}")
    half = window // 2
    offsets = np.flip(np.arange(-half, window - half, dtype=np.float64))
    powers = np.reshape(np.arange(order + 1, dtype=np.float64), (-1, 1))
    design = offsets**powers
    target = np.zeros(order + 1, dtype=np.float64)
    target[0] = 1.0  # the value itself (no derivative, unit spacing)
    cutoff = np.finfo(np.float64).eps * max(design.shape[-1], design.shape[-2])
    return lstsq(design, target, cond=cutoff)[0]


def savgol_interior(values: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """The convolution of ``values`` with the odd-length ``coefficients`` at the samples
    a whole window away from either end (``len(values) − len(coefficients) + 1``), with
    the roundings of ``scipy.ndimage.convolve1d`` (``NI_Correlate1D``): weights symmetric
    within the double epsilon summed in pairs, outermost pair first, after the centre."""
    values = np.asarray(values, dtype=np.float64)
    weights = np.asarray(coefficients, dtype=np.float64)[::-1]  # convolve1d: correlate
    size = weights.size
    half = size // 2
    n = values.size - size + 1
    if size % 2 != 1 or n < 1:
        raise ValueError(f"an odd window no longer than the record is needed, got {size}")

    def at(offset: int) -> np.ndarray:  # values[i + offset] for the interior i
        return values[half + offset : half + offset + n]

    symmetric = all(abs(weights[half + k] - weights[half - k]) <= np.finfo(float).eps
                    for k in range(1, half + 1))  # fmt: skip
    antisymmetric = not symmetric and all(
        abs(weights[half + k] + weights[half - k]) <= np.finfo(float).eps
        for k in range(1, half + 1)
    )
    if symmetric or antisymmetric:
        out = at(0) * weights[half]
        for k in range(half, 0, -1):
            pair = at(-k) + at(k) if symmetric else at(-k) - at(k)
            out = out + pair * weights[half - k]
        return out
    out = at(half) * weights[size - 1]
    for k in range(-half, half):
        out = out + at(k) * weights[half + k]
    return out


def full_cycles(time: np.ndarray, frequency: float) -> int:
    """Number of whole periods of ``frequency`` [Hz] the record spans."""
    span = float(time[-1] - time[0]) + float(np.median(np.diff(time)))
    return int(np.floor(span * frequency + 1e-9))


METHODS = ("auto", "cycle-spread", "high-pass")


def estimate_noise(run: Any, frequency: float | None = None, method: str = "auto") -> NoiseEstimate:
    """Standard deviation of the force noise of a run [N], from the data alone.

    By the spread between recorded cycles when the run holds at least
    :data:`MIN_CYCLES` full cycles (:func:`cycle_spread_residuals`), else by a
    high-pass of the force (:func:`highpass_residuals`); both with a robust
    scale, so sharp valve corners are not taken for noise.

    Parameters
    ----------
    run
        Anything with ``time`` [s] and ``force`` [N] arrays and a ``frequency``
        [Hz] (a :class:`fdident.rig.Run`).
    frequency
        Excitation frequency [Hz]; default ``run.frequency`` (the plan's).
    method
        ``"auto"`` (as above), or force ``"cycle-spread"`` or ``"high-pass"``.

    Returns
    -------
    NoiseEstimate
        ``sigma`` [N], ``method``, the number of residuals and the relative
        standard error of ``sigma``.
    """
    if method not in METHODS:
        raise ValueError(f"method {method!r} is not one of {list(METHODS)}")
    frequency = float(run.frequency if frequency is None else frequency)
    time = np.asarray(run.time, dtype=float)
    force = np.asarray(run.force, dtype=float)
    if method == "auto":
        enough = full_cycles(time, frequency) >= MIN_CYCLES
        method = "cycle-spread" if enough else "high-pass"
    if method == "cycle-spread":
        return _estimate(cycle_spread_residuals(time, force, frequency), method)
    return _estimate(highpass_residuals(force), method)
