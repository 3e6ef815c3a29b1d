"""Batch fits: several synthetic dampers fitted one by one, and the one that stands out.

Each damper is synthetic (fdident.synth, 2 runs, 1 % force noise, seeded); every fit starts
away from every truth. Three share one truth, a fourth has its preload valve area A_PVO
25 % larger, far beyond the standard errors of the fit.
"""

from __future__ import annotations

import dataclasses
import math
import shutil

import pandas as pd
import pytest
import yaml

from fdident.cli import main
from fdident.identify import FitSettings, fit
from fdident.identify.batch import compare_batch, consistency, z_threshold
from fdident.parameters import load_parameters, save_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.synth import readme_text, synthesize

FREE = ["A_PVO", "g_PVR"]
PLAN = TestPlan.grid([6.0, 12.0], [0.5], name="batch")
DIFFERENT = 1.25  # A_PVO of the deviating damper, relative to the batch's truth


def test_consistency_statistics_match_a_hand_computation():
    # y = (0, 0, 3), SE 1 each: weighted mean 1, Q = 1 + 1 + 4 = 6 (2 dof), p = exp(-3),
    # DerSimonian-Laird tau^2 = (6 - 2) / (3 - 3/3) = 2, I^2 = 4/6. Leaving out the third:
    # mean 0, tau^2 0, Var mu 1/2, z = 3 / sqrt(1.5). Leaving out the first: others (0, 3),
    # Q 4.5, tau^2 = 3.5, mu 1.5, Var mu = 4.5 / 2, z = -1.5 / sqrt(1 + 3.5 + 2.25).
    stats = consistency([0.0, 0.0, 3.0], [1.0, 1.0, 1.0])
    assert stats["weighted_mean"] == pytest.approx(1.0)
    assert stats["q"] == pytest.approx(6.0) and stats["dof"] == 2
    assert stats["p_value"] == pytest.approx(math.exp(-3.0))
    assert stats["tau"] == pytest.approx(math.sqrt(2.0))
    assert stats["i2"] == pytest.approx(4.0 / 6.0)
    assert stats["z"][2] == pytest.approx(3.0 / math.sqrt(1.5))
    assert stats["z"][0] == pytest.approx(-1.5 / math.sqrt(6.75))
    assert stats["z"][1] == pytest.approx(stats["z"][0])
    # Two dampers: Q, but no leave-one-out deviation.
    two = consistency([0.0, 2.0], [1.0, 1.0])
    assert two["q"] == pytest.approx(2.0) and all(math.isnan(z) for z in two["z"])
    # Two-sided 5 %, Bonferroni over 3 tests: the normal quantile at 1 - 0.05/6 is 2.394.
    assert z_threshold(3) == pytest.approx(2.394, abs=1e-3)


def _damper(truth, seed: int):
    traces, _ = synthesize(truth, PLAN, noise=0.01, displacement_noise=0.0, force_offset=5.0,
                           cycles=2, seed=seed)  # fmt: skip
    return traces


@pytest.fixture(scope="module")
def batch(fd_truth):
    """Three dampers of one truth (seeds 21-23) and one with A_PVO x 1.25 (seed 24)."""
    different = fd_truth.replace(A_PVO=fd_truth["A_PVO"] * DIFFERENT)
    data = {f"same{i}": _damper(fd_truth, 20 + i) for i in (1, 2, 3)}
    data["different"] = _damper(different, 24)
    start = fd_truth.replace(A_PVO=fd_truth["A_PVO"] * 0.8, g_PVR=fd_truth["g_PVR"] * 1.2)
    return data, start


@pytest.fixture(scope="module")
def fits(batch):
    data, start = batch
    return {name: fit(traces, start, FREE, FitSettings()) for name, traces in data.items()}


def test_the_deviating_damper_is_flagged_and_the_others_are_not(fits, fd_truth):
    assert all(r.success for r in fits.values())
    for name, result in fits.items():
        truth = fd_truth["A_PVO"] * (DIFFERENT if name == "different" else 1.0)
        assert result.parameters["A_PVO"] == pytest.approx(truth, rel=0.02)
    alike = compare_batch({k: fits[k] for k in ("same1", "same2", "same3")})
    assert alike.flagged == {}
    assert alike.summary.set_index("parameter").loc["A_PVO", "p_value"] > 0.01
    mixed = compare_batch({k: fits[k] for k in ("same1", "same2", "different")})
    assert mixed.flagged == {"different": ["A_PVO"]}
    a_pvo = mixed.summary.set_index("parameter").loc["A_PVO"]
    assert a_pvo["p_value"] < 1e-6 and a_pvo["dampers"] == 3
    # The batch mean and sample SD are of the fitted values, in file units (mm²).
    values = mixed.table.query("parameter == 'A_PVO'")["value"]
    assert a_pvo["mean"] == pytest.approx(values.mean()) and a_pvo["sd"] > 0


