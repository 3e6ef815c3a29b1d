"""Ride-comfort and road-holding metrics of a quarter-car run (pure functions).

The paper (Sec. 3.2) compares an FD and a conventional damper by

- RMS body acceleration, Eq. 25, and its reduction factor, Eq. 26;
- RMS tyre force, Eq. 27, and its reduction factor, Eq. 28.

Eq. 27 as printed is the RMS of the *total* tyre normal force, which the static
load (here 7357 N for Tab. 2) dominates: a 10 % change of the dynamic part moves
it by well under 1 %. fdident therefore reports both, ``tyre_force_rms`` (Eq. 27
as printed, static load included) and ``dynamic_tyre_force_rms`` (static load
removed), with the static load alongside; the Eq. 28 reduction in the study
tables is that of the *dynamic* tyre force unless a column says otherwise.

Comfort is also given as the ISO 2631-1 frequency-weighted RMS acceleration
(weighting W_k, vertical, seated), built from the standard's Annex A definition
with :mod:`scipy.signal`.
"""

from __future__ import annotations

import math

import numpy as np

# ISO 2631-1:1997 Annex A, Table A.2, weighting W_k. Frequencies [Hz], quality factors [-].
WK_BAND_HIGH_PASS = 0.4  # f1
WK_BAND_LOW_PASS = 100.0  # f2
WK_BAND_Q = 1.0 / math.sqrt(2.0)  # Q1 = Q2
WK_TRANSITION = 12.5  # f3 = f4 (acceleration-velocity transition)
WK_TRANSITION_Q = 0.63  # Q4
WK_STEP_LOWER = 2.37  # f5 (upward step)
WK_STEP_LOWER_Q = 0.91  # Q5
WK_STEP_UPPER = 3.35  # f6
WK_STEP_UPPER_Q = 0.91  # Q6


def rms(signal, time=None) -> float:
    """Root-mean-square value over the record, Eq. 25: √(∫ x² dt / T).

    Parameters
    ----------
    signal
        Samples x(t) [any unit].
    time
        Sample times [s]; if omitted, the samples are taken as equally spaced and the
        integral is the mean of the squares.

    Returns
    -------
    float
        RMS value [unit of ``signal``].
    """
    x = np.asarray(signal, dtype=float)
    if time is None:
        return float(np.sqrt(np.mean(x**2)))
    t = np.asarray(time, dtype=float)
    return float(np.sqrt(np.trapezoid(x**2, t) / (t[-1] - t[0])))


def reduction(fd_value: float, conventional_value: float) -> float:
    """Reduction factor of the FD damper against the conventional one, Eqs. 26 and 28.

    δ = (1 − RMS_FD / RMS_C) · 100 %: positive when the FD damper gives the smaller value.

    Parameters
    ----------
    fd_value
        Metric with the FD damper [any unit].
    conventional_value
        The same metric with the conventional damper [same unit].

    Returns
    -------
    float
        δ [%]; NaN when the conventional value is zero.
    """
    if conventional_value == 0:
        return math.nan
    return (1.0 - fd_value / conventional_value) * 100.0


def peak(signal) -> float:
    """Largest absolute value of a signal [unit of ``signal``]."""
    return float(np.max(np.abs(np.asarray(signal, dtype=float))))


def fraction_of_time(condition) -> float:
    """Fraction of equally spaced samples for which ``condition`` holds [-]."""
    flags = np.asarray(condition, dtype=bool)
    return float(np.count_nonzero(flags) / flags.size) if flags.size else 0.0


# ISO 2631-1 W_k ------------------------------------------------------------------------------


def _second_order(frequency: float, quality: float) -> np.ndarray:
    """Coefficients of s² + ω s / Q + ω² (highest power first) for ω = 2π·frequency."""
    omega = 2.0 * math.pi * frequency
    return np.array([1.0, omega / quality, omega**2])


