"""The bias bound of a model-form discrepancy (fdident.identify.misfit) on linear models
whose discrepancy is known."""

from __future__ import annotations

import math

import numpy as np

from fdident.identify.misfit import (
    QUADRATURE,
    Envelope,
    FitArrays,
    bias_bound,
    equal_weight,
    gain,
    systematic_envelope,
    widened,
)
from fdident.identify.uncertainty import covariance_methods, t_quantile

RUNS, PER_CYCLE, CYCLES = 6, 200, 2


def run_means_removed(values, runs):
    """Each run's mean removed (the offsets' projection P)."""
    means = np.array([values[runs == i].mean(axis=0) for i in range(RUNS)])
    return values - means[runs]


def valve_case(rng, amplitude=3.0, sigma=1.0):
    """y = X·β + δ + ε over 6 runs of 2 cycles: column 0 a valve-like term active in the
    first half cycle, column 1 one active in the second half only (a full sine period
    there: zero mean per run, so the offsets' projection leaves it alone and it is
    orthogonal to column 0); δ a sharp transition (a valve smoothing the model does not
    have) at phase 0.05, repeating every cycle, where only column 0 is sensitive. Returns
    the fit's arrays, (JᵀJ)⁻¹, s², the error β̂ − β and the true shift G·δ."""
    phase = np.tile(np.arange(PER_CYCLE * CYCLES) / PER_CYCLE, RUNS)
    runs = np.repeat(np.arange(RUNS), PER_CYCLE * CYCLES)
    f = np.mod(phase, 1.0)
    level = 1.0 + runs  # runs of different amplitude
    x = np.column_stack([np.clip(np.sin(2 * np.pi * f), 0, None) ** 2 * level,
                         np.sin(4 * np.pi * f) * (f >= 0.5) * level])  # fmt: skip
    x = run_means_removed(x, runs)
    delta = amplitude * sigma * np.tanh((f - 0.05) / 0.02) * np.exp(-(((f - 0.05) / 0.08) ** 2))
    delta = run_means_removed(delta, runs)
    beta = np.array([1.0, -2.0])
    y = x @ beta + delta + rng.normal(0.0, sigma, x.shape[0])
    inverse = np.linalg.inv(x.T @ x)
    estimate = inverse @ x.T @ y
    residual = x @ estimate - y  # the fit's sign convention: model − data
    s2 = float(residual @ residual) / (y.size - 2)
    arrays = FitArrays(x, residual, runs, phase)
    return arrays, inverse, s2, estimate - beta, inverse @ x.T @ delta


def test_bias_bound_holds_the_true_shift_of_a_known_discrepancy():
    """On 30 noise draws of a linear model with a known cycle-repeating discrepancy, the
    bound from the measured envelope (the residual alone: the discrepancy is not given to
    it) holds the true shift G·δ of both parameters every time, and is not vacuous (less
    than 4× the shift of the sensitive parameter). Measured: bound / |shift| 1.82-2.77
    (column 0); with a significance cut at 2 standard errors it fails in 2 of 30."""
    rng = np.random.default_rng(11)
    ratios = []
    for _ in range(30):
        arrays, inverse, _, _, shift = valve_case(rng)
        bound = bias_bound(arrays, inverse, systematic_envelope(arrays))
        assert np.all(bound >= np.abs(shift)), (bound, shift)
        ratios.append(bound[0] / abs(shift[0]))
    assert max(ratios) < 4.0


def test_bias_bound_is_the_shift_of_the_worst_discrepancy_within_the_envelope():
    """With the envelope given (e_b per phase bin), the bound equals |G·δ| of the
    discrepancy with each bin's sign aligned with G's bin sum, and no discrepancy within the
    envelope moves the estimate further (200 random signs and magnitudes)."""
    rng = np.random.default_rng(3)
    arrays, inverse, _, _, _ = valve_case(rng)
    bins = arrays.runs * 16 + np.minimum((np.mod(arrays.phase, 1.0) * 16).astype(int), 15)
    envelope = Envelope(bins, rng.uniform(0.0, 2.0, RUNS * 16))
    bound = bias_bound(arrays, inverse, envelope)
    g = gain(arrays, inverse)
    for i in range(2):
        sums = np.bincount(bins, g[i], minlength=RUNS * 16)
        worst = np.sign(sums)[bins] * envelope.row_values()
        assert np.isclose(abs(g[i] @ worst), bound[i], rtol=1e-10)
        for _ in range(100):
            delta = rng.uniform(-1, 1, RUNS * 16)[bins] * envelope.row_values()
            assert abs(g[i] @ delta) <= bound[i] * (1 + 1e-12)


