"""The force noise level estimated from the data, against the known noise of synthetic runs."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fdident.analysis.noise import estimate_noise, robust_sigma, trimmed_sigma
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.synth import synthesize

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
PLAN = TestPlan.grid([1.0, 5.0, 10.0, 15.0], [0.05, 0.25, 1.0], name="noise")
SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def truth():
    return load_parameters(CONFIGS / "paper_fig9_fit.yaml")


def _ratios(params, cycles, method="auto"):
    """Estimated / true σ per run (the synthetic σ is 1 % of the clean run's peak |force|)."""
    clean, _ = synthesize(params, PLAN, noise=0.0, displacement_noise=0.0, cycles=cycles)
    sigma = {run.name: 0.01 * np.max(np.abs(run.force)) for run in clean}
    ratios: dict[str, list[float]] = {}
    for seed in SEEDS:
        traces, _ = synthesize(params, PLAN, noise=0.01, seed=seed, force_offset=5.0, cycles=cycles)
        for run in traces:
            estimate = estimate_noise(run, method=method)
            ratios.setdefault(run.name, []).append(estimate.sigma / sigma[run.name])
    return clean, sigma, ratios


def test_robust_scales_of_gaussian_values():
    values = np.random.default_rng(0).normal(3.0, 2.0, 20000)
    assert robust_sigma(values) == pytest.approx(2.0, rel=0.03)
    assert trimmed_sigma(values)[0] == pytest.approx(2.0, rel=0.02)
    spiked = values.copy()
    spiked[:200] = 1e3  # 1 % outliers (valve corners) do not count as noise
    assert trimmed_sigma(spiked)[0] == pytest.approx(2.0, rel=0.03)


def test_cycle_spread_within_15_percent_over_1_to_15_hz(truth):
    clean, sigma, ratios = _ratios(truth, cycles=2)
    assert len(ratios) == 11  # 1 Hz at 1 m/s is beyond the stroke
    for name, values in ratios.items():
        assert np.mean(values) == pytest.approx(1.0, abs=0.15), (name, values)
        assert all(0.6 < v < 1.4 for v in values), (name, values)
    for run in clean:  # the sharp valve corners of a noise-free run are not noise
        estimate = estimate_noise(run)
        assert estimate.method == "cycle-spread"
        assert estimate.sigma < 0.35 * sigma[run.name], run.name


def test_high_pass_when_fewer_than_two_cycles(truth):
    _, _, ratios = _ratios(truth, cycles=1)
    for name, values in ratios.items():
        frequency = float(name.split("Hz")[0][1:])
        if frequency <= 5.0:  # at 1 kHz the force of faster runs has content near Nyquist
            assert np.mean(values) == pytest.approx(1.0, abs=0.15), (name, values)
        assert np.mean(values) < 1.6, (name, values)


def test_methods_and_white_noise_on_a_sine():
    rng = np.random.default_rng(4)
    time = np.arange(0, 3.0, 1e-3)
    force = 800 * np.sin(2 * np.pi * 2.0 * time) + rng.normal(0, 5.0, time.size)
    run = SimpleNamespace(time=time, force=force, frequency=2.0)
    spread = estimate_noise(run)
    assert spread.method == "cycle-spread" and spread.sigma == pytest.approx(5.0, rel=0.08)
    assert spread.relative_error < 0.03
    high = estimate_noise(run, method="high-pass")
    assert high.sigma == pytest.approx(5.0, rel=0.08)
    with pytest.raises(ValueError, match="method"):
        estimate_noise(run, method="fft")


def test_the_truncated_variance_is_scipys():
    """The tail correction of trimmed_sigma without scipy.stats: SciPy's number at the
    default cut, within 1e-15 for cuts from 1 to 9, and a variance that a truncation
    lowers (0 < v <= 1, rising towards 1 with the cut)."""
    from scipy.stats import norm

    from fdident.analysis.noise import TRIM, truncated_variance

    def scipys(cut):
        return 1.0 - 2.0 * cut * norm.pdf(cut) / (2.0 * norm.cdf(cut) - 1.0)

    assert truncated_variance(TRIM) == scipys(TRIM)
    cuts = np.linspace(1.0, 9.0, 400)
    ours = np.array([truncated_variance(c) for c in cuts])
    np.testing.assert_allclose(ours, [scipys(c) for c in cuts], rtol=1e-15, atol=0)
    assert np.all((ours > 0) & (ours <= 1)) and np.all(np.diff(ours) >= 0) and ours[0] < 0.3
    # a sample truncated at the cut has that variance (to its sampling error)
    draws = np.random.default_rng(2).normal(size=2_000_000)
    kept = draws[np.abs(draws) <= 1.5]
    assert np.var(kept) == pytest.approx(truncated_variance(1.5), rel=3e-3)


# The high-pass without scipy.signal: the same numbers as scipy's Savitzky-Golay, bit for bit.


@pytest.mark.parametrize(("window", "order"), [(7, 5), (5, 2), (9, 3), (11, 4), (21, 5)])
def test_savgol_coefficients_are_scipys(window, order):
    from scipy.signal import savgol_coeffs

    from fdident.analysis.noise import savgol_coefficients

    assert np.array_equal(savgol_coefficients(window, order), savgol_coeffs(window, order))


@pytest.mark.parametrize("size", [9, 10, 60, 2001])
def test_savgol_interior_is_scipys_filter(size):
    from scipy.signal import savgol_filter

    from fdident.analysis.noise import savgol_coefficients, savgol_interior

    rng = np.random.default_rng(size)
    values = 300.0 * np.sin(np.arange(size) / 7.0) + rng.normal(0.0, 2.5, size)
    for window, order in [(7, 5), (5, 2), (9, 3)]:
        half = window // 2
        expected = savgol_filter(values, window, order, mode="interp")[half : size - half]
        got = savgol_interior(values, savgol_coefficients(window, order))
        assert np.array_equal(got, expected)


@pytest.mark.parametrize("kind", ["antisymmetric", "general"])
def test_savgol_interior_follows_ndimage_for_any_weights(kind):
    """The antisymmetric and general paths of ndimage's correlation (each rounds in its
    own order), against scipy.ndimage.convolve1d itself."""
    from scipy.ndimage import convolve1d

    from fdident.analysis.noise import savgol_interior

    rng = np.random.default_rng(5)
    values = rng.normal(0.0, 1.0, 500) * 1e3
    weights = rng.normal(0.0, 1.0, 7)
    if kind == "antisymmetric":
        weights = np.r_[weights[:3], 0.0, -weights[:3][::-1]]
    got = savgol_interior(values, weights)
    assert np.array_equal(got, convolve1d(values, weights, mode="constant")[3:-3])


def test_highpass_residuals_are_those_of_scipys_smoother():
    from scipy.signal import savgol_coeffs, savgol_filter

    from fdident.analysis.noise import HIGHPASS_POLYORDER, HIGHPASS_WINDOW, highpass_residuals

    rng = np.random.default_rng(11)
    force = 800.0 * np.sin(np.linspace(0.0, 12.0, 3000)) + rng.normal(0.0, 4.0, 3000)
    window, order, half = HIGHPASS_WINDOW, HIGHPASS_POLYORDER, HIGHPASS_WINDOW // 2
    central = float(savgol_coeffs(window, order)[half])
    smooth = savgol_filter(force, window, order, mode="interp")
    expected = (force - smooth)[half : force.size - half] / np.sqrt(1.0 - central)
    assert np.array_equal(highpass_residuals(force), expected)


def test_a_fit_and_its_report_import_neither_scipy_stats_nor_signal():
    """What a fit imports (solve, covariance, batch and multi-start modules, the report) and
    the noise weights it computes leave scipy.stats and scipy.signal out (0.5-1 s)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "import fdident.commands.fit, fdident.identify.batch, fdident.identify.multistart\n"
        "import fdident.identify.solve, fdident.identify.uncertainty, fdident.analysis.report\n"
        "from fdident.identify.weights import displacement_sigma\n"
        "from fdident.identify.uncertainty import t_quantile\n"
        "displacement_sigma(np.sin(np.linspace(0, 9, 500)))\n"
        "t_quantile(40)\n"
        "print(sorted(m for m in ('scipy.stats', 'scipy.signal') if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)  # fmt: skip
    assert done.stdout.strip() == "[]"
