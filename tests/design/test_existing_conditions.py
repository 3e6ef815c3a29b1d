"""``fdident design --existing`` on a folder with ``conditions.csv``: each existing run's
information at its own conditions, and the contradictions refused with no output."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from fdident.cli import main
from fdident.commands.design import existing_run_parameters
from fdident.design import Criterion, RigLimits, design_tests
from fdident.errors import ConditionsError
from fdident.parameters import ParameterSet, load_parameters
from fdident.plan import TestPlan
from fdident.rig import read_measurements, write_measurements
from fdident.synth import synthesize
from tests.conftest import CONFIGS

TAB1 = CONFIGS / "paper_tab1.yaml"
FREE = ["g_PVR", "p_PVR_crack"]
GRID = ("1:20:2", "0.05:1:2")
SMALL = ["--frequencies", GRID[0], "--velocities", GRID[1], "--runs", "1", "--quiet"]
#: The clicker of the existing runs: the rebound orifice half Tab. 1's 2.2 mm².
CLICKED = 1.1


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Two runs of Tab. 1 with a conditions.csv that sets A_PVO per run (the clicker)."""
    params = load_parameters(TAB1)
    plan = TestPlan.grid([2.0, 6.0], [0.1, 0.4], name="existing")
    traces, _ = synthesize(params, plan, noise=0.01, seed=3)
    path = write_measurements(traces, tmp_path_factory.mktemp("d") / "set", "# synthetic\n",
                              {"synthetic": True})  # fmt: skip
    rows = "".join(f"{run.name},{CLICKED}\n" for run in traces)
    (path / "conditions.csv").write_text(f"run,A_PVO [mm^2]\n{rows}", encoding="utf-8")
    return path


def _design(params, existing, existing_parameters=None):
    limits = RigLimits.parse(*GRID, "70mm", "8kN", "1.2m/s")
    return design_tests(params, FREE, 1, limits, Criterion("D", (1.0, 1.0)),
                        damper_stroke=0.0786, existing=existing,
                        existing_parameters=existing_parameters)  # fmt: skip


def test_existing_runs_are_evaluated_at_their_own_conditions(folder, tmp_path):
    params = load_parameters(TAB1)
    existing = read_measurements(folder)
    per_run = existing_run_parameters(TAB1, folder, existing, FREE)
    assert {name: p["A_PVO"] for name, p in per_run.items()} == pytest.approx(
        {run.name: CLICKED * 1e-6 for run in existing}
    )
    honoured = _design(params, existing, per_run).summary("existing").se_theta
    # The same runs measured on a damper whose A_PVO is the clicked one (no conditions): the
    # information of the existing runs must be the same.
    clicked = ParameterSet({**params, "A_PVO": CLICKED * 1e-6})
    reference = _design(clicked, existing).summary("existing").se_theta
    assert honoured == pytest.approx(reference, rel=1e-8)
    # Ignoring the conditions (every run at Tab. 1's 2.2 mm²) would be far off.
    ignored = _design(params, existing).summary("existing").se_theta
    assert np.all(np.abs(ignored / honoured - 1) > 0.5)


def test_the_command_reports_the_conditions_it_honoured(folder, tmp_path):
    out = tmp_path / "design"
    code = main(["design", "--params", str(TAB1), "--free", ",".join(FREE), "--existing",
                 str(folder), "--out", str(out), *SMALL])  # fmt: skip
    assert code == 0
    report = (out / "design_report.md").read_text(encoding="utf-8")
    assert "each evaluated at its own conditions" in report
    assert "A_PVO 1.1–1.1 mm^2" in report


def test_a_free_parameter_the_conditions_set_is_refused(folder, tmp_path, capsys):
    out = tmp_path / "design"
    code = main(["design", "--params", str(TAB1), "--free", "A_PVO,g_PVR", "--existing",
                 str(folder), "--out", str(out), *SMALL])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "conditions.csv" in capsys.readouterr().err


def test_a_free_parameter_fitted_per_group_is_refused(folder, tmp_path, capsys):
    grouped = tmp_path / "grouped"
    shutil.copytree(folder, grouped)
    names = [run.name for run in read_measurements(folder)]
    rows = "".join(f"{name},g{i % 2}\n" for i, name in enumerate(names))
    (grouped / "conditions.csv").write_text(f"run,group\n{rows}", encoding="utf-8")
    fitted = tmp_path / "fitted.yaml"
    text = TAB1.read_text(encoding="utf-8")
    groups = "".join(f"  g{i}:\n    parameters:\n      g_PVR: {{value: {v}, unit: m^3/s/MPa}}\n"
                     for i, v in enumerate((3.0e-4, 4.5e-4)))  # fmt: skip
    fitted.write_text(f"{text}\ngroups:\n{groups}", encoding="utf-8")
    with pytest.raises(ConditionsError, match="fitted per group"):
        existing_run_parameters(fitted, grouped, read_measurements(grouped), FREE)
    out = tmp_path / "design"
    code = main(["design", "--params", str(fitted), "--free", ",".join(FREE), "--existing",
                 str(grouped), "--out", str(out), *SMALL])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "fitted per group" in capsys.readouterr().err
    # Without g_PVR free, each run takes its group's g_PVR.
    per_run = existing_run_parameters(fitted, grouped, read_measurements(grouped), ["A_PVO"])
    assert [per_run[name]["g_PVR"] for name in names] == pytest.approx(
        [3.0e-4 / 1e6 if i % 2 == 0 else 4.5e-4 / 1e6 for i in range(len(names))]
    )
