"""Shared, per-group and per-run parameters: the mapping, its Jacobian, the CLI's refusals."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fdident.cli import main
from fdident.errors import ConditionsError, FitError, ParameterError
from fdident.identify import FitSettings, fit
from fdident.identify.conditions import ParameterMapping
from fdident.identify.groups import trend_breaks
from fdident.identify.problem import ShootingProblem
from fdident.parameter_groups import load_group_parameters
from fdident.parameters import NAMES, load_parameters, save_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.rig.conditions import CONDITIONS_FILE, read_conditions
from fdident.synth_groups import conditions_text, synthesize_programme

PSI = 6894.757293168361
GROUPS = {"click_1": {"A_BVO": 0.35e-6}, "click_2": {"A_BVO": 0.7e-6}}
CHARGES = [{"p_g0": 50 * PSI}, {"p_g0": 150 * PSI}]


@pytest.fixture(scope="module")
def programme(fd_truth):
    """2 settings x 2 runs, each run at one of 2 gas charges: the small case."""
    plan = TestPlan.grid([6.0, 12.0], [0.3], name="small")
    return synthesize_programme(fd_truth, plan, GROUPS, CHARGES, noise=0.01, seed=5, cycles=2)


def write_folder(traces, rows, folder, text=None):
    write_measurements(traces, folder, "# Synthetic (fdident synth_groups)\n", {"synthetic": True})
    (folder / CONDITIONS_FILE).write_text(text or conditions_text(rows, {"p_g0": "psi"}),
                                          encoding="utf-8")  # fmt: skip
    return folder


def test_mapping_assembles_each_runs_vector_and_routes_the_jacobian(programme, tmp_path,
                                                                    fd_truth):  # fmt: skip
    traces, rows = programme
    path = tmp_path / CONDITIONS_FILE
    path.write_text(conditions_text(rows), encoding="utf-8")
    conditions = read_conditions(path, traces.names)
    mapping = ParameterMapping.build(traces.names, fd_truth, ["g_PVR"], ["A_BVO"], conditions)
    assert mapping.labels == ("g_PVR", "A_BVO@click_1", "A_BVO@click_2")
    vectors = mapping.vectors([1.0, 2.0, 3.0])
    i_g, i_a, i_p = (NAMES.index(k) for k in ("g_PVR", "A_BVO", "p_g0"))
    for r, row in enumerate(rows):
        assert vectors[r, i_g] == 1.0
        assert vectors[r, i_a] == (2.0 if row["group"] == "click_1" else 3.0)
        assert vectors[r, i_p] == pytest.approx(row["p_g0"])
    # 4 runs, every one its own (group, charge): four distinct vectors.
    assert len(set(mapping.partition)) == 4
    jac = mapping.expand(np.array([[10.0, 20.0]] * 4), np.arange(4))
    for r, row in enumerate(rows):
        expected = [10.0, 20.0, 0.0] if row["group"] == "click_1" else [10.0, 0.0, 20.0]
        assert list(jac[r]) == expected
    with pytest.raises(FitError, match="both in --free and in --per-group"):
        ParameterMapping.build(traces.names, fd_truth, ["A_BVO"], ["A_BVO"], conditions)
    with pytest.raises(FitError, match="needs a conditions.csv"):
        ParameterMapping.build(traces.names, fd_truth, ["g_PVR"], ["A_BVO"], None)


def test_per_group_jacobian_matches_finite_differences(programme, tmp_path, fd_truth):
    """The chain rule of the mapping against central differences of the residuals: a
    per-group column is nonzero on its group's rows only, and equals the derivative."""
    traces, rows = programme
    path = tmp_path / CONDITIONS_FILE
    path.write_text(conditions_text(rows), encoding="utf-8")
    conditions = read_conditions(path, traces.names)
    mapping = ParameterMapping.build(traces.names, fd_truth, ["g_PVR", "A_PVO"], ["A_BVO"],
                                     conditions)  # fmt: skip
    problem = ShootingProblem(list(traces), fd_truth, ["g_PVR", "A_PVO"], FitSettings(),
                              mapping=mapping)  # fmt: skip
    theta = np.array([0.05, -0.04, 0.1, -0.1])
    w0 = problem.initial_guess(theta)
    starts = problem.pinned_starts(w0)
    _, jac = problem.single_shooting(theta, starts)
    group_rows = {
        g: np.isin(problem._residual_runs,
                   [traces.names.index(r["run"]) for r in rows if r["group"] == g])
        for g in GROUPS
    }  # fmt: skip
    for column in range(theta.size):
        up, down = theta.copy(), theta.copy()
        up[column] += 1e-6
        down[column] -= 1e-6
        finite = (problem.single_shooting(up, starts, False)[0]
                  - problem.single_shooting(down, starts, False)[0]) / 2e-6  # fmt: skip
        assert np.max(np.abs(finite - jac[:, column])) <= 1e-5 * max(1.0, np.abs(finite).max())
    for column, group in ((2, "click_1"), (3, "click_2")):
        assert np.all(jac[~group_rows[group], column] == 0.0)
        assert np.max(np.abs(jac[group_rows[group], column])) > 1.0
    # The runs keep their own gas charge in the simulated start (the rest state is p_g0).
    for k, row in enumerate(rows):
        lay = problem.layouts[k]
        assert lay.name == row["run"]
    assert len({round(float(s[0]), 9) for s in starts.T}) > 1


