"""Covariance, confidence intervals and identifiability at the solution of a fit.

Every run's first node is pinned and the continuity conditions hold at the solution, so the
covariance of the lifted problem's KKT system equals that of single shooting from the pinned
starts: with J = ∂r/∂θ of the scaled residuals r and the offsets o eliminated (each enters
its run's rows as o / force_scale; Schur complement = the run means removed, J_P = P·J),

    Cov(θ) = s²·(J_Pᵀ·J_P)⁻¹,   Var(o_i) = s²·(force_scale² / n_i + m_iᵀ·(J_PᵀJ_P)⁻¹·m_i),

with m_i = force_scale · (mean of J over run i's rows) and s² = ‖r‖² / (m − n_estimated).
The node states of every run (its initial state included) are counted in the degrees of
freedom. A direction whose information is lost in double precision (singular value of the
column-equilibrated J_P below RANK_TOLERANCE times the largest) is undetermined: the
parameters with a share in it get no interval, the others theirs from the pseudo-inverse on
the determined directions, and the fit is "unresolved".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import stdtrit

from fdident.identify.misfit import (
    ABSORBED,
    FitArrays,
    bias_bound,
    equal_weight,
    local_energy,
    quadrature_interval,
    systematic_envelope,
    widened,
)

CORRELATION_WARNING = 0.95
BOUND_MARGIN = 1e-3  # fraction of the θ range that counts as "at the bound"
RANK_TOLERANCE = 1e-12  # σ_min / σ_max of the equilibrated Jacobian: numerically singular
NULL_SHARE = 1e-4  # a parameter's share in a null direction that leaves it undetermined


# The interval methods (FitResult.intervals); the text goes into fitted.yaml and the report.
METHODS = {
    "wald": "Wald: s²·(J_PᵀWJ_P)⁻¹ of the weighted fit, residuals taken as independent "
    "(t quantile, m − n degrees of freedom)",
    "sandwich-cycles": "sandwich (cluster-robust) covariance with one block per recorded "
    "cycle: B⁻¹·(Σ_b J_bᵀr_b·r_bᵀJ_b)·B⁻¹, B = J_PᵀWJ_P, G/(G−1) corrected, t with G − 1 "
    "degrees of freedom for G blocks; holds for residuals correlated within a cycle",
    "sandwich-runs": "the same sandwich with one block per run: holds for residuals "
    "correlated within a run (a run's systematic misfit counts as one draw)",
    "jackknife-runs": "delete-one-run jackknife, each run's removal a Gauss-Newton step "
    "from the optimum: (G−1)/G·Σ(δ_g − δ̄)(δ_g − δ̄)ᵀ, t with G − 1 degrees of freedom",
    "jackknife-floor": "the run jackknife, never narrower than Wald in any direction: "
    "C_J + (C_W − C_J)⁺ (the positive part of the difference), which dominates both; t with "
    "G − 1 degrees of freedom (a jackknife over few runs is itself uncertain)",
    "discrepancy": "the cycle sandwich plus a model discrepancy (Kennedy & O'Hagan) per run "
    "whose covariance is the autocovariance, in phase, of the run's cycle-repeating residual",
    "set-membership": "every parameter set whose fit is worse by less than the energy of "
    "the cycle-repeating (systematic) residual, linearised: ½·δθᵀJᵀWJ·δθ <= ½·Σ δ_k², the "
    "bounded-error reading of a model that is right only to within its measured misfit "
    "(never narrower than Wald)",
    "bias-bound": "Wald ± the largest shift of each parameter by a model discrepancy within "
    "the measured systematic envelope: |Δθ_i| <= c·Σ_b |Σ_{t∈b} G_it|·e_b with G = "
    "(J_PᵀWJ_P)⁻¹J_PᵀW, e_b the cycle-repeating residual's debiased RMS in phase bin b (32 "
    "a cycle) and c = 1.5 for the part of the discrepancy the parameters absorb, added to "
    "the t·standard error",
    "floor-bias": "the jackknife floor's interval ± the bias bound without the factor c "
    "(Σ_b |Σ_{t∈b} G_it|·e_b): the runs' disagreement and the worst shift by a discrepancy "
    "within the measured envelope together",
    "floor-quadrature": "the jackknife floor's t·standard error and 1.2 times the bias bound "
    "combined in quadrature: √((t·se)² + (1.2·Σ_b |Σ_{t∈b} G_it|·e_b)²), the statistical and "
    "the systematic error taken as independent",
    "equal-weight-bias": "the bias-bound interval of the equal-weight least squares (every "
    "run weighted alike), centred on its estimate θ̂ + Δ, Δ one Gauss-Newton step from the "
    "weighted fit: θ̂ + Δ ± (t·se + 1.5·Σ_b |Σ_{t∈b} G_it|·e_b), se, G and e_b those of the "
    "equal-weight residual (not centred on the fitted value)",
    "local-set-membership": "set membership with a tolerance per parameter: the "
    "cycle-repeating residual's energy weighted by where that parameter's row of G lies "
    "(never narrower than Wald)",
    "bootstrap-runs": "percentile interval of refits of the runs resampled with replacement "
    "(fdident fit --bootstrap N)",
    "bootstrap-cycles": "percentile interval of refits of the fitted force plus the residual "
    "with a random sign per cycle (fdident fit --bootstrap N --bootstrap-scheme cycles)",
}

# Chosen by measurement (benchmarks/bench_coverage.py): the interval in ci95 of an adequate
# fit, and of one whose residual shows model-form error.
STATISTICAL_METHOD = "jackknife-floor"
# The model-form interval, in order of preference: floor-quadrature needs the run jackknife
# (MIN_JACKKNIFE_RUNS runs); with fewer runs set membership.
MODEL_FORM_METHODS = ("floor-quadrature", "set-membership")
FALLBACK_METHOD = "sandwich-cycles"  # in ci95 when there are fewer than MIN_JACKKNIFE_RUNS
MIN_JACKKNIFE_RUNS = 6
MIN_BLOCKS = 10  # cycles for the cycle sandwich in ci95 (fewer: Wald)
JACKKNIFE_SHARE = 0.05  # information the other runs keep below which a deletion is no small step


@dataclass
class Covariance:
    """One estimate of Cov(θ) and the degrees of freedom of its t quantile."""

    method: str
    covariance_theta: np.ndarray
    dof: int
    shift: np.ndarray | None = None  # the interval's centre − the estimate (θ); None: centred

    @property
    def std_error_theta(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance_theta), 0, None))


@dataclass
class Uncertainty:
    """Second-order statistics of a fit in scaled (θ) and physical units."""

    residual_variance: float  # s² in scaled residual units
    dof: int
    covariance_theta: np.ndarray  # (n_free, n_free)
    std_error_theta: np.ndarray
    correlation: np.ndarray
    std_error_offsets: np.ndarray  # [N]
    weakest_directions: list[tuple[float, dict[str, float]]] = field(default_factory=list)
    at_bound: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    resolved: bool = True
    undetermined: list[str] = field(default_factory=list)  # with a share in a null direction
    methods: dict[str, Covariance] = field(default_factory=dict)  # every interval method
    arrays: FitArrays | None = field(default=None, repr=False)  # the methods' inputs


def analyse(problem, w: np.ndarray) -> Uncertainty:
    """Covariance of the free parameters and offsets at the solution ``w``."""
    theta = w[problem.index_theta]
    _, jac = problem.single_shooting(theta, problem.pinned_starts(w))
    e = w[problem.index_e]
    n_estimated = problem.n_free + problem.n_offsets + problem.model.n_states * len(problem.layouts)
    dof = max(problem.n_residuals - n_estimated, 1)
    s2 = float(e @ e) / dof
    projected = problem.project(jac)
    norms = np.linalg.norm(projected, axis=0)
    scale = np.where(norms > 0, norms, 1.0)  # a column of zeros stays one (σ = 0)
    _, sigma, vt = np.linalg.svd(projected / scale, full_matrices=False)
    null = sigma <= RANK_TOLERANCE * sigma[0]
    # A parameter with a share in an undetermined direction has no finite interval; the
    # others keep theirs (the pseudo-inverse on the determined directions).
    undetermined = (norms == 0) | np.any(np.abs(vt[null]) > NULL_SHARE, axis=0)
    inverse = (vt[~null].T / sigma[~null] ** 2) @ vt[~null] / np.outer(scale, scale)
    cov_theta = s2 * inverse
    cov_theta[undetermined, :] = cov_theta[:, undetermined] = np.nan
    se_theta = np.sqrt(np.clip(np.diag(cov_theta), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_theta / np.outer(se_theta, se_theta)
    se_offsets = np.zeros(problem.n_offsets)
    if problem.n_offsets:
        # A run's residuals carry its weight: o_i = −force_scale·mean(r_i) / weight_i.
        weight = problem.run_weights
        m = problem.force_scale * problem.run_means(jac)
        counts = np.asarray([len(lay.residual_samples) for lay in problem.layouts], dtype=float)
        variance = problem.force_scale**2 / counts + np.einsum("if,fg,ig->i", m, inverse, m)
        se_offsets = np.sqrt(s2 * np.clip(variance, 0, None)) / weight
    names = [n for n, u in zip(problem.free, undetermined, strict=True) if u]
    result = Uncertainty(s2, dof, cov_theta, se_theta, corr, se_offsets,
                         resolved=not names, undetermined=names)  # fmt: skip
    arrays = fit_arrays(problem, projected, e)
    methods, shares = covariance_methods(arrays, s2, dof, inverse, undetermined)
    result.methods.update(methods)
    result.arrays = arrays
    if shares is not None:
        alone = [lay.name for lay, share in zip(problem.layouts, shares, strict=True)
                 if share < JACKKNIFE_SHARE]  # fmt: skip
        if alone:
            result.warnings.append(
                f"without {', '.join(alone[:6])}{' and more' if len(alone) > 6 else ''} the "
                f"other runs keep less than {JACKKNIFE_SHARE:.0%} of the information on some "
                "direction: the run jackknife there is no small step and its interval is "
                "not reliable (fdident fit --bootstrap, or more runs)"
            )
    _identifiability(problem, w, result)
    return result


def fit_arrays(problem, projected: np.ndarray, residual: np.ndarray) -> FitArrays:
    """The arrays every interval method needs (:class:`fdident.identify.misfit.FitArrays`)."""
    phase = []
    for run, lay in zip(problem.runs, problem.layouts, strict=True):
        time = np.asarray(run.time)
        phase.append((time[lay.residual_samples] - float(time[0])) * run.frequency)
    runs = np.asarray(problem._residual_runs, dtype=int)
    return FitArrays(np.asarray(projected), np.asarray(residual, dtype=float), runs,
                     np.concatenate(phase), np.asarray(problem.run_weights))  # fmt: skip


def covariance_methods(
    arrays: FitArrays, s2: float, dof: int, inverse: np.ndarray, undetermined: np.ndarray
) -> tuple[dict[str, Covariance], np.ndarray | None]:
    """Every interval method's covariance from a fit's arrays (METHODS but the bootstrap),
    and the run jackknife's information shares (None with fewer than MIN_JACKKNIFE_RUNS runs).
    ``inverse`` is (J_PᵀWJ_P)⁺ and ``s2`` the residual variance with ``dof`` degrees of
    freedom."""
    jac, e = arrays.jac, arrays.residual
    out: dict[str, Covariance] = {}

    def keep(method, cov, groups):
        cov = np.array(cov, dtype=float)
        cov[undetermined, :] = cov[:, undetermined] = np.nan
        out[method] = Covariance(method, cov, max(int(groups), 1))

    cov_theta = s2 * inverse
    keep("wald", cov_theta, dof)
    cov_theta = out["wald"].covariance_theta
    blocks = arrays.cycle_blocks()
    for method, groups_of in (("sandwich-cycles", blocks), ("sandwich-runs", arrays.runs)):
        cov, groups = sandwich(jac, e, inverse, groups_of)
        keep(method, cov, groups - 1)
    shares = None
    n_runs = int(np.unique(arrays.runs).size)
    if n_runs >= MIN_JACKKNIFE_RUNS:
        cov, shares = jackknife_with_shares(jac, e, arrays.runs)
        keep("jackknife-runs", cov, n_runs - 1)
        cov[undetermined, :] = cov[:, undetermined] = 0.0
        floor = dominating(cov, np.nan_to_num(cov_theta))
        keep("jackknife-floor", floor, n_runs - 1)
    extra, energy = systematic_parts_of(arrays)
    t = t_quantile(dof)
    # Set membership: every θ whose fit is worse by less than the cycle-repeating residual's
    # energy is consistent with a model error of that size: ½·δθᵀ(JᵀJ)δθ <= ½·E_sys, i.e.
    # a Wald-shaped interval with t²·Cov = E_sys·(JᵀJ)⁻¹.
    keep("set-membership", (max(energy, s2 * t**2) / t**2) * inverse, dof)
    cov = inverse @ (block_meat(jac, e, blocks) + extra) @ inverse
    keep("discrepancy", cov, out["sandwich-cycles"].dof)
    envelope = systematic_envelope(arrays)
    # Bias bound: Wald ± the largest shift of each parameter by a discrepancy within the
    # measured systematic envelope (fdident.identify.misfit).
    bound = bias_bound(arrays, inverse, envelope)
    keep("bias-bound", widened(np.nan_to_num(cov_theta), ABSORBED * bound, t), dof)
    # The run jackknife floored at Wald (the adequate fit's interval) ± the bias bound
    # itself (no factor: the jackknife counts the runs' disagreement the bound leaves out).
    if "jackknife-floor" in out:
        floor = np.nan_to_num(out["jackknife-floor"].covariance_theta)
        groups = out["jackknife-floor"].dof
        keep("floor-bias", widened(floor, bound, t_quantile(groups)), groups)
        keep("floor-quadrature", quadrature_interval(floor, bound, t_quantile(groups)), groups)
    # The bias-bound interval of the equal-weight estimate, centred on it (misfit.equal_weight).
    equal = equal_weight(arrays, dof) if n_runs >= MIN_JACKKNIFE_RUNS else None
    if equal is not None:  # measured with 9 runs (benchmarks/bench_coverage.py)
        own = bias_bound(equal.arrays, equal.inverse, systematic_envelope(equal.arrays))
        cov = np.nan_to_num(equal.s2 * equal.inverse)
        keep("equal-weight-bias", widened(cov, ABSORBED * own, t), dof)
        out["equal-weight-bias"].shift = np.where(undetermined, np.nan, equal.shift)
    # Local set membership: each parameter's tolerance the envelope's energy seen through
    # its row of G (never narrower than Wald).
    local = local_energy(arrays, inverse, envelope)
    variance = np.maximum(local, s2 * t**2) / t**2 * np.diag(inverse)
    se = np.sqrt(np.clip(np.diag(cov_theta), 0, None))
    factor = np.where(se > 0, np.sqrt(variance) / np.where(se > 0, se, 1.0), 1.0)
    keep("local-set-membership", cov_theta * np.outer(factor, factor), dof)
    return out, shares


def dominating(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """first + (second − first)⁺: a covariance no smaller than either in any direction (the
    positive part of the difference by its eigen-decomposition)."""
    values, vectors = np.linalg.eigh(0.5 * ((second - first) + (second - first).T))
    return first + (vectors * np.clip(values, 0.0, None)) @ vectors.T


def cycle_blocks(problem) -> np.ndarray:
    """Block index of every residual row: one block per recorded cycle of each run."""
    out, first = [], 0
    for run, lay in zip(problem.runs, problem.layouts, strict=True):
        time = np.asarray(run.time)
        cycle = np.floor((time[lay.residual_samples] - time[0]) * run.frequency + 1e-9)
        cycle = cycle.astype(int) - int(cycle.min())
        out.append(first + cycle)
        first += int(cycle.max()) + 1
    return np.concatenate(out)


def block_meat(jac, residual, blocks) -> np.ndarray:
    """Σ_b s_b s_bᵀ with s_b = J_bᵀ r_b, times the G/(G − 1) small-sample factor."""
    groups = np.unique(blocks)
    scores = np.zeros((groups.size, jac.shape[1]))
    np.add.at(scores, np.searchsorted(groups, blocks), jac * residual[:, None])
    return scores.T @ scores * groups.size / max(groups.size - 1, 1)


def sandwich(jac, residual, inverse, blocks) -> tuple[np.ndarray, int]:
    """Cluster-robust covariance B⁺·(Σ_b s_b s_bᵀ)·B⁺ with s_b = J_bᵀ r_b, the G/(G − 1)
    small-sample factor, and the number of blocks G."""
    return inverse @ block_meat(jac, residual, blocks) @ inverse, int(np.unique(blocks).size)


def discrepancy_meat(problem, jac, residual) -> np.ndarray:
    """Σ_i J_iᵀ·Σ_δ,i·J_i: the information a model discrepancy δ_i like the one the fit
    leaves takes from each run i (Kennedy & O'Hagan's discrepancy, its covariance taken
    from the data).

    δ_i is the run's residual averaged by phase over its cycles (the part that repeats every
    cycle, as in :func:`fdident.identify.adequacy.systematic_rms`); Σ_δ,i is its circular
    autocovariance in phase, the random part of the bin means removed at lag 0 and the
    spectrum clipped at zero (positive semi-definite). The discrepancy is taken as a random
    function of phase of that covariance, independent between runs, equally likely to lie
    along the parameters' sensitivities as across them: the part of the true discrepancy
    the parameters absorb leaves no residual, and this is its stand-in.
    """
    return systematic_parts(problem, jac, residual)[0]


def systematic_parts(problem, jac, residual) -> tuple[np.ndarray, float]:
    """:func:`discrepancy_meat` and the energy Σ_k δ_k² of the cycle-repeating residual over
    all runs (scaled, weighted units; the random part of the phase means removed)."""
    return systematic_parts_of(fit_arrays(problem, jac, residual))


def systematic_parts_of(arrays: FitArrays) -> tuple[np.ndarray, float]:
    """:func:`systematic_parts` from a fit's arrays."""
    jac = arrays.jac
    meat, energy = np.zeros((jac.shape[1], jac.shape[1])), 0.0
    for run in np.unique(arrays.runs):
        rows = arrays.runs == run
        phase = arrays.phase[rows]
        cycles = float(np.ptp(phase))
        if cycles < 1.5:
            continue  # one cycle: nothing repeats to tell discrepancy from noise
        bins = max(8, int(phase.size / cycles))
        index = np.minimum((np.mod(phase, 1.0) * bins).astype(int), bins - 1)
        count = np.bincount(index, minlength=bins).astype(float)
        r = arrays.residual[rows]
        use = count >= 2
        total = np.bincount(index, r, minlength=bins)
        mean = np.where(use, total / np.maximum(count, 1), 0.0)
        squares = np.bincount(index, r**2, minlength=bins)
        var = np.where(use, (squares - count * mean**2) / np.maximum(count - 1, 1), 0.0)
        spectrum = np.abs(np.fft.fft(mean)) ** 2 / bins  # periodogram of the bin means
        spectrum -= float(np.sum(np.where(use, var / np.maximum(count, 1), 0.0))) / bins
        spectrum = np.clip(spectrum, 0.0, None)  # white part of the noise in the means out
        energy += phase.size * float(np.mean(spectrum))  # n_i · c_i(0)
        sums = np.zeros((bins, jac.shape[1]))
        np.add.at(sums, index, jac[rows])
        transformed = np.fft.fft(sums, axis=0)
        # Σ_{b,b'} S_b S_b'ᵀ c(b − b') = (1/B) Σ_ω ĉ(ω) Ŝ(ω) Ŝ(ω)ᴴ (c circular, ĉ = spectrum·B/B)
        meat += np.real(np.einsum("w,wi,wj->ij", spectrum, transformed, transformed.conj())) / bins
    return meat, energy


