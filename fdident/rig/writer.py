"""Writer of the canonical rig CSV folder (read back by :func:`fdident.rig.read_measurements`)."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fdident.errors import TraceError
from fdident.parameters import write_yaml
from fdident.rig.canonical import (
    DATASET_FILE,
    HEADER_UNITS,
    PLAN_FILE,
    PLAN_UNITS,
    README_FILE,
)
from fdident.rig.dataset import DatasetMeta, meta_from_mapping
from fdident.rig.traces import CHANNELS, Run, Traces
from fdident.units import from_si

#: Significant digits written for every value (float64 round trip needs 17; 12 is < 1e-11 relative).
DIGITS = 12


def _format(values: np.ndarray) -> list[str]:
    return [f"{value:.{DIGITS}g}" for value in values]


def _run_csv(run: Run, meta: DatasetMeta) -> str:
    """A run's CSV text in the data set's declared sign convention and force kind."""
    force = run.force if meta.gas_force is None else run.force - meta.gas_force
    values = {
        "time": run.time,
        "displacement": meta.sign * run.displacement,
        "velocity": meta.sign * run.velocity,
        "force": meta.sign * force,
    }
    columns = [_format(from_si(1.0, HEADER_UNITS[c]) * values[c]) for c in CHANNELS]
    header = ",".join(f"{channel} [{HEADER_UNITS[channel]}]" for channel in CHANNELS)
    body = "\n".join(",".join(row) for row in zip(*columns, strict=True))
    return f"{header}\n{body}\n"


def _plan_csv(runs: list[Run]) -> str:
    header = "file," + ",".join(f"{key} [{unit}]" for key, unit in PLAN_UNITS.items())
    rows = []
    for run in runs:
        values = [
            f"{from_si(run.plan()[key], unit):.{DIGITS}g}" for key, unit in PLAN_UNITS.items()
        ]
        rows.append(",".join([f"{run.name}.csv", *values]))
    return header + "\n" + "\n".join(rows) + "\n"


def write_measurements(
    traces_or_runs: Traces | Iterable[Run],
    folder: str | Path,
    readme_text: str,
    dataset_meta: DatasetMeta | Mapping[str, Any] | None = None,
    *,
    overwrite: bool = False,
) -> Path:
    """Write runs as a canonical measurement folder, atomically.

    Everything is written to a temporary folder next to ``folder`` and renamed
    into place at the end, so a reader never sees half a data set.

    Parameters
    ----------
    traces_or_runs
        The runs (SI, rebound-positive, damping force), e.g. from a simulation.
    folder
        Target folder; its name is the data-set name unless the metadata gives one.
    readme_text
        Contents of ``README.md`` (provenance, rig or model, sampling, sign
        convention, force kind; say if the data are synthetic).
    dataset_meta
        Contents of ``dataset.yaml``, as :class:`~fdident.rig.dataset.DatasetMeta` or
        a mapping of its keys (e.g. ``{"synthetic": True}``). The files are written in
        its sign convention and force kind (``force: raw`` with ``gas_force``
        writes ``F_damping - gas_force``), so reading back returns the same runs.
    overwrite
        Replace an existing folder (otherwise an existing folder is an error).

    Returns
    -------
    Path
        The folder written.
    """
    folder = Path(folder)
    runs = list(traces_or_runs)
    if not runs:
        raise TraceError("no runs to write", file=folder)
    if isinstance(dataset_meta, Mapping):
        meta = meta_from_mapping(dict(dataset_meta))
    else:
        meta = dataset_meta or DatasetMeta()
    if folder.exists() and not overwrite:
        raise FileExistsError(f"{folder} exists (pass overwrite=True to replace it)")
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for run in runs:
            (staging / f"{run.name}.csv").write_text(_run_csv(run, meta), encoding="utf-8")
        (staging / PLAN_FILE).write_text(_plan_csv(runs), encoding="utf-8")
        (staging / README_FILE).write_text(readme_text, encoding="utf-8")
        document = {k: v for k, v in meta.document().items() if k != "columns"}
        write_yaml(staging / DATASET_FILE, document)  # canonical names: no columns map
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old.", dir=folder.parent))
            folder.rename(old / folder.name)
            staging.rename(folder)
            shutil.rmtree(old)
        else:
            staging.rename(folder)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return folder