def wk_transfer_function() -> tuple[np.ndarray, np.ndarray]:
    """Analogue transfer function W_k(s) of ISO 2631-1 Annex A as polynomials in s.

    W_k = H_h · H_l · H_t · H_s with (ω_i = 2π f_i)

    - band-limiting high pass H_h = s² / (s² + ω1 s/Q1 + ω1²),
    - band-limiting low pass H_l = ω2² / (s² + ω2 s/Q1 + ω2²),
    - acceleration-velocity transition H_t = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²),
    - upward step H_s = (s² + ω5 s/Q5 + ω5²) / (s² + ω6 s/Q6 + ω6²), a step from
      (f5/f6)² ≈ 0.5 at low frequency up to 1,

    with f1 = 0.4 Hz, f2 = 100 Hz, Q1 = 1/√2, f3 = f4 = 12.5 Hz, Q4 = 0.63,
    f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.

    Returns
    -------
    numerator, denominator
        Polynomial coefficients in s, highest power first (for
        :func:`scipy.signal.freqs` or :func:`scipy.signal.bilinear`).
    """
    omega2 = 2.0 * math.pi * WK_BAND_LOW_PASS
    omega3 = 2.0 * math.pi * WK_TRANSITION
    omega4 = 2.0 * math.pi * WK_TRANSITION
    numerator = np.polymul([1.0, 0.0, 0.0], [omega2**2])  # H_h and H_l numerators
    numerator = np.polymul(numerator, np.array([1.0, omega3]) * omega4**2 / omega3)  # H_t
    numerator = np.polymul(numerator, _second_order(WK_STEP_LOWER, WK_STEP_LOWER_Q))  # H_s
    denominator = np.polymul(
        _second_order(WK_BAND_HIGH_PASS, WK_BAND_Q), _second_order(WK_BAND_LOW_PASS, WK_BAND_Q)
    )
    denominator = np.polymul(denominator, _second_order(WK_TRANSITION, WK_TRANSITION_Q))
    denominator = np.polymul(denominator, _second_order(WK_STEP_UPPER, WK_STEP_UPPER_Q))
    return numerator, denominator


def wk_gain(frequency) -> np.ndarray:
    """Magnitude |W_k(j 2π f)| of the analogue ISO 2631-1 weighting [-].

    Parameters
    ----------
    frequency
        Frequencies f [Hz].
    """
    from scipy.signal import freqs

    numerator, denominator = wk_transfer_function()
    omega = 2.0 * math.pi * np.atleast_1d(np.asarray(frequency, dtype=float))
    _, response = freqs(numerator, denominator, worN=omega)
    return np.abs(response)


def wk_filter_sos(sample_rate: float) -> np.ndarray:
    """Digital W_k filter (bilinear transform of :func:`wk_transfer_function`) as sections.

    Parameters
    ----------
    sample_rate
        Sampling rate of the acceleration [Hz]; at 1 kHz the bilinear warping is
        below 0.5 % up to 30 Hz and 3 % at the 100 Hz band edge.

    Returns
    -------
    numpy.ndarray
        Second-order sections for :func:`scipy.signal.sosfilt`.
    """
    from scipy.signal import bilinear_zpk, tf2zpk, zpk2sos

    zeros, poles, gain = tf2zpk(*wk_transfer_function())
    return zpk2sos(*bilinear_zpk(zeros, poles, gain, sample_rate))


def wk_weighted(acceleration, sample_rate: float) -> np.ndarray:
    """Apply ISO 2631-1 W_k to an equally sampled acceleration (causal filter).

    Parameters
    ----------
    acceleration
        Vertical acceleration [m/s²].
    sample_rate
        Sampling rate [Hz].

    Returns
    -------
    numpy.ndarray
        Frequency-weighted acceleration a_w(t) [m/s²].
    """
    from scipy.signal import sosfilt

    return sosfilt(wk_filter_sos(sample_rate), np.asarray(acceleration, dtype=float))


def wk_weighted_rms(acceleration, sample_rate: float) -> float:
    """ISO 2631-1 frequency-weighted RMS acceleration a_w (W_k) [m/s²].

    Parameters
    ----------
    acceleration
        Vertical body acceleration, equally sampled [m/s²].
    sample_rate
        Sampling rate [Hz].
    """
    return rms(wk_weighted(acceleration, sample_rate))


