"""Parameters held at catalogue values: their sensitivity and tolerance (fdident.identify.held).

Synthetic, seeded data. The damper fits start 30 % off the truth; the held value is set
wrong where the interval must count it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fdident.cli import main
from fdident.errors import ConfigError
from fdident.identify import FitSettings, fit
from fdident.identify.held import HeldTerm, check_against, combined, consider
from fdident.identify.uncertainty import t_quantile
from fdident.plan import TestPlan
from fdident.synth import synthesize

ROOT = Path(__file__).resolve().parents[2]
FREE = ["A_CO", "A_FDmax", "p_PVR_crack", "g_PVR"]


def off_start(truth, free, factor=0.3):
    return truth.replace(**{k: truth[k] * (1 + factor if i % 2 else 1 - factor)
                            for i, k in enumerate(free)})  # fmt: skip


# Settings and their refusals -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("held_tolerance: {k_a: -0.1}\n", "held_tolerance.k_a", ">= 0"),
        ("held_tolerance: {k_b: 0.1}\n", "held_tolerance.k_b", "not a damper parameter"),
        ("held_tolerance: {k_a: ten}\n", "held_tolerance.k_a", "must be a number"),
        ("held_tolerance: {k_a: .nan}\n", "held_tolerance.k_a", "finite"),
        ("held_tolerance: [k_a]\n", "held_tolerance", "must map"),
        ("held_sensitivity: some\n", "held_sensitivity", "'all'"),
        ("held_sensitivity: [k_a, k_b]\n", "held_sensitivity", "not a damper parameter"),
    ],
)
def test_settings_file_refuses_bad_held_entries_naming_file_and_key(tmp_path, text, key, says):
    path = tmp_path / "fit.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        FitSettings.load(path)
    message = str(caught.value)
    assert str(path) in message and f"key '{key}'" in message and says in message


def test_held_names_are_checked_against_the_fit(fd_truth):
    free = ["A_CO", "k_a"]
    with pytest.raises(ConfigError, match="k_a is free in this fit"):
        check_against(FitSettings(held_tolerance={"k_a": 0.2}), free, fd_truth, file="f.yaml")
    with pytest.raises(ConfigError, match="not used by the model"):  # F_c without friction
        check_against(FitSettings(held_tolerance={"F_c": 0.2}), free, fd_truth)
    with pytest.raises(ConfigError, match="held at 0"):  # p_BVR_crack = 0 in the set
        check_against(FitSettings(held_tolerance={"p_BVR_crack": 0.2}), free, fd_truth)
    with pytest.raises(ConfigError, match="free in this fit, not held"):
        check_against(FitSettings(held_sensitivity=["A_CO"]), free, fd_truth)
    held = check_against(FitSettings(held_tolerance={"p_max": 0.3}, held_sensitivity="all"),
                         free, fd_truth)  # fmt: skip
    assert held[0] == "p_max" and "A_a" in held and "F_c" not in held
    assert "p_BVR_crack" not in held and not set(held) & set(free)


def test_fit_refuses_a_free_held_name_before_fitting(small_traces, fd_truth, monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("the fit ran")

    monkeypatch.setattr("fdident.identify.solve._trust_region", no_solve)
    with pytest.raises(ConfigError, match="A_CO is free"):
        fit(small_traces, fd_truth, ["A_CO"], FitSettings(held_tolerance={"A_CO": 0.1}))


def test_cli_refuses_a_bad_tolerance_before_any_fit(tmp_path, monkeypatch, capsys):
    config = tmp_path / "fit.yaml"
    config.write_text("held_tolerance: {A_CO: 0.1}\n", encoding="utf-8")
    monkeypatch.setattr("fdident.commands.fit._fit_checked", lambda *a, **k: 1 / 0)
    out = tmp_path / "out"
    code = main(["fit", str(ROOT / "measurements" / "example-fd-damper"), "--params",
                 str(ROOT / "configs" / "example_fit_start.yaml"), "--free", "A_CO,p_max",
                 "--config", str(config), "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 2 and not out.exists()
    err = capsys.readouterr().err
    assert str(config) in err and "key 'held_tolerance.A_CO'" in err and "free" in err


# A linear model: the sensitivity and the combined interval -------------------------------------


def test_linear_model_sensitivity_equals_refits_and_the_interval_covers():
    """y = A_f·θ_f + A_h·θ_h + noise, θ_h held at 0 while the truth's is drawn with σ_h.
    S must equal the refits' finite differences (exact for a linear model), and the combined
    interval must hold the truth about 95 % of the time where the statistical one does not."""
    rng = np.random.default_rng(3)
    m, sigma_noise, sigma_h = 60, 0.1, np.array([0.5, 0.2])
    a_f = rng.normal(size=(m, 3))
    a_h = a_f[:, :2] @ np.array([[0.8, 0.0], [0.3, -0.5]]) + 0.3 * rng.normal(size=(m, 2))
    inverse = np.linalg.inv(a_f.T @ a_f)
    s = consider(inverse, a_f, a_h)
    y = rng.normal(size=m)
    fitted = np.linalg.lstsq(a_f, y, rcond=None)[0]
    for j in range(2):
        moved = np.linalg.lstsq(a_f, y - a_h[:, j] * 1e-3, rcond=None)[0]
        np.testing.assert_allclose((moved - fitted) / 1e-3, s[:, j], rtol=1e-8, atol=1e-10)
    term = HeldTerm(["a", "b", "c"], ["h1", "h2"], {"h1": 1.0, "h2": 1.0}, s,
                    {"h1": sigma_h[0], "h2": sigma_h[1]}, np.ones(3), "wald")  # fmt: skip
    np.testing.assert_allclose(term.covariance(), s @ np.diag(sigma_h**2) @ s.T, rtol=1e-12)
    dof = m - 3
    t = t_quantile(dof)
    stat = sigma_noise**2 * inverse
    total = combined(stat, dof, term.covariance(), t_quantile)
    truth = np.array([1.0, -2.0, 0.5])
    held_stat = held_total = 0
    trials = 2000
    for _ in range(trials):
        theta_h = rng.normal(0.0, sigma_h)
        data = a_f @ truth + a_h @ theta_h + rng.normal(0.0, sigma_noise, m)
        estimate = np.linalg.lstsq(a_f, data, rcond=None)[0]
        error = np.abs(estimate - truth)
        held_stat += int(np.sum(error <= t * np.sqrt(np.diag(stat))))
        held_total += int(np.sum(error <= t * np.sqrt(np.diag(total))))
    assert held_stat / (3 * trials) < 0.5  # the statistical interval misses
    assert 0.93 <= held_total / (3 * trials) <= 0.97


# The damper ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def four_runs(fd_truth):
    plan = TestPlan.grid([2.0, 12.0], [0.15, 0.5], name="small")
    traces, _ = synthesize(fd_truth, plan, noise=0.01, displacement_noise=0.0, force_offset=5.0,
                           cycles=2, seed=11)  # fmt: skip
    return traces


def test_damper_sensitivity_matches_refits_with_the_held_value_moved(four_runs, fd_truth):
    """S from the sample map's sensitivities against central differences of refits from the
    optimum with k_a and p_max moved by ±2 % (the same data)."""
    free = ["A_CO", "A_FDmax", "g_PVR"]
    settings = FitSettings(held_sensitivity=["k_a", "p_max", "c_CO", "c_FD"])
    result = fit(four_runs, off_start(fd_truth, free), free, settings)
    assert result.success and result.final_cost < result.initial_cost
    term = result.held
    assert term.held == ["k_a", "p_max", "c_CO", "c_FD"]
    assert not result.interval_method.endswith("+held")  # no tolerance: ci95 unchanged
    # Only the products c_CO·A_CO and c_FD·A_FDmax enter the flows (Eqs. 18 and 12):
    # the fit answers a held discharge coefficient 1 % off by the area 1 % the other way.
    s = dict(zip(term.held, term.sensitivity.T, strict=True))
    assert s["c_CO"] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)
    assert s["c_FD"] == pytest.approx([0.0, -1.0, 0.0], abs=1e-6)
    step = math.log(1.02)
    for j, name in enumerate(term.held[:2]):
        moves = []
        for sign in (1, -1):
            start = result.parameters.replace(**{name: fd_truth[name] * math.exp(sign * step)})
            again = fit(four_runs, start, free, FitSettings())
            assert again.success
            moves.append([math.log(again.parameters[k]) for k in free])
        difference = (np.array(moves[0]) - np.array(moves[1])) / (2 * step)
        # A_CO's elasticity is of order 1 and the others' small: compare on the scale of the
        # column's largest entry, 2 % (the Gauss-Newton S leaves out residual curvature).
        scale = np.max(np.abs(difference))
        assert scale > 0.1
        np.testing.assert_allclose(term.sensitivity[:, j], difference, atol=0.02 * scale)


def test_wrong_held_value_missed_by_statistical_interval_held_by_consider(four_runs, fd_truth):
    """k_a held 1.5× too small (a catalogue value a factor off), the fit given a 40 %
    tolerance: the free parameters absorb it, the statistical interval misses the truth of
    A_CO, the interval with the held term holds every free parameter."""
    catalogue = fd_truth.replace(k_a=fd_truth["k_a"] / 1.5)
    settings = FitSettings(held_tolerance={"k_a": 0.4})
    result = fit(four_runs, off_start(catalogue, FREE), FREE, settings)
    assert result.success and result.final_cost < 0.1 * result.initial_cost
    assert result.interval_method.endswith("+held")
    base = result.intervals[result.interval_method.removesuffix("+held")]
    missed = [k for k in FREE if not base[k][0] <= fd_truth[k] <= base[k][1]]
    assert "A_CO" in missed
    for k in FREE:
        low, high = result.ci95[k]
        assert low <= fd_truth[k] <= high, k
    # the combination: half-widths (in ln p) in quadrature
    method = result.interval_method.removesuffix("+held")
    dof = result.covariances[method]["dof"]
    for k in FREE:
        half = [math.log(intervals[k][1] / intervals[k][0]) / 2
                for intervals in (result.ci95, base, result.intervals["held"])]  # fmt: skip
        assert half[0] == pytest.approx(math.hypot(half[1], half[2]), rel=1e-6)
        assert half[0] > max(half[1], half[2])
    assert result.covariances[result.interval_method]["dof"] == dof  # for prediction bands
    # what the report and fitted.yaml say
    doc = result.document()
    assert doc["fit"]["held"]["tolerance"] == {"k_a": 0.4}
    assert doc["parameters"]["A_CO"]["method"] == result.interval_method
    assert "held" in doc["parameters"]["A_CO"]["intervals"]
    assert "consider covariance" in doc["fit"]["intervals"]["methods"][result.interval_method]
    assert "## Held parameters" in result.report()


def test_cli_fit_with_tolerances_writes_them_beside_the_other_intervals(four_runs, fd_truth,
                                                                        tmp_path):  # fmt: skip
    from fdident.bands import read_uncertainty
    from fdident.parameters import load_parameters, save_parameters
    from fdident.rig import write_measurements

    data = tmp_path / "data"
    write_measurements(four_runs, data, "# Synthetic (fdident synth)\n", {"synthetic": True})
    start = tmp_path / "start.yaml"
    save_parameters(off_start(fd_truth.replace(k_a=fd_truth["k_a"] / 1.5), FREE), start)
    config = tmp_path / "fit.yaml"
    config.write_text("held_tolerance: {k_a: 0.4}\nheld_sensitivity: [A_a]\n", encoding="utf-8")
    out = tmp_path / "fit"
    code = main(["fit", str(data), "--params", str(start), "--free", ",".join(FREE), "--config",
                 str(config), "--out", str(out), "--no-heatmap", "--quiet"])  # fmt: skip
    assert code == 0
    fitted = out / "fitted.yaml"
    load_parameters(fitted)  # still a valid parameter file
    report = (out / "fit_report.md").read_text(encoding="utf-8")
    assert "## Held parameters" in report and "| A_a |" in report and "| k_a |" in report
    uncertainty, _ = read_uncertainty(fitted)  # the bands take ci95's covariance, held term in
    assert uncertainty is not None and uncertainty.method.endswith("+held")
