"""Fit parameters to a table of steady-state peak forces (paper Figs. 9 and 14).

Engineers often have only peak rebound and compression force against frequency
and peak velocity. Each table row is a sine test simulated to periodic steady
state; the residuals are (simulated − target) / target per given force, so every
row weighs alike in relative terms. The free parameters are log-scaled and
bounded by their declared bounds; a Levenberg-Marquardt iteration drives them with
forward differences of 5 % in each parameter on peaks settled to 0.01 N (the simulator
is cheap: ~10 ms per row). Peaks settled to the default 0.5 N would be noise at that step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from fdident.errors import FitError, TraceError
from fdident.identify.scaling import ParameterScaling
from fdident.parameters import ParameterSet
from fdident.simulate import SimulationSettings, Simulator

PEAK_SETTLE_TOLERANCE = 0.01  # [N] change of both peaks between cycles
DIFF_STEP = 0.05  # finite-difference step in ln(parameter)
COLUMNS = ("frequency [Hz]", "peak_velocity [m/s]", "rebound_force [N]", "compression_force [N]")


def read_peak_table(path: str | Path) -> pd.DataFrame:
    """Read a peak-force table; blanks are allowed in the force columns."""
    path = Path(path)
    try:
        table = pd.read_csv(path, comment="#")
    except FileNotFoundError:
        raise TraceError("file not found", file=path) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise TraceError(f"not a readable CSV table ({exc})", file=path) from None
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise TraceError(f"missing columns {missing}; expected {list(COLUMNS)}", file=path)
    for column in COLUMNS:
        values = pd.to_numeric(table[column], errors="coerce")
        bad = table[column].notna() & values.isna()
        if bad.any():
            row = int(np.flatnonzero(bad)[0]) + 2
            raise TraceError(f"not a number: {table[column][bad].iloc[0]!r}", file=path,
                             location=f"row {row}, column {column!r}")  # fmt: skip
        table[column] = values
    for column in COLUMNS[:2]:
        if table[column].isna().any() or (table[column] <= 0).any():
            row = int(np.flatnonzero(table[column].isna() | (table[column] <= 0))[0]) + 2
            raise TraceError("must be a positive number", file=path,
                             location=f"row {row}, column {column!r}")  # fmt: skip
    return table[list(COLUMNS)]


@dataclass
class PeakFitResult:
    parameters: ParameterSet
    start: ParameterSet
    free: list[str]
    table: pd.DataFrame  # targets with simulated peaks and relative errors
    success: bool
    message: str
    evaluations: int
    initial_cost: float
    final_cost: float


def simulated_peaks(simulator: Simulator, params: ParameterSet, table: pd.DataFrame):
    """Simulated (rebound, compression) peak forces [N] for each table row."""
    rebound, compression = [], []
    for f, v in zip(table["frequency [Hz]"], table["peak_velocity [m/s]"], strict=True):
        r = simulator.run_sine(params, f, v)
        rebound.append(r.peak_rebound_force)
        compression.append(r.peak_compression_force)
    return np.array(rebound), np.array(compression)


def fit_peaks(table: pd.DataFrame, start: ParameterSet, free: list[str], options=None,
              max_evaluations: int = 400, progress=None) -> PeakFitResult:  # fmt: skip
    """Fit the free parameters so that simulated steady-state peaks match ``table``."""
    # Settle tightly: the default 0.5 N criterion would be noise at the finite-difference step.
    simulator = Simulator(options, SimulationSettings(steady_tolerance=PEAK_SETTLE_TOLERANCE))
    for f, v in zip(table["frequency [Hz]"], table["peak_velocity [m/s]"], strict=True):
        a = v / (2 * math.pi * f)
        simulator.check_stroke(start, -a, a, f"table row {f:g} Hz, {v:g} m/s")
    scaling = ParameterScaling.build(free, start, "log")
    targets = table[["rebound_force [N]", "compression_force [N]"]].to_numpy(dtype=float).T
    given = np.isfinite(targets)
    if not given.any():
        raise FitError("the peak table has no forces to fit")
    count = [0]

    def params_of(theta):
        return start.replace(**dict(zip(free, scaling.to_physical(theta), strict=True)))

    def residuals(theta):
        count[0] += 1
        simulated = np.vstack(simulated_peaks(simulator, params_of(theta), table))
        r = (simulated[given] - targets[given]) / np.abs(targets[given])
        if progress is not None:
            progress(count[0], 0.5 * float(r @ r))
        return r

    low, high = scaling.bounds()
    theta, r, message, success = _levenberg_marquardt(residuals, len(free), low, high,
                                                      max_evaluations)  # fmt: skip
    r0 = residuals(np.zeros(len(free)))
    fitted = params_of(theta)
    rebound, compression = simulated_peaks(simulator, fitted, table)
    out = table.copy()
    out["simulated_rebound [N]"] = rebound
    out["simulated_compression [N]"] = compression
    out["error_rebound [%]"] = 100 * (rebound / table["rebound_force [N]"] - 1)
    out["error_compression [%]"] = 100 * (compression / table["compression_force [N]"] - 1)
    return PeakFitResult(
        parameters=fitted,
        start=start,
        free=list(free),
        table=out,
        success=success,
        message=message,
        evaluations=count[0],
        initial_cost=0.5 * float(r0 @ r0),
        final_cost=0.5 * float(r @ r),
    )


def _levenberg_marquardt(residuals, n, low, high, max_evaluations, tol=1e-6):
    """Bounded Levenberg-Marquardt on θ (forward differences); returns θ, r, message, ok."""
    theta = np.zeros(n)
    r = residuals(theta)
    damping, evaluations = 1e-2, 1
    while evaluations + n + 1 <= max_evaluations:
        jac = np.empty((r.size, n))
        for j in range(n):
            step = np.zeros(n)
            step[j] = DIFF_STEP if theta[j] + DIFF_STEP <= high[j] else -DIFF_STEP
            jac[:, j] = (residuals(theta + step) - r) / step[j]
        evaluations += n
        gradient = jac.T @ r
        if np.max(np.abs(gradient)) < tol:
            return theta, r, "gradient below tolerance", True
        while evaluations < max_evaluations:
            normal = jac.T @ jac
            delta = np.linalg.solve(normal + damping * np.diag(np.diag(normal) + 1e-12), -gradient)
            trial = np.clip(theta + delta, low, high)
            r_trial = residuals(trial)
            evaluations += 1
            if r_trial @ r_trial < r @ r:
                improvement = (r @ r - r_trial @ r_trial) / max(r @ r, 1e-300)
                moved = np.max(np.abs(trial - theta))
                theta, r, damping = trial, r_trial, max(damping / 3, 1e-7)
                if improvement < tol or moved < tol:
                    return theta, r, "relative cost change below tolerance", True
                break
            damping *= 4
            if damping > 1e8:
                return theta, r, "no descent step found (local minimum)", True
    return theta, r, f"stopped after {max_evaluations} evaluations", False
