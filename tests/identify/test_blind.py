"""Blind fits: a damper the defaults have never seen, fitted from the catalogue values.

Synthetic truth drawn away from Tab. 1 (every valve and FD-branch parameter ×[0.5, 2],
log-uniform, seeded); the fit starts from Tab. 1 itself with default settings and every
drawn parameter free. Nothing here starts at, or is tuned to, the truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fdident.cli import main
from fdident.identify import FitSettings, fit
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.simulate import Simulator
from fdident.synth import perturbed, synthesize

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
VALVES = ["g_PVR", "p_PVR_crack", "A_PVO", "g_PVC", "p_PVC_crack", "A_BVO", "g_BVC",
          "p_BVC_crack"]  # fmt: skip
FD_BRANCH = ["A_FDmax", "p_FD_crack", "A_CO", "F_0a", "k_a", "p_max"]
FREE = VALVES + FD_BRANCH
PLAN = TestPlan.grid([1, 3, 6, 10, 15], [0.05, 0.15, 0.25, 0.35, 0.5], name="blind 25")
SEED = 1  # a frequency-dependent damper: its FD valve opens (asserted below)
READING = {"accumulator_reference": "compression"}


@pytest.fixture(scope="module")
def catalogue():
    return load_parameters(CONFIGS / "paper_tab1.yaml")


@pytest.fixture(scope="module")
def blind(catalogue):
    """24 runs (1 Hz at 0.5 m/s is beyond the stroke), 1 % force noise, offsets within ±5 N.

    Without displacement noise: with it, the fit is biased by errors in variables (A_PVO
    +0.1 % = 4.8 SE here) and the intervals, which count force noise only, miss.
    """
    truth = perturbed(catalogue, FREE, seed=SEED)
    simulator = Simulator(READING)
    opening = simulator.run_sine(truth, 15.0, 0.35).fd_opening
    assert np.max(opening) > 0.5, "this seed's FD valve does not open: pick another"
    traces, _ = synthesize(truth, PLAN, noise=0.01, displacement_noise=0.0, force_offset=5.0,
                           seed=SEED, simulator=simulator)  # fmt: skip
    return truth, traces


@pytest.mark.slow
def test_blind_damper_converges_from_tab1_and_recovers_its_truth(blind, catalogue):
    truth, traces = blind
    distance = [abs(np.log(catalogue[k] / truth[k])) for k in FREE]
    assert np.mean(distance) > 0.2  # the start, Tab. 1, is well away from this damper
    result = fit(traces, catalogue, FREE, FitSettings(model_options=READING))
    assert result.success, result.status
    z = {k: (result.parameters[k] - truth[k]) / result.std_error[k] for k in FREE}
    assert all(abs(v) < 3.0 for v in z.values()), z
    assert result.adequacy.adequate, result.adequacy.verdict()


@pytest.mark.slow
def test_the_wrong_reading_is_flagged_and_compare_options_picks_the_right_one(
    blind, catalogue, tmp_path
):
    """The data were made with the vented accumulator; fitted with the absolute reading the
    adequacy verdict must say so, and --compare-options must keep the vented one."""
    truth, traces = blind
    wrong = fit(traces, catalogue, FREE, FitSettings(model_options={
        "accumulator_reference": "absolute"}))  # fmt: skip
    assert not wrong.adequacy.adequate, wrong.adequacy.verdict()
    data, start = tmp_path / "data", tmp_path / "tab1.yaml"
    write_measurements(traces, data, "# Synthetic blind damper (made by fdident synth)\n")
    start.write_text((CONFIGS / "paper_tab1.yaml").read_text(encoding="utf-8"))
    out = tmp_path / "out"
    code = main(["fit", str(data), "--params", str(start), "--free", ",".join(FREE),
                 "--compare-options", "accumulator_reference=absolute,compression",
                 "--out", str(out), "--quiet", "--no-heatmap"])  # fmt: skip
    assert code == 0
    fitted = yaml.safe_load((out / "fitted.yaml").read_text(encoding="utf-8"))
    assert fitted["fit"]["model_options"]["accumulator_reference"] == "compression"
    selection = fitted["fit"]["reading_selection"]
    assert selection["kept"] == "accumulator_reference=compression"
    assert selection["candidates"][1]["delta_bic"] > 10  # strong evidence, not a coin toss
    assert "Model reading chosen from the data" in (out / "fit_report.md").read_text("utf-8")
    assert (out / "compare_options.csv").exists()
