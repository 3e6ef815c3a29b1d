"""Candidate rig tests: sine tests (f, v) within the limits of a rig and of the damper.

A candidate is a sine test x(t) = a·sin(2πft) with peak velocity v = 2πf·a. The grid is
log-spaced in frequency and peak velocity. Where a grid point would need more displacement
than the rig or the damper allows (a > the amplitude limit), the test at that frequency
is *amplitude-limited* instead: a = the limit, v = 2πf·a (rounded down, so it stays
inside), once per frequency. Tests whose steady-state peak force exceeds the rig's force
limit are excluded after they are simulated (:mod:`fdident.design.information`).

Command-line forms (each value may carry its own unit; without one it is in the unit
given): ``0.5:25`` (12 log-spaced points), ``0.5:25:20`` (20 points), ``1,2,5,10`` (a list).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from fdident.errors import ConfigError, UnitError
from fdident.plan import SineRun
from fdident.units import to_si

#: Grid points of a range given as ``LO:HI``.
RANGE_POINTS = {"frequency": 12, "velocity": 10}
#: Significant digits of the grid values (rig-friendly numbers in plan.csv).
DIGITS = 3
#: The damper's own stroke is used up to this fraction (the model refuses the end itself).
DAMPER_STROKE_MARGIN = 0.99

_QUANTITY = re.compile(r"^\s*(?P<number>[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)\s*(?P<unit>\S*)\s*$")


def parse_quantity(text: str, unit_si: str, default_unit: str, flag: str) -> float:
    """``"70mm"``, ``"8 kN"``, ``"1.2"`` -> SI value; a bare number is in ``default_unit``.

    Raises
    ------
    ConfigError
        A malformed number or a unit of the wrong dimension, naming ``flag``.
    """
    match = _QUANTITY.match(str(text))
    if not match:
        raise ConfigError(f"{text!r} is not a number with an optional unit", location=flag)
    unit = match["unit"] or default_unit
    try:
        return to_si(float(match["number"]), unit, unit_si)
    except UnitError as exc:
        raise ConfigError(exc.message, location=flag) from None


def parse_grid(text: str, unit_si: str, default_unit: str, flag: str, points: int) -> list[float]:
    """A grid of positive values from ``LO:HI``, ``LO:HI:N`` (log-spaced) or ``A,B,C`` [SI].

    Values are rounded to :data:`DIGITS` significant digits and made unique.
    """
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (2, 3):
            raise ConfigError(f"{text!r} is not LO:HI or LO:HI:N", location=flag)
        low, high = (parse_quantity(p, unit_si, default_unit, flag) for p in parts[:2])
        if len(parts) == 3:
            if not parts[2].strip().isdigit() or int(parts[2]) < 1:
                raise ConfigError(f"point count {parts[2]!r} must be a positive integer",
                                  location=flag)  # fmt: skip
            points = int(parts[2])
        if not 0 < low <= high:
            raise ConfigError(f"{text!r}: need 0 < LO <= HI", location=flag)
        values = np.geomspace(low, high, points) if high > low else np.array([low])
    else:
        values = [parse_quantity(p, unit_si, default_unit, flag) for p in text.split(",")]
        if not all(v > 0 for v in values):
            raise ConfigError(f"{text!r}: every value must be positive", location=flag)
    return sorted({round_significant(float(v)) for v in values})


def round_significant(value: float, digits: int = DIGITS, down: bool = False) -> float:
    """``value`` to ``digits`` significant digits (towards zero with ``down``)."""
    if value == 0:
        return 0.0
    exponent = math.floor(math.log10(abs(value))) - digits + 1
    scaled = value / 10.0**exponent
    scaled = math.floor(scaled + 1e-9) if down else round(scaled)
    return float(f"{scaled * 10.0**exponent:.{digits}g}")


@dataclass(frozen=True)
class RigLimits:
    """What the rig may do, and the candidate grid [SI].

    Attributes
    ----------
    frequencies
        Candidate frequencies [Hz].
    velocities
        Candidate peak velocities [m/s].
    stroke
        Largest displacement amplitude the rig may drive, ±[m] (half its peak-to-peak travel).
    max_force
        Largest peak force the rig may apply [N].
    max_velocity
        Largest peak velocity of the rig [m/s].
    """

    frequencies: tuple[float, ...]
    velocities: tuple[float, ...]
    stroke: float
    max_force: float
    max_velocity: float

    def __post_init__(self):
        for flag, value in (("--stroke", self.stroke), ("--max-force", self.max_force),
                            ("--max-velocity", self.max_velocity)):  # fmt: skip
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be positive, got {value:g} (SI)", location=flag)
        if not self.frequencies or min(self.frequencies) <= 0:
            raise ConfigError("need positive frequencies", location="--frequencies")
        if not self.velocities or min(self.velocities) <= 0:
            raise ConfigError("need positive peak velocities", location="--velocities")
        if min(self.velocities) > self.max_velocity:
            raise ConfigError(
                f"every candidate velocity is above the rig's {self.max_velocity:g} m/s",
                location="--velocities",
            )

    @classmethod
    def parse(cls, frequencies: str, velocities: str, stroke: str, max_force: str,
              max_velocity: str) -> RigLimits:  # fmt: skip
        """From the command-line texts (see the module docstring for the forms)."""
        return cls(
            tuple(parse_grid(frequencies, "Hz", "Hz", "--frequencies",
                             RANGE_POINTS["frequency"])),
            tuple(parse_grid(velocities, "m/s", "m/s", "--velocities",
                             RANGE_POINTS["velocity"])),
            parse_quantity(stroke, "m", "mm", "--stroke"),
            parse_quantity(max_force, "N", "N", "--max-force"),
            parse_quantity(max_velocity, "m/s", "m/s", "--max-velocity"),
        )  # fmt: skip


@dataclass(frozen=True)
class Candidate:
    """One candidate sine test."""

    frequency: float  # [Hz]
    peak_velocity: float  # [m/s]
    amplitude_limited: bool = False

    @property
    def amplitude(self) -> float:
        """Displacement amplitude a = v / (2πf) [m]."""
        return self.peak_velocity / (2 * math.pi * self.frequency)

    @property
    def name(self) -> str:
        return SineRun(self.frequency, self.peak_velocity).name


def candidate_tests(limits: RigLimits, damper_stroke: float) -> list[Candidate]:
    """The candidate grid within the stroke and velocity limits, frequency-major.

    Parameters
    ----------
    limits
        The rig's limits and the grid.
    damper_stroke
        The damper's usable displacement amplitude [m]
        (:func:`fdident.commands.common.stroke_amplitude`).

    Raises
    ------
    ConfigError
        If no candidate is left.
    """
    reach = min(limits.stroke, DAMPER_STROKE_MARGIN * damper_stroke)
    out: list[Candidate] = []
    for f in limits.frequencies:
        at_f = [v for v in limits.velocities if v <= limits.max_velocity]
        free = [v for v in at_f if v / (2 * math.pi * f) <= reach]
        out += [Candidate(f, v) for v in free]
        if len(free) < len(at_f):  # the stroke binds: the largest test at this frequency
            v = round_significant(min(2 * math.pi * f * reach, limits.max_velocity), down=True)
            if v > (free[-1] if free else 0.0):
                out.append(Candidate(f, v, amplitude_limited=True))
    if not out:
        raise ConfigError(
            f"no candidate test within the stroke ±{reach * 1e3:.1f} mm and "
            f"{limits.max_velocity:g} m/s",
            location="--stroke",
        )
    return out
