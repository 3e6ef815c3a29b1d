"""The profile likelihood of a fit whose runs have their own conditions (``conditions.csv``):
every profile point simulates each run with its own row, as the fit did."""

from __future__ import annotations

import pytest

from fdident.cli import main
from fdident.identify import FitSettings, fit
from fdident.identify.profile import profile_likelihood
from fdident.parameters import save_parameters
from fdident.plan import TestPlan
from fdident.rig import read_measurements, write_measurements
from fdident.rig.conditions import find_conditions
from fdident.rig.traces import Traces
from fdident.synth import readme_text, synthesize

#: The rebound orifice of each run (a clicker changed between the two runs) [mm²].
CLICKS = {6.0: 2.2, 12.0: 1.1}


@pytest.fixture(scope="module")
def clicked(tab1, tmp_path_factory):
    """Tab. 1 at 0.15 m/s, 6 Hz with A_PVO 2.2 mm² and 12 Hz with 1.1 mm², and the
    conditions.csv that says so."""
    runs = []
    for frequency, area in CLICKS.items():
        damper = tab1.replace(A_PVO=area * 1e-6)
        plan = TestPlan.grid([frequency], [0.15], name="clicked")
        traces, _ = synthesize(damper, plan, noise=0.01, seed=int(frequency), force_offset=5.0)
        runs += list(traces)
    folder = tmp_path_factory.mktemp("clicked") / "data"
    readme = readme_text("Tab. 1, A_PVO per run", "6 and 12 Hz at 0.15 m/s",
                         "tests/identify/test_profile_conditions.py")  # fmt: skip
    write_measurements(Traces(tuple(runs), name="clicked"), folder, readme, {"synthetic": True})
    rows = "".join(f"{run.name},{area}\n" for run, area in zip(runs, CLICKS.values(), strict=True))
    (folder / "conditions.csv").write_text(f"run,A_PVO [mm^2]\n{rows}", encoding="utf-8")
    traces = read_measurements(folder)
    return folder, traces, find_conditions(folder, traces.names)


@pytest.mark.slow
def test_a_profile_over_runs_with_their_own_conditions_covers_the_truth(tab1, clicked, tmp_path):
    folder, traces, conditions = clicked
    start = tab1.replace(A_BVO=tab1["A_BVO"] * 0.7)  # 30 % off
    result = fit(traces, start, ["A_BVO"], FitSettings(), conditions=conditions)
    assert result.success
    (profile,) = profile_likelihood(traces, result, ["A_BVO"])
    low, high = profile.interval()
    assert profile.verdict == "identifiable" and profile.agrees_with_wald(0.2)
    assert low < tab1["A_BVO"] < high
    # No profile point lies below the fit: the points see the runs as the fit saw them.
    assert profile.reference == pytest.approx(result.final_cost, rel=1e-9)
    # Were a profile point to simulate the runs without their rows (as if both had Tab. 1's
    # orifice), it would see the data as the fit without conditions does, with a residual
    # far above the fit's (compared as RMS residual / noise: the weights follow the
    # residual), and the profile would neither agree with Wald nor hold the truth.
    ignored = fit(traces, start, ["A_BVO"], FitSettings())
    assert ignored.adequacy.ratio > 2 * result.adequacy.ratio  # RMS residual / noise
    # The command profiles the folder with its conditions (it refused them before).
    path = save_parameters(start, tmp_path / "start.yaml")
    out = tmp_path / "profile"
    code = main(["profile", str(folder), "--params", str(path), "--free", "A_BVO", "--profile",
                 "A_BVO", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0 and (out / "profile_report.md").is_file()


def test_a_free_parameter_the_conditions_set_is_refused_before_any_fit(tab1, clicked, tmp_path,
                                                                      capsys):  # fmt: skip
    folder = clicked[0]
    path = save_parameters(tab1, tmp_path / "start.yaml")
    out = tmp_path / "profile"
    code = main(["profile", str(folder), "--params", str(path), "--free", "A_PVO,A_BVO",
                 "--profile", "A_BVO", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 2 and not out.exists()
    assert "conditions.csv" in capsys.readouterr().err
