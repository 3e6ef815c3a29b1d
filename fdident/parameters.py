"""Damper parameters: one declaration each, parameter sets, and their YAML form.

Every parameter of the damper model is declared exactly once in :data:`PARAMETERS`
with its key (the paper's symbol written as an identifier), SI unit, default
(Tab. 1 of the paper, with the unit errata of ``docs/model.md`` applied),
physical bounds and meaning. A :class:`ParameterSet` holds SI values only.

YAML form (``configs/paper_tab1.yaml``)::

    parameters:
      A_p: {value: 1017.4, unit: mm^2}
      beta: {value: 17000, unit: bar}
      ...

Loading converts each value to SI once and rejects unknown keys, missing or
unparseable units, units of the wrong dimension and out-of-bounds values, with
an error that names the key and the file.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from fdident.errors import ParameterError, UnitError
from fdident.units import from_si, to_si


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one model parameter.

    Attributes
    ----------
    key
        Identifier used in code and files (the paper's symbol, e.g. ``p_PVR_crack``).
    symbol
        The symbol as printed in the paper (LaTeX-ish), for reports.
    unit
        SI unit of the stored value.
    default
        Default value in SI (Tab. 1, errata applied).
    lower, upper
        Physical bounds in SI (inclusive).
    meaning
        One line: what it is.
    file_unit
        Unit used in files and for the declared numbers (the paper's unit).
    required
        Whether a parameter file must give it (Tab. 1 ones must; parameters
        fdident adds to the paper's model default to a documented value).
    """

    key: str
    symbol: str
    unit: str
    default: float
    lower: float
    upper: float
    meaning: str
    file_unit: str
    required: bool = True


def _p(key, symbol, unit, file_unit, default, lower, upper, meaning, required=True):
    """Declare a parameter; default and bounds are given in ``file_unit`` (the paper's)."""

    def si(x: float) -> float:
        return to_si(float(x), file_unit, unit)

    return ParameterSpec(
        key, symbol, unit, si(default), si(lower), si(upper), meaning, file_unit, required
    )


_A, _P, _G, _V = "m^2", "Pa", "m^3/s/Pa", "m^3"

#: Every parameter of the damper model, in the order of the model's parameter vector.
#: Columns: key, paper symbol, SI unit, file unit, default, lower, upper (file unit), meaning.
# fmt: off
PARAMETERS: tuple[ParameterSpec, ...] = (
    # Damper and oil (Tab. 1, first block)
    _p("A_p", "A_p", _A, "mm^2", 1017.4, 10, 1e4, "piston area"),
    _p("A_pr", "A_pr", _A, "mm^2", 254.3, 1, 5e3, "piston-rod cross-section area"),
    _p("p_g0", "p_g0", _P, "MPa", 0.6, 0.01, 10, "static gas pressure (absolute)"),
    _p("V_g0", "V_g0", _V, "m^3", 0.02, 1e-7, 1, "static gas volume (Tab. 1 prints 0.02 m³)"),
    _p("n", "n", "-", "-", 1.4, 1.0, 1.67, "polytropic (adiabatic) index of the gas"),
    _p("beta", "β", _P, "bar", 17000, 1000, 50000, "oil bulk modulus (Tab. 1 prints Pa)"),
    _p("rho", "ρ", "kg/m^3", "kg/m^3", 850, 600, 1200, "oil density"),
    _p("V_r0", "V_r0", _V, "dm^3", 0.06, 1e-3, 10, "rebound-chamber volume at mid-stroke"),
    _p("V_c0", "V_c0", _V, "dm^3", 0.08, 1e-3, 10, "compression-chamber volume at mid-stroke"),
    # Piston valve
    _p("A_PVO", "A_PVO", _A, "mm^2", 2.2, 0, 100, "piston-valve constant orifice area"),
    _p("c_PVO", "c_PVO", "-", "-", 0.99, 0.05, 1.0, "piston-orifice discharge coefficient"),
    _p("g_PVR", "g_PVR", _G, "m^3/s/MPa", 3.8e-4, 0, 0.1, "piston rebound relief slope"),
    _p("g_PVC", "g_PVC", _G, "m^3/s/MPa", 1.3e-3, 0, 0.1, "piston compression relief slope"),
    _p("p_PVR_crack", "p_PVR-crack", _P, "MPa", 1.52, 0, 20, "piston rebound cracking Δp"),
    _p("p_PVC_crack", "p_PVC-crack", _P, "MPa", 0.12, 0, 20, "piston compression cracking Δp"),
    # Base valve
    _p("A_BVO", "A_BVO", _A, "mm^2", 0.5, 0, 100, "base-valve constant orifice area"),
    _p("c_BVO", "c_BVO", "-", "-", 0.93, 0.05, 1.0, "base-orifice discharge coefficient"),
    _p("g_BVR", "g_BVR", _G, "m^3/s/MPa", 1.7e-3, 0, 0.1, "base rebound (intake) relief slope"),
    _p("g_BVC", "g_BVC", _G, "m^3/s/MPa", 2.7e-4, 0, 0.1, "base compression relief slope"),
    _p("p_BVR_crack", "p_BVR-crack", _P, "MPa", 0.0, 0, 20, "base rebound (intake) cracking Δp"),
    _p("p_BVC_crack", "p_BVC-crack", _P, "MPa", 1.0, 0, 20, "base compression cracking Δp"),
    # FD valve and accumulator
    _p("A_CO", "A_CO", _A, "mm^2", 0.16, 1e-3, 100, "control-orifice area (Tab. 1 prints mm³)"),
    _p("F_0a", "F_0a", "N", "N", 150, 0, 1e4, "accumulator spring preload force"),
    _p("A_a", "A_a", _A, "mm^2", 397, 1, 1e4, "accumulator piston area"),
    _p("k_a", "k_a", "N/m", "N/mm", 950, 0.1, 1e6, "accumulator spring stiffness"),
    _p("c_CO", "c_CO", "-", "-", 0.7, 0.05, 1.0, "control-orifice discharge coefficient"),
    _p("c_FD", "c_FD", "-", "-", 0.7, 0.05, 1.0, "FD-valve discharge coefficient"),
    _p("A_FDmax", "A_FDmax", _A, "mm^2", 5.6, 0, 100, "FD-valve area at full opening"),
    _p("p_FD_crack", "p_FD-crack", _P, "MPa", 0.7, 0, 20, "FD-valve spring pre-tension Δp"),
    _p("p_max", "p_max", _P, "MPa", 0.25, 1e-3, 20, "FD pilot Δp from cracking to full opening"),
    # Added by fdident, not in Tab. 1 (docs/model.md)
    _p("V_a0", "V_a0", _V, "cm^3", 10.0, 1e-3, 100,
       "accumulator dead volume while its piston sits on the preload stop", required=False),
    # Seal friction, used only with the model option friction=coulomb (docs/model.md)
    _p("F_c", "F_c", "N", "N", 20.0, 0, 1000,
       "seal (Coulomb) friction force while sliding; friction=coulomb only", required=False),
    _p("v_s", "v_s", "m/s", "mm/s", 5.0, 0.01, 1000,
       "seal friction smoothing velocity: F_c·tanh(1) = 0.76·F_c at v_s; friction=coulomb only",
       required=False),
    _p("c_v", "c_v", "N*s/m", "N*s/m", 50.0, 0, 1e4,
       "seal viscous friction coefficient; friction=coulomb only", required=False),
)
# fmt: on

