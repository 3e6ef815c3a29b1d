"""``fdident design`` through the CLI: outputs, the --existing question, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.cli import main
from fdident.design import Criterion, RigLimits, design_tests
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.rig.canonical import PLAN_COLUMNS, plan_entries
from fdident.rig.csvfile import read_table
from fdident.synth import synthesize
from tests.conftest import CONFIGS

FIG9 = CONFIGS / "paper_fig9_fit.yaml"
FD_BRANCH = "A_CO,k_a,A_FDmax,p_max"
SMALL_GRID = ["--frequencies", "1:20:5", "--velocities", "0.05:1:5"]


def _design(tmp_path, *extra):
    out = tmp_path / "design"
    argv = ["design", "--params", str(FIG9), "--free", FD_BRANCH, "--out", str(out), "--quiet",
            *SMALL_GRID, *extra]  # fmt: skip
    return main(argv), out


def test_design_writes_a_rig_ready_plan_the_plan_reader_accepts(tmp_path):
    code, out = _design(tmp_path, "--runs", "4", "--stroke", "50mm", "--max-force", "6 kN")
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"plan.csv", "design_report.md", "design.png",
                                                "candidates.csv"}  # fmt: skip
    entries = plan_entries(read_table(out / "plan.csv"), "file", PLAN_COLUMNS)
    assert len(entries) == 4
    for name, (entry, _) in entries.items():
        assert entry.amplitude == pytest.approx(entry.peak_velocity / (2 * np.pi * entry.frequency))
        assert entry.amplitude <= 0.05 and entry.peak_velocity <= 1.2
        assert name.endswith(".csv")
    report = (out / "design_report.md").read_text(encoding="utf-8")
    for text in ("Predicted standard errors", "Tab. 3", "criterion D", "A_CO", "p_max"):
        assert text in report
    assert (out / "design.png").read_bytes()[:4] == b"\x89PNG"


def test_next_tests_after_slow_runs_only_excite_the_fd_branch(tmp_path):
    # 15 runs at 0.05 m/s (Tab. 3's frequencies): the FD valve of the Fig. 9 set barely opens,
    # so A_CO and p_max are poorly determined. The next three tests must be fast, mid-velocity
    # ones and cut their predicted standard errors at least threefold.
    params = load_parameters(FIG9)
    slow = TestPlan.grid(range(1, 16), [0.05], name="0.05 m/s")
    traces, _ = synthesize(params, slow, noise=0.01, seed=3)
    existing = write_measurements(traces, tmp_path / "slow", "# synthetic\n", {"synthetic": True})
    free = FD_BRANCH.split(",")
    limits = RigLimits.parse("1:20:5", "0.05:1:5", "70mm", "8kN", "1.2m/s")
    from fdident.rig import read_measurements

    design = design_tests(params, free, 3, limits, Criterion("D", (1.0,) * 4),
                          damper_stroke=0.0786, existing=read_measurements(existing))  # fmt: skip
    fast_mid = [t for t in design.chosen if t.frequency >= 5 and 0.1 <= t.peak_velocity <= 0.6]
    assert len(fast_mid) >= 2, [(t.frequency, t.peak_velocity) for t in design.chosen]
    before = design.summary("existing").se_theta
    after = design.summary("existing + designed").se_theta
    for name in ("A_CO", "p_max"):
        i = free.index(name)
        assert before[i] / after[i] >= 3, (name, before[i], after[i])
    # and the command agrees with the API
    code, out = _design(tmp_path, "--runs", "3", "--existing", str(existing))
    assert code == 0
    written = plan_entries(read_table(out / "plan.csv"), "file", PLAN_COLUMNS)
    assert sorted(e.frequency for e, _ in written.values()) == sorted(
        t.frequency for t in design.chosen
    )


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--runs", "0"], "--runs"),
        (["--runs", "2", "--stroke=-70mm"], "--stroke"),
        (["--runs", "2", "--max-velocity", "0"], "--max-velocity"),
        (["--runs", "2", "--frequencies", "25:0.5"], "--frequencies"),
        (["--runs", "2", "--free", "A_CO,not_a_parameter"], "not_a_parameter"),
        (["--runs", "2", "--weights", "A_PVO=3"], "--weights"),
        (["--runs", "2", "--max-force", "20N"], "--max-force"),  # nothing within the limits
        (["--runs", "40"], "--runs"),  # more tests than candidates within the limits
    ],
)
def test_bad_requests_give_a_named_error_and_no_output(tmp_path, capsys, extra, words):
    code, out = _design(tmp_path, *extra)
    assert code == 2
    assert words in capsys.readouterr().err
    assert not out.exists()
    assert not any(p.name.startswith(".design") for p in tmp_path.iterdir())


def test_help_describes_the_limits(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["design", "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--existing", "--criterion", "--weights", "--stroke", "--max-force",
                 "--max-velocity", "--frequencies", "--velocities", "--scheduler"):  # fmt: skip
        assert flag in text


@pytest.mark.slow
def test_candidates_evaluated_on_processes_or_dask_give_the_same_design():
    params = load_parameters(FIG9)
    limits = RigLimits.parse("2,12", "0.1,0.5", "70mm", "8kN", "1.2m/s")
    runs = [
        design_tests(params, ["A_CO", "p_max"], 2, limits, Criterion("D", (1.0, 1.0)),
                     damper_stroke=0.0786, workers=workers, scheduler=scheduler)
        for workers, scheduler in ((1, None), (2, None), (2, "local"))
    ]  # fmt: skip
    for other in runs[1:]:
        assert [t.name for t in other.chosen] == [t.name for t in runs[0].chosen]
        for a, b in zip(runs[0].candidates, other.candidates, strict=True):
            np.testing.assert_array_equal(a.information, b.information)
