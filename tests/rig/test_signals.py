"""Cycles from the measured displacement (fdident.rig.signals.cycle_times, cycle_frequency)."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.rig.signals import cycle_frequency, cycle_times, zero_crossings


def motion(frequency=2.02, amplitude=0.02, rate=300.0, cycles=5.3, crank=0.0, drift=0.0,
           noise=0.0, seed=0):  # fmt: skip
    rng = np.random.default_rng(seed)
    t = np.arange(int(cycles * rate / frequency)) / rate
    theta = 2 * np.pi * frequency * t
    x = amplitude * np.sin(theta)
    if crank:
        x += amplitude / crank * (np.sqrt(1 - (crank * np.cos(theta)) ** 2) - 1)
    return t, x + drift * t + rng.normal(0.0, noise, t.size)


@pytest.mark.parametrize("crank", [0.0, 0.3])
@pytest.mark.parametrize("drift", [0.0, 2e-3])
def test_the_frequency_the_motion_shows_not_the_plans(crank, drift):
    """Sine (scotch yoke) and slider crank, with and without drift, plan 1 % low."""
    t, x = motion(crank=crank, drift=drift, noise=2e-6)
    assert cycle_frequency(t, x, 2.0) == pytest.approx(2.02, rel=5e-4)
    starts = cycle_times(t, x, 2.0)
    assert len(starts) == 5  # the upward crossings of 5.3 cycles starting at zero, rising
    assert np.allclose(np.diff(starts), 1 / 2.02, rtol=2e-3)


def test_a_record_without_whole_cycles_keeps_the_plan_frequency():
    t, x = motion(cycles=0.7)
    assert cycle_frequency(t, x, 2.0) == 2.0
    assert cycle_frequency(t, np.zeros_like(t), 2.0) == 2.0


def _schmitt_crossings(time, signal, hysteresis):
    """The trigger of zero_crossings' docstring, sample by sample (its definition)."""
    crossings, state, last_zero = [], 0, float("nan")
    for index in range(1, len(signal)):
        previous, current = signal[index - 1], signal[index]
        if (previous < 0) != (current < 0):
            fraction = -previous / (current - previous)
            last_zero = time[index - 1] + fraction * (time[index] - time[index - 1])
        side = 1 if current > hysteresis else -1 if current < -hysteresis else 0
        if side and side != state:
            if state:
                crossings.append(last_zero)
            state = side
    return np.array(crossings)


def test_zero_crossings_are_the_sample_by_sample_trigger_exactly():
    """The array form gives the sample-by-sample Schmitt trigger's crossings bit for bit:
    noisy sines, pure noise, exact zeros, gaps (NaN), a signal that never crosses, records of
    0-2 samples, jittered time stamps, hystereses from none to above the signal."""
    rng = np.random.default_rng(4)
    for trial in range(400):
        n = int(rng.integers(0, 300)) if trial > 5 else trial % 3
        time = np.cumsum(rng.uniform(0.5, 1.5, n)) * 1e-3
        kind = trial % 5
        if kind == 0:
            signal = np.sin(2 * np.pi * rng.uniform(1, 30) * time) + rng.normal(0, 0.3, n)
        elif kind == 1:
            signal = rng.normal(0, 1, n)
        elif kind == 2:
            signal = np.round(rng.normal(0, 1, n))  # exact zeros between signs
        elif kind == 3:
            signal = np.sin(2 * np.pi * 5 * time)
            if n:
                signal[rng.integers(0, n, 3)] = np.nan
        else:
            signal = rng.normal(0.5, 0.1, n)  # never below zero
        hysteresis = float(rng.choice([0.0, 0.1, 0.3, 1.0, 5.0]))
        expected = _schmitt_crossings(time, signal, hysteresis)
        found = zero_crossings(time, signal, hysteresis)
        assert found.shape == expected.shape, (trial, found, expected)
        np.testing.assert_array_equal(found, expected)
