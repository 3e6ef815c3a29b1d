"""A band of an interval method not centred on the fit's estimate (equal-weight-bias): the
fitted.yaml covariance entry records the centre and the band lies about it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fdident.bands import covariance_entry, propagate, read_uncertainty
from fdident.errors import ConfigError
from fdident.parameters import load_parameters

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_fig9_fit.yaml"
NAMES = ["A_CO", "p_max"]


def shifted_file(tmp_path, shift, centre=True):
    """paper_fig9_fit.yaml with a covariance of method ``x`` in ci95: A_CO log-scaled
    (SE 0.1 in ln p), p_max linear (θ scale 1e5 Pa, SE 0.2 in θ), centred ``shift`` (θ)
    away from the values."""
    document = yaml.safe_load(CONFIG.read_text())
    entry = covariance_entry(NAMES, ["log", "linear"], [1.0, 1e5], np.diag([0.01, 0.04]),
                             10**6, shift if centre else None)  # fmt: skip
    document["fit"]["intervals"] = {"ci95": "x", "covariance": {"x": entry}}
    path = tmp_path / "fitted.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_band_of_a_shifted_method_lies_about_its_centre(tmp_path):
    """The band of the parameters themselves is the method's interval: about A_CO·e^0.5 (a
    factor e^(t·0.1) either way) and p_max − 1e4 Pa (± t·0.2e5 Pa); without the recorded
    centre, about the values (so the check tells the two apart)."""
    base = load_parameters(CONFIG)
    t = 1.959966

    def values(parameters):
        return np.array([math.log(parameters["A_CO"]), parameters["p_max"]])

    u, _ = read_uncertainty(shifted_file(tmp_path, np.array([0.5, -0.1])))
    band = propagate(values, base, u)
    assert band.centre == pytest.approx([math.log(base["A_CO"]) + 0.5, base["p_max"] - 1e4])
    assert band.half_width == pytest.approx([t * 0.1, t * 0.2e5], rel=1e-4)
    u, _ = read_uncertainty(shifted_file(tmp_path, None, centre=False))
    assert propagate(values, base, u).centre == pytest.approx(values(base))


def test_a_malformed_centre_is_refused_with_its_place(tmp_path):
    path = shifted_file(tmp_path, np.array([0.5, -0.1]))
    document = yaml.safe_load(path.read_text())
    document["fit"]["intervals"]["covariance"]["x"]["centre"] = [0.5]
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(ConfigError, match="malformed centre") as info:
        read_uncertainty(path)
    assert "fit.intervals.covariance.x.centre" in str(info.value)