def jackknife(jac, residual, blocks) -> np.ndarray:
    """Delete-one-block jackknife of θ, each deletion a Gauss-Newton step from the optimum:
    δ_g = (JᵀJ − J_gᵀJ_g)⁻¹·J_gᵀr_g (the other blocks' gradient is −J_gᵀr_g there)."""
    return jackknife_with_shares(jac, residual, blocks)[0]


def jackknife_with_shares(jac, residual, blocks) -> tuple[np.ndarray, np.ndarray]:
    """:func:`jackknife` and, per block, the least share of the information that the other
    blocks keep in any direction (the smallest generalised eigenvalue of (JᵀJ − J_gᵀJ_g, JᵀJ)
    on the determined directions): near 0, one block alone determines a direction and its
    deletion step is no small step."""
    from scipy.linalg import eigh

    groups = np.unique(blocks)
    full = jac.T @ jac
    norms = np.sqrt(np.clip(np.diag(full), 0, None))
    keep = norms > 0
    scale = np.where(keep, norms, 1.0)
    deltas, shares = [], []
    for g in groups:
        rows = blocks == g
        jg = jac[rows]
        reduced = full - jg.T @ jg
        deltas.append(np.linalg.lstsq(reduced, jg.T @ residual[rows], rcond=1e-12)[0])
        a = (reduced / np.outer(scale, scale))[np.ix_(keep, keep)]
        b = (full / np.outer(scale, scale))[np.ix_(keep, keep)]
        try:
            shares.append(float(eigh(a, b, eigvals_only=True)[0]))
        except np.linalg.LinAlgError:  # the full information itself is singular
            shares.append(0.0)
    deltas = np.asarray(deltas)
    centred = deltas - deltas.mean(axis=0)
    n = groups.size
    return (n - 1) / n * centred.T @ centred, np.asarray(shares)


