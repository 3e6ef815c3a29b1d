"""Interval methods: the robust covariances, per-run weights and the effective noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fdident.errors import FitError
from fdident.identify import FitSettings, fit
from fdident.identify.problem import ShootingProblem
from fdident.identify.uncertainty import jackknife, sandwich, t_quantile
from fdident.identify.weights import effective_noise, force_noise
from fdident.plan import TestPlan
from fdident.rig import Traces
from fdident.simulate import Simulator
from fdident.synth import perturbed, synthesize


def clustered_regression(rng, groups=12, size=40, rho_share=0.8):
    """y = X·β + u_g + ε: a common error u_g within each group (share rho_share of the
    variance), as a residual that repeats within a cycle or run."""
    x = rng.normal(size=(groups * size, 2))
    x[:, 1] = np.repeat(rng.normal(size=groups), size) + 0.3 * x[:, 1]  # a group-level regressor
    blocks = np.repeat(np.arange(groups), size)
    u = np.repeat(rng.normal(0, np.sqrt(rho_share), groups), size)
    y = x @ np.array([1.0, -2.0]) + u + rng.normal(0, np.sqrt(1 - rho_share), x.shape[0])
    return x, y, blocks


def test_sandwich_covers_where_wald_does_not_under_residuals_correlated_within_blocks():
    """400 data sets with errors shared within blocks: the Wald interval of the group-level
    coefficient holds the truth far less often than 95 %, the block sandwich (t with G − 1
    degrees of freedom) about 95 %. Measured: Wald 32 %, sandwich 93 %."""
    rng = np.random.default_rng(5)
    held = {"wald": 0, "sandwich": 0}
    for _ in range(400):
        x, y, blocks = clustered_regression(rng)
        inverse = np.linalg.inv(x.T @ x)
        beta = inverse @ x.T @ y
        r = y - x @ beta
        s2 = r @ r / (len(y) - 2)
        cov_s, groups = sandwich(x, r, inverse, blocks)
        for name, cov, dof in (("wald", s2 * inverse, len(y) - 2), ("sandwich", cov_s, groups - 1)):
            half = t_quantile(dof) * np.sqrt(cov[1, 1])
            held[name] += abs(beta[1] + 2.0) <= half
    assert held["wald"] / 400 < 0.6
    assert held["sandwich"] / 400 >= 0.9


def test_one_step_jackknife_equals_refits_for_a_linear_model():
    """For a linear least-squares problem the Gauss-Newton step that removes a block is the
    refit without it, so the one-step jackknife is the exact delete-one-block jackknife."""
    rng = np.random.default_rng(2)
    x, y, blocks = clustered_regression(rng, groups=7, size=15)
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    r = x @ beta - y  # the fit's sign convention: model − data
    refits = np.array([np.linalg.lstsq(x[blocks != g], y[blocks != g], rcond=None)[0]
                       for g in range(7)])  # fmt: skip
    centred = refits - refits.mean(axis=0)
    expected = 6 / 7 * centred.T @ centred
    assert np.allclose(jackknife(x, r, blocks), expected, rtol=1e-9, atol=0)


def test_run_weights_scale_residuals_and_jacobian_rows_of_both_formulations(small_traces, fd_truth):
    """Weights (2, 0.5): the single-shooting residuals and Jacobian rows of each run are its
    weight times the unweighted ones, and the lifted problem's Jacobian still matches
    central differences of its constraints."""
    free = ["g_PVR", "A_CO"]
    problem = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    w0 = problem.initial_guess(np.array([0.05, -0.05]))
    theta, starts = w0[problem.index_theta], problem.pinned_starts(w0)
    r1, j1 = problem.single_shooting(theta, starts)
    problem.set_run_weights([2.0, 0.5])
    r2, j2 = problem.single_shooting(theta, starts)
    rows = problem.row_weights
    assert set(np.unique(rows)) == {0.5, 2.0}
    assert np.allclose(r2, rows * r1) and np.allclose(j2, rows[:, None] * j1)
    w = problem.initial_guess(np.array([0.05, -0.05]))
    assert np.allclose(problem.evaluate(w, jacobian=False)[0][problem.n_continuity :], 0,
                       atol=1e-9)  # fmt: skip
    model, measured = problem.model_forces(w)
    unweighted = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    model1, _ = unweighted.model_forces(unweighted.initial_guess(np.array([0.05, -0.05])))
    assert np.allclose(model, model1, rtol=1e-9, atol=1e-9)
    jac = problem.jacobian(w)
    for column in [0, 1, problem.index_offsets.start, problem.index_offsets.start + 1]:
        h = 1e-6
        up, down = w.copy(), w.copy()
        up[column] += h
        down[column] -= h
        finite = (problem.evaluate(up, False)[0] - problem.evaluate(down, False)[0]) / (2 * h)
        exact = jac[:, [column]].toarray().ravel()
        assert np.max(np.abs(finite - exact)) <= 1e-5 * max(1.0, np.max(np.abs(finite)))
    with pytest.raises(FitError, match="positive"):
        problem.set_run_weights([1.0, 0.0])


def test_effective_noise_finds_each_runs_force_and_displacement_noise(fd_truth):
    """Force noise of 2 N and 20 N and displacement noise of 20 µm and 5 µm added to clean
    runs: σ_F and σ_x estimated from the records within 10 %, the displacement noise's effect
    on the model force is there, larger relative to the force where σ_x is larger, and the
    run with the larger effective noise is weighted less."""
    plan = TestPlan.grid([6.0, 12.0], [0.5], name="clean")
    clean, _ = synthesize(fd_truth, plan, noise=0.0, displacement_noise=0.0, cycles=2)
    rng = np.random.default_rng(3)
    noisy = []
    for run, sf, sx in zip(clean, (2.0, 20.0), (20e-6, 5e-6), strict=True):
        x = run.displacement + rng.normal(0, sx, run.time.size)
        noisy.append(replace(run, displacement=x, velocity=np.gradient(x, run.time),
                             force=run.force + rng.normal(0, sf, run.time.size)))  # fmt: skip
    problem = ShootingProblem(noisy, fd_truth, ["g_PVR"], FitSettings())
    noise = force_noise(problem)
    assert noise.displacement_sigma == pytest.approx([20e-6, 5e-6], rel=0.1)
    assert noise.force_sigma == pytest.approx([2.0, 20.0], rel=0.1)
    w = problem.initial_guess()
    problem.bounds(w)
    noise = effective_noise(problem, w, noise)
    assert np.all(noise.propagated_sigma > 0)
    relative = noise.propagated_sigma / [np.max(np.abs(r.force)) for r in noisy]
    # Only the noise below each run's conditioning cutoff drives the model, and the 6 Hz
    # run's cutoff is half the 12 Hz run's: velocity noise grows as σ_x·f_c^1.5, so 4× the
    # σ_x gives about 4·0.5^1.5 = 1.4× the relative effect.
    cutoffs = [problem.conditioning[r.name].cutoff for r in noisy]
    assert cutoffs[0] == pytest.approx(cutoffs[1] / 2, rel=0.05)
    assert relative[0] > 1.2 * relative[1]
    assert np.argmin(noise.weights) == np.argmax(noise.effective_sigma)
    counts = np.array([len(lay.residual_samples) for lay in problem.layouts])
    assert np.sum(counts * noise.weights**2) / counts.sum() == pytest.approx(1.0)


def family_data(truth, seed, smoothing=0.05):
    """Nine runs of a damper generated with smoothing 0.05 MPa (the fit's: 0.001; pass
    0.001 for data of the fit's own model), per-run force noise 0.3-3 % of the peak, 5 µm
    displacement noise, offsets within ±5 N: the data of benchmarks/bench_coverage.py (the
    damper of seed ``seed``)."""
    plan = TestPlan.grid([2.0, 6.0, 12.0], [0.05, 0.15, 0.5], name="family")
    clean, _ = synthesize(truth, plan, noise=0.0, displacement_noise=0.0, cycles=2, seed=seed,
                          simulator=Simulator({"smoothing": smoothing}))  # fmt: skip
    rng = np.random.default_rng(10_000 + seed)
    runs = []
    for run in clean:
        sigma = np.exp(rng.uniform(np.log(0.003), np.log(0.03))) * np.max(np.abs(run.force))
        force = run.force + rng.normal(0, sigma, run.force.size) + rng.uniform(-5, 5)
        x = run.displacement + rng.normal(0, 5e-6, run.force.size)
        runs.append(replace(run, force=force, displacement=x, velocity=np.gradient(x, run.time)))
    return Traces(tuple(runs), name="family")


FAMILY_FREE = ["g_PVR", "p_PVR_crack", "A_PVO", "A_CO", "A_FDmax", "p_max"]


@pytest.mark.slow
def test_default_intervals_hold_the_truth_where_todays_wald_intervals_do_not(fd_truth):
    """Two dampers (6 free parameters each, 12 intervals) with a model-form difference,
    per-run noise varying 10× and displacement noise, fitted from 30 % off (dampers 0 and 1
    of benchmarks/bench_coverage.py). Today's Wald interval (the unweighted fit's) holds the
    truth in at most 3 of 12; the default (ci95; the fits are not adequate, so the
    floor-quadrature interval) in at least 11 of 12, and it is no interval of everything: a
    factor at most 8 either side of the estimate, A_PVO within ±15 %. Measured: Wald 0 of 12
    (z up to 47), default 12 of 12, factors 1.06-3.94 (A_PVO 1.09, 1.06)."""
    wald_held, default_held = 0, 0
    for seed in (2026, 2027):
        truth = perturbed(fd_truth, FAMILY_FREE, seed=seed, factor=1.3)
        traces = family_data(truth, seed)
        start = truth.replace(**{k: truth[k] * (1.3 if i % 2 else 0.7)
                                 for i, k in enumerate(FAMILY_FREE)})  # fmt: skip
        before = fit(traces, start, FAMILY_FREE, FitSettings(noise_weights=False))
        after = fit(traces, start, FAMILY_FREE)
        assert before.success and after.success
        assert not after.adequacy.adequate  # the model-form difference shows
        assert after.interval_method == "floor-quadrature"
        for k in FAMILY_FREE:
            low, high = before.intervals["wald"][k]
            wald_held += low <= truth[k] <= high
            a, b = after.ci95[k]
            default_held += a <= truth[k] <= b
            assert np.sqrt(b / a) <= 8.0, k
        a, b = after.ci95["A_PVO"]
        assert np.sqrt(b / a) <= 1.15
    assert wald_held <= 3
    assert default_held >= 11


def test_jackknife_floor_dominates_both_covariances_in_every_direction():
    """C_J + (C_W − C_J)⁺ is no smaller than either covariance along any direction, and equal
    to the larger where one dominates the other."""
    from fdident.identify.uncertainty import dominating

    rng = np.random.default_rng(8)
    a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    first, second = a @ a.T, b @ b.T
    both = dominating(first, second)
    for _ in range(200):
        u = rng.normal(size=3)
        assert u @ both @ u >= max(u @ first @ u, u @ second @ u) - 1e-9
    assert np.allclose(dominating(first, first + second), first + second)
    assert np.allclose(dominating(first + second, second), first + second)


@pytest.mark.slow
def test_default_intervals_of_adequate_fits_hold_the_truth_where_todays_wald_does_not(fd_truth):
    """Two dampers of the fit's own model (dampers 1 and 4 of benchmarks/bench_coverage.py
    --seed 4000 --smoothing 0.001, picked because today's Wald interval misses there; the
    family's rates are in README "Uncertainty"), per-run noise varying 10×, 5 µm displacement
    noise, fitted from 30 % off. The fits are adequate, so ci95 holds the statistical
    default (jackknife-floor). Measured: today's Wald (unweighted) held 6 of 12, the weighted
    Wald 11 of 12, the default 12 of 12 at a median 1.08× today's width."""
    held = {"today": 0, "weighted wald": 0, "default": 0}
    widths = []
    for seed in (4001, 4004):
        truth = perturbed(fd_truth, FAMILY_FREE, seed=seed, factor=1.3)
        traces = family_data(truth, seed, smoothing=0.001)
        start = truth.replace(**{k: truth[k] * (1.3 if i % 2 else 0.7)
                                 for i, k in enumerate(FAMILY_FREE)})  # fmt: skip
        before = fit(traces, start, FAMILY_FREE, FitSettings(noise_weights=False))
        after = fit(traces, start, FAMILY_FREE)
        assert before.success and after.success
        assert after.adequacy.adequate and after.interval_method == "jackknife-floor"
        for k in FAMILY_FREE:
            for name, (low, high) in (("today", before.intervals["wald"][k]),
                                      ("weighted wald", after.intervals["wald"][k]),
                                      ("default", after.ci95[k])):  # fmt: skip
                held[name] += low <= truth[k] <= high
            low, high = before.intervals["wald"][k]
            widths.append((after.ci95[k][1] - after.ci95[k][0]) / (high - low))
    assert held["today"] <= 8, held
    assert held["default"] >= 11, held
    assert np.median(widths) <= 3.0, widths


@pytest.mark.parametrize("level", [0.95, 0.9, 0.99, 0.5])
def test_t_quantile_is_scipy_stats_t_ppf(level):
    """Without scipy.stats, the same number as its t.ppf at every dof (bit for bit)."""
    from scipy import stats

    from fdident.identify.uncertainty import t_quantile

    for dof in (1, 2, 3, 5, 9, 40, 73, 1000, 148_000):
        assert t_quantile(dof, level) == float(stats.t.ppf(0.5 + level / 2, dof))
