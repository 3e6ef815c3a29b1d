"""Fixtures for the rig tests: synthetic sine runs built in memory."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.rig import Run


def make_run(
    name: str = "r1",
    frequency: float = 2.0,
    peak_velocity: float = 0.1,
    rate: float = 200.0,
    cycles: float = 3.0,
    offset: float = 0.0,
    damping: float = 2000.0,
    **changes,
) -> Run:
    """A sine run x = A sin(2 pi f t) with a linear-plus-friction force, SI, rebound positive."""
    amplitude = peak_velocity / (2 * np.pi * frequency)
    time = np.arange(int(round(cycles * rate / frequency)) + 1) / rate + offset
    phase = 2 * np.pi * frequency * (time - offset)
    velocity = peak_velocity * np.cos(phase)
    values = {
        "name": name,
        "time": time,
        "displacement": amplitude * np.sin(phase),
        "velocity": velocity,
        "force": damping * velocity + 100.0 * np.tanh(velocity / 0.02),
        "frequency": frequency,
        "peak_velocity": peak_velocity,
        "amplitude": amplitude,
        "source": f"memory/{name}.csv",
    }
    values.update(changes)
    return Run(**values)


@pytest.fixture
def sine_run():
    """Factory of synthetic sine runs (see :func:`make_run`)."""
    return make_run
