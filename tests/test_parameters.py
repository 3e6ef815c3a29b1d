"""The parameter registry and its YAML form: round trip and every error path."""

from __future__ import annotations

import pytest
import yaml

from fdident.errors import ParameterError
from fdident.parameters import (
    NAMES,
    PARAMETERS,
    SPECS,
    ParameterSet,
    load_parameters,
    save_parameters,
)

TAB1_KEYS = (
    "A_p A_pr p_g0 V_g0 n beta rho V_r0 V_c0 A_PVO c_PVO g_PVR g_PVC p_PVR_crack p_PVC_crack "
    "A_BVO c_BVO g_BVR g_BVC p_BVR_crack p_BVC_crack A_CO F_0a A_a k_a c_CO c_FD A_FDmax "
    "p_FD_crack p_max"
).split()


def test_every_tab1_parameter_is_declared_once_with_unit_bounds_and_meaning():
    assert len(NAMES) == len(set(NAMES))
    assert set(TAB1_KEYS) <= set(NAMES)
    for spec in PARAMETERS:
        assert spec.lower <= spec.default <= spec.upper, spec.key
        assert spec.unit and spec.meaning and spec.symbol


def test_tab1_file_converts_paper_units_to_si(tab1):
    # Spot checks against Tab. 1 by hand: mm^2, bar (beta erratum), dm^3, N/mm, m^3/s/MPa.
    assert tab1["A_p"] == pytest.approx(1017.4e-6, rel=1e-12)
    assert tab1["beta"] == pytest.approx(1.7e9, rel=1e-12)
    assert tab1["V_r0"] == pytest.approx(0.06e-3, rel=1e-12)
    assert tab1["k_a"] == pytest.approx(950e3, rel=1e-12)
    assert tab1["g_PVR"] == pytest.approx(3.8e-10, rel=1e-12)
    assert tab1["p_PVR_crack"] == pytest.approx(1.52e6, rel=1e-12)


def test_save_load_round_trips_exactly(tmp_path, tab1):
    changed = tab1.replace(A_CO=0.123456789e-6, k_a=1234.5678e3, g_PVR=3.3333e-10)
    path = save_parameters(changed, tmp_path / "p.yaml")
    assert load_parameters(path) == changed
    assert load_parameters(path) != tab1


def _write(tmp_path, entries, top=None):
    doc = {"parameters": entries, **(top or {})}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def _tab1_entries():
    return {s.key: {"value": s.default, "unit": s.unit} for s in PARAMETERS if s.required}


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda e: e.update(A_x={"value": 1, "unit": "mm^2"}), "unknown parameter 'A_x'"),
        (lambda e: e["A_p"].pop("unit"), "missing 'unit'"),
        (lambda e: e["A_p"].pop("value"), "missing 'value'"),
        (lambda e: e["A_p"].update(unit="mmm^2"), "unknown unit"),
        (lambda e: e["A_CO"].update(value=0.16, unit="mm^3"), "not compatible"),
        (lambda e: e["A_p"].update(value=-5.0, unit="mm^2"), "outside the physical bounds"),
        (lambda e: e["beta"].update(value=17000, unit="Pa"), "outside the physical bounds"),
        (lambda e: e["A_p"].update(value="big"), "is not a number"),
        (lambda e: e["A_p"].update(value=True), "is not a number"),
        (lambda e: e.pop("k_a"), "missing parameters ['k_a']"),
        (lambda e: e.update(A_p=5.0), "must be a mapping"),
        (lambda e: e["A_p"].update(tolerance=1), "unknown entry keys"),
    ],
)
def test_bad_parameter_files_name_file_and_key(tmp_path, mutate, message):
    entries = _tab1_entries()
    mutate(entries)
    path = _write(tmp_path, entries)
    with pytest.raises(ParameterError) as info:
        load_parameters(path)
    assert message in str(info.value)
    assert str(path) in str(info.value)


def test_error_names_the_key(tmp_path):
    entries = _tab1_entries()
    entries["k_a"]["unit"] = "N/mm^3"
    with pytest.raises(ParameterError, match="key 'k_a'"):
        load_parameters(_write(tmp_path, entries))


def test_unknown_top_level_key_and_non_mapping(tmp_path):
    with pytest.raises(ParameterError, match="unknown top-level keys"):
        load_parameters(_write(tmp_path, _tab1_entries(), {"paramters": {}}))
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="top level must be a mapping"):
        load_parameters(path)


def test_missing_file_and_broken_yaml(tmp_path):
    with pytest.raises(ParameterError, match="file not found"):
        load_parameters(tmp_path / "nope.yaml")
    path = tmp_path / "broken.yaml"
    path.write_text("parameters: {A_p: [1,\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="invalid YAML"):
        load_parameters(path)


def test_parameter_set_rejects_out_of_bounds_and_unknown():
    with pytest.raises(ParameterError, match="outside"):
        ParameterSet({"A_p": -1.0})
    with pytest.raises(ParameterError, match="unknown parameter"):
        ParameterSet({"A_q": 1.0})
    assert SPECS["V_a0"].required is False
