"""Quarter-car configuration: vehicle (Tab. 2), end stops, tyre law and solver settings.

:func:`load_quarter_car` reads ``configs/qcm_tab2.yaml`` (values with units, converted
to SI once) into a :class:`QuarterCarConfig`; the model that uses it is
:class:`fdident.ride.quarter_car.QuarterCar`, where the end-stop and tyre laws are
written out.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from fdident.errors import ConfigError, FdidentError
from fdident.parameters import read_yaml_mapping
from fdident.units import to_si

TYRE_LAWS = ("linear", "unilateral")
SOLVER_METHODS = ("radau", "cvodes")
#: Default ``radau_tolerance`` per number of stages (SolverSettings.element_tolerance).
RADAU_TOLERANCES = {2: 2.5e-5, 3: 6e-5}


def _check_positive(settings, section: str) -> None:
    """Raise :class:`ConfigError` naming the first field of a dataclass that is not > 0."""
    for field in fields(settings):
        value = getattr(settings, field.name)
        if not (np.isfinite(value) and value > 0):
            raise ConfigError(f"{section}.{field.name} must be positive, got {value}")


@dataclass(frozen=True)
class QuarterCarParameters:
    """Masses and stiffnesses of the quarter car (paper Tab. 2), SI.

    Attributes
    ----------
    body_mass
        Sprung mass M_b [kg] (Tab. 2: 720 kg).
    wheel_mass
        Unsprung mass M_w [kg] (Tab. 2: 30 kg).
    tyre_stiffness
        Tyre vertical stiffness k_t [N/m] (Tab. 2: 200 kN/m).
    spring_stiffness
        Suspension spring stiffness k_s [N/m] (Tab. 2: 15 kN/m).
    gravity
        Gravitational acceleration g, for the static tyre load only [m/s²].
    """

    body_mass: float = 720.0
    wheel_mass: float = 30.0
    tyre_stiffness: float = 200e3
    spring_stiffness: float = 15e3
    gravity: float = 9.81

    def validate(self) -> None:
        """Raise :class:`ConfigError` unless every value is finite and positive."""
        _check_positive(self, "quarter_car")

    @property
    def static_tyre_load(self) -> float:
        """(M_b + M_w)·g [N]."""
        return (self.body_mass + self.wheel_mass) * self.gravity


@dataclass(frozen=True)
class EndStops:
    """Bump and rebound stops: smooth linear springs just inside the damper's stroke.

    Attributes
    ----------
    clearance
        Distance inside each end of the stroke at which a stop starts to act [m].
    stiffness
        Stop stiffness k_stop beyond that point [N/m].
    smoothing
        Width w of the smooth ramp [m]: the stop force is 0 at contact and k_stop·(δ − w/2)
        (before hardening) once δ ≥ w deep.
    hardening
        Progression h [-]: at depth δ the stop gives k_stop·δ·(1 + h·(δ/clearance)²), so
        (1 + h)·k_stop·clearance at the end of the stroke (polyurethane stops stiffen).
    """

    clearance: float = 0.020
    stiffness: float = 2e6
    smoothing: float = 0.0005
    hardening: float = 9.0

    def validate(self) -> None:
        """Raise :class:`ConfigError` for non-positive values."""
        _check_positive(self, "end_stops")


@dataclass(frozen=True)
class SolverSettings:
    """Settings of the quarter-car integrator.

    Attributes
    ----------
    relative_tolerance
        CVODES ``reltol`` [-].
    absolute_tolerance
        CVODES ``abstol``, in state units (m, m/s, MPa, cm³) [-].
    max_steps
        Cap on internal steps per output interval (``max_num_steps``).
    method
        ``"radau"`` (default): the compiled Radau IIA integrator with error control,
        :mod:`fdident.ride.radau_car`; ``"cvodes"``: CVODES with the tolerances above.
    radau_tolerance
        Relative error allowed per Radau element [-]; the absolute one is 1 % of it in
        state units (m, m/s, MPa, cm³), the ratio of the CVODES tolerances. Unset (None,
        the default): :data:`RADAU_TOLERANCES` of ``radau_stages`` (:attr:`element_tolerance`),
        each the loosest on the accuracy ladder of ``benchmarks/bench_qcm.py`` whose largest
        metric and reduction errors over its 18 cases (against CVODES at 1e-10/1e-12) stay
        within those of CVODES at 1e-6/1e-8 (2.5e-4, 0.048 %-points) and, with 3 stages,
        within the 5.2e-5 of the code before elements the transformed Newton does not solve
        were retried shorter: 6e-5 with 3 stages (1.8e-5; 5e-5 gives 3.0e-5, 7e-5 and 8e-5
        6.1e-5, 1e-4 7.2e-5), 2.5e-5 with 2 (1.6e-4; 3e-5 gave 2.5e-4).
    max_step
        Longest Radau element [s].
    radau_stages
        Stages of the Radau IIA elements: 3 (default, order 5, RADAU5's embedded estimate and
        transformed Newton) or 2 (order 3, an embedded order-2 estimate). At their default
        tolerances the 3-stage elements are 9x as accurate over the 18 cases of
        ``benchmarks/bench_qcm.py`` (largest metric error 1.8e-5 against 1.6e-4) in less
        CPU time (0.65x; 0.39 as many elements; README, "Performance") [-].
    """

    relative_tolerance: float = 1e-6
    absolute_tolerance: float = 1e-8
    max_steps: int = 20000
    method: str = "radau"
    radau_tolerance: float | None = None
    max_step: float = 1e-3
    radau_stages: int = 3

    @property
    def element_tolerance(self) -> float:
        """``radau_tolerance``, or if unset the default of ``radau_stages``."""
        if self.radau_tolerance is not None:
            return float(self.radau_tolerance)
        return RADAU_TOLERANCES[self.radau_stages]

    def validate(self) -> None:
        """Raise :class:`ConfigError` for non-numbers, non-positive tolerances or step caps."""
        for key in ("relative_tolerance", "absolute_tolerance", "max_steps", "radau_tolerance",
                    "max_step", "radau_stages"):  # fmt: skip
            value = getattr(self, key)
            if not (value is None and key == "radau_tolerance") and (
                isinstance(value, bool) or not isinstance(value, (int, float))
            ):
                raise ConfigError(f"solver.{key} must be a number, got {value!r}")
        if not (self.relative_tolerance > 0 and self.absolute_tolerance > 0):
            raise ConfigError("solver tolerances must be positive")
        if not (int(self.max_steps) == self.max_steps and self.max_steps > 0):
            raise ConfigError(f"solver.max_steps must be a positive integer, got {self.max_steps}")
        if self.method not in SOLVER_METHODS:
            raise ConfigError(f"solver.method must be one of {SOLVER_METHODS}, got {self.method!r}")
        if not (np.isfinite(self.max_step) and self.max_step > 0):
            raise ConfigError(f"solver.max_step must be positive, got {self.max_step} s")
        if self.radau_stages not in (2, 3):
            raise ConfigError(f"solver.radau_stages must be 2 or 3, got {self.radau_stages!r}")
        tolerance = self.radau_tolerance
        if tolerance is not None and not (np.isfinite(tolerance) and 0 < tolerance < 1):
            raise ConfigError(
                f"solver.radau_tolerance must be in (0, 1), got {self.radau_tolerance}"
            )


@dataclass(frozen=True)
class QuarterCarConfig:
    """Everything in a quarter-car file (``configs/qcm_tab2.yaml``)."""

    vehicle: QuarterCarParameters = QuarterCarParameters()
    end_stops: EndStops = EndStops()
    tyre: str = "linear"
    solver: SolverSettings = SolverSettings()
    source: str = "defaults (Tab. 2)"

    def validate(self) -> None:
        """Check every part; raise :class:`ConfigError` naming the problem."""
        self.vehicle.validate()
        self.end_stops.validate()
        self.solver.validate()
        if self.tyre not in TYRE_LAWS:
            raise ConfigError(f"tyre must be one of {TYRE_LAWS}, got {self.tyre!r}")


# (section, key) -> (dataclass field, SI unit) for the value+unit entries of a QCM file.
_VEHICLE_KEYS = {
    "body_mass": "kg",
    "wheel_mass": "kg",
    "tyre_stiffness": "N/m",
    "spring_stiffness": "N/m",
    "gravity": "m/s^2",
}
_STOP_KEYS = {"clearance": "m", "stiffness": "N/m", "smoothing": "m", "hardening": "-"}
_SOLVER_KEYS = {
    "relative_tolerance",
    "absolute_tolerance",
    "max_steps",
    "method",
    "radau_tolerance",
    "max_step",
    "radau_stages",
}
_TOP_KEYS = {"description", "source", "quarter_car", "end_stops", "tyre", "solver"}


def _quantities(section: Any, allowed: dict[str, str], name: str, path: Path) -> dict[str, float]:
    """Convert a ``{key: {value, unit}}`` section to SI, rejecting unknown keys."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ConfigError(f"'{name}' must be a mapping", file=path, location=f"key {name!r}")
    values = {}
    for key, entry in section.items():
        where = f"key '{name}.{key}'"
        if key not in allowed:
            raise ConfigError(
                f"unknown key {key!r} (expected one of {sorted(allowed)})",
                file=path,
                location=where,
            )
        if not isinstance(entry, dict) or set(entry) - {"value", "unit", "note"}:
            raise ConfigError("entry must be {value: ..., unit: ...}", file=path, location=where)
        raw = entry.get("value")
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(f"value {raw!r} is not a number", file=path, location=where)
        if "unit" not in entry:
            raise ConfigError(f"missing 'unit' (e.g. {allowed[key]!r})", file=path, location=where)
        try:
            values[key] = to_si(float(raw), str(entry["unit"]), allowed[key])
        except FdidentError as exc:
            raise ConfigError(exc.message, file=path, location=where) from None
    return values