def test_trend_breaks_flags_the_group_out_of_order():
    # Rising with small errors; the third lies 10 SE below its lower neighbour.
    assert trend_breaks([1.0, 2.0, 1.5, 4.0], [0.05] * 4) == [False, False, True, False]
    # The same dip within its errors is not a break.
    assert trend_breaks([1.0, 2.0, 1.5, 4.0], [0.5] * 4) == [False] * 4
    # An end group stepping against the direction.
    assert trend_breaks([1.0, 2.0, 3.0, 2.0, 5.0, 6.0], [0.01] * 6)[3]
    assert trend_breaks([3.0, 1.0, 2.0, 3.0, 4.0], [0.01] * 5)[0]
    assert trend_breaks([5.0, 4.0, 3.0], [0.1] * 3) == [False] * 3  # falling is monotone too
    assert trend_breaks([1.0, 2.0], [0.01, 0.01]) == [False, False]  # no trend with two


# The CLI's refusals: a named error naming file and line, exit code 2, nothing written. ------


def cli_refuses(folder, start, *extra, out):
    code = main(["fit", str(folder), "--params", str(start), "--out", str(out), "--quiet",
                 *extra])  # fmt: skip
    assert code == 2
    assert not out.exists()


@pytest.fixture
def folder(programme, tmp_path):
    traces, rows = programme
    return write_folder(traces, rows, tmp_path / "data")


@pytest.fixture
def start(fd_truth, tmp_path):
    return save_parameters(fd_truth, tmp_path / "start.yaml")


def rewrite(folder, edit):
    path = folder / CONDITIONS_FILE
    path.write_text(edit(path.read_text(encoding="utf-8")), encoding="utf-8")
    return path


BAD_TABLES = {
    "run missing from the table": (lambda t: "\n".join(t.splitlines()[:-1]) + "\n",
                                   "without a row"),
    "row for a run that does not exist": (lambda t: t + "click_9_f6Hz_v0.3mps,click_9,50\n",
                                          "line 6"),
    "unknown parameter column": (lambda t: t.replace("p_g0 [psi]", "p_gas [psi]"),
                                 "unknown parameter column"),
    "unit that does not convert": (lambda t: t.replace("p_g0 [psi]", "p_g0 [mm^2]"),
                                   "not compatible"),
    "blank group": (lambda t: t.replace(",click_2,", ",,", 1), "blank group"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_TABLES))
