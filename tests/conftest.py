"""Shared fixtures: paths found relative to this file, never the working directory."""

from __future__ import annotations

import os

# numpy as the commands run it (fdident.cli.BLAS_THREADS, set before numpy loads): one
# OpenBLAS thread, so that a test's process runs one thread as a command's does (the
# heatmap report forks its side workers only from such a process, fdident.analysis.workers).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

from fdident.parameters import ParameterSet, load_parameters  # noqa: E402

# Property tests check values, not speed: on 2 shared cores under load one example can take
# longer than Hypothesis's 200 ms deadline, and data generation trips its "too slow" check.
settings.register_profile(
    "shared-cores", deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("shared-cores")

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def tab1() -> ParameterSet:
    """Tab. 1 as shipped in configs/paper_tab1.yaml."""
    return load_parameters(CONFIGS / "paper_tab1.yaml")


@pytest.fixture
def conditioning_calls(monkeypatch) -> list[str]:
    """The names of the records the input conditioning works on, in order, while the test
    runs (each call of ``fdident.rig.conditioning._condition``)."""
    from fdident.rig import conditioning

    calls: list[str] = []
    condition = conditioning._condition

    def counted(run, setting):
        calls.append(run.name)
        return condition(run, setting)

    monkeypatch.setattr(conditioning, "_condition", counted)
    return calls
