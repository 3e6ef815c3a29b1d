"""Physics of the damper model: rest, mass balance, options, errata made executable."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fdident.errors import ModelOptionError
from fdident.model.damper import OUTPUT_NAMES, DamperModel, ModelOptions

OPTION_SETS = [
    {},
    {"accumulator_reference": "compression"},
    {"relief_law": "printed"},
    {"fd_opening": "printed"},
    {"variant": "conventional"},
]


@pytest.mark.parametrize("options", OPTION_SETS)
def test_damper_at_rest_has_no_force_and_no_motion(tab1, options):
    model = DamperModel(options)
    state = model.initial_state(tab1)
    p = tab1.vector()
    assert abs(float(model.force(state, 0.0, 0.0, tab1.vector()))) < 1e-6
    np.testing.assert_allclose(np.asarray(model.rhs(state, 0.0, 0.0, p)).ravel(), 0.0, atol=1e-9)


def _balance_residual(model, params, state, x, v):
    """Σ_i (V_i/β)·dp_i/dt + dV_i/dt − dV_g/dt over the three oil chambers (should be 0)."""
    p = params.vector()
    ds = np.asarray(model.rhs(state, x, v, p)).ravel()
    y = dict(zip(OUTPUT_NAMES, np.asarray(model.outputs(state, x, v, p)).ravel(), strict=True))
    v_acc_expr = model.output_expressions[OUTPUT_NAMES.index("accumulator_volume")]
    grad = ca.Function("g", [model.state, model.p], [ca.jacobian(v_acc_expr, model.state)])
    dv_acc = (np.asarray(grad(state, p)) @ ds).item()
    annulus = params["A_p"] - params["A_pr"]
    v_r = params["V_r0"] - annulus * x
    v_c = params["V_c0"] + params["A_p"] * x
    beta = params["beta"]
    # The pilot chamber's oil is compressed at its dead volume V_a0 (docs/model.md).
    stored = (v_r * ds[0] + v_c * ds[1] + params["V_a0"] * ds[2]) * 1e6 / beta
    # With the spring side vented to the compression chamber, its oil volume shrinks by what the
    # accumulator gains; referenced to zero, the spring side holds no oil.
    spring_side = -dv_acc if model.options.accumulator_reference == "compression" else 0.0
    moved = -annulus * v + params["A_p"] * v + dv_acc + spring_side
    gas_volume_rate = ds[3] * 1e-6
    return stored + moved - gas_volume_rate, abs(y["piston_flow"]) + abs(y["base_flow"])


@pytest.mark.parametrize("reference", ["absolute", "compression"])
def test_oil_volume_balance_closes_at_random_states(tab1, reference):
    """Erratum 2: leaving Q_a out of the rebound-chamber balance would break this."""
    model = DamperModel({"accumulator_reference": reference})
    rng = np.random.default_rng(3)
    for _ in range(25):
        state = np.array([rng.uniform(0.3, 4.0), rng.uniform(0.3, 2.5), rng.uniform(0.4, 3.0), 0])
        x, v = rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5)
        residual, scale = _balance_residual(model, tab1, state, x, v)
        assert abs(residual) < 1e-9 * max(scale, 1e-6)


def test_gas_force_term_cancels_static_gas_force(tab1):
    """Eq. 21: with p_r = p_c = p_g = p the force is zero for any p, not only p_g0.

    The gas volume is chosen so that Eq. 20 gives p_g = p; the same chambers with the gas
    left at V_g0 (p_g = p_g0) must give the force A_pr·(p_g0 − p), so a force law that
    dropped or mis-signed the gas term fails.
    """
    model = DamperModel()
    values = tab1.vector()
    gas = OUTPUT_NAMES.index("gas_pressure")
    for pressure in (0.3, 0.6, 2.0, 4.0):  # MPa; p_g0 of Tab. 1 is 0.6 MPa
        volume_change = tab1["V_g0"] * ((tab1["p_g0"] / (pressure * 1e6)) ** (1 / tab1["n"]) - 1)
        state = np.array([pressure, pressure, pressure, volume_change * 1e6])  # MPa, cm³
        outputs = np.asarray(model.outputs(state, 0.0, 0.0, values)).ravel()
        assert outputs[gas] == pytest.approx(pressure * 1e6, rel=1e-12)
        assert abs(float(model.force(state, 0.0, 0.0, values))) < 1e-6
        at_rest_gas = np.array([pressure, pressure, pressure, 0.0])
        expected = tab1["A_pr"] * (tab1["p_g0"] - pressure * 1e6)
        force = float(model.force(at_rest_gas, 0.0, 0.0, values))
        assert force == pytest.approx(expected, rel=1e-9, abs=1e-6)


def test_unknown_options_are_refused():
    with pytest.raises(ModelOptionError, match="not one of"):
        ModelOptions(variant="semi-active")
    with pytest.raises(ModelOptionError, match="unknown model option"):
        ModelOptions.from_strings(["relief=linear"])
    with pytest.raises(ModelOptionError, match="name=value"):
        ModelOptions.from_strings(["relief_law"])
    with pytest.raises(ModelOptionError, match="twice"):
        ModelOptions.from_strings(["variant=fd", "variant=conventional"])
    with pytest.raises(ModelOptionError, match="smoothing"):
        ModelOptions.from_strings(["smoothing=wide"])
    assert ModelOptions.from_strings(["smoothing=0.002"]).smoothing == 0.002


def test_stroke_from_volumes_and_areas(tab1):
    low, high = DamperModel.stroke(tab1)
    assert low == pytest.approx(-78.6e-3, abs=0.05e-3)
    assert high == pytest.approx(78.6e-3, abs=0.05e-3)


@pytest.mark.parametrize("reference", ["absolute", "compression"])
def test_conservation_form_is_the_same_ode(tab1, reference):
    """rhs = (∂storage/∂state)⁻¹·flux at random states, the accumulator on and off its stop:
    the fit's sample map integrates storage/flux, the simulator rhs, and both must be one
    model. Storing the pilot oil at V_acc instead of V_a0 would break it by ~1e-5."""
    model = DamperModel({"accumulator_reference": reference})
    p = tab1.vector()
    jac = ca.Function("M", [model.state, model.displacement, model.p],
                      [ca.jacobian(model.storage(model.state, model.displacement, model.p),
                                   model.state)])  # fmt: skip
    rng = np.random.default_rng(5)
    for _ in range(50):
        state = np.array([rng.uniform(0.3, 4.0), rng.uniform(0.3, 2.5), rng.uniform(0.2, 3.0),
                          rng.uniform(-5, 5)])  # fmt: skip
        x, v = rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5)
        rhs = np.asarray(model.rhs(state, x, v, p)).ravel()
        flux = np.asarray(model.flux(state, x, v, p)).ravel()
        from_storage = np.linalg.solve(np.asarray(jac(state, x, p)), flux)
        np.testing.assert_allclose(from_storage, rhs, rtol=1e-9, atol=1e-9)
