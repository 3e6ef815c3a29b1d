"""Per-parameter intervals for a model that is right only to within its measured misfit.

A model discrepancy δ (the model-form error, the part of the measured force no parameter set
reproduces) shifts the least-squares estimate by Δθ = G·δ, G = (J_PᵀWJ_P)⁻¹J_PᵀW: every
parameter by its own row of G, so a parameter insensitive to where the misfit lies barely
moves. The fit measures δ only through its residual, the part that repeats every cycle
(:func:`systematic_envelope`: the residual binned in phase per run, the noise in the bin
means removed and only the significant bins kept). The bias bound bounds the shift of each
parameter over every discrepancy within that envelope, constant in sign over a phase bin
(a smooth discrepancy):

    |Δθ_i| <= Σ_b |Σ_{t∈b} G_it| · e_b,

the worst case with every bin's sign aligned with G. The residual shows δ less the part
the parameters absorbed (J_P·Δθ leaves no residual), so the bound is taken ABSORBED = 1.5
times (measured: a factor 1 holds 83 of 120 on the model-form family, 1.5 holds 116). The
interval is Wald's ± that (added to the t·standard error: the statistical and the
systematic error in the worst case together). ``floor-bias`` (in ``ci95`` of a fit that is
not adequate before ``floor-quadrature``) adds the bound without the factor to the run
jackknife floored at Wald, whose run-to-run disagreement carries what the envelope cannot see
(:mod:`fdident.identify.uncertainty`).

Two more combine the same bound differently. ``floor-quadrature``, the interval in ``ci95``
of a fit that is not adequate, takes the jackknife floor's t·standard error and
QUADRATURE = 1.2 times the bound in quadrature (the statistical and the systematic error
taken as independent, not in the worst case together). ``equal-weight-bias`` moves the
centre: the noise weights 1/σ_run trust the quiet runs, but where the fit is not
adequate the model-form error, not the noise, sets their residual, and the weighted estimate
is further off than one that weights every run alike (measured, benchmarks/bench_coverage.py).
:func:`equal_weight` takes one Gauss-Newton step from the weighted optimum to the
equal-weight least squares (exact for a linear model; for the damper one step is not the
optimum: where Wald covers in the model-form family it lands a median 1.26 Wald half-widths
from the truth, the equal-weight optimum 0.57, benchmarks/bench_width.py), and the interval
is that estimate ± its Wald t·standard error + ABSORBED times its own bias bound (the
bias-bound recipe on the equal-weight residual, none of its constants changed); it need not
hold the fitted value at
its centre (:class:`fdident.identify.uncertainty.Covariance` ``shift``). Where the noise, not
the misfit, sets the residual of most runs equal weights cost width (a linear case in
tests/identify/test_misfit.py: 1.6-2.5× floor-bias's).

Everything here works on :class:`FitArrays`, the arrays a fit's intervals need (the
benchmark saves them and evaluates the methods again without refitting).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Chosen by measurement on one family (benchmarks/bench_coverage.py, model-form family,
# seed 2026) and confirmed on a second seed and on the same-model family:
BINS_PER_CYCLE = 32  # phase bins of the systematic envelope
SIGNIFICANCE = 0.0  # a bin's debiased mean square counts above this many standard errors
ABSORBED = 1.5  # factor on the bound: the residual shows δ less the part θ absorbed
MIN_CYCLES = 1.5  # recorded cycles below which nothing repeats to tell δ from noise
# floor-quadrature's factor on the bound, chosen on seeds 2026 and 3026 of the model-form
# family (28 dampers) among 1.0-1.5 (1.2: 163/168, where 1.0 held 157/168) and held out on
# seeds 4026, 5026 and 6026 (28 dampers: 164/168; benchmarks/bench_coverage.py):
QUADRATURE = 1.2


@dataclass
class FitArrays:
    """What every interval method needs at a fit's solution (scaled θ, weighted residuals).

    ``jac``: the residual Jacobian with each run's mean removed (J_P, rows weighted);
    ``residual``: the weighted residual r; ``runs``: each row's run; ``phase``: each row's
    time since its run's first sample times the run's frequency (cycles)."""

    jac: np.ndarray
    residual: np.ndarray
    runs: np.ndarray
    phase: np.ndarray
    weights: np.ndarray | None = None  # each run's weight (None: not known)

    def save(self, path: str | Path, **extra) -> None:
        if self.weights is not None:
            extra["weights"] = self.weights
        np.savez_compressed(path, jac=self.jac, residual=self.residual, runs=self.runs,
                            phase=self.phase, **extra)  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> tuple[FitArrays, dict]:
        with np.load(path, allow_pickle=False) as data:
            items = {k: data[k] for k in data.files}
        arrays = cls(*(items.pop(k) for k in ("jac", "residual", "runs", "phase")),
                     weights=items.pop("weights", None))  # fmt: skip
        return arrays, items

    def cycle_blocks(self) -> np.ndarray:
        """Block index of every row: one block per recorded cycle of each run."""
        out, first = np.zeros(self.runs.size, dtype=int), 0
        for run in np.unique(self.runs):
            rows = self.runs == run
            cycle = np.floor(self.phase[rows] + 1e-9).astype(int)
            cycle -= int(cycle.min())
            out[rows] = first + cycle
            first += int(cycle.max()) + 1
        return out


@dataclass
class Envelope:
    """The measured systematic residual: per phase bin (over all runs) its rows' bin index
    (−1: a run with too few cycles) and the bin's debiased RMS e_b, zero where not
    significant."""

    bins: np.ndarray  # (n_rows,) bin of each row, −1 for none
    rms: np.ndarray  # (n_bins,) e_b

    def row_values(self) -> np.ndarray:
        """e_b of every row's bin (0 for a row in none)."""
        if self.rms.size == 0:
            return np.zeros(self.bins.size)
        return np.where(self.bins >= 0, self.rms[np.maximum(self.bins, 0)], 0.0)


