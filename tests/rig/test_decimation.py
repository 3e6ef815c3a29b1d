"""Decimation of fast-sampled records before the fit (fdident.rig.signals.decimate_run)."""

from __future__ import annotations

import numpy as np

from fdident.rig.signals import decimate_run
from fdident.rig.traces import Run


def test_decimation_keeps_the_stroke_and_removes_what_would_alias():
    """10 kHz -> 2 kHz: a 6 Hz force survives to 1e-3 of its amplitude; a 1.9 kHz tone (above
    the new 1 kHz Nyquist frequency, it would alias to 100 Hz) is attenuated 100-fold."""
    t = np.arange(0, 1.0, 1e-4)
    slow = 1000.0 * np.sin(2 * np.pi * 6 * t)
    tone = 50.0 * np.sin(2 * np.pi * 1900 * t)
    x = 0.01 * np.sin(2 * np.pi * 6 * t)
    run = Run("r", t, x, np.gradient(x, t), slow + tone, 6.0, 0.377, 0.01, "synthetic")
    out = decimate_run(run, 5)
    assert np.allclose(out.time, t[::5])
    assert out.force.shape == out.time.shape == out.displacement.shape
    inner = slice(50, -50)  # away from the record's ends
    error = out.force[inner] - slow[::5][inner]
    assert np.max(np.abs(error)) < 0.5 + 1e-3 * 1000.0
    assert np.max(np.abs(out.displacement[inner] - x[::5][inner])) < 1e-5
    assert decimate_run(run, 1) is run
