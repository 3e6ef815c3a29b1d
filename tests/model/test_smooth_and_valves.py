"""Smoothed switches converge to the sharp laws; every law passes no flow at zero Δp."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.model.smooth import clamp01, ramp, signed_sqrt, smoothstep
from fdident.model.valves import fd_flow, fd_opening, orifice, relief

GRID = np.linspace(-3.0, 3.0, 2001)


def _eval(fn, u, w):
    return np.array([float(fn(x, w)) for x in u])


@pytest.mark.parametrize(
    ("smooth", "sharp"),
    [
        (ramp, lambda u: np.maximum(u, 0.0)),
        (clamp01, lambda u: np.clip(u, 0.0, 1.0)),
        (signed_sqrt, lambda u: np.sign(u) * np.sqrt(np.abs(u))),
        (smoothstep, lambda u: (u > 0).astype(float)),
    ],
)
def test_smoothed_law_converges_to_sharp_law(smooth, sharp):
    # Mean absolute error over the grid (the step's sharp form jumps, so no max norm).
    errors = [
        np.mean(np.abs(_eval(smooth, GRID, width) - sharp(GRID))) for width in (1e-1, 1e-2, 1e-3)
    ]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3
    np.testing.assert_allclose(_eval(smooth, GRID, 0), sharp(GRID), atol=1e-12)


def test_ramp_is_exactly_zero_below_its_switch():
    assert all(float(ramp(u, 1e-2)) == 0.0 for u in (-1.0, -1e-9, 0.0))


@pytest.mark.parametrize("law", ["linear", "printed"])
@pytest.mark.parametrize("crack", [0.0, 0.12e6, 1.52e6])
def test_relief_passes_no_flow_at_or_below_cracking(law, crack):
    for dp in (0.0, -1e5, crack * 0.999):
        assert float(relief(dp, 3.8e-10, crack, 1e3, law)) == 0.0
    assert float(relief(crack + 1e5, 3.8e-10, crack, 1e3, law)) > 0


def test_zero_flow_at_zero_pressure_difference():
    assert float(orifice(0.0, 2.2e-6, 0.99, 850.0, 1e3)) == 0.0
    assert float(fd_flow(0.0, 1.0, 5.6e-6, 0.7, 850.0, 1e3)) == 0.0
    assert float(fd_flow(-1e5, 1.0, 5.6e-6, 0.7, 850.0, 1e3)) == 0.0  # one-way


def test_orifice_matches_bernoulli_away_from_zero():
    dp = 0.5e6
    expected = 0.99 * 2.2e-6 * np.sqrt(2 * dp / 850.0)
    assert float(orifice(dp, 2.2e-6, 0.99, 850.0, 1e3)) == pytest.approx(expected, rel=1e-5)
    assert float(orifice(-dp, 2.2e-6, 0.99, 850.0, 1e3)) == pytest.approx(-expected, rel=1e-5)


def test_fd_opening_readings_have_opposite_signs():
    # Rebound pressure leads the pilot pressure by 0.8 MPa (fast rise): the corrected reading
    # opens the valve (0.4 of 0.25 MPa past cracking at 0.7 MPa), the printed one keeps it shut.
    corrected = float(fd_opening(2.0e6, 1.2e6, 0.7e6, 0.25e6, 1e3, "corrected"))
    printed = float(fd_opening(2.0e6, 1.2e6, 0.7e6, 0.25e6, 1e3, "printed"))
    assert corrected == pytest.approx(0.4, abs=1e-3)
    assert printed == 0.0
    # Slow rise (pilot follows): printed reading is fully open, the corrected one shut (Eq. 13).
    assert float(fd_opening(2.0e6, 2.0e6, 0.7e6, 0.25e6, 1e3, "printed")) == pytest.approx(1.0)
    assert float(fd_opening(2.0e6, 2.0e6, 0.7e6, 0.25e6, 1e3, "corrected")) == 0.0
