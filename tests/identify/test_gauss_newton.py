"""The multiple-shooting constrained Gauss–Newton (``solver: gauss-newton``).

Synthetic truths, starts away from them: the solver must reach the optimum the trust region
reaches (same cost), prove it (success only with closed gaps and a negligible promised
decrease) and end loudly when it has not.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fdident.errors import ConvergenceError
from fdident.identify import FitSettings, fit, gauss_newton, solve
from fdident.identify.problem import ShootingProblem
from fdident.parameters import load_parameters
from fdident.plan import load_plan
from fdident.simulate import Simulator
from fdident.synth import synthesize

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FREE = ["g_PVR", "A_CO", "p_FD_crack"]


def off_start(truth, free, factor=0.3):
    return truth.replace(**{k: truth[k] * (1 + factor if i % 2 else 1 - factor)
                            for i, k in enumerate(free)})  # fmt: skip


@pytest.mark.parametrize("noise_weights", [False, True])
def test_reaches_the_trust_region_optimum_from_30_percent_off(small_traces, fd_truth,
                                                              noise_weights):  # fmt: skip
    """Unweighted, and with the per-run noise weights (both solvers then solve again with
    the effective-noise weights from their first optimum: the same least squares)."""
    start = off_start(fd_truth, FREE)
    settings = {"noise_weights": noise_weights}
    reference = fit(small_traces, start, FREE, FitSettings(**settings))
    result = fit(small_traces, start, FREE, FitSettings(solver="gauss-newton", **settings))
    assert reference.success, reference.status
    assert result.success, result.status
    assert result.status == "Solve_Succeeded"
    assert result.final_cost == pytest.approx(reference.final_cost, rel=1e-6)
    for k in FREE:  # the same optimum, not only the cost: within a tenth of a standard error
        se = reference.std_error[k]
        assert math.isfinite(se) and se > 0, k
        assert abs(result.parameters[k] - reference.parameters[k]) < 0.1 * se, k
        assert abs(result.parameters[k] / start[k] - 1) > 0.05, k  # it moved from the start
    if noise_weights:
        assert result.noise.weights == pytest.approx(reference.noise.weights, rel=1e-3)


def test_a_step_puts_each_runs_offset_at_its_optimum_under_run_weights(small_traces, fd_truth):
    """A run's offset o [N] adds weight · o / force_scale to its residuals: the trial point
    of a step must set it so that the run's mean residual vanishes, whatever the weight."""
    problem = ShootingProblem(list(small_traces), fd_truth, FREE, FitSettings())
    problem.set_run_weights([0.25, 4.0])
    w0 = problem.initial_guess()  # offsets at their optimum for the start
    optimum = w0[problem.index_offsets].copy()
    problem.bounds(w0)
    w = w0.copy()
    w[problem.index_offsets] += [3.0, -2.0]  # [N]
    free_nodes = gauss_newton.free_node_indices(problem)
    lin = gauss_newton._Linearisation(problem, w, free_nodes)
    assert np.max(np.abs(problem.run_means(lin.r))) > 1e-3  # the offsets are off
    trial = lin.trial(np.zeros(problem.n_free), lin.pr, free_nodes)
    assert trial[problem.index_offsets] == pytest.approx(optimum, abs=1e-6)
    g = problem.evaluate(trial, jacobian=False)[0]
    residual = g[problem.n_continuity :] + trial[problem.index_e]
    assert np.max(np.abs(problem.run_means(residual))) < 1e-9


def test_the_stopping_rule_accepts_an_optimum_and_refuses_an_open_gap(small_traces, fd_truth):
    """Converged means closed gaps and a full step that promises < tol of the cost: from the
    trust region's optimum one call proves it; the same point with one node moved by 0.05
    MPa does not pass (one call allowed); a tolerance below what the step promises there
    ends loudly, never as success."""
    start = off_start(fd_truth, FREE)
    settings = FitSettings(noise_weights=False)
    reference = fit(small_traces, start, FREE, settings)
    assert reference.success, reference.status
    problem = ShootingProblem(list(small_traces), start, FREE, settings)
    theta = problem.scaling.to_theta([reference.parameters[k] for k in FREE])
    w0 = problem.initial_guess(theta)
    at_optimum = gauss_newton.solve(problem, w0, max_iter=1, tolerance=1e-6)
    assert at_optimum.success and at_optimum.iterations == 1, at_optimum.status
    assert at_optimum.cost == pytest.approx(reference.final_cost, rel=1e-9)
    opened = w0.copy()
    opened[gauss_newton.free_node_indices(problem)[5 * problem.model.n_states]] += 0.05
    gap = gauss_newton.solve(problem, opened, max_iter=1, tolerance=1e-6)
    assert not gap.success
    assert gap.status.startswith("Maximum_Iterations_Exceeded"), gap.status
    assert float(gap.status.split("largest gap ")[1].split(",")[0]) > 1e-3, gap.status
    strict = gauss_newton.solve(problem, w0, max_iter=20, tolerance=1e-300)
    assert not strict.success, strict.status
    assert strict.status.startswith(("Maximum_Iterations_Exceeded", "Stalled")), strict.status
    assert strict.cost <= at_optimum.cost * (1 + 1e-12)