def t_quantile(dof: int, level: float = 0.95) -> float:
    """The two-sided ``level`` quantile of Student's t with ``dof`` degrees of freedom:
    ``scipy.stats.t.ppf(0.5 + level / 2, dof)``, the same number (its ``_ppf`` is this
    ``stdtrit``) without importing ``scipy.stats`` (0.5 s of a fit's start)."""
    return float(stdtrit(dof, 0.5 + level / 2))


def _identifiability(problem, w: np.ndarray, u: Uncertainty) -> None:
    names = problem.free
    theta = w[problem.index_theta]
    low, high = problem.scaling.bounds()
    span = np.where(np.isfinite(high - low), high - low, 1.0)
    for i, name in enumerate(names):
        if (
            theta[i] - low[i] < BOUND_MARGIN * span[i]
            or high[i] - theta[i] < BOUND_MARGIN * span[i]
        ):
            u.at_bound.append(name)
            u.warnings.append(f"{name} ended at or near its bound: its interval is not reliable")
    if not u.resolved:
        u.warnings.append(
            "the information matrix is singular: the data do not determine "
            f"{', '.join(u.undetermined)} (no interval; the other intervals stand)"
        )
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(u.correlation[i, j]) > CORRELATION_WARNING:
                u.warnings.append(
                    f"{names[i]} and {names[j]} are correlated ({u.correlation[i, j]:+.3f}): "
                    "the data determine a combination of them better than either"
                )
    # Weakest Fisher-information directions = largest-variance directions of Cov(θ), among
    # the determined parameters.
    kept = [i for i, name in enumerate(names) if name not in u.undetermined]
    values, vectors = np.linalg.eigh(u.covariance_theta[np.ix_(kept, kept)])
    label = ["ln " if k == "log" else "" for k in problem.scaling.kinds]
    for index in np.argsort(values)[::-1][: min(3, len(kept))]:
        vector = vectors[:, index] * np.sign(vectors[np.argmax(np.abs(vectors[:, index])), index])
        parts = {
            names[kept[k]]: float(vector[k])
            for k in np.argsort(-np.abs(vector)) if abs(vector[k]) > 0.2
        }  # fmt: skip
        std = float(np.sqrt(max(values[index], 0.0)))
        u.weakest_directions.append((std, parts))
        if std > 0.5:
            text = " + ".join(f"{c:+.2f}·{label[names.index(n)]}{n}" for n, c in parts.items())
            u.warnings.append(
                f"direction {text} is poorly resolved (standard error {std:.2g} in scaled units)"
            )