SPECS: dict[str, ParameterSpec] = {spec.key: spec for spec in PARAMETERS}
NAMES: tuple[str, ...] = tuple(SPECS)

_TOP_LEVEL_KEYS = {"parameters", "description", "source", "converged", "fit", "provenance"}
_TOP_LEVEL_KEYS |= {"groups", "conditions"}  # of a fit with groups: fdident.parameter_groups
_ENTRY_KEYS = {"value", "unit", "std_error", "ci95", "method", "intervals", "free", "note", "start"}


def spec(key: str) -> ParameterSpec:
    """The declaration of parameter ``key`` (raises :class:`ParameterError` if unknown)."""
    try:
        return SPECS[key]
    except KeyError:
        raise ParameterError(f"unknown parameter {key!r}", location=f"key {key!r}") from None


def check_value(key: str, value: float, file: object = None) -> float:
    """Check one SI value against its declared bounds and return it as a float."""
    s = spec(key)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f"value {value!r} is not a number", file=file, location=f"key {key!r}"
        ) from None
    if not math.isfinite(number) or not s.lower <= number <= s.upper:
        raise ParameterError(
            f"{number:g} {s.unit} is outside the physical bounds [{s.lower:g}, {s.upper:g}] "
            f"{s.unit} ({s.meaning})",
            file=file,
            location=f"key {key!r}",
        )
    return number


class ParameterSet(Mapping[str, float]):
    """A complete set of damper parameter values in SI, keyed as :data:`PARAMETERS`.

    Immutable; use :meth:`replace` to derive a changed set.
    """

    def __init__(self, values: Mapping[str, float] | None = None, *, source: str | None = None):
        merged = {s.key: s.default for s in PARAMETERS}
        for key, value in (values or {}).items():
            merged[key] = check_value(key, value, source)
        self._values = merged
        self.source = source

    @classmethod
    def default(cls) -> ParameterSet:
        """Tab. 1 of the paper with the unit errata applied (see ``docs/model.md``)."""
        return cls(source="Tab. 1 (defaults)")

    def __getitem__(self, key: str) -> float:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(NAMES)

    def __len__(self) -> int:
        return len(NAMES)

    def __repr__(self) -> str:
        return f"ParameterSet(source={self.source!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ParameterSet) and self._values == other._values

    __hash__ = None  # type: ignore[assignment]

    def replace(self, **changes: float) -> ParameterSet:
        """A copy with some values changed (SI)."""
        return ParameterSet({**self._values, **changes}, source=self.source)

    def vector(self) -> list[float]:
        """Values in the order of :data:`PARAMETERS` (the model's parameter vector)."""
        return [self._values[k] for k in NAMES]

    @classmethod
    def from_vector(cls, values, source: str | None = None) -> ParameterSet:
        return cls(dict(zip(NAMES, (float(v) for v in values), strict=True)), source=source)


