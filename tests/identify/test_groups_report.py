"""What a per-group fit reports: its progress line, the per-group table's interval method,
and standard errors, intervals and correlations of every fitted value in fitted.yaml and
fit_report.md; the report's profile command profiles the per-group values too."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fdident.cli import main
from fdident.identify.groups import value_scale
from fdident.parameters import save_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.rig.conditions import CONDITIONS_FILE
from fdident.synth_groups import conditions_text, synthesize_programme

PSI = 6894.757293168361
GROUPS = {"click_1": {"A_BVO": 0.35e-6}, "click_2": {"A_BVO": 0.7e-6}}
CHARGES = [{"p_g0": 50 * PSI}, {"p_g0": 150 * PSI}]
LABELS = ["g_PVR", "A_PVO", "A_BVO@click_1", "A_BVO@click_2"]


@pytest.fixture(scope="module")
def fitted(fd_truth, tmp_path_factory):
    """The small programme fitted by the command (g_PVR, A_PVO shared; A_BVO per group)."""
    plan = TestPlan.grid([6.0, 12.0], [0.3], name="small")
    traces, rows = synthesize_programme(fd_truth, plan, GROUPS, CHARGES, noise=0.01, seed=5,
                                        cycles=2)  # fmt: skip
    root = tmp_path_factory.mktemp("report")
    folder = root / "data"
    write_measurements(traces, folder, "# Synthetic (fdident synth_groups)\n", {"synthetic": True})
    (folder / CONDITIONS_FILE).write_text(conditions_text(rows, {"p_g0": "psi"}),
                                          encoding="utf-8")  # fmt: skip
    start = save_parameters(fd_truth.replace(g_PVR=1.3 * fd_truth["g_PVR"], A_BVO=0.5e-6),
                            root / "start.yaml")  # fmt: skip
    out = root / "fit"
    return (
        folder,
        out,
        [
            "fit",
            str(folder),
            "--params",
            str(start),
            "--free",
            "g_PVR,A_PVO",
            "--per-group",
            "A_BVO",
            "--no-heatmap",
            "--out",
            str(out),
        ],
    )


def test_the_progress_line_counts_shared_and_per_group_values(fitted, capsys):
    folder, out, argv = fitted
    assert main(argv) == 0
    printed = capsys.readouterr().err  # progress lines go to stderr
    assert ("fitting 4 values: 2 shared (g_PVR, A_PVO) + 1 per group (A_BVO) x 2 groups to "
            "4 runs") in printed  # fmt: skip
    doc = yaml.safe_load((out / "fitted.yaml").read_text(encoding="utf-8"))
    method = doc["fit"]["intervals"]["ci95"]
    # Standard errors, intervals (every method's) and correlations of every fitted value.
    assert doc["fit"]["correlation"]["names"] == LABELS
    matrix = np.array(doc["fit"]["correlation"]["matrix"])
    assert matrix.shape == (4, 4) and np.allclose(np.diag(matrix), 1.0)
    assert np.all(np.abs(matrix) <= 1.0) and abs(matrix[0, 2]) > 0  # a real coupling
    for name in ("g_PVR", "A_PVO"):
        assert doc["parameters"][name]["std_error"] > 0
    for group in GROUPS:
        entry = doc["groups"][group]["parameters"]["A_BVO"]
        assert entry["std_error"] > 0 and entry["method"] == method
        low, high = entry["ci95"]
        assert low < entry["value"] < high
        assert entry["intervals"][method] == entry["ci95"]
        assert "wald" in entry["intervals"]
    report = (out / "fit_report.md").read_text(encoding="utf-8")
    section = report.split("## Per-group parameters")[1]
    assert f"95 % intervals: **{method}**" in section and "Wald intervals" not in section
    methods = report.split("## Intervals by method")[1].split("\n\n")[1]  # its table
    for name in ("g_PVR [m^3/s/MPa]", "A_BVO@click_1 [mm^2]", "A_BVO@click_2 [mm^2]"):
        assert f"| {name} |" in methods, name
    assert "## Correlation of every fitted value" in report
    assert "| A_BVO@click_1 |" in report.split("## Correlation of every fitted value")[1]
    command = next(line for line in report.splitlines() if "fdident profile " in line)
    assert "--free g_PVR,A_PVO --per-group A_BVO --profile" in command
    assert command.split("--profile ")[1].split()[0].split(",")[-1] == "A_BVO"


def test_a_group_interval_spanning_decades_is_drawn_on_a_log_axis():
    """The UTFSM fit's 0 A compression blow-off came with an interval of 1.7e-5 to 244 MPa:
    on a linear axis every other current's value and the trend flatten to a line at zero."""
    low = np.array([1.7e-5, 0.61, 1.41, 2.01, 2.64])
    high = np.array([244.0, 3.03, 5.46, 7.79, 9.06])
    assert value_scale(low, high) == "log"
    assert value_scale(low[1:], high[1:]) == "linear"  # each within a factor 10
    assert value_scale(np.array([-0.1, 0.5]), np.array([1e3, 0.6])) == "linear"  # not positive
    assert value_scale(np.array([0.0, 0.5]), np.array([np.inf, 0.6])) == "linear"  # unresolved
