"""A fit over settings by every solver and driver: gauss-newton, ipopt, multi-start, the
reading comparison and a batch (each folder with its own conditions.csv) reach the trust
region's optimum.

The small programme (2 clicker settings, each its own bleed area, 2 runs each at two gas
charges), g_PVR shared and A_BVO per group, from 30 % off.

Tolerance of "the same optimum": every fitted value within SAME_SE of its standard error and
the cost within SAME_COST (relative). The solvers stop on their own tests (trust region:
relative changes below 1e-8; gauss-newton and ipopt: tol 1e-6 on the promised relative
decrease), so their costs may differ by about 1e-6 of the cost; Δ(2·NLL) = 2·Δcost/s² is
then about 1e-3 and a value can sit some 0.03 SE away. Measured: 0.002 SE and 1.2e-7.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml

from fdident.cli import main
from fdident.identify import FitSettings, fit
from fdident.identify.conditions import ParameterMapping, parameter_of
from fdident.identify.problem import ShootingProblem
from fdident.parameters import SPECS, save_parameters
from fdident.rig import write_measurements
from fdident.rig.conditions import CONDITIONS_FILE
from fdident.units import to_si

GROUP_START = {"click_1": {"A_BVO": 0.7 * 0.35e-6}, "click_2": {"A_BVO": 1.3 * 0.7e-6}}
SAME_SE = 0.05
SAME_COST = 1e-6


@pytest.fixture(scope="module")
def start(fd_truth):
    return fd_truth.replace(g_PVR=1.3 * fd_truth["g_PVR"])


@pytest.fixture(scope="module")
def trust_region(programme, start):
    _, traces, conditions = programme
    result = fit(traces, start, ["g_PVR"], FitSettings(), conditions=conditions,
                 per_group=["A_BVO"], group_start=GROUP_START)  # fmt: skip
    assert result.success, result.status
    return result


def same_optimum(result, reference, values=None):
    values = result.values if values is None else values
    assert set(values) == set(reference.values)
    for name, value in values.items():
        z = (value - reference.values[name]) / reference.std_error[name]
        assert abs(z) < SAME_SE, (name, z)
    assert abs(result.final_cost / reference.final_cost - 1) < SAME_COST


def test_the_lifted_jacobian_routes_each_groups_column(programme, fd_truth):
    """The lifted problem's θ columns against central differences of its constraints."""
    _, traces, conditions = programme
    mapping = ParameterMapping.build(traces.names, fd_truth, ["g_PVR"], ["A_BVO"], conditions)
    problem = ShootingProblem(list(traces), fd_truth, ["g_PVR"], FitSettings(), mapping=mapping)
    w = problem.initial_guess(np.array([0.05, -0.1, 0.1]))
    problem.bounds(w)
    w[problem.index_nodes] *= 1.001  # off the simulated path: gaps open, nodes matter
    jac = problem.jacobian(w).toarray()
    for column in range(problem.n_free):
        up, down = w.copy(), w.copy()
        up[column] += 1e-6
        down[column] -= 1e-6
        finite = (problem.evaluate(up, jacobian=False)[0]
                  - problem.evaluate(down, jacobian=False)[0]) / 2e-6  # fmt: skip
        assert np.max(np.abs(finite - jac[:, column])) <= 1e-5 * max(1.0, np.abs(finite).max())
    # A group's column is zero on the other group's residual rows.
    rows = problem.n_continuity + np.arange(problem.n_residuals)
    run_group = [conditions.group_of(name) for name in traces.names]
    for column, group in ((1, "click_1"), (2, "click_2")):
        other = [run_group[r] != group for r in problem._residual_runs]
        assert np.all(jac[rows[other], column] == 0.0)
        assert np.max(np.abs(jac[rows[~np.array(other)], column])) > 1.0


@pytest.mark.parametrize("solver", ["gauss-newton", "ipopt"])
def test_the_lifted_solvers_reach_the_trust_regions_optimum(solver, programme, start,
                                                            trust_region):  # fmt: skip
    _, traces, conditions = programme
    result = fit(traces, start, ["g_PVR"], FitSettings(solver=solver), conditions=conditions,
                 per_group=["A_BVO"], group_start=GROUP_START)  # fmt: skip
    assert result.success, result.status
    assert type(result) is type(trust_region)
    same_optimum(result, trust_region)
    for name, value in result.values.items():  # it moved from 30 % off
        assert abs(value / result.mapping.start_values[result.free.index(name)] - 1) > 0.2


def doc_values(path):
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    entry = doc["parameters"]["g_PVR"]
    values = {"g_PVR": to_si(entry["value"], entry["unit"])}
    for group, values_of in doc["groups"].items():
        entry = values_of["parameters"]["A_BVO"]
        values[f"A_BVO@{group}"] = to_si(entry["value"], entry["unit"])
    return doc, values


