"""Rig test plans: sine tests by frequency and peak velocity (paper Tab. 3).

A plan YAML (``configs/tab3_plan.yaml``) gives the frequencies and peak
velocities of a full-factorial sine test; the displacement amplitude of each
run follows as a = v / (2π f).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from fdident.errors import ConfigError, UnitError
from fdident.parameters import read_yaml_mapping
from fdident.units import to_si


@dataclass(frozen=True)
class SineRun:
    """One sine test: x(t) = a·sin(2π f t)."""

    frequency: float  # [Hz]
    peak_velocity: float  # [m/s]

    @property
    def amplitude(self) -> float:
        """Displacement amplitude a = v / (2π f) [m]."""
        return self.peak_velocity / (2 * math.pi * self.frequency)

    @property
    def name(self) -> str:
        return f"f{self.frequency:g}Hz_v{self.peak_velocity:g}mps"


@dataclass(frozen=True)
class TestPlan:
    """A set of sine runs, in the order they are to be run (velocity-major as Tab. 3)."""

    __test__ = False  # not a pytest test class

    name: str
    runs: tuple[SineRun, ...]

    @classmethod
    def grid(cls, frequencies, peak_velocities, name: str = "plan") -> TestPlan:
        runs = tuple(SineRun(float(f), float(v)) for v in peak_velocities for f in frequencies)
        return cls(name, runs)

    @property
    def frequencies(self) -> list[float]:
        return sorted({r.frequency for r in self.runs})

    @property
    def peak_velocities(self) -> list[float]:
        return sorted({r.peak_velocity for r in self.runs})


def _positive_list(data: dict, key: str, unit_si: str, path: Path) -> list[float]:
    entry = data.get(key)
    if not isinstance(entry, dict) or "value" not in entry or "unit" not in entry:
        raise ConfigError(
            f"expected {key}: {{value: [...], unit: ...}}", file=path, location=f"key {key!r}"
        )
    values = entry["value"]
    if not isinstance(values, list) or not values:
        raise ConfigError("value must be a non-empty list", file=path, location=f"key {key!r}")
    out = []
    for i, value in enumerate(values):
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise ConfigError(
                f"entry {i} ({value!r}) must be a positive number",
                file=path,
                location=f"key {key!r}",
            )
        try:
            out.append(to_si(float(value), str(entry["unit"]), unit_si))
        except UnitError as exc:
            raise ConfigError(exc.message, file=path, location=f"key {key!r}") from None
    return out


def load_plan(path: str | Path) -> TestPlan:
    """Load a plan YAML with ``frequencies`` and ``peak_velocities`` (value + unit)."""
    path = Path(path)
    data = read_yaml_mapping(path, error=ConfigError)
    unknown = set(data) - {"name", "description", "frequencies", "peak_velocities"}
    if unknown:
        raise ConfigError(f"unknown keys {sorted(unknown)}", file=path)
    frequencies = _positive_list(data, "frequencies", "Hz", path)
    velocities = _positive_list(data, "peak_velocities", "m/s", path)
    return TestPlan.grid(frequencies, velocities, name=str(data.get("name", path.stem)))
