"""Constrained Gauss–Newton on the lifted multiple-shooting problem (``solver: gauss-newton``).

The variables are those of :class:`~fdident.identify.problem.ShootingProblem`: the scaled
free parameters θ, one force offset per run, the shooting nodes (each run's first node
pinned) and the lifted residuals e, which are set to r(w) at every point, so that only the
continuity gaps c(w) remain as constraints. Each iteration linearises the gaps and the
residuals with the sample map's exact sensitivities and solves the Gauss–Newton subproblem

    min ½‖P(r + R_n Δn + R_θ Δθ)‖²   s.t.  c + C_n Δn + C_θ Δθ = 0,
                                          θ_low ≤ θ + Δθ ≤ θ_high,  |Δθ_i| ≤ Δ,

by condensing (Bock's constrained Gauss–Newton for multiple shooting): C_n, the gaps'
derivative with respect to the free nodes, is block lower-bidiagonal with unit diagonal, so
Δn = −C_n⁻¹(c + C_θ Δθ) costs one sparse triangular solve for 1 + n_θ right-hand sides and
leaves a bounded linear least-squares problem in θ alone (P removes each run's mean: the
offsets at their optimum, as in the trust region), solved exactly (bounded-variable least
squares, 8–14 columns).

Globalisation: a trust region, the box |Δθ_i| ≤ Δ in the scaled θ (log units by default).
The trial point moves θ, the offsets and the nodes by the linearised step; its continuity
gaps (second order in the step) are then closed by Newton's method on the free nodes
(:func:`_closed`; quadratic, in parallel over the intervals: measured 0.25 → 5e-4 → 3e-8 MPa),
so that every iterate is continuous and the cost is a merit function without a penalty
weight. A trial is accepted when the cost falls by at least ACCEPT of what the linear model
predicts; Δ doubles after a good step that reached it and shrinks after a poor or failed one
(a node that leaves its bounds, a sample map that does not converge, gaps that do not close).
An earlier version merged the gaps into an exact-penalty merit ½‖r‖² + ν‖c‖₁ instead: with
the continuity multipliers near 1.5e3 the penalty on gaps of 1e-5 MPa outweighed cost
decreases of 0.04 and the solve crawled (150 iterations, cost 1857.0 against the optimum's
1849.9 on 12 runs of blind damper 0); with Levenberg–Marquardt damping instead of the box it
took early steps of 5–7 log units into the closed-FD-valve plateau (cost 3677).

Convergence is proved, not assumed: the solve ends successfully only when every gap is
below GAP_TOLERANCE and the full Gauss–Newton step (bounded, no trust region) promises a
relative decrease of the cost below ``tolerance``. Otherwise it ends after ``max_iter``
sample-map calls, or when Δ falls below MIN_RADIUS without an acceptable step, with
``success`` False and the reason in ``status``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import lsq_linear

from fdident.errors import FitError
from fdident.identify.problem import ShootingProblem

GAP_TOLERANCE = 1e-8  # largest continuity gap of a converged solution [MPa, cm³]
NEWTON_LIMIT = 1e-8  # a trial point whose sample map leaves a larger stage residual fails
ACCEPT = 1e-4  # accept a step when the actual / predicted cost decrease exceeds this
INITIAL_RADIUS = 0.5  # trust-region box half-width in the scaled θ (log: a factor 1.65)
MAX_RADIUS = 8.0
MIN_RADIUS = 1e-10  # no acceptable step within this radius: stalled
MAX_CLOSING = 4  # Newton iterations on the nodes to close a trial's gaps


@dataclass
class GaussNewtonSolution:
    """Outcome of :func:`solve`."""

    w: np.ndarray
    success: bool
    status: str
    iterations: int
    cost: float


class _Linearisation:
    """Gaps, residuals and their condensed Gauss–Newton model at one point w."""

    def __init__(self, problem: ShootingProblem, w: np.ndarray, free_nodes: np.ndarray):
        g, values, self.newton = problem.evaluate(w)
        n_c = problem.n_continuity
        self.w = w.copy()
        # The lifted residual variables follow the point: e = r(w), so g's residual rows are 0.
        self.w[problem.index_e] += g[n_c:]
        self.r = self.w[problem.index_e]
        self.c = g[:n_c]
        sparsity = problem.jacobian_sparsity
        jac = sp.csc_matrix((values, sparsity.row(), sparsity.colind()), shape=sparsity.shape)
        continuity, residual = jac[:n_c], jac[n_c:]
        theta = problem.index_theta
        c_nodes = continuity[:, free_nodes].tocsc()
        self.lu = spla.splu(c_nodes, permc_spec="NATURAL")
        rhs = np.column_stack([self.c, continuity[:, theta].toarray()])
        x = self.lu.solve(rhs) if n_c else np.zeros((0, 1 + problem.n_free))
        self.dn0, self.dn_theta = -x[:, 0], -x[:, 1:]
        self.r_nodes = residual[:, free_nodes].tocsr()
        self.r_tilde = self.r + self.r_nodes @ self.dn0
        self.j_tilde = residual[:, theta].toarray() + self.r_nodes @ self.dn_theta
        self.problem = problem
        self.pr = problem.project(self.r_tilde)
        self.pj = problem.project(self.j_tilde)
        self.cost = 0.5 * float(self.r @ self.r)
        self.gap_max = float(np.max(np.abs(self.c))) if n_c else 0.0

    def step(self, radius: float, low: np.ndarray, high: np.ndarray):
        """Δθ of the bounded subproblem within the box |Δθ_i| <= radius (the trust region,
        in the scaled θ: log units by default) and the model's residual after it."""
        theta = self.w[self.problem.index_theta]
        lb = np.maximum(low - theta, -radius)
        ub = np.minimum(high - theta, radius)
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)  # θ on a bound stays feasible
        d = lsq_linear(self.pj, -self.pr, bounds=(lb, ub), method="bvls").x
        return d, self.pr + self.pj @ d

    def trial(self, d: np.ndarray, model: np.ndarray, free_nodes: np.ndarray) -> np.ndarray:
        """The point after Δθ = d: nodes moved by the linearised continuity, offsets to the
        model's optimum (each run's mean of the linearised residual removed)."""
        p = self.problem
        w = self.w.copy()
        w[p.index_theta] += d
        w[free_nodes] += self.dn0 + self.dn_theta @ d
        if p.n_offsets:
            full = self.r_tilde + self.j_tilde @ d  # with the current offsets
            # A run's offset o adds weight · o / force_scale to each of its residuals.
            w[p.index_offsets] -= p.force_scale * p.run_means(full) / p.run_weights
        w[p.index_e] = model  # replaced by r(w) when the trial is evaluated
        return w