def test_bias_bound_holds_both_truths_where_one_set_membership_factor_cannot():
    """The discrepancy biases the sensitive parameter (column 0) and leaves the other alone.
    Wald misses column 0; set membership's single factor holds it only by widening column 1
    as much, more than 10× its Wald interval; the bias bound (Wald's and the run jackknife
    floor's) holds both truths (30 draws) with column 1 at most half as wide as set
    membership's. Measured: Wald holds column 0 in 0 of 30; set membership column 1 at
    11.5-12.7× Wald; bias-bound column 0 at 7.5-10.7× Wald, column 1 at 0.26-0.47 of set
    membership's width (floor-bias 0.25-0.47)."""
    rng = np.random.default_rng(7)
    held = {"wald": 0, "set-membership": 0, "bias-bound": 0, "floor-bias": 0}
    widths = {"set-membership": [], "bias-bound": [], "floor-bias": []}
    for _ in range(30):
        arrays, inverse, s2, error, _ = valve_case(rng)
        dof = arrays.residual.size - 2
        methods, _ = covariance_methods(arrays, s2, dof, inverse, np.zeros(2, dtype=bool))
        half = {m: t_quantile(methods[m].dof) * methods[m].std_error_theta for m in held}
        for m in held:
            held[m] += int(np.all(np.abs(error) <= half[m]))
        for m in widths:
            widths[m].append(half[m][1] / half["wald"][1])
    assert held["wald"] <= 3
    assert held["bias-bound"] == held["floor-bias"] == 30
    assert min(widths["set-membership"]) > 10.0
    for m in ("bias-bound", "floor-bias"):
        assert np.all(np.array(widths[m]) <= 0.5 * np.array(widths["set-membership"])), m


def test_widened_adds_the_bound_to_each_half_width_and_keeps_the_correlations():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T
    bound = np.array([0.5, 0.0, 2.0])
    t = 2.0
    out = widened(cov, bound, t)
    se, new = np.sqrt(np.diag(cov)), np.sqrt(np.diag(out))
    assert np.allclose(t * new, t * se + bound)
    assert np.allclose(out / np.outer(new, new), cov / np.outer(se, se))
    quadrature = np.sqrt(np.diag(widened(cov, bound, t, "quadrature")))
    assert np.allclose(t * quadrature, np.hypot(t * se, bound))


def test_runs_of_one_cycle_show_no_systematic_residual_and_the_bound_is_zero():
    """With one recorded cycle a run's repeating residual cannot be told from noise: no
    envelope, no bias bound, and bias-bound is Wald's interval."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 2))
    runs, phase = np.repeat(np.arange(3), 100), np.tile(np.arange(100) / 100.0, 3)
    arrays = FitArrays(x, rng.normal(size=300), runs, phase)
    inverse = np.linalg.inv(x.T @ x)
    envelope = systematic_envelope(arrays)
    assert envelope.rms.size == 0 and not np.any(envelope.row_values())
    assert not np.any(bias_bound(arrays, inverse, envelope))
    methods, _ = covariance_methods(arrays, 1.0, 298, inverse, np.zeros(2, dtype=bool))
    assert np.allclose(methods["bias-bound"].covariance_theta, methods["wald"].covariance_theta)


def weighted_valve_case(rng, amplitude=3.0):
    """The valve case with the runs' noise 10× apart (σ 0.3-3, log-spaced) and the same
    discrepancy in every run (a model-form error does not scale with the noise), fitted
    with the weights 1/σ_run normalised to mean square 1 as the fit's. Returns the weighted
    fit's arrays (weights in them), (J_PᵀWJ_P)⁻¹, s², the weighted estimate's error, the
    equal-weight (ordinary) least squares' error, X, δ and y."""
    phase = np.tile(np.arange(PER_CYCLE * CYCLES) / PER_CYCLE, RUNS)
    runs = np.repeat(np.arange(RUNS), PER_CYCLE * CYCLES)
    f = np.mod(phase, 1.0)
    x = np.column_stack([np.clip(np.sin(2 * np.pi * f), 0, None) ** 2 * (1.0 + runs),
                         np.sin(4 * np.pi * f) * (f >= 0.5) * (1.0 + runs)])  # fmt: skip
    x = run_means_removed(x, runs)
    delta = amplitude * np.tanh((f - 0.05) / 0.02) * np.exp(-(((f - 0.05) / 0.08) ** 2))
    delta = run_means_removed(delta, runs)
    sigma = np.geomspace(0.3, 3.0, RUNS)[::-1]
    beta = np.array([1.0, -2.0])
    y = x @ beta + delta + rng.normal(0.0, 1.0, x.shape[0]) * sigma[runs]
    weights = 1.0 / sigma
    weights /= np.sqrt(np.mean(weights[runs] ** 2))
    jac = x * weights[runs][:, None]
    inverse = np.linalg.inv(jac.T @ jac)
    estimate = inverse @ jac.T @ (y * weights[runs])
    residual = (x @ estimate - y) * weights[runs]
    s2 = float(residual @ residual) / (y.size - 2)
    arrays = FitArrays(jac, residual, runs, phase, weights)
    ordinary = np.linalg.solve(x.T @ x, x.T @ y)
    return arrays, inverse, s2, estimate - beta, ordinary - beta, x, delta