@pytest.mark.parametrize("solver", ["gauss-newton", "ipopt"])
def test_first_nodes_still_moving_after_the_repinnings_end_loudly(small_traces, fd_truth,
                                                                  monkeypatch, solver):  # fmt: skip
    """Both multiple-shooting solvers share one re-pinning loop: with a tolerance no move
    meets, the fit fails and says why, after MAX_REPINNING re-pinnings."""
    monkeypatch.setattr(solve, "REPIN_TOLERANCE", 0.0)
    monkeypatch.setattr(solve, "MAX_REPINNING", 1)
    start = off_start(fd_truth, FREE)
    result = fit(small_traces, start, FREE, FitSettings(solver=solver, noise_weights=False))
    assert not result.success
    assert "first nodes still moving after 1 re-pinnings" in result.status, result.status


@pytest.mark.parametrize("solver", ["gauss-newton", "ipopt"])
def test_an_iteration_limit_ends_loudly_and_writes_no_fitted_yaml(small_traces, fd_truth,
                                                                  tmp_path, solver):  # fmt: skip
    """Both multiple-shooting solvers: a limit reached is a failed fit, never a result."""
    start = off_start(fd_truth, FREE)
    result = fit(small_traces, start, FREE, FitSettings(solver=solver, max_iter=2))
    assert not result.success
    assert result.status.startswith("Maximum_Iterations_Exceeded"), result.status
    with pytest.raises(ConvergenceError):
        result.write_yaml(tmp_path / "fitted.yaml")
    assert not (tmp_path / "fitted.yaml").exists()


def blind_damper_0(n_runs: int = 12):
    """Damper 0 of ``benchmarks/bench_blind.py`` (seed 2026): every valve and FD parameter
    of Tab. 1 times a log-uniform factor in [1/2, 2], absolute accumulator reading; 12 of its
    74 runs, evenly spread, 1 % force noise, 0.01 mm displacement noise, offsets up to 5 N."""
    base = load_parameters(CONFIGS / "paper_tab1.yaml")
    names = ["A_PVO", "g_PVR", "g_PVC", "p_PVR_crack", "p_PVC_crack", "A_BVO", "g_BVC",
             "p_BVC_crack", "A_FDmax", "p_FD_crack", "p_max", "A_CO", "k_a", "F_0a"]  # fmt: skip
    rng = np.random.default_rng(2026)
    truth = base.replace(**{k: base[k] * math.exp(rng.uniform(-math.log(2), math.log(2)))
                            for k in names})  # fmt: skip
    reading = {"accumulator_reference": "absolute"}
    plan = load_plan(CONFIGS / "tab3_plan.yaml")
    traces, _ = synthesize(truth, plan, noise=0.01, displacement_noise=1e-5, force_offset=5.0,
                           cycles=2, sample_rate=1000.0, seed=2026000,
                           simulator=Simulator(reading))  # fmt: skip
    runs = list(traces)
    chosen = sorted({int(round(i)) for i in np.linspace(0, len(runs) - 1, n_runs)})
    return base, truth, [runs[i] for i in chosen], reading


FREE12 = ["g_PVR", "p_PVR_crack", "A_PVO", "g_PVC", "p_PVC_crack", "A_BVO", "g_BVC",
          "p_BVC_crack", "A_FDmax", "p_FD_crack", "A_CO", "F_0a"]  # fmt: skip


@pytest.mark.slow
def test_blind_damper_reaches_the_trust_region_optimum_from_tab1():
    """From Tab. 1 (the truth is 0.5-2x away in every valve and FD parameter), 12 free, k_a
    and p_max held at Tab. 1, one least squares for both (unweighted, as in
    ``bench_blind.py --unweighted``). Measured (12 runs, benchmarks/results/blind_solvers.md):
    trust region 1522.21, gauss-newton 1522.21; ``solver: ipopt`` ended 'Solved To
    Acceptable Level' 0.37 % higher before, in another basin of F_0a, and fails this test."""
    base, truth, runs, reading = blind_damper_0()
    assert np.mean([abs(math.log(base[k] / truth[k])) for k in FREE12]) > 0.2
    settings = {"model_options": reading, "noise_weights": False}
    reference = fit(runs, base, FREE12, FitSettings(**settings))
    result = fit(runs, base, FREE12, FitSettings(solver="gauss-newton", **settings))
    assert reference.success, reference.status
    assert result.success, result.status
    # Converged means the full step promises < 1e-6 of the cost: at most that far above.
    assert result.final_cost <= reference.final_cost * (1 + 1e-5)


def test_ipopt_options_reach_ipopt(small_traces, fd_truth):
    """``ipopt_options`` are handed to IPOPT as they are and override the settings' own."""
    start = off_start(fd_truth, FREE)
    settings = FitSettings(solver="ipopt", noise_weights=False, ipopt_options={"max_iter": 1})
    result = fit(small_traces, start, FREE, settings)
    assert settings.max_iter == 150
    assert not result.success
    assert result.status.startswith("Maximum_Iterations_Exceeded"), result.status
    assert result.iterations == 1
