"""Rig data in: readers of measurement files, validation, and the canonical writer.

Every reader returns the same validated :class:`Traces` (SI, rebound positive,
damping force)::

    from fdident.rig import read_measurements
    traces = read_measurements("measurements/labcontrol-mr-damper")

Formats: the canonical folder (:mod:`fdident.rig.canonical`) and the loose
single-CSV run table (:mod:`fdident.rig.run_table`). Validation rules and
tolerances: :mod:`fdident.rig.validate` and ``docs/rig-data.md``.
"""

from fdident.rig.canonical import read_measurements
from fdident.rig.dataset import DatasetMeta, load_dataset_meta
from fdident.rig.run_table import read_run_table
from fdident.rig.traces import Run, Traces
from fdident.rig.writer import write_measurements

__all__ = [
    "DatasetMeta",
    "Run",
    "Traces",
    "load_dataset_meta",
    "read_measurements",
    "read_run_table",
    "write_measurements",
]
