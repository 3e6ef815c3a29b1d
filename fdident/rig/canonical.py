"""Reader of the canonical rig CSV folder (the form every fdident data set is kept in).

Layout of a measurement folder::

    plan.csv       file,frequency [Hz],peak_velocity [m/s],amplitude [mm]
    <run>.csv      time [s],displacement [mm],velocity [m/s],force [N]   (one per plan row)
    README.md      provenance, rig, sampling, sign convention, force kind
    dataset.yaml   optional metadata (fdident.rig.dataset); absent: rebound-positive, damping

Notes
-----
- Column names are matched case-insensitively against the alias table shared
  with the run-table reader (:data:`fdident.rig.csvfile.CHANNEL_ALIASES`):
  ``position``, ``stroke``, ``disp`` or ``x`` for the displacement, ``load`` for
  the force, ``t`` for time, ``v`` for velocity. ``dataset.yaml`` may map other
  names with a ``columns:`` key.
- Units are read from the header brackets and converted once with
  :mod:`fdident.units`: any unit of the right dimension is accepted (m, mm; N,
  kN; m/s, mm/s; s, ms ...). A column without a unit is an error.
- Files without a header are read by position when ``dataset.yaml`` gives a positional
  ``columns:`` map (position -> channel and unit; :mod:`fdident.rig.dataset`).
- ``velocity`` is optional; without it the velocity is derived from the
  displacement (:func:`fdident.rig.signals.derive_velocity`).
- Extra columns are ignored with a warning. Blank lines are skipped; a UTF-8
  byte-order mark is accepted.
- CSV files in the folder that the plan does not name are ignored with a
  warning (``run_details.csv`` and similar side tables are expected).
- The sign convention and force kind of the files come from ``dataset.yaml``
  and are converted once, in :func:`fdident.rig.build.build_run`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdident.errors import PlanError, TraceError
from fdident.rig.build import PlanEntry, assemble, raw_run
from fdident.rig.conditions import CONDITIONS_FILE
from fdident.rig.csvfile import (
    ColumnSpec,
    Table,
    channel_specs,
    check_mapped_columns,
    ignored_columns,
    locate_columns,
    numeric_column,
    read_positional_table,
    read_table,
    text_column,
)
from fdident.rig.dataset import DatasetMeta, load_dataset_meta
from fdident.rig.traces import Traces

#: Canonical channel -> accepted source names, SI unit, required (the shared alias table).
COLUMNS: dict[str, ColumnSpec] = channel_specs()

#: Columns of ``plan.csv``.
PLAN_COLUMNS: dict[str, ColumnSpec] = {
    "file": ColumnSpec(("file",), None),
    "frequency": ColumnSpec(("frequency",), "Hz"),
    "peak_velocity": ColumnSpec(("peak_velocity",), "m/s"),
    "amplitude": ColumnSpec(("amplitude",), "m"),
}

#: Units written by :func:`fdident.rig.write_measurements`, and the canonical header.
HEADER_UNITS = {"time": "s", "displacement": "mm", "velocity": "m/s", "force": "N"}
PLAN_UNITS = {"frequency": "Hz", "peak_velocity": "m/s", "amplitude": "mm"}

PLAN_FILE = "plan.csv"
DATASET_FILE = "dataset.yaml"
README_FILE = "README.md"


def plan_entries(table: Table, key_column: str, columns: dict[str, ColumnSpec]) -> dict:
    """Plan rows keyed by ``key_column``, values :class:`PlanEntry` and their line numbers.

    Raises
    ------
    PlanError
        A key appears twice, or a frequency, peak velocity or amplitude is not > 0.
    """
    index = locate_columns(table, columns)
    keys = text_column(table, index[key_column])
    values = {
        key: numeric_column(table, index[key], spec.si_unit)
        for key, spec in columns.items()
        if key != key_column
    }
    entries: dict[str, tuple[PlanEntry, int]] = {}
    for row, (key, line) in enumerate(zip(keys, table.lines, strict=True)):
        if key in entries:
            raise PlanError(
                f"{key_column} {key!r} appears twice (first on line {entries[key][1]})",
                file=table.path,
                location=f"line {line}",
            )
        entry = PlanEntry(
            float(values["frequency"][row]),
            float(values["peak_velocity"][row]),
            float(values["amplitude"][row]),
        )
        for field, value in vars(entry).items():
            if not (np.isfinite(value) and value > 0):
                raise PlanError(
                    f"{field} must be a positive number, got {value!r}",
                    file=table.path,
                    location=f"line {line}",
                )
        entries[key] = (entry, line)
    return entries


def readme_provenance(folder: Path) -> str | None:
    """First non-empty line of the folder's README.md (without '#'), or None."""
    readme = folder / README_FILE
    if not readme.is_file():
        return None
    for line in readme.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.strip():
            return line.strip().lstrip("#").strip()
    return None


