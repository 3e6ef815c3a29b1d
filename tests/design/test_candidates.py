"""Candidate grid and rig limits: parsing with units, amplitude-limited tests, refusals."""

from __future__ import annotations

import math

import pytest

from fdident.design.candidates import (
    RigLimits,
    candidate_tests,
    parse_grid,
    parse_quantity,
    round_significant,
)
from fdident.errors import ConfigError


def test_quantities_carry_their_units_and_bare_numbers_take_the_default():
    assert parse_quantity("70mm", "m", "mm", "--stroke") == pytest.approx(0.07)
    assert parse_quantity("7 cm", "m", "mm", "--stroke") == pytest.approx(0.07)
    assert parse_quantity("70", "m", "mm", "--stroke") == pytest.approx(0.07)
    assert parse_quantity("8kN", "N", "N", "--max-force") == pytest.approx(8000.0)
    assert parse_quantity("1200mm/s", "m/s", "m/s", "--max-velocity") == pytest.approx(1.2)


@pytest.mark.parametrize("text", ["70kg", "seventy", "70 mm mm"])
def test_a_bad_quantity_names_its_flag(text):
    with pytest.raises(ConfigError, match="--stroke"):
        parse_quantity(text, "m", "mm", "--stroke")


def test_ranges_are_log_spaced_and_lists_are_taken_as_given():
    grid = parse_grid("1:100:3", "Hz", "Hz", "--frequencies", 12)
    assert grid == [1.0, 10.0, 100.0]
    assert len(parse_grid("0.5:25", "Hz", "Hz", "--frequencies", 12)) == 12
    assert parse_grid("2,1,50mm/s", "m/s", "m/s", "--velocities", 10) == [0.05, 1.0, 2.0]


@pytest.mark.parametrize("text", ["25:0.5", "-1:5", "1:5:0", "1:2:3:4", "0,1"])
def test_bad_ranges_are_refused(text):
    with pytest.raises(ConfigError, match="--frequencies"):
        parse_grid(text, "Hz", "Hz", "--frequencies", 12)


@pytest.mark.parametrize(
    ("flag", "kwargs"),
    [("--stroke", {"stroke": "-70mm"}), ("--max-force", {"max_force": "0N"}),
     ("--max-velocity", {"max_velocity": "-1"})],
)  # fmt: skip
def test_impossible_limits_are_refused(flag, kwargs):
    texts = {"frequencies": "1:10", "velocities": "0.1:1", "stroke": "70mm",
             "max_force": "8kN", "max_velocity": "1.2"} | kwargs  # fmt: skip
    with pytest.raises(ConfigError, match=flag):
        RigLimits.parse(**texts)


def test_where_the_stroke_binds_the_test_is_amplitude_limited_once_per_frequency():
    limits = RigLimits.parse("0.5,1,10", "0.1,0.3,1", "50mm", "8kN", "1.2")
    tests = candidate_tests(limits, damper_stroke=0.0786)
    by_f = {f: [t for t in tests if t.frequency == f] for f in (0.5, 1.0, 10.0)}
    # 0.5 Hz: 0.1 m/s needs 31.8 mm (fits), 0.3 m/s needs 95 mm: limited at 2π·0.5·50 mm
    assert [t.peak_velocity for t in by_f[0.5]] == [0.1, 0.157]
    assert by_f[0.5][1].amplitude_limited and by_f[0.5][1].amplitude <= 0.05
    assert [t.peak_velocity for t in by_f[10.0]] == [0.1, 0.3, 1.0]
    assert not any(t.amplitude_limited for t in by_f[10.0])
    assert all(t.amplitude <= 0.05 for t in tests)


def test_the_damper_stroke_binds_when_it_is_shorter_than_the_rig():
    limits = RigLimits.parse("1", "0.1,0.3", "200mm", "8kN", "1.2")
    (only, limited) = candidate_tests(limits, damper_stroke=0.03)
    assert limited.amplitude_limited and limited.amplitude <= 0.99 * 0.03
    assert limited.peak_velocity == pytest.approx(2 * math.pi * 0.99 * 0.03, rel=1e-2)


def test_velocities_above_the_rig_limit_are_refused():
    with pytest.raises(ConfigError, match="--velocities"):
        RigLimits.parse("1:10", "2:3", "70mm", "8kN", "1.2")


def test_rounding_down_stays_inside():
    assert round_significant(0.21991, down=True) == 0.219
    assert round_significant(0.21991) == 0.22
