"""Reader of the loose dialect: one CSV export holding every run, told apart by a ``run`` column.

Typical of rig software that exports a whole test sequence at once::

    run,time [s],position [mm],force [kN],frequency [Hz],peak_velocity [m/s],amplitude [mm]
    r01,0.000,0.00,0.012,1.0,0.05,7.96
    ...

Notes
-----
- Column names are matched case-insensitively against :data:`COLUMNS`, whose
  channels come from the alias table shared with the canonical folder reader
  (:data:`fdident.rig.csvfile.CHANNEL_ALIASES`: e.g. ``position``, ``stroke``,
  ``disp`` or ``x`` for displacement, ``t`` for time, ``load`` for force);
  units may be written ``name [unit]`` or ``name (unit)``. A ``columns:`` map in
  the ``dataset=`` YAML renames further channels.
- The plan comes either from per-row ``frequency``/``peak_velocity``/``amplitude``
  columns (which must be constant within a run) or from a separate plan CSV
  (``run,frequency [Hz],peak_velocity [m/s],amplitude [mm]``; ``file`` is
  accepted for ``run``) given as ``plan=``. Not both.
- Rows of one run must be contiguous; the time axis of each run is checked on
  its own (it may restart at zero per run).
- Metadata (sign convention, force kind, gas force, synthetic) is given by an
  explicit ``dataset=`` YAML file in the ``dataset.yaml`` form; none means
  rebound-positive damping force.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdident.errors import PlanError
from fdident.rig.build import PlanEntry, assemble, raw_run
from fdident.rig.csvfile import (
    ColumnSpec,
    Table,
    channel_specs,
    check_mapped_columns,
    ignored_columns,
    locate_columns,
    numeric_column,
    read_table,
    text_column,
)
from fdident.rig.dataset import DatasetMeta, load_dataset_meta
from fdident.rig.traces import Traces

#: Columns beside the four channels: run name and per-row plan values.
EXTRA_COLUMNS: dict[str, ColumnSpec] = {
    "run": ColumnSpec(("run", "test", "run_name"), None),
    "frequency": ColumnSpec(("frequency", "freq"), "Hz", required=False),
    "peak_velocity": ColumnSpec(("peak_velocity", "v_peak"), "m/s", required=False),
    "amplitude": ColumnSpec(("amplitude", "a"), "m", required=False),
}


def table_columns(renames: dict[str, str] | None = None) -> dict[str, ColumnSpec]:
    """The run-table columns: the shared channel aliases (``renames`` applied) and the extras."""
    plan = {key: spec for key, spec in EXTRA_COLUMNS.items() if key != "run"}
    return {"run": EXTRA_COLUMNS["run"], **channel_specs(renames), **plan}


#: Canonical name -> accepted source names, SI unit, required.
COLUMNS: dict[str, ColumnSpec] = table_columns()

#: Columns of a separate plan file for a run table.
PLAN_COLUMNS: dict[str, ColumnSpec] = {
    "run": ColumnSpec(("run", "file"), None),
    "frequency": ColumnSpec(("frequency", "freq"), "Hz"),
    "peak_velocity": ColumnSpec(("peak_velocity", "v_peak"), "m/s"),
    "amplitude": ColumnSpec(("amplitude", "a"), "m"),
}

_PLAN_KEYS = ("frequency", "peak_velocity", "amplitude")


def _run_blocks(table: Table, names: list[str]) -> dict[str, slice]:
    blocks: dict[str, slice] = {}
    start = 0
    for index in range(1, len(names) + 1):
        if index == len(names) or names[index] != names[start]:
            name = names[start]
            if name in blocks:
                raise PlanError(
                    f"rows of run {name!r} are not contiguous",
                    file=table.path,
                    location=f"line {table.lines[start]}",
                )
            if not name:
                raise PlanError(
                    "empty run name", file=table.path, location=f"line {table.lines[start]}"
                )
            blocks[name] = slice(start, index)
            start = index
    return blocks


def _plan_from_rows(table: Table, index: dict[str, int], blocks: dict[str, slice]) -> dict:
    values = {key: numeric_column(table, index[key], COLUMNS[key].si_unit) for key in _PLAN_KEYS}
    entries = {}
    for name, rows in blocks.items():
        numbers = []
        for key in _PLAN_KEYS:
            block = values[key][rows]
            if not np.all(block == block[0]):
                bad = int(np.flatnonzero(block != block[0])[0]) + rows.start
                raise PlanError(
                    f"{key} changes within run {name!r}",
                    file=table.path,
                    location=f"line {table.lines[bad]}, column {table.header[index[key]].text!r}",
                )
            numbers.append(float(block[0]))
        entry = PlanEntry(*numbers)
        if not all(np.isfinite(v) and v > 0 for v in numbers):
            raise PlanError(
                f"plan values of run {name!r} must be positive numbers, got {entry}",
                file=table.path,
                location=f"line {table.lines[rows.start]}",
            )
        entries[name] = entry
    return entries


def read_run_table(
    path: str | Path,
    *,
    plan: str | Path | None = None,
    dataset: str | Path | None = None,
    stroke: float | None = None,
) -> Traces:
    """Read and validate a single-CSV export with a ``run`` column.

    Parameters
    ----------
    path
        The CSV export.
    plan
        Optional plan CSV (``run,frequency [Hz],peak_velocity [m/s],amplitude [mm]``),
        required if the export has no per-row plan columns.
    dataset
        Optional metadata YAML in the ``dataset.yaml`` form.
    stroke
        Usable displacement amplitude about mid-stroke [m], checked if given.

    Returns
    -------
    Traces
        The same validated object as :func:`fdident.rig.read_measurements`.
    """
    from fdident.rig.canonical import plan_entries

    path = Path(path)
    meta = load_dataset_meta(dataset) if dataset is not None else DatasetMeta()
    columns = table_columns(meta.columns)
    table = read_table(path)
    if meta.columns:
        check_mapped_columns(table, meta.columns, dataset)
    index = locate_columns(table, columns)
    blocks = _run_blocks(table, text_column(table, index["run"]))
    has_plan_columns = [key for key in _PLAN_KEYS if key in index]
    if plan is not None and has_plan_columns:
        raise PlanError(f"plan given twice: in columns {has_plan_columns} and in {plan}", file=path)
    if plan is not None:
        plan_table = read_table(plan)
        entries = {k: e for k, (e, _) in plan_entries(plan_table, "run", PLAN_COLUMNS).items()}
        missing = [name for name in blocks if name not in entries]
        if missing:
            raise PlanError(f"runs {missing} have no plan row", file=plan)
    elif len(has_plan_columns) == len(_PLAN_KEYS):
        entries = _plan_from_rows(table, index, blocks)
    else:
        absent = [key for key in _PLAN_KEYS if key not in index]
        raise PlanError(
            f"no plan: the export lacks columns {absent} and no plan file was given", file=path
        )
    warnings: list[str] = []
    whole, _ = raw_run(table, path.stem, columns)
    raws = [(whole.subset(name, rows), entries[name]) for name, rows in blocks.items()]
    extra = ignored_columns(table, index)
    if extra:
        warnings.append(f"{path}: ignored columns {extra}")
    metadata = {"format": "run-table", "source": str(path), "provenance_line": None}
    return assemble(
        raws, meta, name=meta.name or path.stem, metadata=metadata, warnings=warnings, stroke=stroke
    )
