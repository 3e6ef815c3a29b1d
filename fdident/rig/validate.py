"""Validation of rig traces before anything is fitted.

Each rule raises a named exception of :mod:`fdident.errors` that names the
file, the run and the line or column; softer findings are returned as warning
strings, which the readers collect in :attr:`fdident.rig.Traces.warnings`.
The rules and tolerances (documented in ``docs/rig-data.md``):

===============================  =====================================  =======================
rule                             tolerance                              exception / warning
===============================  =====================================  =======================
finite values in used channels   none                                   NonFiniteError
time strictly increasing         none                                   TimeAxisError
no gaps                          every interval <= 1.5 x median         TimeAxisError
sampling jitter                  every interval within 1 % of median    warning
at least one full cycle          >= 1 cycle                             SignalMismatchError
frequency agrees with plan       within 5 %                             SignalMismatchError
amplitude agrees with plan       within 15 %                            SignalMismatchError
peak velocity vs plan            within 30 % (harmonic fit, not max)    warning
amplitude within stroke          plan and measured amplitude <= stroke  StrokeError
velocity sign vs d(x)/dt         correlation > 0                        SignConventionError
force sign vs motion             dissipated energy > 0                  SignConventionError
clipped force                    >= 5 samples held at max or min,       ClippedSignalError
                                 in >= 2 places
===============================  =====================================  =======================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from fdident.errors import (
    ClippedSignalError,
    NonFiniteError,
    SignalMismatchError,
    SignConventionError,
    StrokeError,
    TimeAxisError,
)
from fdident.rig.signals import estimate_cycles, estimate_peak_velocity
from fdident.rig.traces import Run

FREQUENCY_TOLERANCE = 0.05
AMPLITUDE_TOLERANCE = 0.15
PEAK_VELOCITY_TOLERANCE = 0.30
GAP_FACTOR = 1.5
JITTER_TOLERANCE = 0.01
CLIP_MIN_SAMPLES = 5
CLIP_MIN_PLATEAUS = 2


def _line(lines: Sequence[int] | None, index: int) -> str:
    return f"line {lines[index]}" if lines is not None else f"sample {index}"


def check_finite(
    channels: Mapping[str, np.ndarray], *, file: object, lines: Sequence[int] | None = None
) -> None:
    """Reject NaN or infinite values, naming the column and the first bad line.

    Parameters
    ----------
    channels
        Column label -> values, in file order.
    file
        File the values come from.
    lines
        Line number of each sample in the file.
    """
    for label, values in channels.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise NonFiniteError(
                f"{bad.size} non-finite value(s) ({float(values[bad[0]])!r} first)",
                file=file,
                location=f"{_line(lines, int(bad[0]))}, column {label!r}",
            )


def check_time(
    time: np.ndarray, *, file: object, lines: Sequence[int] | None = None, run: str = ""
) -> list[str]:
    """Check the time axis: strictly increasing, no gaps; return jitter warnings.

    Raises
    ------
    TimeAxisError
        On a repeated or decreasing time stamp, or an interval longer than
        1.5 times the median interval (a gap).
    """
    if len(time) < 2:
        raise TimeAxisError("fewer than two samples", file=file, location=run or None)
    steps = np.diff(time)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        index = int(bad[0]) + 1
        kind = "repeated" if steps[bad[0]] == 0 else "decreasing"
        raise TimeAxisError(
            f"time is not strictly increasing ({kind} time stamp {float(time[index])!r} s "
            f"after {float(time[index - 1])!r} s)",
            file=file,
            location=_line(lines, index),
        )
    median = float(np.median(steps))
    gaps = np.flatnonzero(steps > GAP_FACTOR * median)
    if gaps.size:
        index = int(gaps[0]) + 1
        raise TimeAxisError(
            f"gap in sampling: {steps[gaps[0]]:g} s between samples where the median "
            f"interval is {median:g} s ({gaps.size} gap(s))",
            file=file,
            location=_line(lines, index),
        )
    jitter = float(np.max(np.abs(steps - median)) / median)
    if jitter > JITTER_TOLERANCE:
        return [
            f"{run or file}: sampling jitter {100 * jitter:.1f} % of the median interval "
            f"{median:g} s (tolerance {100 * JITTER_TOLERANCE:g} %)"
        ]
    return []


def _plateaus_at(force: np.ndarray, level: float, resolution: float) -> list[int]:
    """Lengths of runs of consecutive samples within ``resolution`` of ``level``."""
    held = np.abs(force - level) <= resolution
    edges = np.diff(np.concatenate(([0], held.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [int(length) for length in ends - starts]


def check_clipping(run: Run) -> None:
    """Detect a force channel clipped at a sensor limit.

    A clipped channel holds its maximum (or minimum) value exactly for
    several consecutive samples in several places: at least
    :data:`CLIP_MIN_SAMPLES` samples each, in at least :data:`CLIP_MIN_PLATEAUS`
    plateaus.

    Raises
    ------
    ClippedSignalError
    """
    force = run.force
    span = float(force.max() - force.min())
    if span == 0:
        raise ClippedSignalError("force is constant", file=run.source, location="column 'force'")
    resolution = 1e-9 * span
    for side, level in (("maximum", force.max()), ("minimum", force.min())):
        plateaus = [n for n in _plateaus_at(force, level, resolution) if n >= CLIP_MIN_SAMPLES]
        if len(plateaus) >= CLIP_MIN_PLATEAUS:
            raise ClippedSignalError(
                f"force is clipped at its {side} {level:g} N: held for {max(plateaus)} samples "
                f"in {len(plateaus)} places (sensor limit?)",
                file=run.source,
                location="column 'force'",
            )


def check_signs(run: Run) -> None:
    """Check that velocity follows d(displacement)/dt and that the force dissipates energy.

    Raises
    ------
    SignConventionError
        If velocity correlates negatively with the derivative of the displacement,
        or the work done on the damper, the integral of (F - mean F) v dt, is
        negative (force in the other sign convention than the motion).
    """
    if not run.velocity_derived:
        slope = np.gradient(run.displacement, run.time)
        if float(np.dot(slope - slope.mean(), run.velocity - run.velocity.mean())) < 0:
            raise SignConventionError(
                "velocity has the opposite sign to d(displacement)/dt: the velocity column "
                "is in another sign convention than the displacement",
                file=run.source,
                location="column 'velocity'",
            )
    force = run.force - run.force.mean()
    power = force * run.velocity
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(run.time)))
    if work < 0:
        raise SignConventionError(
            f"the force generates energy ({work:.3g} J over the record) instead of dissipating "
            "it: the force is in another sign convention than the motion",
            file=run.source,
            location="column 'force'",
        )


def check_plan(run: Run, stroke: float | None = None) -> list[str]:
    """Check the displacement signal against the plan entry and the stroke.

    Frequency within 5 %, amplitude within 15 %, at least one full cycle;
    plan and measured amplitude within ``stroke`` [m] if given. The peak velocity
    is only compared (30 %) and a warning returned: distorted motion can have a
    peak velocity well above 2 pi f A. It is estimated from a least-squares
    harmonic fit (:func:`fdident.rig.signals.estimate_peak_velocity`), not from
    the maximum of noisy (or noisily derived) samples.

    Raises
    ------
    SignalMismatchError, StrokeError
    """
    where = f"run {run.name!r}"
    estimate = estimate_cycles(run.time, run.displacement, run.frequency)
    if estimate.cycles < 1:
        raise SignalMismatchError(
            f"fewer than one full cycle in the displacement (plan: {run.frequency:g} Hz over "
            f"{run.time[-1] - run.time[0]:g} s)",
            file=run.source,
            location=where,
        )
    for label, planned, shown, unit, scale, tolerance in (
        ("frequency", run.frequency, estimate.frequency, "Hz", 1.0, FREQUENCY_TOLERANCE),
        ("amplitude", run.amplitude, estimate.amplitude, "mm", 1e3, AMPLITUDE_TOLERANCE),
    ):
        ratio = shown / planned
        if abs(ratio - 1) > tolerance:
            raise SignalMismatchError(
                f"plan {label} {scale * planned:g} {unit}, but the displacement shows "
                f"{scale * shown:.4g} {unit} (x{ratio:.2f}; tolerance {100 * tolerance:g} %)",
                file=run.source,
                location=where,
            )
    if stroke is not None:
        measured = float(np.max(np.abs(run.displacement)))
        for label, value in (("plan amplitude", run.amplitude), ("displacement", measured)):
            if value > stroke:
                raise StrokeError(
                    f"{label} {1e3 * value:g} mm exceeds the stroke {1e3 * stroke:g} mm "
                    "(usable amplitude about mid-stroke)",
                    file=run.source,
                    location=where,
                )
    warnings = []
    measured_velocity = None if run.velocity_derived else run.velocity
    peak = estimate_peak_velocity(
        run.time, run.displacement, measured_velocity, run.frequency, cycles=estimate
    )
    if abs(peak / run.peak_velocity - 1) > PEAK_VELOCITY_TOLERANCE:
        warnings.append(
            f"{run.name}: measured peak velocity {peak:.4g} m/s differs from the plan "
            f"{run.peak_velocity:g} m/s by more than {100 * PEAK_VELOCITY_TOLERANCE:g} %"
        )
    return warnings


def validate_run(run: Run, stroke: float | None = None) -> list[str]:
    """Apply the signal rules (plan, stroke, signs, clipping) to a run; return its warnings.

    The file-level rules (:func:`check_finite`, :func:`check_time`) run in the
    readers, where line numbers are known.
    """
    warnings = check_plan(run, stroke)
    check_signs(run)
    check_clipping(run)
    return warnings
