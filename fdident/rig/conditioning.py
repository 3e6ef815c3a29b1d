"""Input conditioning: the displacement that drives the model, chosen from the record itself.

A rig's displacement channel carries content the damper never felt: mains lines (50, 52,
60 Hz) and structural vibration picked up by the sensor or its cable, quantisation steps of
the transducer's converter, broadband noise. Differentiated at the sampling rate, each is a
real velocity input to the stiff hydraulic model, which answers with a force the damper
never made (a ±30 N ripple on a 200 N test from a 19 µm line at 52 Hz). The motion that
drives the model must be the motion the force responded to.

``input_cutoff: auto`` (the default of :class:`fdident.identify.FitSettings` and of
``fdident heatmap``) conditions each record from its own content, in two steps
(docs/model.md, "Input conditioning"):

1. **Lines.** Narrow peaks of the displacement spectrum (at least :data:`LINE_PROMINENCE`
   times the local median) are fitted as sinusoids by least squares on the record's own
   time stamps, together with the test's harmonics. A damper driven at that frequency with
   the test's own equivalent damping c = |F₁| / (2π f₀ |x₁|) would make a force
   c·2π f·a; if the force holds less than :data:`LINE_COHERENCE` of that at the line's
   frequency (or less than :data:`LINE_NOISE` standard errors of its noise), the line has
   no counterpart in the force and is subtracted. The first
   :data:`PROTECTED_HARMONICS` harmonics of the test are never taken for lines.
2. **Cutoff.** The test's harmonics k·f₀ (f₀ from the measured cycles, not the plan) are
   fitted by least squares; a harmonic is significant if its amplitude exceeds
   :data:`HARMONIC_SIGNIFICANCE` standard errors of the non-periodic remainder (and
   :data:`HARMONIC_FLOOR` of the fundamental). The cutoff
   is :data:`CUTOFF_PER_HARMONIC` × the highest significant harmonic in an unbroken run from
   the fundamental (gaps of at most :data:`HARMONIC_GAP`), or × the highest line the force
   responded to (real motion, kept), at least
   :data:`MIN_CUTOFF_HARMONICS` × f₀ and at most 0.4 × the sampling rate: a 4th-order
   Butterworth applied forwards and backwards, on a uniform grid (spline-resampled if the
   time stamps jitter) with the record extended by its own whole cycles (trend removed), so
   that neither the ends nor the jitter add motion.

A number (``input_cutoff: 15``) is the fixed zero-phase low-pass of
:func:`fdident.simulate.filter_displacement` as before; ``0`` drives the model with the
displacement as recorded. Every call returns what was applied (:class:`InputConditioning`),
which the fit report and the heatmap report print per run.

The model is always driven by the displacement channel (and its derivative), never by a
velocity column: the sample map integrates the velocity to the displacement increment, and a
rig's velocity channel (differentiated and filtered by its controller) lags and disagrees
with the position it came from. When a record has its own velocity column, the
conditioning says so and reports its lag and gain against the derivative of the conditioned
displacement at the test frequency.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from fdident.errors import ConfigError, SignalMismatchError
from fdident.rig.signals import MEASURED_FREQUENCY_RANGE, shown_frequency

#: The setting that chooses the conditioning from the data.
AUTO = "auto"

#: A line: a narrow spectral peak at least this many times the local median amplitude.
LINE_PROMINENCE = 12.0
#: Half width of the window of that local median [Hz, and at least 8 bins].
LINE_WINDOW = 5.0
#: A line has no counterpart when the force holds less than this fraction of the force a
#: damper with the test's equivalent damping would make at its frequency and amplitude.
LINE_COHERENCE = 0.1
#: ... or than this many standard errors of a force amplitude (the force holds nothing there
#: that its noise would not).
LINE_NOISE = 3.0
#: At most this many lines are removed per record.
MAX_LINES = 6
#: Harmonics k <= this of the test frequency are never taken for lines.
PROTECTED_HARMONICS = 4
#: Harmonics fitted for the cutoff (and beside a line) at most.
MAX_HARMONICS = 40
#: A harmonic is significant above this many standard errors of its amplitude.
HARMONIC_SIGNIFICANCE = 8.0
#: ... and above this fraction of the fundamental (below it a harmonic moves nothing).
HARMONIC_FLOOR = 1e-4
#: Non-significant harmonics allowed between two significant ones.
HARMONIC_GAP = 2
#: Cutoff = this × the highest significant harmonic (a 4th-order Butterworth forwards and
#: backwards passes half its cutoff with a gain 1 − 0.4 %) ...
CUTOFF_PER_HARMONIC = 2.0
#: ... and at least this × the test frequency (gain at f₀: 1 − 1.5e-5).
MIN_CUTOFF_HARMONICS = 4.0
#: ... and at most this × the sampling rate.
MAX_CUTOFF_RATE = 0.4
#: Time stamps that vary by more than this (relative) are resampled onto a uniform grid.
JITTER_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Line:
    """A line removed from (or kept in) a displacement record.

    Attributes
    ----------
    frequency
        Its frequency [Hz].
    amplitude
        Its displacement amplitude [m].
    force_amplitude
        The force's amplitude at that frequency [N].
    expected_force
        The force a damper with the test's equivalent damping would make there [N].
    """

    frequency: float
    amplitude: float
    force_amplitude: float
    expected_force: float
    removed: bool = True

    def describe(self) -> str:
        what = "removed" if self.removed else "kept, the force responded to it"
        return (
            f"{self.frequency:.2f} Hz line of {self.amplitude * 1e6:.3g} µm {what} (force "
            f"{self.force_amplitude:.3g} N there beyond the damper's own harmonics; a damper "
            f"moved so would make {self.expected_force:.3g} N)"
        )


@dataclass(frozen=True)
class InputConditioning:
    """The displacement that drives the model and how it was obtained.

    Attributes
    ----------
    displacement
        The conditioned displacement on the record's time stamps [m].
    setting
        The setting asked for: ``"auto"``, or a fixed cutoff [Hz] (0: none).
    cutoff
        Low-pass cutoff applied [Hz] (0: none).
    lines
        Narrow peaks examined (:class:`Line`): subtracted, or kept because the force
        responded to them (then the cutoff passes them).
    frequency
        Test frequency from the measured cycles [Hz] (the plan's if none were found).
    harmonics
        Highest significant harmonic of the test (``auto`` only, else 0).
    drive
        Which channel drives the model and why (one sentence).
    """

    displacement: np.ndarray
    setting: str | float
    cutoff: float
    lines: tuple[Line, ...]
    frequency: float
    harmonics: int
    drive: str

    def lowpass(self, time: np.ndarray, signal: np.ndarray) -> np.ndarray:
        """``signal`` [m] on the record's time stamps low-passed as the displacement was (a
        noise copy through the same linear filter; lines are not searched again)."""
        if not self.cutoff:
            return signal
        if self.setting == AUTO:
            return periodic_lowpass(time, signal, self.frequency, self.cutoff)
        return fixed_lowpass(time, signal, self.cutoff)

    def describe(self) -> str:
        """One line for a report."""
        if self.setting == AUTO:
            how = (
                f"auto: low-pass {self.cutoff:.3g} Hz (= {self.cutoff / self.frequency:.3g} × "
                f"the measured {self.frequency:.4g} Hz; harmonics significant up to "
                f"{self.harmonics})"
            )
        elif self.cutoff:
            how = f"fixed low-pass {self.cutoff:.3g} Hz"
        else:
            how = "none (the displacement as recorded)"
        lines = "; ".join(line.describe() for line in self.lines) or "no line found"
        return f"{how}; {lines}; {self.drive}"


def check_setting(value) -> str | float:
    """``"auto"`` or a cutoff >= 0 [Hz]; anything else is a :class:`ConfigError`."""
    if isinstance(value, str) and value.strip().lower() == AUTO:
        return AUTO
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"input_cutoff must be 'auto' or a cutoff >= 0 Hz, got {value!r}",
            location="input_cutoff",
        ) from None
    if not number >= 0 or not math.isfinite(number):
        raise ConfigError(f"input_cutoff must be >= 0 Hz, got {value!r}", location="input_cutoff")
    return number


def condition_run(run, setting: str | float = AUTO) -> InputConditioning:
    """The displacement of ``run`` (a :class:`fdident.rig.traces.Run`) that drives the model.

    ``setting``: ``"auto"`` (lines and cutoff from the record, see the module docstring), a
    fixed zero-phase low-pass cutoff [Hz], or 0 for none.
    """
    setting = check_setting(setting)
    key = _cache_key(run, setting)
    cached = _CACHE.get(key)
    if cached is not None:
        _CACHE.move_to_end(key)
        return cached
    conditioned = _condition(run, setting)
    conditioned.displacement.setflags(write=False)  # shared by every caller of the record
    _remember(key, conditioned)
    return conditioned


def _condition(run, setting) -> InputConditioning:
    time = np.asarray(run.time, dtype=float)
    x = np.asarray(run.displacement, dtype=float)
    force = np.asarray(run.force, dtype=float)
    drive = _drive_note(run)
    if setting != AUTO:
        x_out = fixed_lowpass(time, x, setting)
        rate = 1.0 / float(np.median(np.diff(time)))
        cutoff = min(float(setting), MAX_CUTOFF_RATE * rate) if setting else 0.0
        return InputConditioning(x_out, setting, cutoff, (), float(run.frequency), 0, drive)
    frequency = measured_frequency(run)
    # The basis of every harmonic fit below (the first 40 harmonics' sines and cosines on the
    # record's time stamps) computed once; each fit takes its leading columns.
    harmonics_basis = _HarmonicBasis(time, frequency, _harmonic_count(time, frequency))
    x_lines, lines, trend_fit = _remove_lines(time, x, force, frequency, harmonics_basis)
    harmonics = _significant_harmonics(time, x_lines, frequency, harmonics_basis)
    rate = 1.0 / float(np.median(np.diff(time)))
    kept = [line.frequency for line in lines if not line.removed]
    cutoff = min(max(CUTOFF_PER_HARMONIC * harmonics * frequency,
                     MIN_CUTOFF_HARMONICS * frequency,
                     CUTOFF_PER_HARMONIC * max(kept, default=0.0)),
                 MAX_CUTOFF_RATE * rate)  # fmt: skip
    # x unchanged by the lines: the low-pass's trend is the candidates' fit of the same samples
    reuse = trend_fit if not any(line.removed for line in lines) else None
    x_out = _periodic_lowpass(time, x_lines, frequency, cutoff, harmonics_basis, reuse)
    drive = _drive_note(run, time, x_out, frequency, harmonics_basis)
    return InputConditioning(x_out, AUTO, cutoff, tuple(lines), frequency, harmonics, drive)


#: Conditioned records kept (by content, :func:`condition_run`), at most this many samples in
#: all (8 bytes each): a fit and its report, or a band's parameter sets, condition each record
#: once.
CACHE_SAMPLES = 4_000_000
_CACHE: OrderedDict = OrderedDict()


def _cache_key(run, setting) -> tuple:
    """What :func:`_condition` reads of ``run``: its channels (by digest), plan frequency and
    velocity column; with the name and file of its error messages."""
    digest = hashlib.blake2b(digest_size=20)
    channels = [run.time, run.displacement, run.force]
    if not run.velocity_derived:
        channels.append(run.velocity)
    for channel in channels:
        values = np.ascontiguousarray(channel, dtype=float)
        digest.update(str(values.shape).encode())
        digest.update(memoryview(values).cast("B"))
    return (setting, float(run.frequency), bool(run.velocity_derived), str(run.name),
            str(run.source), digest.digest())  # fmt: skip


def _remember(key, conditioned: InputConditioning) -> None:
    _CACHE[key] = conditioned
    total = sum(item.displacement.size for item in _CACHE.values())
    while total > CACHE_SAMPLES and len(_CACHE) > 1:
        _, dropped = _CACHE.popitem(last=False)
        total -= dropped.displacement.size


def clear_cache() -> None:
    """Forget every conditioned record (:func:`condition_run` conditions each anew)."""
    _CACHE.clear()


def measured_frequency(run) -> float:
    """The test frequency the displacement shows [Hz]
    (:func:`fdident.rig.signals.shown_frequency`).

    Raises :class:`fdident.errors.SignalMismatchError` for a record shorter than one cycle
    at its plan frequency or without motion at it (no whole cycle within 20 % of it).
    """
    time = np.asarray(run.time, dtype=float)
    duration = float(time[-1] - time[0])
    if duration * run.frequency < 1.0:
        raise SignalMismatchError(
            f"the record lasts {duration:.3g} s, shorter than one cycle at its plan frequency "
            f"{run.frequency:g} Hz", file=run.source, location=run.name,
        )  # fmt: skip
    shown = shown_frequency(time, np.asarray(run.displacement, dtype=float), run.frequency)
    if not abs(shown / run.frequency - 1) <= MEASURED_FREQUENCY_RANGE:
        what = f"{shown:.3g} Hz" if np.isfinite(shown) else "no whole cycle"
        raise SignalMismatchError(
            f"the displacement shows no motion at the plan frequency {run.frequency:g} Hz "
            f"({what})", file=run.source, location=run.name,
        )  # fmt: skip
    return float(shown)


# Least squares on the record's own time stamps --------------------------------------------


def _basis(time: np.ndarray, frequencies) -> np.ndarray:
    """Columns 1, τ, τ² (τ = time centred and scaled) and sin, cos at each frequency."""
    tau = (time - time.mean()) / max(np.ptp(time), 1e-12)
    columns = [np.ones_like(time), tau, tau**2]
    for f in frequencies:
        phase = 2 * np.pi * f * time
        columns += [np.sin(phase), np.cos(phase)]
    return np.column_stack(columns)


def _rate(time: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(time)))


def _harmonic_count(time: np.ndarray, frequency: float) -> int:
    rate = _rate(time)
    return max(1, min(MAX_HARMONICS, int(MAX_CUTOFF_RATE * rate / frequency)))


def _apply(design: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    return np.einsum("ki,i->k", design, coefficients, optimize=False)


def _fit(time, signal, frequencies):
    """Least-squares coefficients of :func:`_basis` and the basis. By the normal equations,
    formed without BLAS (``einsum``): the columns are near-orthogonal over whole cycles, and
    a threaded BLAS on these small products is slower by orders of magnitude on a loaded
    machine."""
    return _fit_design(_basis(time, frequencies), signal)


def _fit_design(design: np.ndarray, signal: np.ndarray):
    """:func:`_fit` on a given basis."""
    gram = np.einsum("ki,kj->ij", design, design, optimize=False)
    rhs = np.einsum("ki,k->i", design, signal, optimize=False)
    try:
        coefficients = np.linalg.solve(gram, rhs)
    except np.linalg.LinAlgError:
        coefficients, *_ = np.linalg.lstsq(design, signal, rcond=None)
    return coefficients, design


class _HarmonicBasis:
    """The :func:`_basis` of the first ``count`` harmonics of ``frequency`` on ``time``,
    computed once for the several fits of one record: :meth:`design` of ``m`` harmonics is
    the same array as ``_basis(time, [k * frequency for k in 1..m])``."""

    def __init__(self, time: np.ndarray, frequency: float, count: int):
        self.time, self.frequency, self.count = time, frequency, count
        self._full = _basis(time, [k * frequency for k in range(1, count + 1)])
        self._designs: dict[int, np.ndarray] = {count: self._full}

    def design(self, harmonics: int) -> np.ndarray:
        if harmonics > self.count:
            return _basis(self.time, [k * self.frequency for k in range(1, harmonics + 1)])
        if harmonics not in self._designs:  # C-ordered like _basis' own (same sums in _fit)
            self._designs[harmonics] = np.ascontiguousarray(self._full[:, : 3 + 2 * harmonics])
        return self._designs[harmonics]

    def fit(self, signal: np.ndarray, harmonics: int):
        """:func:`_fit` of ``signal`` with the first ``harmonics`` harmonics."""
        return _fit_design(self.design(harmonics), signal)


def _harmonic_fit(time, signal, frequency, harmonics, basis: _HarmonicBasis | None):
    """:func:`_fit` of the first ``harmonics`` harmonics of ``frequency``, on ``basis`` if it
    is of these time stamps and frequency."""
    if basis is not None and basis.time is time and basis.frequency == frequency:
        return basis.fit(signal, harmonics)
    return _fit(time, signal, [k * frequency for k in range(1, harmonics + 1)])


def _near(frequency: float, line: float, n_harmonics: int) -> list[int]:
    """The harmonics fitted beside a line: the first few (they carry the motion) and those
    within three test frequencies of the line (they leak into it)."""
    low = max(1, math.floor(line / frequency) - 2)
    high = min(n_harmonics, math.ceil(line / frequency) + 2)
    return sorted({*range(1, min(PROTECTED_HARMONICS, n_harmonics) + 1), *range(low, high + 1)})


def _line_fit(time, signal, frequency, line, n_harmonics):
    """Amplitude of ``signal`` at ``line`` [Hz] fitted with the harmonics of :func:`_near`
    that are not within half a bin of it; its fitted line component and the squared
    remainder."""
    resolution = 1.0 / max(np.ptp(time), 1e-12)
    harmonics = [k * frequency for k in _near(frequency, line, n_harmonics)
                 if abs(k * frequency - line) > 0.5 * resolution]  # fmt: skip
    coefficients, design = _fit(time, signal, [*harmonics, line])
    component = _apply(design[:, -2:], coefficients[-2:])
    remainder = float(np.sum((_apply(design, coefficients) - signal) ** 2))
    return math.hypot(*coefficients[-2:]), component, remainder


def _refine_line(time, x, frequency, guess, n_harmonics):
    """The line's frequency that best explains x within a bin of ``guess``."""
    from scipy.optimize import minimize_scalar

    resolution = 1.0 / max(np.ptp(time), 1e-12)
    result = minimize_scalar(
        lambda f: _line_fit(time, x, frequency, f, n_harmonics)[2],
        bounds=(guess - resolution, guess + resolution), method="bounded",
        options={"xatol": 1e-3 * resolution},
    )  # fmt: skip
    return float(result.x)