def load_quarter_car(path: str | Path) -> QuarterCarConfig:
    """Read a quarter-car file (values with units, converted to SI once).

    Parameters
    ----------
    path
        YAML file with sections ``quarter_car`` (Tab. 2 masses and stiffnesses),
        ``end_stops``, ``tyre`` (``linear`` or ``unilateral``) and ``solver``.

    Raises
    ------
    ConfigError
        Naming the file and key, for unknown keys, missing or incompatible units,
        non-numbers and non-positive values.
    """
    path = Path(path)
    data = read_yaml_mapping(path, error=ConfigError)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r}", file=path, location=f"key {unknown[0]!r}")
    vehicle = _quantities(data.get("quarter_car"), _VEHICLE_KEYS, "quarter_car", path)
    stops = _quantities(data.get("end_stops"), _STOP_KEYS, "end_stops", path)
    solver = data.get("solver") or {}
    if not isinstance(solver, dict) or set(solver) - _SOLVER_KEYS:
        extra = sorted(set(solver) - _SOLVER_KEYS) if isinstance(solver, dict) else solver
        raise ConfigError(f"unknown solver settings {extra}", file=path, location="key 'solver'")
    config = QuarterCarConfig(
        vehicle=QuarterCarParameters(**vehicle),
        end_stops=EndStops(**stops),
        tyre=str(data.get("tyre", "linear")),
        solver=SolverSettings(**solver),
        source=str(path),
    )
    try:
        config.validate()
    except ConfigError as exc:
        raise ConfigError(exc.message, file=path) from None
    return config