def test_cli_refuses_a_bad_table_and_writes_nothing(case, folder, start, tmp_path, capsys):
    edit, expected = BAD_TABLES[case]
    path = rewrite(folder, edit)
    cli_refuses(folder, start, "--free", "g_PVR", "--per-group", "A_BVO",
                out=tmp_path / "out")  # fmt: skip
    err = capsys.readouterr().err
    assert str(path) in err and expected in err


def test_cli_refuses_per_group_without_group_column(folder, start, tmp_path, capsys):
    path = rewrite(folder, lambda t: "\n".join(
        ",".join(c for i, c in enumerate(line.split(",")) if i != 1) for line in t.splitlines()
    ) + "\n")  # fmt: skip
    cli_refuses(folder, start, "--free", "g_PVR", "--per-group", "A_BVO",
                out=tmp_path / "out")  # fmt: skip
    err = capsys.readouterr().err
    assert f"{path}, header" in err and "needs a 'group' column" in err


def test_cli_refuses_a_parameter_free_and_set_by_the_table(folder, start, tmp_path, capsys):
    for extra in (["--free", "p_g0"], ["--free", "g_PVR", "--per-group", "p_g0"]):
        cli_refuses(folder, start, *extra, out=tmp_path / "out")
        err = capsys.readouterr().err
        assert f"{folder / CONDITIONS_FILE}, column 'p_g0 [psi]'" in err


def test_cli_refuses_per_group_without_a_table(programme, start, tmp_path, capsys):
    traces, _ = programme
    folder = tmp_path / "plain"
    write_measurements(traces, folder, "# Synthetic\n", {"synthetic": True})
    cli_refuses(folder, start, "--free", "g_PVR", "--per-group", "A_BVO",
                out=tmp_path / "out")  # fmt: skip
    assert "needs a conditions.csv" in capsys.readouterr().err


def test_group_with_no_run_and_unknown_group_in_a_params_file(tmp_path, fd_truth):
    path = save_parameters(fd_truth, tmp_path / "p.yaml")
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    doc["groups"] = {"click_1": {"parameters": {"A_BVO": {"value": 0.35, "unit": "mm^2"}}}}
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    assert load_parameters(path) == fd_truth  # plain use: the shared values
    assert load_group_parameters(path, "click_1")["A_BVO"] == pytest.approx(0.35e-6)
    with pytest.raises(ParameterError, match="group .click_7. is not in the file") as info:
        load_group_parameters(path, "click_7")
    assert info.value.file == str(path)


def test_a_group_the_table_does_not_have(programme, tmp_path):
    traces, rows = programme
    path = tmp_path / CONDITIONS_FILE
    path.write_text(conditions_text(rows), encoding="utf-8")
    with pytest.raises(ConditionsError, match="has no run"):
        read_conditions(path, traces.names).runs_of("click_7")


