"""Reader of ``conditions.csv``: what differs between the runs of a data set besides the motion.

A test programme runs one damper at several settings (clicker positions, shim stacks, coil
currents) and gas charges. ``conditions.csv`` beside the runs says which run was made under
which condition::

    run,group,p_g0 [psi],T_oil [°C]
    f2Hz_v0.05mps,click_12,100,25
    f2Hz_v0.15mps,click_12,150,25
    ...

Columns
-------
``run``
    The run's name: its file stem (``f2Hz_v0.05mps`` for ``f2Hz_v0.05mps.csv``). Required;
    every run of the folder has exactly one row, and every row names a run of the folder.
``group``
    Optional: the name of the setting the run was made at (``click_12``, ``0.5A``,
    ``shim_24``). ``fdident fit --per-group NAMES`` fits each of NAMES once per group.
``NAME [unit]`` with NAME a parameter key of :data:`fdident.parameters.PARAMETERS`
    Sets that parameter for that run (``p_g0 [psi]``). The unit is converted once, on load,
    with :mod:`fdident.units`; the value must lie within the parameter's declared bounds.
    Such a parameter is fixed per run: it cannot also be free in the fit.
any other ``NAME [unit]``
    A recorded quantity that is not a model parameter (oil temperature ``T_oil [°C]``, coil
    current ``I [A]``): its values are kept as written, in the unit written, and carried
    into the fit's report and ``fitted.yaml`` (per run, and per group where a group holds
    one value); they never enter the model. Its unit must be one no damper parameter has:
    a column whose unit :mod:`fdident.units` reads as an area, a pressure, a pure number or
    any other dimension of a parameter, but whose name is no parameter key, is a misspelt
    parameter (``A_BV0 [mm^2]``) and refused. A pure count is written with a unit such as
    ``[clicks]``.

Every other form is an error, raised as :class:`fdident.errors.ConditionsError` naming the
file and the line (or the column): a run of the folder without a row, a row for a run that
is not in the folder, a run twice, an unknown parameter column, a unit that does not
convert, a value that is not a number or is out of bounds, a column without a unit, a blank
group cell. Readers never fit: the checks that involve the fit's free parameters are
:meth:`Conditions.check_fit`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from fdident.errors import ConditionsError, UnitError
from fdident.parameters import NAMES, SPECS
from fdident.rig.csvfile import read_table
from fdident.units import parse_unit, to_si

CONDITIONS_FILE = "conditions.csv"
RESERVED = ("run", "group")

_CELL = re.compile(r"^(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?$")


@dataclass(frozen=True)
class Conditions:
    """The conditions of a data set's runs, in SI where they set a parameter.

    Attributes
    ----------
    path
        The ``conditions.csv`` they were read from.
    runs
        Run names in table order.
    groups
        Run -> group name, or None without a ``group`` column.
    parameters
        Parameter key -> {run: SI value} for each parameter column.
    parameter_units
        Parameter key -> the unit written in the header.
    recorded
        Column name -> {run: value as written (float, or text)} for the columns that are
        not parameters.
    recorded_units
        Column name -> unit as written.
    lines
        Run -> its line in the file.
    """

    path: Path
    runs: tuple[str, ...]
    groups: dict[str, str] | None
    parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    parameter_units: dict[str, str] = field(default_factory=dict)
    recorded: dict[str, dict[str, float | str]] = field(default_factory=dict)
    recorded_units: dict[str, str] = field(default_factory=dict)
    lines: dict[str, int] = field(default_factory=dict)

    @property
    def group_names(self) -> list[str]:
        """The groups in the order they first appear in the table (empty without groups)."""
        if self.groups is None:
            return []
        return list(dict.fromkeys(self.groups[run] for run in self.runs))

    def group_of(self, run: str) -> str | None:
        return None if self.groups is None else self.groups[run]

    def runs_of(self, group: str) -> list[str]:
        """The runs of ``group``; a group that no run has is a :class:`ConditionsError`."""
        runs = [run for run in self.runs if self.group_of(run) == group]
        if not runs:
            known = ", ".join(self.group_names) or "none: no group column"
            raise ConditionsError(f"group {group!r} has no run (groups: {known})",
                                  file=self.path, location="column 'group'")  # fmt: skip
        return runs

    def values_for(self, run: str) -> dict[str, float]:
        """The parameter values [SI] the table sets for ``run``."""
        return {key: column[run] for key, column in self.parameters.items()}

    def recorded_for(self, group: str) -> dict[str, float | str]:
        """The recorded quantities that are the same for every run of ``group``."""
        runs = self.runs_of(group)
        out = {}
        for name, column in self.recorded.items():
            values = {column[run] for run in runs}
            if len(values) == 1:
                out[name] = values.pop()
        return out

    def check_fit(self, free: list[str], per_group: list[str]) -> None:
        """Refuse a fit that contradicts the table.

        Raises
        ------
        ConditionsError
            A parameter both free (``--free`` or ``--per-group``) and set by a column; a
            ``--per-group`` parameter without a ``group`` column.
        """
        for name in [*free, *per_group]:
            if name in self.parameters:
                raise ConditionsError(
                    f"{name} is set per run by this column and cannot also be fitted "
                    f"(--free / --per-group); drop one of them",
                    file=self.path,
                    location=f"column '{name} [{self.parameter_units[name]}]'",
                )
        if per_group and self.groups is None:
            raise ConditionsError(
                f"--per-group {','.join(per_group)} needs a 'group' column naming each run's "
                "setting",
                file=self.path,
                location="header",
            )

    def describe(self) -> str:
        """One line: how many runs, groups and which columns."""
        parts = [f"{len(self.runs)} runs"]
        if self.groups is not None:
            parts.append(f"{len(self.group_names)} groups ({', '.join(self.group_names)})")
        if self.parameters:
            parts.append("per run: " + ", ".join(self.parameters))
        if self.recorded:
            parts.append("recorded: " + ", ".join(self.recorded))
        return f"{self.path}: " + "; ".join(parts)


def read_conditions(path: str | Path, run_names) -> Conditions:
    """Read and check ``conditions.csv`` against the runs of its data set.

    Parameters
    ----------
    path
        The ``conditions.csv`` file.
    run_names
        The names (file stems) of every run of the data set.

    Raises
    ------
    ConditionsError
        Naming the file and the line or column (module docstring).
    """
    path = Path(path)
    table = read_table(path)
    names = list(run_names)
    columns: list[tuple[int, str, str | None]] = []
    seen: set[str] = set()
    for i, cell in enumerate(table.header):
        match = _CELL.match(cell.text.strip())
        name = match["name"].strip() if match else cell.text.strip()
        unit = None if match is None or match["unit"] is None else match["unit"].strip()
        where = f"column {cell.text!r}"
        if name in seen:
            raise ConditionsError(f"column {name!r} appears twice", file=path, location=where)
        seen.add(name)
        columns.append((i, name, unit))
    if "run" not in seen:
        have = [cell.text for cell in table.header]
        raise ConditionsError(f"no 'run' column (the header has {have})", file=path,
                              location="header")  # fmt: skip
    index = {name: i for i, name, _ in columns}
    run_cells = [row[index["run"]] for row in table.rows]
    lines: dict[str, int] = {}
    known = set(names)
    for run, line in zip(run_cells, table.lines, strict=True):
        where = f"line {line}"
        if not run:
            raise ConditionsError("blank 'run' cell", file=path, location=where)
        if run in lines:
            raise ConditionsError(f"run {run!r} appears twice (first on line {lines[run]})",
                                  file=path, location=where)  # fmt: skip
        if run not in known:
            raise ConditionsError(
                f"run {run!r} is not a run of the data set (a 'run' is a run file's stem)",
                file=path,
                location=where,
            )
        lines[run] = line
    missing = [run for run in names if run not in lines]
    if missing:
        raise ConditionsError(
            f"runs of the data set without a row: {missing} (every run needs one)",
            file=path,
            location="column 'run'",
        )
    groups = None
    if "group" in index:
        groups = {}
        for run, row, line in zip(run_cells, table.rows, table.lines, strict=True):
            if not row[index["group"]]:
                raise ConditionsError(f"run {run!r} has a blank group (a group with no name)",
                                      file=path, location=f"line {line}")  # fmt: skip
            groups[run] = row[index["group"]]
    parameters, parameter_units, recorded, recorded_units = {}, {}, {}, {}
    for i, name, unit in columns:
        if name in RESERVED:
            continue
        where = f"column {table.header[i].text!r}"
        if not unit:
            raise ConditionsError(f"column {name!r} has no unit; write it as '{name} [unit]'",
                                  file=path, location=where)  # fmt: skip
        cells = [row[i] for row in table.rows]
        if name in SPECS:
            parameters[name] = _parameter_column(path, name, unit, cells, run_cells, table.lines)
            parameter_units[name] = unit
        else:
            _check_not_a_parameter(path, name, unit, where)
            recorded[name] = {run: _value(cell) for run, cell in zip(run_cells, cells, strict=True)}
            recorded_units[name] = unit
    order = tuple(run_cells)
    return Conditions(path, order, groups, parameters, parameter_units, recorded, recorded_units,
                      lines)  # fmt: skip


def find_conditions(folder: str | Path, run_names) -> Conditions | None:
    """``conditions.csv`` of a data folder read against its runs, or None if it has none."""
    path = Path(folder) / CONDITIONS_FILE
    return read_conditions(path, run_names) if path.is_file() else None


def _parameter_column(path, name, unit, cells, runs, lines) -> dict[str, float]:
    spec = SPECS[name]
    column = f"column '{name} [{unit}]'"
    try:
        to_si(1.0, unit, spec.unit)
    except UnitError as exc:
        raise ConditionsError(f"{exc.message} (the unit of {name}, {spec.meaning})",
                              file=path, location=column) from None  # fmt: skip
    values = {}
    for run, cell, line in zip(runs, cells, lines, strict=True):
        where = f"line {line}, {column}"
        try:
            value = to_si(float(cell), unit, spec.unit)
        except ValueError:
            raise ConditionsError(f"value {cell!r} is not a number", file=path,
                                  location=where) from None  # fmt: skip
        if not math.isfinite(value) or not spec.lower <= value <= spec.upper:
            raise ConditionsError(
                f"{cell} {unit} is outside the bounds of {name} [{spec.lower:g}, "
                f"{spec.upper:g}] {spec.unit}",
                file=path,
                location=where,
            )
        values[run] = value
    return values


def _check_not_a_parameter(path, name, unit, where) -> None:
    """A column that is no parameter must have a unit no parameter has (module docstring)."""
    try:
        parsed = parse_unit(unit)
    except UnitError:
        return  # °C, A, clicks: no parameter's unit
    for key in NAMES:
        if parse_unit(SPECS[key].unit).compatible(parsed):
            raise ConditionsError(
                f"unknown parameter column {name!r}: no parameter has this key, and its unit "
                f"{unit!r} is that of a parameter (e.g. {key}); parameter keys are those of "
                "fdident.parameters (a recorded quantity needs a unit no parameter has)",
                file=path,
                location=where,
            )


def _value(cell: str) -> float | str:
    try:
        return float(cell)
    except ValueError:
        return cell
