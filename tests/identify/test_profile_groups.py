"""Profiles of a fit over settings: the shared values once, and each group's value.

The small programme of tests/identify/conftest.py (2 clicker settings, each its own
bleed area, 2 runs each at two gas charges), fitted with g_PVR shared and A_BVO per group from
30 % off. Every profile point fixes one value and re-fits the others, shared and every
group's, with each run's own conditions.
"""

from __future__ import annotations

import pandas as pd
import pytest

from fdident.cli import main
from fdident.errors import FitError
from fdident.identify import FitSettings, fit
from fdident.identify.profile import check_profiled, profile_likelihood, write_profiles
from fdident.parameters import save_parameters

#: The profile interval's half-widths within this of the Wald ones (relative): the case is
#: near-linear (measured 0.97-1.02).
WALD_TOLERANCE = 0.1


@pytest.fixture(scope="module")
def fitted(programme, fd_truth):
    _, traces, conditions = programme
    start = fd_truth.replace(g_PVR=1.3 * fd_truth["g_PVR"])
    group_start = {"click_1": {"A_BVO": 0.7 * 0.35e-6}, "click_2": {"A_BVO": 1.3 * 0.7e-6}}
    result = fit(traces, start, ["g_PVR"], FitSettings(), conditions=conditions,
                 per_group=["A_BVO"], group_start=group_start)  # fmt: skip
    assert result.success, result.status
    return result


def test_each_groups_value_is_profiled_with_all_else_refitted(
    programme, programme_groups, fitted, fd_truth, tmp_path
):
    traces = programme[1]
    profiles = profile_likelihood(traces, fitted, ["g_PVR", "A_BVO"])  # A_BVO: every group's
    assert [p.name for p in profiles] == ["g_PVR", "A_BVO@click_1", "A_BVO@click_2"]
    areas = {f"A_BVO@{g}": v["A_BVO"] for g, v in programme_groups.items()}
    truth = {"g_PVR": fd_truth["g_PVR"], **areas}
    for profile in profiles:
        low, high = profile.interval()
        assert profile.verdict == "identifiable", profile.name
        assert low < truth[profile.name] < high, profile.name
        assert profile.estimate == fitted.values[profile.name]
        assert profile.agrees_with_wald(WALD_TOLERANCE), (profile.name, profile.wald_ratios())
        # No point below the fit: each sees the runs with their own rows, as the fit did.
        assert profile.delta(fitted.final_cost) == pytest.approx(0.0, abs=1e-6)
        for _, point in profile.points():
            assert set(point.parameters) == set(fitted.free)
    # Along a group's profile the shared value is re-fitted (measured: it moves by 0.02 % and
    # 0.5 % over the two, far above the solver's 1e-8 step tolerance), and so is the other
    # group's (coupled through g_PVR only, by 3e-7).
    for name, other in (("A_BVO@click_1", "A_BVO@click_2"), ("A_BVO@click_2", "A_BVO@click_1")):
        points = [p for _, p in next(p for p in profiles if p.name == name).points()]
        shared = [p.parameters["g_PVR"] for p in points]
        assert max(shared) > 1.0001 * min(shared), (name, min(shared), max(shared))
        assert len({p.parameters[other] for p in points}) > 1, name
    written = write_profiles(profiles, tmp_path)
    assert tmp_path / "profile_groups_A_BVO.png" in written
    summary = pd.read_csv(tmp_path / "profile_summary.csv", keep_default_na=False)
    assert summary["group"].tolist() == ["", "click_1", "click_2"]
    assert summary["key"].tolist() == ["g_PVR", "A_BVO", "A_BVO"]
    text = (tmp_path / "profile_report.md").read_text(encoding="utf-8")
    shared, per_group = text.split("## A_BVO per group")
    assert "| g_PVR |" in shared and "click_1" not in shared
    assert "| click_1 | mm^2 |" in per_group and "| click_2 | mm^2 |" in per_group
    table = pd.read_csv(tmp_path / "profiles.csv")
    assert {"A_BVO@click_1 [mm^2]", "A_BVO@click_2 [mm^2]", "g_PVR [m^3/s/MPa]"} <= set(table)


def test_names_to_profile_are_resolved_against_the_fit(fitted, programme):
    traces = programme[1]
    assert check_profiled(["A_BVO@click_2"], ["g_PVR"], ["A_BVO"], ["click_1", "click_2"]) == [
        "A_BVO@click_2"]  # fmt: skip
    cases = {
        "A_BVO@click_7": "has no group 'click_7'",  # a group the fit does not have
        "g_PVR@click_1": "g_PVR is not fitted per group",
        "A_PVO": "A_PVO'] to profile are not free",  # a parameter the fit held
        "A_nope": "unknown parameter",
    }
    for name, message in cases.items():
        with pytest.raises(FitError, match=message) as info:
            profile_likelihood(traces, fitted, [name])
        assert info.value.location == "--profile"
    with pytest.raises(FitError, match="repeated"):
        profile_likelihood(traces, fitted, ["A_BVO", "A_BVO@click_1"])


def test_the_command_profiles_one_groups_value(programme, fd_truth, tmp_path, capsys):
    folder = programme[0]
    start = save_parameters(fd_truth, tmp_path / "start.yaml")
    out = tmp_path / "bad"
    code = main(["profile", str(folder), "--params", str(start), "--free", "g_PVR",
                 "--per-group", "A_BVO", "--profile", "A_BVO@click_7", "--out", str(out),
                 "--quiet"])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "no group 'click_7'" in capsys.readouterr().err
    out = tmp_path / "profile"
    code = main(["profile", str(folder), "--params", str(start), "--free", "g_PVR",
                 "--per-group", "A_BVO", "--profile", "A_BVO@click_2", "--out", str(out),
                 "--max-points", "6", "--quiet"])  # fmt: skip
    assert code == 0
    summary = pd.read_csv(out / "profile_summary.csv")
    assert summary["parameter"].tolist() == ["A_BVO@click_2"]
    assert summary["profile_low"][0] < 0.7 < summary["profile_high"][0]  # the truth [mm²]
    assert (out / "profile_groups_A_BVO.png").is_file()