@pytest.mark.slow
def test_cli_fit_per_group_and_downstream_group_flag(folder, fd_truth, tmp_path):
    """``fdident fit --per-group`` on the small programme, then heatmap and simulate with
    ``--group``: the fitted.yaml is a --params file plain and per group."""
    start = save_parameters(fd_truth.replace(A_BVO=0.5e-6, g_PVR=fd_truth["g_PVR"] * 1.3),
                            tmp_path / "start.yaml")  # fmt: skip
    out = tmp_path / "fit"
    code = main(["fit", str(folder), "--params", str(start), "--free", "g_PVR", "--per-group",
                 "A_BVO", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    fitted = out / "fitted.yaml"
    doc = yaml.safe_load(fitted.read_text(encoding="utf-8"))
    assert doc["fit"]["free"] == ["g_PVR", "A_BVO@click_1", "A_BVO@click_2"]
    assert set(doc["groups"]) == set(GROUPS)
    assert load_parameters(fitted)["A_BVO"] == pytest.approx(0.5e-6)  # plain: the start value
    for group, values in GROUPS.items():
        entry = doc["groups"][group]["parameters"]["A_BVO"]
        # Within 5 % from a start 43 % and 29 % off (the interval test is the programme's).
        assert entry["value"] * 1e-6 == pytest.approx(values["A_BVO"], rel=0.05)
        assert load_group_parameters(fitted, group)["A_BVO"] == pytest.approx(
            entry["value"] * 1e-6)  # fmt: skip
    assert (out / "groups.csv").exists() and (out / "groups.png").exists()
    assert "## Per-group parameters" in (out / "fit_report.md").read_text(encoding="utf-8")
    assert (out / "heatmap" / "errors.csv").exists()
    heat = tmp_path / "heat"
    assert main(["heatmap", str(folder), "--params", str(fitted), "--group", "click_2",
                 "--out", str(heat)]) == 0  # fmt: skip
    errors = (heat / "errors.csv").read_text(encoding="utf-8")
    assert "click_2_" in errors and "click_1_" not in errors
    bad = tmp_path / "bad"
    assert main(["heatmap", str(folder), "--params", str(fitted), "--group", "click_7",
                 "--out", str(bad)]) == 2  # fmt: skip
    assert not bad.exists()
    plan = tmp_path / "plan.yaml"
    plan.write_text("name: one\nfrequencies: {value: [6], unit: Hz}\n"
                    "peak_velocities: {value: [0.3], unit: m/s}\n", encoding="utf-8")  # fmt: skip
    peaks = {}
    for group in GROUPS:
        sim = tmp_path / f"sim_{group}"
        assert main(["simulate", "--params", str(fitted), "--group", group, "--plan", str(plan),
                     "--out", str(sim), "--no-plots", "--quiet"]) == 0  # fmt: skip
        peaks[group] = (sim / "peaks.csv").read_text(encoding="utf-8")
    assert peaks["click_1"] != peaks["click_2"]  # the group's bleed area reached the model


def test_profile_and_design_refuse_a_free_parameter_the_conditions_set(folder, start, tmp_path,
                                                                      capsys):  # fmt: skip
    """Both take each run with its own row (tests/identify/test_profile_conditions.py,
    tests/design/test_existing_conditions.py); a parameter the table sets per run cannot
    also be free, and they say so before anything is fitted or written."""
    for argv in (
        ["profile", str(folder), "--params", str(start), "--free", "g_PVR,p_g0", "--profile",
         "g_PVR"],
        ["design", "--params", str(start), "--free", "g_PVR,p_g0", "--runs", "2", "--existing",
         str(folder)],
    ):  # fmt: skip
        out = tmp_path / argv[0]
        assert main([*argv, "--out", str(out), "--quiet"]) == 2
        assert not out.exists()
        assert f"{folder / CONDITIONS_FILE}, column 'p_g0" in capsys.readouterr().err


@pytest.mark.slow
def test_a_setting_out_of_order_is_flagged_by_the_fit(fd_truth, tmp_path):
    """A sweep whose third setting has a bleed area out of order (0.33 mm² between 0.45 and
    0.8): the fit's per-group table flags that group and no other."""
    areas = {"click_1": 0.3e-6, "click_2": 0.45e-6, "click_3": 0.33e-6, "click_4": 0.8e-6}
    plan = TestPlan.grid([6.0], [0.15, 0.3], name="sweep")
    traces, rows = synthesize_programme(fd_truth, plan, {g: {"A_BVO": a} for g, a in areas.items()},
                                        CHARGES, noise=0.01, seed=9, cycles=2,
                                        displacement_noise=0.0)  # fmt: skip
    path = tmp_path / CONDITIONS_FILE
    path.write_text(conditions_text(rows), encoding="utf-8")
    conditions = read_conditions(path, traces.names)
    start = fd_truth.replace(A_BVO=0.5e-6, g_PVR=1.3 * fd_truth["g_PVR"])
    result = fit(traces, start, ["g_PVR"], FitSettings(), conditions=conditions,
                 per_group=["A_BVO"])  # fmt: skip
    assert result.success, result.status
    table = result.group_table().set_index("group")
    assert table["A_BVO breaks_trend"].to_dict() == {
        "click_1": False, "click_2": False, "click_3": True, "click_4": False
    }  # fmt: skip
    assert "click_3 break the monotone trend" in result.report()
