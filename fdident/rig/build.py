"""From parsed columns to a validated :class:`~fdident.rig.traces.Run` (shared by every reader).

The one place where the file's sign convention is converted, the gas force
removed and a missing velocity derived, so that each happens exactly once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fdident.rig.csvfile import ColumnSpec, Table, locate_columns, numeric_column
from fdident.rig.dataset import DatasetMeta
from fdident.rig.signals import derive_velocity
from fdident.rig.traces import Run, Traces
from fdident.rig.validate import check_finite, check_time, validate_run


@dataclass(frozen=True)
class PlanEntry:
    """One plan row in SI: frequency [Hz], peak velocity [m/s], amplitude [m]."""

    frequency: float
    peak_velocity: float
    amplitude: float


@dataclass(frozen=True)
class RawRun:
    """A run's columns as read (SI units, the file's sign convention and force kind).

    Attributes
    ----------
    name, source
        Run name and the file it came from.
    time, displacement, force
        [s], [m], [N].
    velocity
        [m/s], or None when the file has no velocity column.
    labels
        Column label (as in the header) of each channel, for messages.
    lines
        Line number of each sample in the file.
    """

    name: str
    source: Path
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray | None
    force: np.ndarray
    labels: dict[str, str]
    lines: Sequence[int] | None = None

    def subset(self, name: str, rows: slice) -> RawRun:
        """The rows ``rows`` of this run as a run called ``name``."""
        velocity = None if self.velocity is None else self.velocity[rows]
        lines = None if self.lines is None else self.lines[rows]
        return RawRun(
            name,
            self.source,
            self.time[rows],
            self.displacement[rows],
            velocity,
            self.force[rows],
            self.labels,
            lines,
        )


def raw_run(
    table: Table, name: str, columns: dict[str, ColumnSpec]
) -> tuple[RawRun, dict[str, int]]:
    """The channels of a table as one run: SI, the file's convention.

    ``columns`` maps ``time``, ``displacement``, ``force`` and optionally
    ``velocity`` to their specs; other entries are located but not read.
    Returns the run and the located column indices.
    """
    index = locate_columns(table, columns)
    channels = {
        key: numeric_column(table, index[key], columns[key].si_unit)
        for key in ("time", "displacement", "velocity", "force")
        if key in index
    }
    raw = RawRun(
        name=name,
        source=table.path,
        time=channels["time"],
        displacement=channels["displacement"],
        velocity=channels.get("velocity"),
        force=channels["force"],
        labels={key: table.header[i].text for key, i in index.items()},
        lines=table.lines,
    )
    return raw, index


def build_run(raw: RawRun, plan: PlanEntry, meta: DatasetMeta) -> tuple[Run, list[str]]:
    """Check the file-level rules, convert to rebound-positive damping force, return run + warnings.

    Raises
    ------
    NonFiniteError, TimeAxisError
        From :func:`fdident.rig.validate.check_finite` and ``check_time``.
    """
    channels = {"time": raw.time, "displacement": raw.displacement, "force": raw.force}
    if raw.velocity is not None:
        channels["velocity"] = raw.velocity
    check_finite(
        {raw.labels[key]: values for key, values in channels.items()},
        file=raw.source,
        lines=raw.lines,
    )
    warnings = check_time(raw.time, file=raw.source, lines=raw.lines, run=raw.name)
    sign = meta.sign
    displacement = sign * raw.displacement
    force = sign * raw.force
    if meta.gas_force is not None:
        force = force + meta.gas_force  # the gas force shows as -gas_force when rebound-positive
    if raw.velocity is None:
        velocity = derive_velocity(raw.time, displacement, plan.frequency)
    else:
        velocity = sign * raw.velocity
    run = Run(
        name=raw.name,
        time=raw.time,
        displacement=displacement,
        velocity=velocity,
        force=force,
        frequency=plan.frequency,
        peak_velocity=plan.peak_velocity,
        amplitude=plan.amplitude,
        source=str(raw.source),
        velocity_derived=raw.velocity is None,
    )
    return run, warnings


def assemble(
    raws: Sequence[tuple[RawRun, PlanEntry]],
    meta: DatasetMeta,
    *,
    name: str,
    metadata: dict,
    warnings: Sequence[str] = (),
    stroke: float | None = None,
) -> Traces:
    """Build, validate and collect runs into :class:`Traces`.

    ``stroke`` [m] overrides the data set's declared stroke.
    """
    stroke = meta.stroke if stroke is None else stroke
    collected = list(warnings)
    runs = []
    for raw, plan in raws:
        run, run_warnings = build_run(raw, plan, meta)
        run_warnings += validate_run(run, stroke)
        runs.append(run)
        collected += run_warnings
    if meta.force == "raw" and meta.gas_force is None:
        collected.append(
            f"{name}: force is the raw rod force and no gas_force is declared; forces "
            "include the static gas force"
        )
    full = {
        "sign_convention": meta.sign_convention,
        "force_kind": meta.force,
        "gas_force": meta.gas_force,
        "synthetic": meta.synthetic,
        "stroke": stroke,
        "description": meta.description,
        "licence": meta.licence,
        "provenance": meta.provenance,
        "columns": meta.columns,
        **metadata,
    }
    return Traces(runs=tuple(runs), name=name, metadata=full, warnings=tuple(collected))