def solve(problem: ShootingProblem, w0: np.ndarray, max_iter: int, tolerance: float,
          report=None) -> GaussNewtonSolution:  # fmt: skip
    """The lifted problem from ``w0`` (its first nodes are pinned at their values there).

    ``report(iteration, cost, max_gap, step, radius, promised)`` is called at each accepted
    point (``promised``: the decrease the full Gauss–Newton step predicts).
    """
    low, high = problem.bounds(w0)
    free_nodes = free_node_indices(problem)
    theta_low, theta_high = low[problem.index_theta], high[problem.index_theta]
    node_low, node_high = low[free_nodes], high[free_nodes]
    w = np.clip(w0, low, high)
    lin = _Linearisation(problem, w, free_nodes)
    if lin.newton > NEWTON_LIMIT:
        return GaussNewtonSolution(lin.w, False, "the sample map did not converge at the start",
                                   0, lin.cost)  # fmt: skip
    radius = INITIAL_RADIUS
    iterations, step_size = 1, 0.0
    while True:
        # Convergence: feasible, and the undamped step promises (almost) nothing more.
        d0, model0 = lin.step(math.inf, theta_low, theta_high)
        promised = 0.5 * float(lin.pr @ lin.pr - model0 @ model0)
        if report is not None:
            report(iterations - 1, lin.cost, lin.gap_max, step_size, radius, promised)
        if lin.gap_max <= GAP_TOLERANCE and promised <= tolerance * max(lin.cost, 1.0):
            return GaussNewtonSolution(lin.w, True, "Solve_Succeeded", iterations, lin.cost)
        if iterations >= max_iter:
            return GaussNewtonSolution(
                lin.w, False, f"Maximum_Iterations_Exceeded ({max_iter} sample-map calls; "
                f"largest gap {lin.gap_max:.2g}, promised decrease {promised:.2g})",
                iterations, lin.cost,
            )  # fmt: skip
        accepted = None
        while accepted is None:
            if radius < MIN_RADIUS:
                return GaussNewtonSolution(
                    lin.w, False, f"Stalled (no acceptable step within radius {radius:.2g})",
                    iterations, lin.cost,
                )  # fmt: skip
            d, model = lin.step(radius, theta_low, theta_high)
            predicted = 0.5 * float(lin.r @ lin.r - model @ model)
            trial, used = _closed(problem, lin.trial(d, model, free_nodes), free_nodes,
                                  node_low, node_high)  # fmt: skip
            iterations += used
            if trial is None or predicted <= 0:
                radius *= 0.25
                if iterations >= max_iter:
                    break
                continue
            ratio = (lin.cost - trial.cost) / predicted
            if ratio < ACCEPT:
                radius = 0.25 * float(np.max(np.abs(d)))
                if iterations >= max_iter:
                    break
                continue
            accepted = trial
            step_size = float(np.max(np.abs(d))) if d.size else 0.0
            if ratio < 0.25:
                radius = 0.5 * step_size
            elif ratio > 0.75 and step_size >= 0.99 * radius:
                radius = min(2.0 * radius, MAX_RADIUS)
        if accepted is None:
            continue  # the iteration limit: reported at the top of the loop
        lin = accepted


def free_node_indices(problem: ShootingProblem) -> np.ndarray:
    """Indices in w of the shooting nodes that are not pinned (after ``problem.bounds``):
    the variables the continuity gaps are solved for."""
    pinned = np.zeros(problem.n_w, dtype=bool)
    pinned[problem.pinned] = True
    nodes = np.arange(problem.index_nodes.start, problem.index_nodes.stop)
    free_nodes = nodes[~pinned[nodes]]
    if len(free_nodes) != problem.n_continuity:
        raise FitError("the multiple-shooting Gauss–Newton needs every state of each run's "
                       "first node pinned")  # fmt: skip
    return free_nodes


def _closed(problem, w, free_nodes, node_low, node_high):
    """The trial point ``w`` with its continuity gaps closed by Newton's method on the free
    nodes (θ and offsets held; each iteration one sample-map call, in parallel over the
    intervals, converging quadratically: gaps 0.25 -> 5e-4 -> 3e-8 MPa measured). Returns
    (linearisation, sample-map calls), or (None, calls) when a node leaves its bounds, the
    map does not converge or the gaps do not close within MAX_CLOSING calls."""
    for used in range(1, MAX_CLOSING + 1):
        nodes = w[free_nodes]
        if np.any(nodes < node_low) or np.any(nodes > node_high):
            return None, used - 1
        lin = _Linearisation(problem, w, free_nodes)
        if lin.newton > NEWTON_LIMIT or not math.isfinite(lin.cost):
            return None, used
        if lin.gap_max <= GAP_TOLERANCE:
            return lin, used
        w = lin.w.copy()
        w[free_nodes] += lin.dn0
    return None, MAX_CLOSING
