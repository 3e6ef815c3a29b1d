"""ISO 8608 spectra and seeded profiles (fdident.ride.roads)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from fdident.errors import ConfigError
from fdident.ride.roads import (
    BOUNDARY_LEVELS,
    CLASS_LEVELS,
    displacement_psd,
    road_level,
    synthesize_profile,
)


def test_class_boundaries_follow_agostinacchio():
    # G_d(n0) = (2^k 1e-3)^2 / 2 with k = 3 (A-B), 5 (C-D), 7 (E-F) (Agostinacchio et al. 2014).
    assert BOUNDARY_LEVELS["A-B"] == pytest.approx(32e-6)
    assert BOUNDARY_LEVELS["C-D"] == pytest.approx(512e-6)
    assert BOUNDARY_LEVELS["E-F"] == pytest.approx(8192e-6)
    assert BOUNDARY_LEVELS["G-H"] == pytest.approx((2**9 * 1e-3) ** 2 / 2)
    # ISO 8608 geometric means: A = 16e-6 m^3, each class x4; a boundary sits between.
    assert CLASS_LEVELS["A"] == pytest.approx(16e-6)
    assert CLASS_LEVELS["H"] == pytest.approx(16e-6 * 4**7)
    assert BOUNDARY_LEVELS["B-C"] == pytest.approx(np.sqrt(CLASS_LEVELS["B"] * CLASS_LEVELS["C"]))


def test_road_names_accept_en_dash_and_reject_unknown():
    assert road_level("c–d") == BOUNDARY_LEVELS["C-D"]
    with pytest.raises(ConfigError, match="unknown road class 'X-Y'"):
        road_level("X-Y")


def test_welch_psd_matches_iso_spectrum_over_the_band():
    """Averaged over four seeds, Welch's estimate is within 30 % of G_d(n) in every bin
    between 0.05 and 2.5 cycle/m and within 5 % on (geometric) average."""
    ratios = []
    for seed in range(4):
        profile = synthesize_profile("C-D", 300.0, seed)
        n, psd = welch(profile.elevation, fs=1.0 / profile.spacing, nperseg=1024)
        inside = (n > 0.05) & (n < 2.5)
        ratios.append(psd[inside] / displacement_psd(n[inside], profile.level))
    ratio = np.mean(ratios, axis=0)
    assert np.all((ratio > 0.7) & (ratio < 1.3)), (ratio.min(), ratio.max())
    assert np.exp(np.mean(np.log(ratio))) == pytest.approx(1.0, abs=0.05)


def test_profile_variance_is_the_integral_of_the_spectrum():
    # σ² = ∫ G_d dn = G_d(n0) n0² (1/n_low − 1/n_high) for w = 2: amplitude factor check.
    profile = synthesize_profile("A-B", 300.0, 3, band=(0.011, 2.83))
    expected = 32e-6 * 0.1**2 * (1 / 0.011 - 1 / 2.83)
    assert np.var(profile.elevation) == pytest.approx(expected, rel=0.05)


def test_same_seed_same_profile_other_seed_differs():
    first = synthesize_profile("E-F", 50.0, 7)
    again = synthesize_profile("E-F", 50.0, 7)
    other = synthesize_profile("E-F", 50.0, 8)
    np.testing.assert_array_equal(first.elevation, again.elevation)
    assert np.max(np.abs(first.elevation - other.elevation)) > 0.01
    assert first.distance[-1] == pytest.approx(50.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"length": -1.0}, "length must be positive"),
        ({"seed": -2}, "seed must be a non-negative integer"),
        ({"spacing": 0.5}, "cannot resolve"),
        ({"band": (1.0, 0.5)}, "band must satisfy"),
    ],
)
def test_bad_profile_settings_raise(kwargs, message):
    arguments = {"road": "C-D", "length": 10.0, "seed": 0, **kwargs}
    with pytest.raises(ConfigError, match=message):
        synthesize_profile(**arguments)