def test_equal_weight_step_lands_on_the_ordinary_least_squares_estimate():
    """On a linear model one Gauss-Newton step from the weighted optimum with every run
    weighted alike is the ordinary least-squares estimate (the run weights divided out; a
    step that kept them would be zero), and its residual is the ordinary one."""
    rng = np.random.default_rng(5)
    arrays, _, _, weighted, ordinary, x, _ = weighted_valve_case(rng)
    equal = equal_weight(arrays, arrays.residual.size - 2)
    assert np.linalg.norm(weighted - ordinary) > 0.01  # the two estimates differ
    assert np.allclose(weighted + equal.shift, ordinary, rtol=0, atol=1e-10)
    assert np.allclose(equal.inverse, np.linalg.inv(x.T @ x), rtol=1e-8)
    assert equal_weight(FitArrays(arrays.jac, arrays.residual, arrays.runs, arrays.phase),
                        10) is None  # fmt: skip


def test_equal_weight_bias_holds_the_truth_and_bounds_the_known_shift():
    """With the discrepancy the same in every run and the noise 10× apart, over 30 noise
    draws: equal-weight-bias is centred on the equal-weight (ordinary least-squares)
    estimate, holds both truths every time, and its bias bound from the residual alone
    holds the true shift (XᵀX)⁻¹Xᵀδ of that estimate. Here the noise, not the discrepancy,
    sets most runs' residual, and equal weights cost: its column-0 half-width is 1.6-2.5×
    floor-bias's (measured), the price README "Uncertainty" weighs on the damper family."""
    rng = np.random.default_rng(17)
    for _ in range(30):
        arrays, inverse, s2, weighted, ordinary, x, delta = weighted_valve_case(rng)
        dof = arrays.residual.size - 2
        methods, _ = covariance_methods(arrays, s2, dof, inverse, np.zeros(2, dtype=bool))
        method = methods["equal-weight-bias"]
        half = t_quantile(method.dof) * method.std_error_theta
        assert np.allclose(weighted + method.shift, ordinary, rtol=0, atol=1e-10)
        assert np.all(np.abs(ordinary) <= half), (ordinary, half)  # the truth inside
        equal = equal_weight(arrays, dof)
        bound = bias_bound(equal.arrays, equal.inverse, systematic_envelope(equal.arrays))
        assert np.all(bound >= np.abs(np.linalg.solve(x.T @ x, x.T @ delta)))