# YAML ----------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """The safe loader with YAML 1.2's floats: ``1e-4`` and ``2E5`` are numbers (YAML 1.1,
    PyYAML's default, needs a dot in the mantissa and reads them as text)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def read_yaml_mapping(path: str | Path, error=ParameterError) -> dict[str, Any]:
    """Read a YAML file whose top level must be a mapping (floats as YAML 1.2 writes them)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error("file not found", file=path) from None
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte {exc.start})", file=path) from None
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        raise error(
            f"invalid YAML: {getattr(exc, 'problem', exc)}", file=path, location=where
        ) from None
    if not isinstance(data, dict):
        raise error("top level must be a mapping", file=path)
    return data


def parse_parameters(entries: Any, file: object = None) -> dict[str, float]:
    """Convert a ``{key: {value, unit}}`` mapping to SI values, checking everything."""
    if not isinstance(entries, dict):
        raise ParameterError(
            "'parameters' must be a mapping", file=file, location="key 'parameters'"
        )
    values: dict[str, float] = {}
    for key, entry in entries.items():
        where = f"key {key!r}"
        if key not in SPECS:
            raise ParameterError(f"unknown parameter {key!r}", file=file, location=where)
        s = SPECS[key]
        if not isinstance(entry, dict):
            raise ParameterError(
                "entry must be a mapping {value: ..., unit: ...}", file=file, location=where
            )
        unknown = set(entry) - _ENTRY_KEYS
        if unknown:
            raise ParameterError(f"unknown entry keys {sorted(unknown)}", file=file, location=where)
        if "value" not in entry:
            raise ParameterError("missing 'value'", file=file, location=where)
        if "unit" not in entry or entry["unit"] is None:
            raise ParameterError(
                f"missing 'unit' (expected e.g. {s.file_unit!r})", file=file, location=where
            )
        raw = entry["value"]
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ParameterError(f"value {raw!r} is not a number", file=file, location=where)
        try:
            si_value = to_si(float(raw), str(entry["unit"]), s.unit)
        except UnitError as exc:
            raise ParameterError(exc.message, file=file, location=where) from None
        values[key] = check_value(key, si_value, file)
    return values


def load_parameters(path: str | Path) -> ParameterSet:
    """Load a parameter YAML file (converted to SI once) into a :class:`ParameterSet`.

    Raises
    ------
    ParameterError
        Naming the file and key, for unknown keys, missing, unparseable or
        incompatible units, non-numbers and out-of-bounds values, and missing
        required parameters.
    """
    path = Path(path)
    data = read_yaml_mapping(path)
    unknown = set(data) - _TOP_LEVEL_KEYS
    if unknown:
        raise ParameterError(f"unknown top-level keys {sorted(unknown)}", file=path)
    if "parameters" not in data:
        raise ParameterError("missing 'parameters' mapping", file=path)
    values = parse_parameters(data["parameters"], path)
    missing = [s.key for s in PARAMETERS if s.required and s.key not in values]
    if missing:
        raise ParameterError(f"missing parameters {missing}", file=path)
    return ParameterSet(values, source=str(path))


def parameter_entry(key: str, value: float) -> dict[str, Any]:
    """The YAML entry for one SI value, in the file unit when that round-trips exactly."""
    s = SPECS[key]
    shown = from_si(value, s.file_unit)
    if to_si(shown, s.file_unit, s.unit) == value:
        return {"value": shown, "unit": s.file_unit}
    return {"value": value, "unit": s.unit}


def parameters_document(params: ParameterSet, **extra: Any) -> dict[str, Any]:
    """The YAML document for a parameter set; ``extra`` top-level keys are added first."""
    doc: dict[str, Any] = dict(extra)
    doc["parameters"] = {key: parameter_entry(key, params[key]) for key in NAMES}
    return doc


class _Dumper(yaml.SafeDumper):
    """Safe YAML dumper that writes each parameter entry on one line."""


def _represent_dict(dumper: yaml.SafeDumper, data: dict) -> yaml.Node:
    flow = "value" in data and all(not isinstance(v, dict) for v in data.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data, flow_style=flow)


_Dumper.add_representer(dict, _represent_dict)


def write_yaml(path: str | Path, document: dict[str, Any], header: str = "") -> Path:
    """Write a YAML document atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    body = yaml.dump(document, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=100)
    tmp.write_text(header + body, encoding="utf-8")
    tmp.replace(path)
    return path


def save_parameters(params: ParameterSet, path: str | Path, header: str = "") -> Path:
    """Write a parameter set to YAML; :func:`load_parameters` reads it back exactly."""
    return write_yaml(path, parameters_document(params), header)