# One run's metrics ---------------------------------------------------------------------------

#: Metrics of one run, in the column order of ``qcm.csv``, with their units.
METRIC_UNITS: dict[str, str] = {
    "body_acceleration_rms": "m/s^2",
    "body_acceleration_wk_rms": "m/s^2",
    "body_acceleration_peak": "m/s^2",
    "tyre_force_rms": "N",
    "dynamic_tyre_force_rms": "N",
    "static_tyre_load": "N",
    "dynamic_tyre_force_peak": "N",
    "suspension_travel_rms": "m",
    "suspension_travel_peak": "m",
    "lift_off_fraction": "-",
    "end_stop_fraction": "-",
    "over_stroke_fraction": "-",
}


def run_metrics(
    time,
    body_acceleration,
    tyre_force,
    static_tyre_load: float,
    suspension_travel,
    *,
    stop_clearance: float,
    stroke: float,
) -> dict[str, float]:
    """All ride and road-holding metrics of one quarter-car run.

    Parameters
    ----------
    time
        Equally spaced sample times [s].
    body_acceleration
        Body (sprung-mass) acceleration z̈1 [m/s²].
    tyre_force
        Total tyre normal force F_t, static load included, as the tyre law gives it
        (negative values mean the linear tyre would pull: lift-off) [N].
    static_tyre_load
        (M_b + M_w)·g [N].
    suspension_travel
        Damper extension from static equilibrium, z1 − z2 [m].
    stop_clearance
        Travel beyond which an end stop is in contact [m].
    stroke
        Usable damper stroke, ± about static equilibrium [m].

    Returns
    -------
    dict
        Keys and units as :data:`METRIC_UNITS`.
    """
    t = np.asarray(time, dtype=float)
    acceleration = np.asarray(body_acceleration, dtype=float)
    force = np.asarray(tyre_force, dtype=float)
    travel = np.asarray(suspension_travel, dtype=float)
    sample_rate = 1.0 / float(t[1] - t[0])
    dynamic = force - static_tyre_load
    return {
        "body_acceleration_rms": rms(acceleration, t),  # Eq. 25
        "body_acceleration_wk_rms": wk_weighted_rms(acceleration, sample_rate),
        "body_acceleration_peak": peak(acceleration),
        "tyre_force_rms": rms(force, t),  # Eq. 27 as printed
        "dynamic_tyre_force_rms": rms(dynamic, t),  # Eq. 27, static load removed
        "static_tyre_load": float(static_tyre_load),
        "dynamic_tyre_force_peak": peak(dynamic),
        "suspension_travel_rms": rms(travel, t),
        "suspension_travel_peak": peak(travel),
        "lift_off_fraction": fraction_of_time(force < 0.0),
        "end_stop_fraction": fraction_of_time(np.abs(travel) > stop_clearance),
        "over_stroke_fraction": fraction_of_time(np.abs(travel) > stroke),
    }


#: Reduction factors of the FD damper against the conventional one: name -> metric.
REDUCTIONS: dict[str, str] = {
    "delta_body_acceleration_rms": "body_acceleration_rms",  # Eq. 26
    "delta_body_acceleration_wk_rms": "body_acceleration_wk_rms",
    "delta_body_acceleration_peak": "body_acceleration_peak",
    "delta_dynamic_tyre_force_rms": "dynamic_tyre_force_rms",  # Eq. 28, dynamic force
    "delta_tyre_force_rms": "tyre_force_rms",  # Eq. 28 as printed (total force)
}


def reductions(fd_metrics: dict[str, float], conventional_metrics: dict[str, float]):
    """Eq. 26/28 reduction factors for every metric in :data:`REDUCTIONS` [%]."""
    return {
        name: reduction(fd_metrics[metric], conventional_metrics[metric])
        for name, metric in REDUCTIONS.items()
    }