def systematic_envelope(arrays: FitArrays, per_cycle: int = BINS_PER_CYCLE,
                        significance: float = SIGNIFICANCE) -> Envelope:  # fmt: skip
    """The cycle-repeating residual per run, binned in phase (``per_cycle`` bins a cycle).

    The noise variance σ² of a run is the pooled spread within fine phase bins (one sample
    per cycle each, as in :func:`fdident.identify.adequacy.systematic_rms`). A fine bin's
    mean m_f holds δ plus noise of variance σ²/n_f, so m_f² − σ²/n_f estimates δ_f²; a coarse
    bin's e_b² is their mean over its fine bins, kept where it exceeds ``significance``
    times its standard error under no discrepancy (√(2/k)·σ²/n for k fine bins), else 0."""
    bins = np.full(arrays.runs.size, -1, dtype=int)
    values: list[float] = []
    for run in np.unique(arrays.runs):
        rows = np.flatnonzero(arrays.runs == run)
        phase = arrays.phase[rows]
        cycles = float(np.ptp(phase))
        if cycles < MIN_CYCLES:
            continue
        r = arrays.residual[rows]
        n_fine = max(8, int(phase.size / cycles))
        fraction = np.mod(phase, 1.0)
        fine = np.minimum((fraction * n_fine).astype(int), n_fine - 1)
        count = np.bincount(fine, minlength=n_fine).astype(float)
        mean = np.bincount(fine, r, minlength=n_fine) / np.maximum(count, 1)
        squares = np.bincount(fine, (r - mean[fine]) ** 2, minlength=n_fine)
        used = count >= 2
        dof = float(np.sum(count[used] - 1))
        if dof < 1:
            continue
        noise = float(np.sum(squares[used])) / dof  # σ² of the run
        coarse_of_fine = np.minimum((np.arange(n_fine) + 0.5) / n_fine * per_cycle,
                                    per_cycle - 1).astype(int)  # fmt: skip
        estimate = np.where(used, mean**2 - noise / np.maximum(count, 1), 0.0)
        k = np.bincount(coarse_of_fine, used.astype(float), minlength=per_cycle)
        e2 = np.bincount(coarse_of_fine, estimate, minlength=per_cycle) / np.maximum(k, 1)
        n_mean = np.bincount(coarse_of_fine, np.where(used, count, 0.0), minlength=per_cycle)
        n_mean = n_mean / np.maximum(k, 1)  # samples per fine bin
        threshold = significance * np.sqrt(2.0 / np.maximum(k, 1)) * noise / np.maximum(n_mean, 1)
        e2 = np.where((k > 0) & (e2 > threshold), e2, 0.0)
        coarse = coarse_of_fine[fine]
        bins[rows] = len(values) + coarse
        values += np.sqrt(e2).tolist()
    return Envelope(bins, np.asarray(values))


