"""Identification: sensitivities, synthetic-truth recovery, offsets, bounds, CLI paths."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
import yaml
from scipy.sparse.linalg import splu

from fdident.cli import main
from fdident.errors import ConfigError, ConvergenceError, FitError
from fdident.identify import FitSettings, fit
from fdident.identify.problem import ShootingProblem
from fdident.identify.uncertainty import analyse
from fdident.parameters import SPECS, load_parameters, save_parameters
from fdident.plan import TestPlan
from fdident.rig import Traces, write_measurements
from fdident.synth import readme_text, synthesize


def off_start(truth, free, factor=0.3):
    """Start each free parameter 30 % off (alternately up and down); refuses a start at truth."""
    start = truth.replace(
        **{k: truth[k] * (1 + factor if i % 2 else 1 - factor) for i, k in enumerate(free)}
    )
    for k in free:
        if abs(start[k] / truth[k] - 1) < 0.25:
            raise AssertionError(f"start of {k} is not away from the truth")
    return start


def test_sensitivities_match_finite_differences(small_traces, fd_truth):
    """The assembled Jacobians against central differences of the converged map: the lifted
    problem's (continuity and residual rows) and the single-shooting residuals'."""
    free = ["g_PVR", "A_CO", "p_FD_crack"]
    problem = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    w0 = problem.initial_guess(np.full(problem.n_free, 0.05))

    def g(w):
        return problem.evaluate(w, jacobian=False)[0]

    jac = problem.jacobian(w0)
    rng = np.random.default_rng(1)
    nodes = rng.choice(np.arange(problem.index_nodes.start, problem.index_nodes.stop), 6)
    residuals = rng.choice(np.arange(problem.index_e.start, problem.index_e.stop), 3)
    for column in [*range(problem.n_free + problem.n_offsets), *nodes, *residuals]:
        h = 1e-6 * max(1.0, abs(w0[column]))
        up, down = w0.copy(), w0.copy()
        up[column] += h
        down[column] -= h
        finite = (g(up) - g(down)) / (2 * h)
        exact = jac[:, [column]].toarray().ravel()
        assert np.max(np.abs(finite - exact)) <= 1e-5 * max(1.0, np.max(np.abs(finite)))
    assert np.allclose(problem.evaluate(w0)[0], g(w0), atol=1e-12)
    starts = problem.pinned_starts(w0)
    theta = w0[problem.index_theta]
    _, jac_ss = problem.single_shooting(theta, starts)
    for column in range(theta.size):
        up, down = theta.copy(), theta.copy()
        up[column] += 1e-6
        down[column] -= 1e-6
        r_up = problem.single_shooting(up, starts, jacobian=False)[0]
        r_down = problem.single_shooting(down, starts, jacobian=False)[0]
        finite = (r_up - r_down) / 2e-6
        assert np.max(np.abs(finite - jac_ss[:, column])) <= 1e-5 * max(1.0, np.abs(finite).max())


def lifted_covariance(problem, w, s2):
    """Reference: the covariance of θ and offsets from the lifted problem's sparse KKT system
    K = [[diag(0, I_e), Aᵀ], [A, 0]] (pinned first nodes dropped): s²·(K⁻¹)_{w,res}(K⁻¹)_{res,w}."""
    keep = np.setdiff1d(np.arange(problem.n_w), problem.pinned)
    A = problem.jacobian(w)[:, keep]
    h = np.zeros(problem.n_w)
    h[problem.index_e] = 1.0
    K = sp.bmat([[sp.diags(h[keep]), A.T], [A, None]], format="csc")
    n_est = problem.n_free + problem.n_offsets
    rhs = np.zeros((K.shape[0], n_est))
    rhs[np.arange(n_est), np.arange(n_est)] = 1.0
    Z = splu(K).solve(rhs)[keep.size + problem.n_continuity :]
    return s2 * (Z.T @ Z)


def test_condensed_covariance_equals_the_lifted_kkt_covariance(small_traces, fd_truth):
    """The dense covariance (offsets eliminated, single shooting from the pinned starts) is
    the one of the lifted multiple-shooting KKT system, parameters and offsets alike."""
    free = ["g_PVR", "A_CO", "p_FD_crack"]
    problem = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    w = problem.initial_guess(np.array([0.1, -0.1, 0.05]))
    problem.bounds(w)
    u = analyse(problem, w)
    assert u.resolved
    reference = lifted_covariance(problem, w, u.residual_variance)
    n_f = problem.n_free
    assert np.allclose(u.covariance_theta, reference[:n_f, :n_f], rtol=1e-6, atol=0)
    assert np.allclose(u.std_error_offsets, np.sqrt(np.diag(reference)[n_f:]), rtol=1e-6)


def test_a_product_of_two_free_parameters_is_reported_undetermined(small_traces, fd_truth):
    """A_CO and c_CO enter only as their product c·A (Eq. 7): the pair has no interval, and
    g_PVR, which the data determine, keeps the one it has with A_CO alone free beside it
    (the pseudo-inverse on the determined directions)."""
    free = ["g_PVR", "A_CO", "c_CO"]
    problem = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    w = problem.initial_guess(np.array([0.05, 0.1, 0.0]))
    problem.bounds(w)
    u = analyse(problem, w)
    assert not u.resolved
    assert u.undetermined == ["A_CO", "c_CO"]
    assert np.all(np.isnan(u.std_error_theta[1:]))
    assert any("do not determine A_CO, c_CO" in text for text in u.warnings)
    alone = ShootingProblem(list(small_traces), fd_truth, free[:2], FitSettings())
    w2 = alone.initial_guess(np.array([0.05, 0.1]))
    alone.bounds(w2)
    reference = analyse(alone, w2)
    assert reference.resolved
    # the same information (the residual variance differs by one degree of freedom)
    information = u.covariance_theta[0, 0] / u.residual_variance
    expected = reference.covariance_theta[0, 0] / reference.residual_variance
    assert information == pytest.approx(expected, rel=1e-6)


@pytest.mark.slow
def test_a_10_khz_record_is_decimated_and_keeps_its_information(fd_truth):
    """The same four tests sampled at 1 kHz and at 10 kHz (1 % force noise per sample).

    The 10 kHz records are decimated by 5 (FitSettings.model_rate 2 kHz). Both fits recover
    the truth within 3 standard errors, and the 10 kHz fit's standard errors are less than
    half the 1 kHz ones: white noise of equal σ per sample carries 10× the information at
    10 kHz (SE ratio ≈ 0.32), and the anti-alias filter keeps it (0.28 expected, the filtered
    noise being slightly correlated). A decimation without the filter would give ≈ 0.71.
    """
    plan = TestPlan.grid([6.0, 12.0], [0.25, 0.5], name="rates")
    free = ["g_PVR", "A_CO", "p_FD_crack"]
    start = off_start(fd_truth, free)
    results = {}
    for rate in (1000.0, 10000.0):
        traces, _ = synthesize(fd_truth, plan, noise=0.01, seed=3, sample_rate=rate,
                               displacement_noise=0.0)  # fmt: skip
        results[rate] = result = fit(traces, start, free)
        assert result.success, result.status
        for name in free:
            assert abs(result.parameters[name] - fd_truth[name]) < 3 * result.std_error[name]
    assert "decimated" not in results[1000.0].provenance
    assert results[10000.0].provenance["decimated"].startswith("4 of 4 records sampled at 10000")
    for name in free:
        assert results[10000.0].std_error[name] < 0.5 * results[1000.0].std_error[name], name


RECOVERY_SEEDS = (11, 12, 13)
RECOVERY_FREE = ["g_PVR", "p_PVR_crack", "A_PVO", "A_FDmax", "p_max", "A_CO"]


def with_offsets(traces, seed, low=5.0, high=20.0):
    """Add a force offset of random sign and magnitude in [low, high] N to every run.

    An estimator that returned zero offsets would miss each of them by at least ``low``.
    """
    rng = np.random.default_rng(1000 + seed)
    offsets = {run.name: float(rng.choice([-1, 1]) * rng.uniform(low, high)) for run in traces}
    runs = tuple(replace(run, force=run.force + offsets[run.name]) for run in traces)
    metadata = {**traces.metadata, "force_offsets": offsets}
    return Traces(runs, name=traces.name, metadata=metadata)


@pytest.fixture(scope="module")
def recoveries(fd_truth):
    """1 % force noise, 0.01 mm displacement noise, offsets of 5-20 N, over three seeds.

    6 free parameters incl. the FD branch and the control-orifice c·A product, started 30 %
    off. The displacement noise is the one docs/model.md calls dominant for the FD branch
    (the benchmarks use it too). Each fit takes 15-20 s; all three converge (17-24
    iterations), every parameter within 4.1 % of the truth.
    """
    plan = TestPlan.grid([2.0, 6.0, 12.0], [0.15, 0.5], name="recovery")
    start = off_start(fd_truth, RECOVERY_FREE)
    fits = []
    for seed in RECOVERY_SEEDS:
        traces, _ = synthesize(fd_truth, plan, noise=0.01, seed=seed, displacement_noise=1e-5)
        traces = with_offsets(traces, seed)
        fits.append((traces, fit(traces, start, RECOVERY_FREE, FitSettings(tol=1e-6))))
    return start, RECOVERY_FREE, fits


@pytest.mark.slow
def test_synthetic_truth_is_recovered_within_its_confidence_intervals(recoveries, fd_truth):
    """At least 14 of the 18 reported 95 % intervals (3 seeds x 6 parameters) hold the truth.

    Measured: 14 of 18 (78 %); nominal would be 17 of 18. The misses are A_PVO (-2.2 SE)
    and A_FDmax (-2.9 SE) at seed 11, p_max (-2.0 SE) and A_CO (+2.0 SE) at seed 12; seed
    13 misses none. Without displacement noise (seeds 11-16) 34 of 36 held the truth: the
    noisy displacement is an input error the covariance does not include, so the intervals
    are too narrow by about that much. One more miss fails this test.
    """
    start, free, fits = recoveries
    covered = []
    for _, result in fits:
        assert result.success, result.status
        assert result.final_cost < 0.1 * result.initial_cost
        for name in free:
            value = result.parameters[name]
            assert value == pytest.approx(fd_truth[name], rel=0.05), name
            assert abs(value / start[name] - 1) > 0.2  # it moved: the fit did the work
            low, high = result.ci95[name]
            covered.append(low < fd_truth[name] < high)
    assert sum(covered) >= 14, covered


@pytest.mark.slow
def test_offsets_recovered_fixed_parameters_fixed_bounds_respected(recoveries, fd_truth):
    start, free, fits = recoveries
    for traces, result in fits:
        for name, true_offset in traces.metadata["force_offsets"].items():
            tolerance = 3 * result.offset_std_error[name] + 0.5
            assert abs(true_offset) > tolerance  # an estimator returning 0 would fail here
            assert result.offsets[name] == pytest.approx(true_offset, abs=tolerance), name
        for name in SPECS:
            if name not in free:
                assert result.parameters[name] == start[name]
            assert SPECS[name].lower <= result.parameters[name] <= SPECS[name].upper


@pytest.mark.slow
def test_fitted_yaml_round_trips_and_is_a_params_file(recoveries, tmp_path):
    _, free, fits = recoveries
    result = fits[0][1]
    path = result.write_yaml(tmp_path / "fitted.yaml", data_hash="abc")
    assert load_parameters(path) == result.parameters
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert doc["converged"] is True
    assert doc["fit"]["correlation"]["names"] == free
    for name in free:
        assert {"std_error", "ci95", "start"} <= set(doc["parameters"][name])


def test_unknown_or_empty_free_parameters_are_refused(small_traces, fd_truth):
    with pytest.raises(FitError, match="unknown free parameter"):
        fit(small_traces, fd_truth, ["A_CO", "A_XX"])
    with pytest.raises(FitError, match="no free parameters"):
        fit(small_traces, fd_truth, [])


def _write(traces, folder):
    return write_measurements(traces, folder, readme_text("test", "small", "test"),
                              {"synthetic": True})  # fmt: skip


def test_cli_fit_writes_outputs_and_stops_short_without_yaml(small_traces, fd_truth, tmp_path):
    data = _write(small_traces, tmp_path / "data")
    start = save_parameters(off_start(fd_truth, ["A_PVO"]), tmp_path / "start.yaml")
    config = tmp_path / "fit.yaml"
    config.write_text("max_iter: 2\n", encoding="utf-8")
    out = tmp_path / "out"
    args = ["fit", str(data), "--params", str(start), "--free", "A_PVO", "--out", str(out)]
    assert main([*args, "--config", str(config), "--quiet", "--no-heatmap"]) == 1
    assert not (out / "fitted.yaml").exists()
    assert (out / "fit_report.md").exists() and (out / "fit.log").exists()
    forced = tmp_path / "forced"
    args[-1] = str(forced)
    assert main([*args, "--config", str(config), "--quiet", "--no-heatmap", "--force"]) == 1
    text = (forced / "fitted.yaml").read_text(encoding="utf-8")
    assert text.startswith("# WARNING: the fit did NOT converge")
    assert yaml.safe_load(text)["converged"] is False
    # The same problem with room to converge writes the tuned YAML and the heatmap report.
    done = tmp_path / "done"
    args[-1] = str(done)
    assert main([*args, "--quiet"]) == 0
    fitted = load_parameters(done / "fitted.yaml")
    assert fitted["A_PVO"] == pytest.approx(fd_truth["A_PVO"], rel=0.02)
    assert (done / "heatmap" / "heatmap_rebound.png").exists()
    # Both reports say per run what drove the model (the default conditioning, from the data).
    for report in (done / "fit_report.md", done / "heatmap" / "report.md"):
        text = report.read_text(encoding="utf-8")
        assert "## Input conditioning" in text
        assert text.count("auto: low-pass") == len(small_traces)
    assert "input_conditioning" in yaml.safe_load((done / "fitted.yaml").read_text())["fit"]


def test_non_converged_result_refuses_to_write_yaml(small_traces, fd_truth, tmp_path):
    result = fit(small_traces, off_start(fd_truth, ["A_PVO"]), ["A_PVO"], FitSettings(max_iter=1))
    assert not result.success
    with pytest.raises(ConvergenceError):
        result.write_yaml(tmp_path / "fitted.yaml")
    assert not (tmp_path / "fitted.yaml").exists()


def test_cli_fit_bad_free_name_exits_2_and_writes_nothing(small_traces, fd_truth, tmp_path):
    data = _write(small_traces, tmp_path / "data")
    start = save_parameters(fd_truth, tmp_path / "start.yaml")
    out = tmp_path / "out"
    code = main(
        ["fit", str(data), "--params", str(start), "--free", "A_PVO,nope", "--out", str(out)]
    )
    assert code == 2
    assert not out.exists()


def test_cli_option_overrides_the_config_even_back_to_a_default(small_traces, fd_truth, tmp_path):
    data = _write(small_traces, tmp_path / "data")
    start = save_parameters(fd_truth, tmp_path / "start.yaml")
    config = tmp_path / "fit.yaml"
    config.write_text("max_iter: 1\nmodel_options: {variant: conventional}\n", encoding="utf-8")
    out = tmp_path / "out"
    args = ["fit", str(data), "--params", str(start), "--free", "A_PVO", "--config", str(config)]
    code = main([*args, "--option", "variant=fd", "--out", str(out), "--quiet", "--force",
                 "--no-heatmap"])  # fmt: skip
    assert code == 1  # one iteration does not converge; --force still writes the YAML
    fitted = yaml.safe_load((out / "fitted.yaml").read_text(encoding="utf-8"))
    assert fitted["converged"] is False
    assert fitted["fit"]["model_options"]["variant"] == "fd"


def test_unknown_solver_or_hessian_is_refused():
    with pytest.raises(ConfigError, match="solver"):
        FitSettings(solver="newton").validate()
    with pytest.raises(ConfigError, match="hessian"):
        FitSettings(hessian="exact").validate()
    FitSettings(solver="ipopt", hessian="limited-memory").validate()
    with pytest.raises(ConfigError, match="ipopt_options"):
        FitSettings(ipopt_options={"bound_push": [1e-8]}).validate()
    with pytest.raises(ConfigError, match="ipopt_options"):
        FitSettings(ipopt_options="bound_push").validate()


def test_example_fit_start_is_the_generating_set_with_the_demo_parameters_30_percent_off():
    from fdident.demo import FREE, START, TRUTH

    truth, start = load_parameters(TRUTH), load_parameters(START)
    for i, name in enumerate(FREE):
        assert start[name] == pytest.approx(truth[name] * (0.7 if i % 2 else 1.3), rel=1e-9)
    assert all(start[k] == pytest.approx(truth[k], rel=1e-12) for k in truth if k not in FREE)