def start_file(start, tmp_path):
    path = save_parameters(start, tmp_path / "start.yaml")
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    doc["groups"] = {g: {"parameters": {"A_BVO": {"value": v["A_BVO"] * 1e6, "unit": "mm^2"}}}
                     for g, v in GROUP_START.items()}  # fmt: skip
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def test_multistart_spreads_every_groups_value(programme, start, trust_region, tmp_path):
    folder = programme[0]
    out = tmp_path / "multi"
    code = main(["fit", str(folder), "--params", str(start_file(start, tmp_path)), "--free",
                 "g_PVR", "--per-group", "A_BVO", "--multistart", "2", "--no-heatmap",
                 "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    table = pd.read_csv(out / "multistart.csv")
    assert table["converged"].all()
    starts = table["A_BVO@click_1_start [mm^2]"].tolist()
    assert starts[0] == pytest.approx(0.7 * 0.35) and len(set(starts)) == 3  # each its own
    assert set(table["A_BVO@click_2_start [mm^2]"].tolist()[1:]) != {1.3 * 0.7}
    for _, row in table.iterrows():  # every start at the one optimum
        for name in trust_region.free:
            unit = SPECS[parameter_of(name)].file_unit
            z = to_si(row[f"{name} [{unit}]"], unit) - trust_region.values[name]
            assert abs(z / trust_region.std_error[name]) < SAME_SE, (row["start"], name)
    assert "## Multi-start" in (out / "fit_report.md").read_text(encoding="utf-8")


def test_compare_options_with_per_group_values(programme, start, trust_region, tmp_path,
                                               capsys):  # fmt: skip
    folder = programme[0]
    params = start_file(start, tmp_path)
    out = tmp_path / "readings"
    code = main(["fit", str(folder), "--params", str(params), "--free", "g_PVR", "--per-group",
                 "A_BVO", "--compare-options", "accumulator_reference=absolute,compression",
                 "--no-heatmap", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    readings = pd.read_csv(out / "compare_options.csv")
    assert readings["reading"][0] == "accumulator_reference=absolute"  # the truth's reading
    # k: 3 fitted values (1 shared + 1 per group x 2 groups), 4 offsets, 4 noise levels.
    assert set(readings["k"]) == {11}
    doc, values = doc_values(out / "fitted.yaml")
    assert doc["fit"]["free"] == ["g_PVR", "A_BVO@click_1", "A_BVO@click_2"]
    for name, value in values.items():
        z = (value - trust_region.values[name]) / trust_region.std_error[name]
        assert abs(z) < SAME_SE, (name, z)
    # A reading without a per-group parameter (friction=none has no F_c), or one that frees it
    # shared for the comparison (friction=coulomb), is refused before anything is fitted.
    capsys.readouterr()
    bad = tmp_path / "bad"
    code = main(["fit", str(folder), "--params", str(params), "--free", "g_PVR", "--per-group",
                 "F_c", "--compare-options", "friction=none,coulomb", "--out", str(bad),
                 "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and not bad.exists(), err
    assert "--per-group F_c" in err and "friction=none" in err


def test_a_batch_fits_each_folder_with_its_own_conditions(programme, start, trust_region,
                                                          tmp_path):  # fmt: skip
    """Two dampers, each with its own conditions.csv (the second calls its second setting
    click_3): each fitted per group; batch.csv compares every fitted value over the dampers
    that have it."""
    folder, traces, _ = programme
    other = tmp_path / "damper_b"
    write_measurements(traces, other, "# Synthetic (fdident synth_groups)\n", {"synthetic": True})
    lines = (folder / CONDITIONS_FILE).read_text(encoding="utf-8").splitlines()
    cells = [line.split(",") for line in lines]
    for row in cells[1:]:  # the group column only: the run names stay
        row[1] = row[1].replace("click_2", "click_3")
    (other / CONDITIONS_FILE).write_text("\n".join(",".join(r) for r in cells) + "\n",
                                         encoding="utf-8")  # fmt: skip
    out = tmp_path / "batch"
    code = main(["fit", str(folder), str(other), "--params", str(start_file(start, tmp_path)),
                 "--free", "g_PVR", "--per-group", "A_BVO", "--no-heatmap", "--out", str(out),
                 "--quiet"])  # fmt: skip
    assert code == 0
    table = pd.read_csv(out / "batch.csv")
    dampers = table.groupby("parameter")["damper"].apply(sorted).to_dict()
    assert dampers == {"g_PVR": ["damper_b", "data"], "A_BVO@click_1": ["damper_b", "data"],
                       "A_BVO@click_2": ["data"], "A_BVO@click_3": ["damper_b"]}  # fmt: skip
    for name in ("data", "damper_b"):
        assert (out / name / "groups.csv").is_file()
        _, values = doc_values(out / name / "fitted.yaml")
        for label, value in values.items():  # the same data: the same optimum
            reference = trust_region.values[label.replace("click_3", "click_2")]
            se = trust_region.std_error[label.replace("click_3", "click_2")]
            assert abs(value - reference) < SAME_SE * se, (name, label)
    # The same damper twice: nothing stands out.
    assert not table["flagged"].any()
    assert "| A_BVO@click_3 [mm^2] |" in (out / "batch_report.md").read_text(encoding="utf-8")


def test_a_batch_with_per_group_needs_a_table_in_every_folder(programme, start, tmp_path,
                                                             capsys):  # fmt: skip
    """A plain folder beside one with a conditions.csv: --per-group is refused before any
    fit, and nothing is written."""
    folder, traces, _ = programme
    plain = tmp_path / "plain"
    write_measurements(traces, plain, "# Synthetic\n", {"synthetic": True})
    params = save_parameters(start, tmp_path / "start.yaml")
    out = tmp_path / "batch"
    code = main(["fit", str(folder), str(plain), "--params", str(params), "--free", "g_PVR",
                 "--per-group", "A_BVO", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "needs a conditions.csv" in capsys.readouterr().err


def test_bootstrap_refuses_conditions_and_writes_nothing(programme, start, tmp_path, capsys):
    """The bootstrap's refits would simulate every run without its row: refused."""
    folder = programme[0]
    params = save_parameters(start, tmp_path / "start.yaml")
    out = tmp_path / "boot"
    code = main(["fit", str(folder), "--params", str(params), "--free", "g_PVR", "--per-group",
                 "A_BVO", "--bootstrap", "4", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "--bootstrap does not take conditions.csv" in capsys.readouterr().err