def test_a_non_converged_fit_is_listed_and_left_out(batch, fits):
    data, start = batch
    stopped = fit(data["same3"], start, FREE, FitSettings(max_iter=1))
    assert not stopped.success
    comparison = compare_batch({"same1": fits["same1"], "same2": fits["same2"],
                                "stopped": stopped})  # fmt: skip
    assert comparison.not_converged == ["stopped"]
    assert set(comparison.summary["dampers"]) == {2}
    assert comparison.flagged == {}
    report = comparison.report()
    assert "**Not converged**" in report and "stopped" in report
    assert "no damper can be singled out" in report


def _write(traces, folder):
    return write_measurements(traces, folder, readme_text("test", "batch", "test"),
                              {"synthetic": True})  # fmt: skip


@pytest.fixture(scope="module")
def folders(batch, tmp_path_factory):
    data, start = batch
    root = tmp_path_factory.mktemp("batch")
    paths = {name: str(_write(traces, root / name)) for name, traces in data.items()}
    return paths, str(save_parameters(start, root / "start.yaml")), root


def test_cli_batch_writes_one_folder_each_and_flags_the_deviating_damper(folders, fd_truth):
    paths, start, root = folders
    out = root / "out"
    dampers = [paths["same1"], paths["same2"], paths["different"]]
    args = ["fit", *dampers, "--params", start, "--free", ",".join(FREE), "--out", str(out),
            "--quiet", "--no-heatmap"]  # fmt: skip
    assert main(args) == 0
    for name in ("same1", "same2", "different"):
        assert (out / name / "fit_report.md").exists() and (out / name / "fit.log").exists()
        fitted = load_parameters(out / name / "fitted.yaml")
        truth = fd_truth["A_PVO"] * (DIFFERENT if name == "different" else 1.0)
        assert fitted["A_PVO"] == pytest.approx(truth, rel=0.02)
    table = pd.read_csv(out / "batch.csv")
    assert len(table) == 3 * len(FREE)
    flagged = table[table["flagged"]]
    assert list(zip(flagged["damper"], flagged["parameter"], strict=True)) == [
        ("different", "A_PVO")
    ]
    assert {"value", "ci_low", "ci_high", "batch_mean", "batch_sd", "z"} <= set(table.columns)
    report = (out / "batch_report.md").read_text(encoding="utf-8")
    assert "- **different**: A_PVO" in report


def test_cli_batch_without_convergence_writes_no_fitted_yaml(folders, tmp_path):
    paths, start, _ = folders
    config = tmp_path / "fit.yaml"
    config.write_text("max_iter: 1\n", encoding="utf-8")
    out = tmp_path / "out"
    args = ["fit", paths["same1"], paths["same2"], "--params", start, "--free", "A_PVO",
            "--config", str(config), "--out", str(out), "--quiet", "--no-heatmap"]  # fmt: skip
    assert main(args) == 1
    for name in ("same1", "same2"):
        assert (out / name / "fit_report.md").exists()
        assert not (out / name / "fitted.yaml").exists()
    assert "**Not converged**" in (out / "batch_report.md").read_text(encoding="utf-8")
    table = pd.read_csv(out / "batch.csv")
    assert not table["converged"].any() and not table["flagged"].any()
    forced = tmp_path / "forced"
    assert main([*args[:-4], "--out", str(forced), "--quiet", "--no-heatmap", "--force"]) == 1
    document = yaml.safe_load((forced / "same1" / "fitted.yaml").read_text(encoding="utf-8"))
    assert document["converged"] is False


def test_cli_batch_refuses_the_same_name_twice_and_bad_folders(folders, tmp_path):
    paths, start, root = folders
    out = tmp_path / "out"
    common = ["--params", start, "--free", "A_PVO", "--out", str(out), "--quiet"]
    twice = main(["fit", paths["same1"], paths["same2"], paths["same1"], *common])
    assert twice == 2 and not out.exists()
    missing = main(["fit", paths["same1"], str(root / "no-such-folder"), *common])
    assert missing == 2 and not out.exists()
    assert main(["fit", paths["same1"], paths["same2"], *common, "--workers", "0"]) == 2
    assert main(["fit", paths["same1"], paths["same2"], *common, "--scheduler", "8786"]) == 2
    assert not out.exists()


def test_a_duplicate_name_error_names_both_folders(folders, tmp_path, capsys):
    paths, start, root = folders
    other = shutil.copytree(paths["same1"], tmp_path / "copy" / "same1")
    code = main(["fit", paths["same1"], str(other), "--params", start, "--free", "A_PVO",
                 "--out", str(tmp_path / "out")])  # fmt: skip
    assert code == 2
    message = capsys.readouterr().err
    assert "same name 'same1'" in message and str(other) in message


def test_a_parameter_without_standard_error_is_not_compared(fits):
    unresolved = dataclasses.replace(
        fits["different"], std_error={**fits["different"].std_error, "A_PVO": math.inf}
    )
    comparison = compare_batch({"same1": fits["same1"], "same2": fits["same2"],
                                "unresolved": unresolved})  # fmt: skip
    dampers = comparison.summary.set_index("parameter")["dampers"]
    assert dampers["A_PVO"] == 2 and dampers["g_PVR"] == 3
    assert "unresolved" not in comparison.flagged  # far off, but its A_PVO has no SE
    assert "no standard error: not compared" in comparison.report()
