"""Synthetic data sets for the fit tests (generated, seeded, labelled synthetic)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.rig import write_measurements
from fdident.rig.conditions import CONDITIONS_FILE, read_conditions
from fdident.synth import synthesize
from fdident.synth_groups import conditions_text, synthesize_programme

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture(scope="session")
def fd_truth():
    """An FD damper whose FD valve works (the Fig. 9 fit), used as the synthetic truth."""
    return load_parameters(CONFIGS / "paper_fig9_fit.yaml")


@pytest.fixture(scope="session")
def small_traces(fd_truth):
    """Two runs, 1 % force noise, per-run offsets up to 5 N: quick fits and the CLI paths."""
    plan = TestPlan.grid([6.0, 12.0], [0.5], name="small")
    traces, _ = synthesize(fd_truth, plan, noise=0.01, seed=7, force_offset=5.0, cycles=2)
    return traces


PSI = 6894.757293168361  # Pa
#: The small programme's clicker settings, each its own bleed area [m²].
GROUPS = {"click_1": {"A_BVO": 0.35e-6}, "click_2": {"A_BVO": 0.7e-6}}


@pytest.fixture(scope="session")
def programme_groups() -> dict:
    """The small programme's settings: {group: {"A_BVO": its bleed area [m²]}}."""
    return GROUPS


@pytest.fixture(scope="module")
def programme(fd_truth, tmp_path_factory):
    """A small synthetic test programme: 2 clicker settings (GROUPS), each at 6 and 12 Hz,
    0.3 m/s, under gas charges of 50 and 150 psi (``p_g0 [psi]`` in its conditions.csv),
    1 % force noise, 2 cycles; (folder, traces, conditions)."""
    plan = TestPlan.grid([6.0, 12.0], [0.3], name="small")
    charges = [{"p_g0": 50 * PSI}, {"p_g0": 150 * PSI}]
    traces, rows = synthesize_programme(fd_truth, plan, GROUPS, charges, noise=0.01, seed=5,
                                        cycles=2)  # fmt: skip
    folder = tmp_path_factory.mktemp("programme") / "data"
    write_measurements(traces, folder, "# Synthetic (fdident synth_groups)\n", {"synthetic": True})
    (folder / CONDITIONS_FILE).write_text(conditions_text(rows, {"p_g0": "psi"}),
                                          encoding="utf-8")  # fmt: skip
    return folder, traces, read_conditions(folder / CONDITIONS_FILE, traces.names)
