"""The weighting contrast of benchmarks/bench_coverage.py (a candidate model-form interval's
bias indicator) on linear models: exact, and its standard error right under no
discrepancy."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_coverage import weighting_contrast  # noqa: E402

from fdident.identify.misfit import FitArrays  # noqa: E402

RUNS, PER_CYCLE, CYCLES = 8, 100, 2
SIGMA = np.geomspace(0.3, 3.0, RUNS)  # per-run noise, 10x between runs
WEIGHTS = 1.0 / np.sqrt(SIGMA)  # run weights that are NOT the noise's (1/σ)


def linear_case(rng, discrepancy: float = 0.0):
    """y = X·β + δ + ε, every run's mean removed; the weighted least squares with WEIGHTS.
    Returns the fit's arrays (weighted rows), (JᵀJ)⁻¹ and the two estimates' difference
    θ_w − θ_u computed directly."""
    phase = np.tile(np.arange(PER_CYCLE * CYCLES) / PER_CYCLE, RUNS)
    runs = np.repeat(np.arange(RUNS), PER_CYCLE * CYCLES)
    f = np.mod(phase, 1.0)
    level = 1.0 + runs
    x = np.column_stack([np.sin(2 * np.pi * f) * level, np.cos(2 * np.pi * f) ** 3 * level])
    delta = discrepancy * np.exp(-(((f - 0.25) / 0.05) ** 2)) * level**2
    means = np.array([delta[runs == r].mean() for r in range(RUNS)])
    y = x @ np.array([1.0, -2.0]) + delta - means[runs] + rng.normal(0.0, SIGMA[runs])
    w = WEIGHTS[runs]
    jac = x * w[:, None]
    inverse = np.linalg.inv(jac.T @ jac)
    weighted = inverse @ jac.T @ (y * w)
    unweighted = np.linalg.lstsq(x, y, rcond=None)[0]
    arrays = FitArrays(jac, (x @ weighted - y) * w, runs, phase, WEIGHTS)
    return arrays, inverse, weighted - unweighted


def test_contrast_is_the_difference_of_the_two_estimates():
    """For a linear model the equal-weight step is exact: d = θ_w − θ_u to rounding (a
    wrong sign or a step from the wrong residual fails)."""
    arrays, inverse, direct = linear_case(np.random.default_rng(1), discrepancy=2.0)
    d, _ = weighting_contrast(arrays, inverse, arrays.runs.size - 2)
    np.testing.assert_allclose(d, direct, rtol=1e-8, atol=1e-12)


def test_contrast_standard_error_under_no_discrepancy():
    """Over 300 noise draws without a discrepancy the contrast's standard error matches the
    spread of d (within 12 %) and |d| > 1.96·sd in 2-9 % of the draws (5 % expected). The
    weights are not the noise's, so one pooled s² (or the efficient-estimator shortcut
    Var θ_u − Var θ_w) gets the standard error wrong."""
    rng = np.random.default_rng(7)
    ds, sds = [], []
    for _ in range(300):
        arrays, inverse, _ = linear_case(rng)
        d, sd = weighting_contrast(arrays, inverse, arrays.runs.size - 2)
        ds.append(d)
        sds.append(sd)
    ds, sds = np.array(ds), np.array(sds)
    ratio = np.std(ds, axis=0) / np.median(sds, axis=0)
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio
    exceed = np.mean(np.abs(ds) > 1.96 * sds, axis=0)
    assert np.all((exceed > 0.02) & (exceed < 0.09)), exceed


def test_contrast_significant_under_a_discrepancy():
    """A cycle-repeating discrepancy growing with the run's level moves the two weightings'
    estimates apart: |d| > 3·sd in at least 9 of 10 draws for the parameter it moves."""
    rng = np.random.default_rng(3)
    z = []
    for _ in range(10):
        arrays, inverse, _ = linear_case(rng, discrepancy=0.5)
        d, sd = weighting_contrast(arrays, inverse, arrays.runs.size - 2)
        z.append(np.abs(d) / sd)
    assert np.sum(np.max(np.array(z), axis=1) > 3.0) >= 9, z
