"""Synthetic data sets for the fit tests (generated, seeded, labelled synthetic)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.synth import synthesize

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
