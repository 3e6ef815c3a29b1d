"""Reports out: peak forces, relative errors (Eq. 24), RMS error, dissipated energy, Tab. 4.

Pure functions in :mod:`fdident.analysis.metrics`; the heatmap report that
simulates every measured run and writes tables and plots in
:mod:`fdident.analysis.report`; the PNG plots it draws in :mod:`fdident.analysis.plots`.
"""

from fdident.analysis.metrics import (
    Cycle,
    RunComparison,
    compare_run,
    comparison_frame,
    dissipated_energy,
    error_table,
    last_cycle,
    peak_forces,
    peak_table,
    relative_error,
    rms_error,
)

__all__ = [
    "Cycle",
    "RunComparison",
    "compare_run",
    "comparison_frame",
    "dissipated_energy",
    "error_table",
    "last_cycle",
    "peak_forces",
    "peak_table",
    "relative_error",
    "rms_error",
]
