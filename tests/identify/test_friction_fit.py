"""Seal friction in the fit: the fit's force carries it, its parameters are free only with
the option, and ``--compare-options friction=none,coulomb`` chooses it from the data.

Synthetic data (``fdident.synth`` with ``friction`` on or off in the generating model);
the fits start from Tab. 1 (valve parameters ×[0.5, 2] away from it) and from the declared
friction defaults, never from the truth.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fdident.cli import main
from fdident.errors import FitError
from fdident.identify import FitSettings, fit
from fdident.identify.problem import ShootingProblem
from fdident.identify.select import compare_readings, parse_candidates, reading_free
from fdident.model.damper import ModelOptions
from fdident.parameters import load_parameters, save_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.simulate import Simulator
from fdident.synth import perturbed, synthesize

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
VALVES = ["A_PVO", "g_PVR", "g_PVC", "p_PVR_crack", "p_PVC_crack", "A_BVO", "g_BVC",
          "p_BVC_crack"]  # fmt: skip
COULOMB = {"friction": "coulomb"}


@pytest.fixture(scope="module")
def tab1():
    return load_parameters(CONFIGS / "paper_tab1.yaml")


def test_the_fit_force_carries_the_friction_and_its_sensitivity(tab1):
    """At the truth, the fit's model force matches data made with friction, and dF/dF_c is
    tanh(v/v_s) at the sample velocities: with the velocity dropped both would be 0."""
    truth = tab1.replace(F_c=40.0, c_v=100.0)
    plan = TestPlan.grid([2.0], [0.1], name="one")
    traces, _ = synthesize(truth, plan, noise=0.0, displacement_noise=0.0, cycles=2,
                           simulator=Simulator(COULOMB))  # fmt: skip
    settings = FitSettings(model_options=COULOMB)
    problem = ShootingProblem(list(traces), truth, ["F_c", "c_v"], settings)
    w0 = problem.initial_guess()
    model, measured = problem.model_forces(w0)
    assert np.sqrt(np.mean((model - measured) ** 2)) < 0.02 * 40.0
    run = traces.runs[0]
    samples = problem.layouts[0].residual_samples
    v = 2 * math.pi * run.frequency * run.amplitude * np.cos(2 * math.pi * run.frequency
                                                             * run.time[samples])  # fmt: skip
    _, jac = problem.single_shooting(np.zeros(2), problem.pinned_starts(w0))
    # Log scaling: dF/dθ = F_c·∂F/∂F_c and c_v·∂F/∂c_v.
    np.testing.assert_allclose(jac[:, 0] * problem.force_scale, 40.0 * np.tanh(v / 5e-3),
                               atol=0.05 * 40.0)  # fmt: skip
    np.testing.assert_allclose(jac[:, 1] * problem.force_scale, 100.0 * v, atol=0.05)
    assert np.ptp(jac[:, 0]) * problem.force_scale > 1.9 * 40.0


def test_a_friction_parameter_is_free_only_with_friction_on(small_traces, fd_truth, tmp_path):
    with pytest.raises(FitError, match=r"\['F_c'\].*friction=coulomb"):
        fit(small_traces, fd_truth, ["A_PVO", "F_c"], FitSettings())
    data, start, out = tmp_path / "data", tmp_path / "start.yaml", tmp_path / "out"
    write_measurements(small_traces, data, "# Synthetic (made by fdident synth)\n")
    save_parameters(fd_truth, start)
    assert main(["fit", str(data), "--params", str(start), "--free", "A_PVO,c_v",
                 "--out", str(out), "--quiet"]) == 2  # fmt: skip
    assert not out.exists()


def test_a_reading_frees_the_parameters_of_its_option_and_drops_unused_ones():
    none, coulomb = ModelOptions(), ModelOptions(friction="coulomb")
    assert reading_free(["A_PVO", "g_PVR"], none) == ["A_PVO", "g_PVR"]
    assert reading_free(["A_PVO", "g_PVR"], coulomb) == ["A_PVO", "g_PVR", "F_c", "c_v"]
    assert reading_free(["A_PVO", "F_c"], none) == ["A_PVO"]
    assert reading_free(["F_c", "A_PVO", "v_s"], coulomb) == ["F_c", "A_PVO", "v_s", "c_v"]
    assert parse_candidates(["friction=none,coulomb"]) == {"friction": ["none", "coulomb"]}
    with pytest.raises(Exception, match="friction"):
        parse_candidates(["friction=none,dahl"])


@pytest.mark.slow
def test_bic_picks_friction_when_the_data_have_it_and_not_when_they_do_not(tab1, tmp_path):
    """Two dampers away from Tab. 1: one with seal friction in the data (compared through the
    CLI, which must record the reading and the friction parameters it freed), one without.
    The right reading must win by ΔBIC > 10 both times, and the fitted F_c must hold the
    truth within 3 standard errors (the data's v_s is the fitted one here).

    Unweighted (``noise_weights: false``): the per-run weights' second solve of each of the
    four fits adds nothing to what is compared here (the weights have tests of their own)."""
    plan = TestPlan.grid([1.0, 4.0, 10.0], [0.05, 0.2, 0.4], name="friction 9")
    rubbing = perturbed(tab1, VALVES, seed=11).replace(F_c=25.0, c_v=80.0)
    traces, _ = synthesize(rubbing, plan, noise=0.01, force_offset=5.0, seed=11,
                           simulator=Simulator(COULOMB))  # fmt: skip
    data, start, out = tmp_path / "data", tmp_path / "start.yaml", tmp_path / "out"
    write_measurements(traces, data, "# Synthetic (made by fdident synth)\n")
    save_parameters(tab1, start)
    config = tmp_path / "fit.yaml"
    config.write_text("noise_weights: false\n", encoding="utf-8")
    code = main(["fit", str(data), "--params", str(start), "--free", ",".join(VALVES),
                 "--compare-options", "friction=none,coulomb", "--out", str(out), "--quiet",
                 "--no-heatmap", "--config", str(config)])  # fmt: skip
    assert code == 0
    fitted = yaml.safe_load((out / "fitted.yaml").read_text(encoding="utf-8"))
    assert fitted["fit"]["reading_selection"]["kept"] == "friction=coulomb"
    assert fitted["fit"]["model_options"]["friction"] == "coulomb"
    assert fitted["fit"]["free"] == [*VALVES, "F_c", "c_v"]
    candidates = {c["reading"]: c for c in fitted["fit"]["reading_selection"]["candidates"]}
    assert candidates["friction=none"]["bic"] - candidates["friction=coulomb"]["bic"] > 10
    assert candidates["friction=coulomb"]["k"] == candidates["friction=none"]["k"] + 2
    entry = fitted["parameters"]["F_c"]
    assert abs(entry["value"] - 25.0) < 3 * entry["std_error"], entry
    assert load_parameters(out / "fitted.yaml")["F_c"] == pytest.approx(entry["value"])

    smooth = perturbed(tab1, VALVES, seed=12)
    traces, _ = synthesize(smooth, plan, noise=0.01, force_offset=5.0, seed=12)
    selection = compare_readings(fit, traces, tab1, VALVES, FitSettings(noise_weights=False),
                                 parse_candidates(["friction=none,coulomb"]))  # fmt: skip
    assert selection.table.iloc[0]["reading"] == "friction=none"
    assert selection.table.iloc[1]["delta_bic"] > 10
    assert all(selection.table["converged"])
    document = selection.best.document()
    assert "friction=coulomb is off" in document["parameters"]["F_c"]["note"]
    assert "note" not in fitted["parameters"]["F_c"]  # the coulomb fit used it
