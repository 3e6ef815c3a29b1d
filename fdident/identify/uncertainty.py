"""Covariance, confidence intervals and identifiability from the Gauss-Newton KKT system.

At the solution w* of the lifted problem min ½‖e‖² s.t. c(w) = 0, a perturbation δ
of the measured forces (scaled residual rows) moves the solution by
dw = (K⁻¹)_{w,c}·δ with K = [[H, Aᵀ], [A, 0]], H = diag(0, I_e), A = ∂c/∂w. With
δ ~ N(0, s²·I) and s² = ‖e‖²/(m − n_estimated) the covariance of the estimated
variables is s²·(K⁻¹)_{w,res}(K⁻¹)_{res,w}. The node states of every run (its
initial state included) are estimated too and are counted in the degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy import stats
from scipy.sparse.linalg import splu

CORRELATION_WARNING = 0.95
BOUND_MARGIN = 1e-3  # fraction of the θ range that counts as "at the bound"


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


def analyse(problem, w: np.ndarray) -> Uncertainty:
    """Covariance of the free parameters and offsets at the solution ``w``."""
    # Pinned variables (lower = upper bound) are constants, not unknowns: drop their columns.
    keep = np.setdiff1d(np.arange(problem.n_w), getattr(problem, "pinned", []))
    A = problem.jacobian(w)[:, keep]
    n_w, n_g = keep.size, A.shape[0]
    h = np.zeros(problem.n_w)
    h[problem.index_e] = 1.0
    K = sp.bmat([[sp.diags(h[keep]), A.T], [A, None]], format="csc")
    e = w[problem.index_e]
    n_estimated = problem.n_free + problem.n_offsets + problem.model.n_states * len(problem.layouts)
    dof = max(problem.n_residuals - n_estimated, 1)
    s2 = float(e @ e) / dof
    n_est = problem.n_free + problem.n_offsets
    residual_rows = slice(n_w + problem.n_continuity, n_w + n_g)
    try:
        lu = splu(K)
        rhs = np.zeros((K.shape[0], n_est))
        rhs[np.arange(n_est), np.arange(n_est)] = 1.0  # θ and offsets come first (never pinned)
        Z = lu.solve(rhs)[residual_rows]
        cov = s2 * (Z.T @ Z)
        resolved = bool(np.all(np.isfinite(cov)))
    except RuntimeError:  # singular KKT matrix: some combination is not determined at all
        cov, resolved = np.full((n_est, n_est), np.nan), False
    cov_theta = cov[: problem.n_free, : problem.n_free]
    se_theta = np.sqrt(np.clip(np.diag(cov_theta), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_theta / np.outer(se_theta, se_theta)
    se_offsets = np.sqrt(np.clip(np.diag(cov)[problem.n_free :], 0, None))
    result = Uncertainty(s2, dof, cov_theta, se_theta, corr, se_offsets, resolved=resolved)
    _identifiability(problem, w, result)
    return result


def t_quantile(dof: int, level: float = 0.95) -> float:
    return float(stats.t.ppf(0.5 + level / 2, dof))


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
        u.warnings.append("the KKT matrix is singular: some parameter combination is undetermined")
        return
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(u.correlation[i, j]) > CORRELATION_WARNING:
                u.warnings.append(
                    f"{names[i]} and {names[j]} are correlated ({u.correlation[i, j]:+.3f}): "
                    "the data determine a combination of them better than either"
                )
    # Weakest Fisher-information directions = largest-variance directions of Cov(θ).
    values, vectors = np.linalg.eigh(u.covariance_theta)
    label = ["ln " if k == "log" else "" for k in problem.scaling.kinds]
    for index in np.argsort(values)[::-1][: min(3, len(names))]:
        vector = vectors[:, index] * np.sign(vectors[np.argmax(np.abs(vectors[:, index])), index])
        parts = {
            names[k]: float(vector[k]) for k in np.argsort(-np.abs(vector)) if abs(vector[k]) > 0.2
        }
        std = float(np.sqrt(max(values[index], 0.0)))
        u.weakest_directions.append((std, parts))
        if std > 0.5:
            text = " + ".join(f"{c:+.2f}·{label[names.index(n)]}{n}" for n, c in parts.items())
            u.warnings.append(
                f"direction {text} is poorly resolved (standard error {std:.2g} in scaled units)"
            )