def gain(arrays: FitArrays, inverse: np.ndarray) -> np.ndarray:
    """G = (J_PᵀWJ_P)⁻¹J_PᵀW in the fit's scaled, weighted units (n_free × n_rows)."""
    return inverse @ arrays.jac.T


def bias_bound(arrays: FitArrays, inverse: np.ndarray, envelope: Envelope,
               per_sample: bool = False) -> np.ndarray:  # fmt: skip
    """max |Δθ_i| over discrepancies within the envelope: Σ_b |Σ_{t∈b} G_it|·e_b (a sign per
    phase bin), or with ``per_sample`` Σ_t |G_it|·e_t (a sign per sample)."""
    g = gain(arrays, inverse)
    rows = envelope.bins >= 0
    if per_sample:
        return np.abs(g[:, rows]) @ envelope.row_values()[rows]
    sums = np.zeros((g.shape[0], envelope.rms.size))
    np.add.at(sums.T, envelope.bins[rows], g[:, rows].T)
    return np.abs(sums) @ envelope.rms


def local_energy(arrays: FitArrays, inverse: np.ndarray, envelope: Envelope) -> np.ndarray:
    """Per parameter, the systematic residual energy seen through its row of G:
    n·Σ_t (G_it² / Σ_t G_it²)·e_t² (the global energy Σ_t e_t² where e is uniform)."""
    g = gain(arrays, inverse)
    e2 = envelope.row_values() ** 2
    weights = g**2 / np.maximum(np.sum(g**2, axis=1, keepdims=True), 1e-300)
    return arrays.runs.size * weights @ e2


def widened(cov: np.ndarray, extra_half: np.ndarray, t: float,
            combine: str = "linear") -> np.ndarray:  # fmt: skip
    """A covariance with the correlations of ``cov`` whose t·standard errors are widened by
    ``extra_half``: t·se' = t·se + h (``linear``) or √((t·se)² + h²) (``quadrature``)."""
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    half = t * se
    new = half + extra_half if combine == "linear" else np.hypot(half, extra_half)
    factor = np.where(se > 0, new / np.where(se > 0, half, 1.0), 1.0)
    out = cov * np.outer(factor, factor)
    zero = se == 0
    out[zero, zero] = (new[zero] / t) ** 2
    return out


def quadrature_interval(floor: np.ndarray, bound: np.ndarray, t: float,
                        factor: float = QUADRATURE) -> np.ndarray:  # fmt: skip
    """``floor-quadrature``: the covariance whose t·standard errors are
    √((t·se)² + (factor·bound)²), se those of ``floor`` (the run jackknife floored at Wald)
    and ``bound`` the bias bound (:func:`bias_bound`), with the correlations of ``floor``."""
    return widened(floor, factor * bound, t, "quadrature")


@dataclass
class EqualWeight:
    """The equal-weight least squares one Gauss-Newton step from the weighted fit's
    optimum: the step ``shift`` (scaled θ), its arrays (every run weighted alike, the
    residual linearised at the stepped estimate), (J_PᵀJ_P)⁺ and s² with the fit's degrees
    of freedom."""

    shift: np.ndarray
    arrays: FitArrays
    inverse: np.ndarray
    s2: float


def equal_weight(arrays: FitArrays, dof: int) -> EqualWeight | None:
    """:class:`EqualWeight` from a weighted fit's arrays (None when the run weights are not
    known). The weights are constant within a run, so the runs' means removed stay removed:
    J_u = J_P / w_run, r_u = r / w_run, Δ = −(J_uᵀJ_u)⁺J_uᵀr_u, r_u + J_u·Δ."""
    if arrays.weights is None:
        return None
    w = np.asarray(arrays.weights, dtype=float)[arrays.runs]
    jac, residual = arrays.jac / w[:, None], arrays.residual / w
    norms = np.linalg.norm(jac, axis=0)
    scale = np.where(norms > 0, norms, 1.0)  # columns equilibrated, as the fit's covariance
    pseudo = np.linalg.pinv(jac / scale, rcond=1e-12)  # (J/s)⁺: (JᵀJ)⁺ = s⁻¹(J/s)⁺(J/s)⁺ᵀs⁻¹
    inverse = (pseudo @ pseudo.T) / np.outer(scale, scale)
    shift = -inverse @ (jac.T @ residual)
    residual = residual + jac @ shift
    stepped = FitArrays(jac, residual, arrays.runs, arrays.phase, np.ones_like(arrays.weights))
    return EqualWeight(shift, stepped, inverse, float(residual @ residual) / max(dof, 1))
