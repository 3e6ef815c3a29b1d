"""Is the fitted model adequate? Residuals against the noise level estimated from the data.

A model that explains the data leaves residuals at the noise level of the force channel:
the RMS residual of a run divided by the noise σ estimated from the same record
(:func:`fdident.analysis.noise.estimate_noise`, independent of any model) is about 1.
Displacement noise adds to the residual too (it drives the model with a velocity that did
not happen), but randomly from cycle to cycle, while a misspecified model (a wrong reading,
a parameter fixed at a wrong value) leaves a residual that repeats every cycle. So each
run's residual is split by phase over its recorded cycles: the *systematic* part is the
residual's phase average (corrected for the random part left in a mean of few cycles), the
*random* part its spread. A run is misfit when its systematic residual exceeds
``SYSTEMATIC_LIMIT`` × σ. Displacement noise is not entirely random in its effect: through
the nonlinear valve laws it biases the force, most at the lowest velocities (measured: up to
0.7 σ at 0.05 m/s with 0.01 mm of noise and the generating model). The fit is therefore
called adequate unless more than ``MISFIT_SHARE`` of the runs are misfit or the overall RMS
residual exceeds ``TOTAL_LIMIT`` × the RMS noise. Measured with the generating model: a
blind damper (24 runs, vented accumulator) 3 misfit runs (all at 0.05 m/s), ratio 1.02;
the bundled example set 3 of 9 runs (two at 0.05 m/s), 1.05; ten blind dampers of 74 runs,
1.06-1.12. With the wrong (absolute) reading the 24-run damper gave 16 misfit runs, across
all velocities, and 1.25; the MR damper fitted with the hydraulic model 10 of 10 and 12.
A fixed parameter that the free ones can compensate (k_a and p_max left at Tab. 1 on the
ten dampers) gave 1.08-1.13: that misspecification does not show in the forces at all.

Calibrated on a seeded family of 66 fits (``benchmarks/bench_adequacy.py``, README
"Uncertainty"): with these thresholds no fit of the generating model was called inadequate
(0 of 24, displacement noise up to 40 µm), 6 of 42 misspecified fits were called adequate,
all of them differences near the noise floor (smoothing 0.005 MPa, 5 N of seal friction);
a grid search found no thresholds that did better on held-out dampers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from fdident.analysis.noise import estimate_noise
from fdident.rig.signals import run_frequency

SYSTEMATIC_LIMIT = 0.5  # systematic RMS residual / noise σ above which a run is misfit
MISFIT_SHARE = 0.5  # more misfit runs than this share: the fit is not adequate
TOTAL_LIMIT = 1.15  # overall RMS residual / RMS noise above which the fit is not adequate


@dataclass(frozen=True)
class Adequacy:
    """The adequacy verdict of a fit.

    Attributes
    ----------
    adequate
        Few enough misfit runs and the overall residual at the noise level (module text).
    ratio
        Overall RMS residual over the RMS noise σ of all runs.
    table
        Per run: noise σ [N] and how it was estimated, RMS residual [N], its ratio to σ
        overall, in rebound (measured force > 0) and in compression, the systematic
        (cycle-repeating) RMS residual over σ, and whether the run is misfit.
    """

    adequate: bool
    ratio: float
    table: pd.DataFrame

    def verdict(self) -> str:
        """One sentence for the report."""
        bad = self.table[self.table["misfit"]]
        if self.adequate:
            note = "" if bad.empty else (
                f"; {len(bad)} runs keep a residual that repeats every cycle, "
                f"{', '.join(bad['run'][:6])}: at the lowest velocities this is typical of "
                "displacement-channel noise"
            )  # fmt: skip
            return (f"adequate: the residual is at the noise level estimated from the data "
                    f"(RMS residual / noise = {self.ratio:.2f}){note}")  # fmt: skip
        halves = []
        for _, row in bad.iterrows():
            half = "rebound" if row["ratio_rebound"] >= row["ratio_compression"] else "compression"
            halves.append(f"{row['run']} ({row['ratio']:.2f}, mostly {half})")
        shown = ", ".join(halves[:8]) + (f" and {len(halves) - 8} more" if len(halves) > 8 else "")
        return (f"NOT adequate: RMS residual / noise = {self.ratio:.2f} overall, and a residual "
                f"that repeats every cycle exceeds {SYSTEMATIC_LIMIT:g} × the noise level in "
                f"{len(bad)} of {len(self.table)} runs: {shown}. The model reading or a "
                "fixed parameter is likely wrong")  # fmt: skip


def assess(runs, fitted: dict[str, pd.DataFrame]) -> Adequacy:
    """Verdict from the runs (for the noise) and the fitted traces of :class:`FitResult`."""
    rows = []
    for run in runs:
        frame = fitted[run.name]
        frequency = run_frequency(run)  # the cycles the displacement shows
        noise = estimate_noise(run, frequency)
        measured = frame["measured_force [N]"].to_numpy()
        residual = frame["fitted_force [N]"].to_numpy() - measured
        rebound = measured > 0

        def rms(values):
            return float(np.sqrt(np.mean(values**2))) if values.size else math.nan

        sigma = max(noise.sigma, 1e-12)
        ratio = rms(residual) / sigma
        phase = frame["time [s]"].to_numpy() * frequency
        systematic = systematic_rms(phase, residual) / sigma
        rows.append({
            "run": run.name,
            "noise_sigma [N]": noise.sigma,
            "noise_method": noise.method,
            "rms [N]": rms(residual),
            "ratio": ratio,
            "ratio_rebound": rms(residual[rebound]) / sigma,
            "ratio_compression": rms(residual[~rebound]) / sigma,
            "systematic": systematic,
            "misfit": bool(systematic > SYSTEMATIC_LIMIT),
        })  # fmt: skip
    table = pd.DataFrame(rows)
    ratio = overall_ratio(table["rms [N]"].to_numpy(), table["noise_sigma [N]"].to_numpy())
    adequate = verdict_from_table(table["systematic"].to_numpy(), table["rms [N]"].to_numpy(),
                                  table["noise_sigma [N]"].to_numpy())  # fmt: skip
    return Adequacy(adequate, ratio, table)


def overall_ratio(rms: np.ndarray, noise: np.ndarray) -> float:
    """RMS over runs of the RMS residual, over the RMS over runs of the noise σ [1]."""
    total = math.sqrt(float(np.mean(np.asarray(rms) ** 2)))
    return total / max(math.sqrt(float(np.mean(np.asarray(noise) ** 2))), 1e-12)


def verdict_from_table(systematic, rms, noise, systematic_limit: float = SYSTEMATIC_LIMIT,
                       misfit_share: float = MISFIT_SHARE,
                       total_limit: float = TOTAL_LIMIT) -> bool:  # fmt: skip
    """The verdict from per-run systematic residual / σ [1], RMS residual [N] and noise σ [N]:
    adequate unless more than ``misfit_share`` of the runs have a systematic residual above
    ``systematic_limit`` × σ or the overall ratio exceeds ``total_limit``."""
    misfit = np.asarray(systematic, dtype=float) > systematic_limit  # NaN (one cycle): not
    return bool(misfit.mean() <= misfit_share and overall_ratio(rms, noise) <= total_limit)


def systematic_rms(phase: np.ndarray, residual: np.ndarray, bins: int | None = None) -> float:
    """RMS of the part of ``residual`` that repeats every cycle (``phase`` in cycles).

    Residuals are binned by phase (about one sample per bin and cycle); the squared bin
    means, less the random part expected in a mean of c samples (s²/c), estimate the
    systematic mean square. Needs at least two cycles; NaN otherwise.
    """
    cycles = float(np.ptp(phase)) if phase.size else 0.0
    if cycles < 1.5:
        return math.nan
    bins = bins or max(8, int(phase.size / cycles))
    index = np.minimum((np.mod(phase, 1.0) * bins).astype(int), bins - 1)
    count = np.bincount(index, minlength=bins)
    total = np.bincount(index, residual, minlength=bins)
    squares = np.bincount(index, residual**2, minlength=bins)
    use = count >= 2
    mean = total[use] / count[use]
    var = (squares[use] - count[use] * mean**2) / (count[use] - 1)
    mean_square = np.sum(count[use] * (mean**2 - var / count[use])) / np.sum(count[use])
    return math.sqrt(max(float(mean_square), 0.0))