def test_a_shifted_interval_is_centred_on_the_estimate_plus_its_shift():
    """FitResult's intervals of a method with a shift (equal-weight-bias) are centred on the
    estimate moved by the shift in θ: a log-scaled parameter's centre value·e^Δ, a linear
    one's value + (dp/dθ)·Δ; without a shift, on the estimate."""
    from types import SimpleNamespace

    from fdident.identify.result import _intervals
    from fdident.identify.uncertainty import Covariance

    problem = SimpleNamespace(free=["a", "b"], scaling=SimpleNamespace(kinds=["log", "linear"]))
    values, slope = np.array([2.0, 10.0]), np.array([2.0, 3.0])
    cov = Covariance("x", np.diag([0.01, 0.04]), 10**6, shift=np.array([0.5, -1.0]))
    _, ci = _intervals(problem, values, slope, cov)
    t = t_quantile(10**6)
    centre_a = 2.0 * np.exp(0.5)
    assert np.allclose(ci["a"], (centre_a * np.exp(-t * 0.1), centre_a * np.exp(t * 0.1)))
    assert np.allclose(ci["b"], (10.0 - 3.0 - t * 0.6, 10.0 - 3.0 + t * 0.6))
    cov.shift = None
    _, ci = _intervals(problem, values, slope, cov)
    assert np.allclose(ci["b"], (10.0 - t * 0.6, 10.0 + t * 0.6))


def test_a_shift_beyond_floating_point_leaves_the_interval_unresolved():
    """A log-scaled parameter the equal-weight step moves by e^±800 (a blind damper's
    undetermined F_0a did): its interval is (0, ∞), not an OverflowError that ends the fit
    (nor (0, 0) the other way); the other parameter's interval stands."""
    from types import SimpleNamespace

    from fdident.identify.result import _intervals
    from fdident.identify.uncertainty import Covariance

    problem = SimpleNamespace(free=["a", "b"], scaling=SimpleNamespace(kinds=["log", "log"]))
    values, slope = np.array([2.0, 10.0]), np.array([2.0, 10.0])
    for far in (800.0, -800.0):
        cov = Covariance("x", np.diag([0.01, 0.04]), 10**6, shift=np.array([far, 0.5]))
        _, ci = _intervals(problem, values, slope, cov)
        assert ci["a"] == (0.0, math.inf)
        centre, spread = 10.0 * np.exp(0.5), np.exp(t_quantile(10**6) * 0.2)
        assert np.allclose(ci["b"], (centre / spread, centre * spread))


def test_floor_quadrature_combines_the_floor_and_the_bound_in_quadrature():
    """floor-quadrature (ci95 of a fit that is not adequate) has the t·standard error
    √((t·se_floor)² + (1.2·bound)²) exactly, not the sum (floor-bias). On the valve case,
    where Wald misses the sensitive parameter every time, it holds both truths in 30 of 30
    draws, each interval narrower than floor-bias's. Measured: 0.85-1.00 of floor-bias's
    half-width for column 0, 0.77-0.88 for column 1."""
    rng = np.random.default_rng(7)
    wald_held = 0
    for _ in range(30):
        arrays, inverse, s2, error, _ = valve_case(rng)
        dof = arrays.residual.size - 2
        methods, _ = covariance_methods(arrays, s2, dof, inverse, np.zeros(2, dtype=bool))
        floor = methods["jackknife-floor"]
        t = t_quantile(floor.dof)
        bound = bias_bound(arrays, inverse, systematic_envelope(arrays))
        half = t * methods["floor-quadrature"].std_error_theta
        assert np.allclose(half, np.hypot(t * floor.std_error_theta, QUADRATURE * bound))
        assert np.all(np.abs(error) <= half)
        wider = t_quantile(methods["floor-bias"].dof) * methods["floor-bias"].std_error_theta
        assert np.all(half < wider)
        wald = t_quantile(methods["wald"].dof) * methods["wald"].std_error_theta
        wald_held += int(np.all(np.abs(error) <= wald))
    assert wald_held == 0


def test_the_equal_weight_interval_leaves_the_other_methods_as_they_are():
    """Every other method's covariance is the same whether the arrays carry run weights
    (equal-weight-bias computed) or not: the equal-weight envelope and bound stay its own."""
    rng = np.random.default_rng(23)
    arrays, inverse, s2, _, _, _, _ = weighted_valve_case(rng)
    dof = arrays.residual.size - 2
    bare = FitArrays(arrays.jac, arrays.residual, arrays.runs, arrays.phase)
    with_weights, _ = covariance_methods(arrays, s2, dof, inverse, np.zeros(2, dtype=bool))
    without, _ = covariance_methods(bare, s2, dof, inverse, np.zeros(2, dtype=bool))
    assert set(with_weights) - set(without) == {"equal-weight-bias"}
    for method, cov in without.items():
        assert np.allclose(with_weights[method].covariance_theta, cov.covariance_theta,
                           rtol=1e-12, atol=0), method  # fmt: skip
