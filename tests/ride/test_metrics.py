"""Ride metrics (fdident.ride.metrics): RMS, reductions, ISO 2631-1 W_k, run metrics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import sosfreqz

from fdident.ride.metrics import reduction, rms, run_metrics, wk_filter_sos, wk_gain

# ISO 2631-1 Table 3, W_k: frequency [Hz] -> weight [-].
WK_TABLE = {0.5: 0.418, 1.0: 0.482, 4.0: 0.967, 6.3: 1.054, 16.0: 0.769}


def test_wk_matches_the_tabulated_weights():
    frequencies = np.array(list(WK_TABLE))
    table = np.array(list(WK_TABLE.values()))
    np.testing.assert_allclose(wk_gain(frequencies), table, rtol=0.02)
    _, response = sosfreqz(wk_filter_sos(1000.0), worN=frequencies, fs=1000.0)
    np.testing.assert_allclose(np.abs(response), table, rtol=0.02)


def test_rms_and_reduction_factor():
    time = np.arange(10001) / 1000.0
    assert rms(2.0 * np.sin(2 * np.pi * 5 * time), time) == pytest.approx(np.sqrt(2), rel=1e-4)
    assert reduction(0.9, 1.0) == pytest.approx(10.0)  # Eq. 26: FD smaller -> positive
    assert reduction(1.1, 1.0) == pytest.approx(-10.0)


def test_run_metrics_fractions_and_dynamic_tyre_force():
    time = np.arange(1000) / 1000.0
    tyre = np.full(time.size, 7000.0)
    tyre[:100] = -5.0  # 10 % lifted
    travel = np.zeros(time.size)
    travel[:50] = 0.07  # 5 % beyond a 0.06 m clearance, none beyond the 0.08 m stroke
    metrics = run_metrics(
        time, np.zeros(time.size), tyre, 7000.0, travel, stop_clearance=0.06, stroke=0.08
    )
    assert metrics["lift_off_fraction"] == pytest.approx(0.1)
    assert metrics["end_stop_fraction"] == pytest.approx(0.05)
    assert metrics["over_stroke_fraction"] == 0.0
    assert metrics["dynamic_tyre_force_rms"] == pytest.approx(np.sqrt(0.1) * 7005, rel=1e-2)
    assert metrics["tyre_force_rms"] > metrics["dynamic_tyre_force_rms"]
