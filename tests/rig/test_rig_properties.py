"""Property-based tests: the unit parser, and reading back what the writer wrote."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fdident.errors import UnitError
from fdident.rig import DatasetMeta, Run, read_measurements, write_measurements
from fdident.units import _SYMBOLS, from_si, parse_unit, to_si

SYMBOLS = sorted(_SYMBOLS)
powers = st.integers(min_value=-3, max_value=3).filter(lambda p: p != 0)


@given(st.sampled_from(SYMBOLS), powers)
def test_power_of_a_symbol(symbol, power):
    unit = parse_unit(f"{symbol}^{power}")
    factor, dimension = _SYMBOLS[symbol]
    assert unit.factor == pytest.approx(float(factor) ** power, rel=1e-12)
    assert unit.dimension == tuple(power * d for d in dimension)


@given(st.sampled_from(SYMBOLS), st.sampled_from(SYMBOLS))
def test_quotient_and_product(numerator, denominator):
    quotient = parse_unit(f"{numerator}/{denominator}")
    product = parse_unit(f"{numerator}*{denominator}")
    a, b = parse_unit(numerator), parse_unit(denominator)
    assert quotient.factor == pytest.approx(a.factor / b.factor, rel=1e-12)
    assert product.factor == pytest.approx(a.factor * b.factor, rel=1e-12)
    assert quotient.dimension == tuple(x - y for x, y in zip(a.dimension, b.dimension, strict=True))


@given(st.sampled_from(SYMBOLS), st.floats(-1e6, 1e6, allow_nan=False))
def test_to_si_and_back(symbol, value):
    assert from_si(to_si(value, symbol), symbol) == pytest.approx(value, rel=1e-12, abs=1e-300)


@given(st.text(alphabet="qQwxyzjZ_", min_size=1, max_size=6))
def test_unknown_symbols_raise_unit_error(text):
    with pytest.raises(UnitError):
        parse_unit(text)


@st.composite
def sine_runs(draw):
    frequency = draw(st.floats(0.5, 20.0))
    peak_velocity = draw(st.floats(0.01, 1.0))
    per_cycle = draw(st.integers(20, 200))
    cycles = draw(st.integers(2, 4))
    phase_offset = draw(st.floats(0.0, 2 * np.pi))
    start = draw(st.floats(0.0, 100.0))
    amplitude = peak_velocity / (2 * np.pi * frequency)
    time = start + np.arange(cycles * per_cycle + 1) / (per_cycle * frequency)
    phase = 2 * np.pi * frequency * (time - start) + phase_offset
    velocity = peak_velocity * np.cos(phase)
    force = draw(st.floats(100.0, 1e4)) * velocity + draw(st.floats(-200.0, 200.0))
    return Run(
        name="generated",
        time=time,
        displacement=amplitude * np.sin(phase),
        velocity=velocity,
        force=force,
        frequency=frequency,
        peak_velocity=peak_velocity,
        amplitude=amplitude,
        source="memory",
    )


@settings(max_examples=15, deadline=None)
@given(sine_runs(), st.sampled_from(["rebound-positive", "compression-positive"]))
def test_reader_returns_what_the_writer_wrote(run, convention):
    with tempfile.TemporaryDirectory() as directory:
        folder = Path(directory) / "set"
        meta = DatasetMeta(sign_convention=convention, synthetic=True)
        write_measurements([run], folder, "# generated\n", meta)
        back = read_measurements(folder)["generated"]
    for channel in ("time", "displacement", "velocity", "force"):
        original = getattr(run, channel)
        scale = np.max(np.abs(original))
        np.testing.assert_allclose(getattr(back, channel), original, rtol=1e-11, atol=1e-11 * scale)
    assert back.frequency == pytest.approx(run.frequency, rel=1e-11)
    assert back.amplitude == pytest.approx(run.amplitude, rel=1e-11)