def read_dataset_meta(folder: Path) -> DatasetMeta:
    """The folder's ``dataset.yaml``, or the defaults (rebound-positive, damping force)."""
    path = folder / DATASET_FILE
    return load_dataset_meta(path) if path.is_file() else DatasetMeta()


def read_measurements(folder: str | Path, *, stroke: float | None = None) -> Traces:
    """Read and validate a canonical measurement folder.

    Parameters
    ----------
    folder
        The folder holding ``plan.csv``, the run CSVs, ``README.md`` and an
        optional ``dataset.yaml``.
    stroke
        Usable displacement amplitude about mid-stroke [m]; runs beyond it are
        rejected. Overrides ``stroke`` in ``dataset.yaml``.

    Returns
    -------
    Traces
        SI, rebound-positive, damping force (gas force removed if declared).

    Raises
    ------
    TraceError
        Or one of its subclasses (MissingColumnError, TimeAxisError, NonFiniteError,
        PlanError, SignalMismatchError, ClippedSignalError, SignConventionError,
        EmptyFileError, EncodingError, RowError), UnitError, ConfigError
        (dataset.yaml, including its ``columns:`` map) or StrokeError, naming the
        file, run and line, column or key. A column named by the ``columns:`` map
        but absent from a file is a MissingColumnError naming the file and the key.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise TraceError("measurement folder not found", file=folder)
    plan_path = folder / PLAN_FILE
    if not plan_path.is_file():
        raise PlanError(f"no {PLAN_FILE} in the measurement folder", file=folder)
    meta = read_dataset_meta(folder)
    entries = plan_entries(read_table(plan_path), "file", PLAN_COLUMNS)
    columns = channel_specs(meta.columns)
    warnings: list[str] = []
    raws = []
    for file_name, (entry, line) in entries.items():
        path = folder / file_name
        if not path.is_file():
            raise PlanError(
                f"plan names {file_name!r}, which is not in the folder",
                file=plan_path,
                location=f"line {line}",
            )
        if meta.positions:  # files without a header, columns by position (dataset.yaml)
            table = read_positional_table(path, meta.positions, folder / DATASET_FILE)
        else:
            table = read_table(path)
        if meta.columns:
            check_mapped_columns(table, meta.columns, folder / DATASET_FILE)
        raw, index = raw_run(table, Path(file_name).stem, columns)
        extra = ignored_columns(table, index)
        if extra:
            warnings.append(f"{path}: ignored columns {extra}")
        raws.append((raw, entry))
    unplanned = sorted(
        p.name
        for p in folder.glob("*.csv")
        if p.name not in (PLAN_FILE, CONDITIONS_FILE) and p.name not in entries
    )
    if unplanned:
        warnings.append(f"{folder}: CSV files not in the plan, ignored: {unplanned}")
    metadata = {
        "format": "canonical",
        "source": str(folder),
        "provenance_line": readme_provenance(folder),
    }
    if metadata["provenance_line"] is None:
        warnings.append(f"{folder}: no {README_FILE} (provenance unknown)")
    return assemble(
        raws,
        meta,
        name=meta.name or folder.name,
        metadata=metadata,
        warnings=warnings,
        stroke=stroke,
    )
