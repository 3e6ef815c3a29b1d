"""The UTFSM MR damper's coil current as a conditions group: ``fdident fit DATA --free SHARED
--per-group NAMES`` end to end on real records (a subset: two motions at 0 A and 1 A)."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml

from fdident.cli import main
from fdident.rig import read_measurements
from fdident.rig.conditions import find_conditions

ROOT = Path(__file__).resolve().parents[2]
UTFSM = ROOT / "measurements" / "utfsm-mr-damper"
TAB1 = ROOT / "configs" / "paper_tab1.yaml"
MOTIONS = ("2mm5Hz", "5mm3Hz")
CURRENTS = ("0A", "1A")
PER_GROUP = ("p_PVR_crack", "p_BVC_crack")


def test_the_set_names_every_run_with_its_coil_current():
    traces = read_measurements(UTFSM)
    conditions = find_conditions(UTFSM, traces.names)
    # conditions.csv is the set's own table, not a run file left out of the plan
    assert not [w for w in traces.warnings if "not in the plan" in w]
    assert conditions.group_names == ["0A", "0.25A", "0.5A", "0.75A", "1A"]
    for group in conditions.group_names:
        runs = conditions.runs_of(group)
        assert len(runs) == 6  # six motions per current
        current = conditions.recorded_for(group)["I"]
        assert group == f"{current:g}A"
        # the file name carries the current: 0x25A = 0.25 A
        assert all(run.endswith(f"Hz{group.replace('.', 'x')}") for run in runs)
    assert conditions.recorded_units == {"I": "A"}


def subset(folder: Path) -> Path:
    """The set's dataset.yaml with the runs of MOTIONS at CURRENTS, files unchanged."""
    (folder / "runs").mkdir(parents=True)
    shutil.copy(UTFSM / "dataset.yaml", folder / "dataset.yaml")
    (folder / "README.md").write_text("# UTFSM subset\n", encoding="utf-8")
    keep = [f"{m}{c.replace('.', 'x')}" for m in MOTIONS for c in CURRENTS]
    with open(UTFSM / "plan.csv", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    plan = [rows[0]] + [r for r in rows[1:] if Path(r[0]).stem in keep]
    for row in plan[1:]:
        shutil.copy(UTFSM / row[0], folder / row[0])
    (folder / "plan.csv").write_text("\n".join(",".join(r) for r in plan) + "\n", "utf-8")
    lines = (UTFSM / "conditions.csv").read_text(encoding="utf-8").splitlines()
    kept = [lines[0]] + [line for line in lines[1:] if line.split(",")[0] in keep]
    (folder / "conditions.csv").write_text("\n".join(kept) + "\n", encoding="utf-8")
    assert len(plan) == len(kept) == 1 + len(keep)
    return folder


@pytest.mark.slow
def test_the_yield_plateau_fitted_per_coil_current_rises_with_the_current(tmp_path):
    folder = subset(tmp_path / "utfsm")
    out = tmp_path / "out"
    code = main(["fit", str(folder), "--params", str(TAB1), "--free", "A_PVO,A_BVO",
                 "--per-group", ",".join(PER_GROUP), "--option", "variant=conventional",
                 "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    fitted = yaml.safe_load((out / "fitted.yaml").read_text(encoding="utf-8"))
    assert fitted["converged"] is True
    assert set(fitted["groups"]) == set(CURRENTS)
    for group in CURRENTS:
        entry = fitted["groups"][group]
        assert sorted(entry["runs"]) == sorted(f"{m}{group}" for m in MOTIONS)
        assert set(PER_GROUP) <= set(entry["parameters"])
    table = pd.read_csv(out / "groups.csv")
    assert list(table["group"]) == list(CURRENTS)  # in the order of the recorded current
    assert (out / "groups.png").read_bytes()[:4] == b"\x89PNG"
    # An MR damper's yield force grows with the coil current: at 1 A the fitted blow-off
    # (the plateau the valve model imitates the yield with) lies above the 0 A one, in both
    # directions, by more than three combined standard errors.
    for name in PER_GROUP:
        low, high = (fitted["groups"][g]["parameters"][name] for g in CURRENTS)
        combined = math.hypot(low["std_error"], high["std_error"])
        assert high["value"] - low["value"] > 3 * combined, name
    report = (out / "fit_report.md").read_text(encoding="utf-8")
    assert "NOT adequate" in report  # an MR damper is outside the model's family
