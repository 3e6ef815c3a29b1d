"""Metrics: Eq. 24 by hand, loop energy of an ellipse, last cycle, RMS, Tab. 4 layout."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from fdident.analysis import (
    compare_run,
    comparison_frame,
    dissipated_energy,
    error_table,
    last_cycle,
    peak_forces,
    peak_table,
    relative_error,
    rms_error,
)
from fdident.errors import TraceError


def _series(frequency=2.0, amplitude=0.01, damping=1500.0, cycles=3, rate=1000.0, gain=1.0):
    time = np.arange(int(cycles * rate / frequency) + 1) / rate
    omega = 2 * np.pi * frequency
    velocity = amplitude * omega * np.cos(omega * time)
    return SimpleNamespace(
        time=time,
        displacement=amplitude * np.sin(omega * time),
        velocity=velocity,
        force=gain * damping * velocity,
    )


def test_eq24_against_hand_computed_values():
    # |1000 - 900| / 1000 * 100 = 10 %; |400 - 420| / 400 * 100 = 5 %; |250 - 250| = 0 %
    assert relative_error(1000.0, 900.0) == pytest.approx(10.0)
    assert relative_error(400.0, 420.0) == pytest.approx(5.0)
    np.testing.assert_allclose(
        relative_error([1000.0, 400.0, 250.0, 80.0], [900.0, 420.0, 250.0, 100.0]),
        [10.0, 5.0, 0.0, 25.0],
    )
    assert np.isnan(relative_error(0.0, 5.0))


def test_peaks_from_last_cycle_compression_as_magnitude():
    series = _series()
    series.force = series.force + np.where(series.time < 0.5, 5000.0, 0.0)  # start-up spike
    cycle = last_cycle(series, 2.0)
    assert cycle.time[0] == pytest.approx(1.0) and cycle.time[-1] == pytest.approx(1.5)
    rebound, compression = peak_forces(cycle.force)
    peak = 1500.0 * 0.01 * 2 * np.pi * 2.0
    assert rebound == pytest.approx(peak, rel=1e-6)
    assert compression == pytest.approx(peak, rel=1e-4) and compression > 0
    with pytest.raises(TraceError, match="shorter than one period"):
        last_cycle(_series(cycles=0.5), 2.0)


def test_energy_of_an_ellipse_loop_equals_its_closed_form():
    # x = A sin(wt), F = c A w cos(wt): loop area pi * A * F0 = pi * c * w * A^2.
    # 1 Hz at 1 kHz is a whole number of samples per period; at 7 Hz the loop is closed
    # by a chord over a fraction of a sample, which costs < 1e-3.
    for frequency, amplitude, damping, tolerance in (
        (1.0, 0.02, 800.0, 1e-5),
        (7.0, 0.003, 2500.0, 1e-3),
    ):
        cycle = last_cycle(_series(frequency, amplitude, damping), frequency)
        expected = np.pi * damping * 2 * np.pi * frequency * amplitude**2
        energy = dissipated_energy(cycle.displacement, cycle.force)
        assert energy == pytest.approx(expected, rel=tolerance)
        reversed_force = dissipated_energy(cycle.displacement, -cycle.force)
        assert reversed_force == pytest.approx(-expected, rel=tolerance)


def test_rms_error_does_not_use_peaks():
    measured = np.array([1.0, -1.0, 1.0, -1.0])
    assert rms_error(measured, measured + 3.0) == pytest.approx(3.0)
    assert rms_error(measured, -measured) == pytest.approx(2.0)


def test_compare_run_and_tab4_layout():
    runs, simulations = [], []
    for frequency in (1.0, 2.0):
        for peak_velocity in (0.1, 0.3):
            amplitude = peak_velocity / (2 * np.pi * frequency)
            measured = _series(frequency, amplitude)
            runs.append(
                SimpleNamespace(
                    name=f"{frequency}-{peak_velocity}",
                    frequency=frequency,
                    peak_velocity=peak_velocity,
                    **vars(measured),
                )
            )
            simulations.append(_series(frequency, amplitude, gain=1.0 - peak_velocity))
    frame = comparison_frame(compare_run(r, s) for r, s in zip(runs, simulations, strict=True))
    np.testing.assert_allclose(frame["delta_rebound [%]"], [10, 30, 10, 30], rtol=1e-9)
    np.testing.assert_allclose(frame["delta_compression [%]"], [10, 30, 10, 30], rtol=1e-3)
    assert (frame["simulated_energy [J]"] < frame["measured_energy [J]"]).all()
    table = error_table(frame)
    assert list(table.index) == [0.1, 0.3, "Avg"]
    assert list(table.columns) == [1.0, 2.0, "Avg"]
    assert table.loc[0.3, 2.0] == pytest.approx(30.0)
    assert table.loc[0.1, "Avg"] == pytest.approx(10.0)
    assert table.loc["Avg", 1.0] == pytest.approx(20.0)
    assert table.loc["Avg", "Avg"] == pytest.approx(20.0)
    with pytest.raises(TraceError, match="time grid"):
        compare_run(runs[0], _series(cycles=2))


def test_peak_table_uses_last_cycle():
    series = _series(2.0, 0.01)
    table = peak_table([(2.0, 0.126, series)])
    assert isinstance(table, pd.DataFrame)
    assert table.loc[0, "rebound [N]"] == pytest.approx(1500 * 0.01 * 4 * np.pi, rel=1e-6)
    assert table.loc[0, "compression [N]"] > 0


@pytest.mark.parametrize("jitter, tolerance", [(0.0, 1e-3), (0.02, 0.05)])
def test_through_lowpass_applies_the_zero_phase_butterworth_gain(jitter, tolerance):
    from fdident.analysis.metrics import high_frequency_ratio, through_lowpass

    # 2 Hz test, 4 cycles at 300 Hz; a 130 Hz tone on a 2 Hz force. With jittered stamps the
    # linear interpolations to and from the uniform grid lose a few % of a tone this close to
    # the Nyquist frequency (3.7 % measured at 2 % jitter): the tolerance says so.
    rng = np.random.default_rng(4)
    step = 1 / 300
    t = np.arange(0, 4.0, step) + rng.uniform(-jitter, jitter, 1200) * step
    base = 100 * np.sin(2 * np.pi * 2 * t)
    tone = 5 * np.sin(2 * np.pi * 130 * t)
    seen = through_lowpass(t, base + tone, 2.0, 100.0, order=2)
    gain = 1 / (1 + (130 / 100) ** 4)  # forward and back: |H|^2 of a 2nd-order Butterworth
    window = np.isfinite(seen)
    assert window.sum() >= 890  # the whole periods at the end (at least three)
    ratio = high_frequency_ratio(t[window], seen[window], (base + tone)[window], 2.0)
    assert ratio == pytest.approx(gain, rel=tolerance)
    low = through_lowpass(t, base, 2.0, 100.0)  # the 2 Hz force untouched (gain 1 - 2e-11)
    error = np.abs(low[window] - base[window])
    # ... but where the jittered window does not close to the sample the ends ring a little
    assert np.max(error[30:-30]) < 0.05 and np.max(error) < 1.0
    assert np.array_equal(through_lowpass(t, base, 2.0, 0.0), base)  # no filter declared