def _force_harmonic(time, force, frequency, k, n_harmonics) -> float:
    """Amplitude of the force's k-th harmonic [N]."""
    orders = sorted({*range(1, min(PROTECTED_HARMONICS, n_harmonics) + 1), k})
    coefficients, _ = _fit(time, force, [j * frequency for j in orders])
    index = orders.index(k)
    return math.hypot(coefficients[3 + 2 * index], coefficients[4 + 2 * index])


def _uniform(time: np.ndarray, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The signal on a uniform grid over the record (cubic spline if the stamps jitter)."""
    dt = np.diff(time)
    if np.ptp(dt) <= JITTER_TOLERANCE * float(np.median(dt)):
        return time, signal
    from scipy.interpolate import CubicSpline

    grid = np.linspace(time[0], time[-1], time.size)
    return grid, CubicSpline(time, signal)(grid)


def line_candidates(time: np.ndarray, x: np.ndarray, frequency: float) -> list[float]:
    """Frequencies [Hz] of narrow peaks of the displacement spectrum (strongest first).

    The spectrum is that of what the test's first harmonics (up to twice
    :data:`PROTECTED_HARMONICS`, fitted by least squares on the record's own time stamps)
    leave: in a record of a few cycles the harmonics' leakage
    would otherwise cover every bin.
    """
    return _line_candidates(time, x, frequency)[0]


def _line_candidates(time, x, frequency, basis: _HarmonicBasis | None = None):
    """:func:`line_candidates` and the harmonic fit it subtracted (coefficients, basis)."""
    n_harmonics = min(_harmonic_count(time, frequency), 2 * PROTECTED_HARMONICS)
    coefficients, design = _harmonic_fit(time, x, frequency, n_harmonics, basis)
    grid, xu = _uniform(time, x - _apply(design, coefficients))
    n = xu.size
    rate = (n - 1) / (grid[-1] - grid[0])
    spectrum = np.abs(np.fft.rfft(xu * np.hanning(n)))
    freqs = np.fft.rfftfreq(n, 1.0 / rate)
    bin_width = freqs[1]
    half = max(8, int(LINE_WINDOW / bin_width))
    # Local maxima within the band, away from the protected harmonics ...
    index = np.arange(2, max(spectrum.size - 2, 2))
    f = freqs[index]
    level = spectrum[index]
    k = np.rint(f / frequency)  # round half to even, as round()
    protected = (k >= 1) & (k <= PROTECTED_HARMONICS) & (np.abs(f - k * frequency)
                                                           <= 0.5 * bin_width)  # fmt: skip
    peak = ((f >= 1.5 * frequency) & (f <= 0.48 * rate) & (level >= spectrum[index - 1])
            & (level >= spectrum[index + 1]) & ~protected)  # fmt: skip
    index = index[peak]
    # ... at least LINE_PROMINENCE times the median of the window about them (the window
    # spectrum[max(0, i - half) : i + half + 1]; whole windows at once, cut ones one by one)
    whole = (index >= half) & (index + half + 1 <= spectrum.size)
    median = np.empty(index.size)
    if np.any(whole):
        windows = np.lib.stride_tricks.sliding_window_view(spectrum, 2 * half + 1)
        median[whole] = np.median(windows[index[whole] - half], axis=1)
    for j in np.flatnonzero(~whole):
        i = int(index[j])
        median[j] = float(np.median(spectrum[max(0, i - half) : i + half + 1]))
    chosen = index[spectrum[index] >= LINE_PROMINENCE * median]
    candidates = [(spectrum[i], freqs[i]) for i in chosen]
    return [f for _, f in sorted(candidates, reverse=True)[:MAX_LINES]], (coefficients, design)


def remove_lines(time: np.ndarray, x: np.ndarray, force: np.ndarray, frequency: float):
    """``x`` with the lines that have no counterpart in ``force`` subtracted, and the lines."""
    return _remove_lines(time, x, force, frequency)[:2]


def _remove_lines(time, x, force, frequency, basis: _HarmonicBasis | None = None):
    """:func:`remove_lines`, and the harmonic fit of ``x`` that :func:`_line_candidates`
    made."""
    # The candidates first: most records show none, and then the force's standard error
    # below (a fit of every force harmonic up to 0.48 x the rate: 963 columns for a 1 Hz
    # record at 1 kHz, 90 % of the conditioning's time) is not needed.
    candidates, trend_fit = _line_candidates(time, x, frequency, basis)
    if not candidates:
        return np.array(x, dtype=float), [], trend_fit
    n_harmonics = _harmonic_count(time, frequency)
    c1x, _ = _harmonic_fit(time, x, frequency, 1, basis)
    c1f, _ = _harmonic_fit(time, force, frequency, 1, basis)
    x1, f1 = math.hypot(*c1x[-2:]), math.hypot(*c1f[-2:])
    if x1 <= 0:
        return x, [], trend_fit
    damping = f1 / (2 * np.pi * frequency * x1)  # the test's equivalent damping [N s/m]
    resolution = 1.0 / max(np.ptp(time), 1e-12)
    n_force = max(1, int(0.48 * _rate(time) / frequency))
    # Standard error of a force amplitude: the force's non-periodic remainder.
    cf, design = _fit(time, force, [k * frequency for k in range(1, n_force + 1)])
    remainder = force - _apply(design, cf)
    dof = max(1, force.size - design.shape[1])
    force_error = math.sqrt(float(np.sum(remainder**2)) / dof * 2.0 / force.size)
    lines, x = [], np.array(x, dtype=float)
    for guess in candidates:
        f = _refine_line(time, x, frequency, guess, n_harmonics)
        amplitude, line_x, _ = _line_fit(time, x, frequency, f, n_harmonics)
        force_amplitude = _line_fit(time, force, frequency, f, n_harmonics)[0]
        k = round(f / frequency)
        if 2 <= k < n_force and abs(f - k * frequency) <= 0.5 * resolution:
            # The line falls on a harmonic k·f₀: the force there holds the damper's own k-th
            # harmonic too; only the excess over the mean of its neighbours k ± 1 can be the
            # line's counterpart.
            beside = 0.5 * (_force_harmonic(time, force, frequency, k - 1, n_force)
                            + _force_harmonic(time, force, frequency, k + 1, n_force))  # fmt: skip
            force_amplitude = max(0.0, force_amplitude - beside)
        expected = damping * 2 * np.pi * f * amplitude
        if force_amplitude < max(LINE_COHERENCE * expected, LINE_NOISE * force_error):
            x = x - line_x
            lines.append(Line(f, amplitude, force_amplitude, expected, removed=True))
        else:
            lines.append(Line(f, amplitude, force_amplitude, expected, removed=False))
    return x, lines, trend_fit


def significant_harmonics(time: np.ndarray, x: np.ndarray, frequency: float) -> int:
    """The highest harmonic of ``frequency`` significant in ``x``, in an unbroken run."""
    return _significant_harmonics(time, x, frequency)


def _significant_harmonics(time, x, frequency, basis: _HarmonicBasis | None = None) -> int:
    n_harmonics = _harmonic_count(time, frequency)
    coefficients, design = _harmonic_fit(time, x, frequency, n_harmonics, basis)
    remainder = x - _apply(design, coefficients)
    dof = max(1, x.size - design.shape[1])
    standard_error = math.sqrt(float(np.sum(remainder**2)) / dof) * math.sqrt(2.0 / x.size)
    amplitudes = np.hypot(coefficients[3::2], coefficients[4::2])
    threshold = max(HARMONIC_SIGNIFICANCE * standard_error, HARMONIC_FLOOR * amplitudes[0])
    highest, gap = 1, 0
    for k, amplitude in enumerate(amplitudes, start=1):
        if amplitude > threshold:
            highest, gap = k, 0
        elif k > 1:
            gap += 1
            if gap > HARMONIC_GAP:
                break
    return highest


def periodic_lowpass(time: np.ndarray, x: np.ndarray, frequency: float,
                     cutoff: float) -> np.ndarray:  # fmt: skip
    """Zero-phase 4th-order Butterworth low-pass at ``cutoff`` [Hz] on a uniform grid, the
    record extended at both ends by its own whole cycles (its quadratic trend, fitted with
    the harmonics, removed first and restored after), returned on the record's own time stamps."""
    return _periodic_lowpass(time, x, frequency, cutoff)


def _periodic_lowpass(time, x, frequency, cutoff, basis: _HarmonicBasis | None = None,
                      trend_fit=None) -> np.ndarray:  # fmt: skip
    """:func:`periodic_lowpass`; ``trend_fit``: the fit of :func:`_line_candidates` of these
    same samples (used on a uniform grid, where it is this fit)."""
    from fdident.rig.butterworth import butter_lowpass, sosfiltfilt

    grid, xu = _uniform(time, x)
    rate = (grid.size - 1) / (grid[-1] - grid[0])
    tau = grid - grid[0]
    # The trend (drift) fitted together with the harmonics: a quadratic fitted alone would
    # take part of the motion with it, and the rest would not repeat.
    n_harmonics = min(_harmonic_count(grid, frequency), 2 * PROTECTED_HARMONICS)
    if trend_fit is not None and grid is time:
        coefficients, design = trend_fit
    else:
        coefficients, design = _harmonic_fit(grid, xu, frequency, n_harmonics, basis)
    trend = _apply(design[:, :3], coefficients[:3])
    periodic = xu - trend
    span = math.floor(tau[-1] * frequency + 1e-9) / frequency  # whole cycles [s]
    pad = min(int(10 * rate / cutoff), 4 * grid.size)
    if span <= 0:
        filtered = periodic
    else:
        step = tau[1] - tau[0]
        outside = np.concatenate(
            [-step * np.arange(pad, 0, -1), tau[-1] + step * np.arange(1, pad + 1)]
        )
        wrapped = np.mod(outside, span)
        extension = np.interp(wrapped, tau, periodic)
        extended = np.concatenate([extension[:pad], periodic, extension[pad:]])
        sos = butter_lowpass(4, cutoff, rate)
        filtered = sosfiltfilt(sos, extended, padtype=None)[pad : pad + grid.size]
    smooth = filtered + trend
    if grid is time:
        return smooth
    from scipy.interpolate import CubicSpline

    return CubicSpline(grid, smooth)(time)


def fixed_lowpass(time: np.ndarray, x: np.ndarray, cutoff: float | None) -> np.ndarray:
    """The fixed cutoff, also :func:`fdident.simulate.filter_displacement`: 4th-order
    Butterworth forwards and backwards, cutoff [Hz] capped at 0.4 × the rate, odd padding over
    ten cutoff periods (the record's ends free of start-up transients); ``None`` or 0 returns
    ``x``."""
    if not cutoff:
        return x
    from fdident.rig.butterworth import butter_lowpass, sosfiltfilt

    rate = 1.0 / float(np.median(np.diff(time)))
    cutoff = min(float(cutoff), MAX_CUTOFF_RATE * rate)
    sos = butter_lowpass(4, cutoff, rate)
    padlen = min(x.size - 1, int(10 * rate / cutoff))
    return sosfiltfilt(sos, x, padtype="odd", padlen=padlen) if x.size > 27 else x


def _drive_note(run, time=None, x=None, frequency=None, basis=None) -> str:
    """Which channel drives the model, and why (with the velocity column's lag if any)."""
    if run.velocity_derived:
        return "drive: the displacement (the record has no velocity column)"
    note = (
        "drive: the displacement, not the record's velocity column (the model integrates the "
        "velocity to the displacement increment, so position and velocity must agree)"
    )
    if time is None:
        return note
    omega = 2 * np.pi * frequency
    cx, _ = _harmonic_fit(time, x, frequency, 1, basis)
    cv, _ = _harmonic_fit(time, np.asarray(run.velocity, dtype=float), frequency, 1, basis)
    # Phasors of a·sin + b·cos: b − i·a; d/dt multiplies by iω.
    derived = 1j * omega * complex(cx[-1], -cx[-2])
    measured = complex(cv[-1], -cv[-2])
    if abs(derived) == 0:
        return note
    ratio = measured / derived  # e^(−iωτ) for a channel that lags by τ
    lag = -math.atan2(ratio.imag, ratio.real) / omega
    return (
        note[:-1]
        + f"; the velocity column lags dx/dt by {lag * 1e3:.3g} ms, gain {abs(ratio):.3f})"
    )
