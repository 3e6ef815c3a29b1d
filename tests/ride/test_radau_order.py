"""The Radau IIA elements of the quarter car: order of convergence and the error estimate.

On a smooth case (a linear damper, a 3 Hz road) the element equations of
:func:`fdident.ride.radau_car.element_functions` are marched at fixed lengths, each solved by
Newton to 1e-14, against CVODES at 1e-12: the global error must fall as h⁵ with 3 stages and
h³ with 2, and RADAU5's estimate of one element must scale as h⁴ (the embedded order-3
solution's error) and bound the element's true error.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fdident.integrate.radau import transformation
from fdident.parameters import ParameterSet
from fdident.ride.config import QuarterCarConfig, SolverSettings
from fdident.ride.quarter_car import LinearDamper, QuarterCar
from fdident.ride.radau_car import element_functions, elevation_at

DT = 0.01  # sample interval [s]
FREQUENCY = 3.0  # road [Hz]
TIGHT = SolverSettings(
    method="cvodes", relative_tolerance=1e-12, absolute_tolerance=1e-14, max_steps=10**6
)


@pytest.fixture(scope="module")
def case():
    params = ParameterSet.default()
    t = np.arange(0.0, 0.5 + DT / 2, DT)
    w = 2 * np.pi * FREQUENCY
    road, rate = 0.01 * np.sin(w * t), 0.01 * w * np.cos(w * t)
    car = QuarterCar(LinearDamper(1500.0), QuarterCarConfig(solver=TIGHT))
    reference = car.simulate(t, road, rate, params)
    slope = np.diff(road) / DT
    hermite = np.vstack([road[:-1], rate[:-1], (3 * slope - 2 * rate[:-1] - rate[1:]) / DT,
                         (rate[:-1] + rate[1:] - 2 * slope) / DT**2])  # fmt: skip
    p = np.concatenate([car.car_vector(params), params.vector()])
    y0 = np.array([road[0], road[0], 0.0, 0.0])
    return car, hermite, p, y0, reference


def solve(functions, y_in, road, p, h, tau0, stages):
    """The element's stages by Newton from y_in, to max|G| <= 1e-14."""
    g, gj = functions[0], functions[1]
    X = np.tile(y_in, stages)
    for _ in range(20):
        residual, jacobian = (np.asarray(v) for v in gj(X, y_in, road, p, h, tau0))
        if np.max(np.abs(residual)) <= 1e-14:
            return X
        X = X - np.linalg.solve(jacobian, residual.ravel())
    assert np.max(np.abs(np.asarray(g(X, y_in, road, p, h, tau0)))) <= 1e-14
    return X


def march(car, hermite, p, y0, stages, per_sample):
    """Body displacement at the sample times, ``per_sample`` equal elements per interval."""
    functions = element_functions(car, stages)
    h, y, out = DT / per_sample, y0.copy(), [y0[0]]
    for k in range(hermite.shape[1]):
        for e in range(per_sample):
            X = solve(functions, y, hermite[:, k], p, h, e * h, stages)
            y = X[-4:]
        out.append(y[0])
    return np.array(out)


@pytest.mark.parametrize(("stages", "order"), [(3, 5), (2, 3)])
def test_the_elements_converge_at_order_2s_minus_1(case, stages, order):
    car, hermite, p, y0, reference = case
    errors = [
        np.max(np.abs(march(car, hermite, p, y0, stages, n) - reference.body_displacement))
        for n in (1, 2, 4)
    ]
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] > 1e-12  # above the reference's own error
    assert np.all(np.abs(observed - order) < 0.5), observed


def test_the_radau5_estimate_is_fourth_order_and_bounds_the_true_error(case):
    car, hermite, p, y0, _ = case
    functions = element_functions(car, 3)
    error = functions[2]
    road = hermite[:, 7]
    y = y0.copy()  # a state along the path: 7 intervals in
    for k in range(7):
        for e in range(4):
            y = solve(functions, y, hermite[:, k], p, DT / 4, e * DT / 4, 3)[-4:]
    estimates, true_errors = [], []
    for h in (DT / 2, DT / 4, DT / 8):
        X = solve(functions, y, road, p, h, 0.0, 3)
        estimates.append(np.abs(np.asarray(error(X, y, road, p, h, 0.0)).ravel()))
        # the element's true error: against 64 elements over the same length
        fine = y.copy()
        for e in range(64):
            fine = solve(functions, fine, road, p, h / 64, e * h / 64, 3)[-4:]
        true_errors.append(np.abs(X[-4:] - fine))
    ratios = (
        np.log2(np.max(estimates[0]) / np.max(estimates[1])),
        np.log2(np.max(estimates[1]) / np.max(estimates[2])),
    )
    assert all(abs(r - 4) < 0.3 for r in ratios), ratios
    for estimate, true in zip(estimates, true_errors, strict=True):
        assert np.max(true) < np.max(estimate)
    # What the C computes (radau_car.c): the combination M_in⁻¹·(h·F(y_in) + Σ d_i·ΔQ_i)
    # filtered by the transformed Newton's real system E1 = λ/h·A − B (λ = 1/γ₀), where
    # A = M_in⁻¹·M(Y₃) and B = M_in⁻¹·∂F/∂y(Y₃) are taken at the element's end (and held from
    # element to element while Newton converges fast): (M(Y₃) − γ₀h·∂F/∂y(Y₃))⁻¹·γ₀·(..).
    # Also fourth order, also above the true error.
    jac, raw = functions[4], functions[5]
    lam = transformation()[2][0, 0]
    from_c = []
    for h in (DT / 2, DT / 4, DT / 8):
        X = solve(functions, y, road, p, h, 0.0, 3)
        mass, jacobian = (np.asarray(v) for v in jac(X, y, road, p, h, 0.0))
        e1 = lam / h * mass - jacobian
        from_c.append(
            np.abs(np.linalg.solve(e1, np.asarray(raw(X, y, road, p, h, 0.0)).ravel()) / h)
        )
    largest = [np.max(e) for e in from_c]
    ratios = (np.log2(largest[0] / largest[1]), np.log2(largest[1] / largest[2]))
    assert all(abs(r - 4) < 0.3 for r in ratios), ratios
    for estimate, true in zip(from_c, true_errors, strict=True):
        assert np.max(true) < np.max(estimate)
    # A and B against the car's balances directly, at the end of the element of length DT/8
    n_car = len(car.CAR_PARAMETERS)
    state = ca.SX.sym("y", 4)
    balances = {}
    for name, elevation in (("in", road[0]), ("end", elevation_at(road, DT / 8))):
        q, f = car.balances(state, elevation, p[:n_car], p[n_car:])
        balances[name] = ca.Function(name, [state], [ca.jacobian(q, state), ca.jacobian(f, state)])
    mass_in = np.asarray(balances["in"](y)[0])
    mass_end, flux_end = (np.asarray(v) for v in balances["end"](X[-4:]))
    np.testing.assert_allclose(mass, np.linalg.solve(mass_in, mass_end), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(jacobian, np.linalg.solve(mass_in, flux_end), rtol=1e-9)


def test_the_second_estimate_takes_the_flux_at_the_shifted_start(case):
    """car_raw2 (RADAU5's estimate after a rejection): car_raw with F(y_in) replaced by
    F(y_in + err), against the car's balances directly."""
    car, hermite, p, y0, _ = case
    functions = element_functions(car, 3)
    raw, raw2 = functions[5], functions[6]
    road, h = hermite[:, 3], DT / 2
    X = solve(functions, y0, road, p, h, 0.0, 3)
    shift = np.array([1e-3, -2e-3, 0.05, 0.3])
    n_car = len(car.CAR_PARAMETERS)
    state = ca.SX.sym("y", 4)
    storage, flux = car.balances(state, road[0], p[:n_car], p[n_car:])
    balances = ca.Function("b", [state], [ca.jacobian(storage, state), flux])
    mass, f_in = (np.asarray(v) for v in balances(y0))
    f_shifted = np.asarray(balances(y0 + shift)[1])
    first = np.asarray(raw(X, y0, road, p, h, 0.0)).ravel()
    expected = first + h * np.linalg.solve(mass, (f_shifted - f_in).ravel())
    np.testing.assert_allclose(np.asarray(raw2(X, y0, road, p, h, 0.0, shift)).ravel(), expected,
                               rtol=1e-9, atol=1e-15)  # fmt: skip
    np.testing.assert_allclose(np.asarray(raw2(X, y0, road, p, h, 0.0, 0 * shift)).ravel(), first,
                               rtol=1e-12, atol=1e-18)  # fmt: skip
    assert np.abs(expected - first).max() > 1e-3 * np.abs(first).max()


def test_three_stages_need_fewer_elements_for_the_same_error(case):
    """The compiled car (error control) at one tolerance: the order-5 elements are longer."""
    _, _, _, _, reference = case
    params = ParameterSet.default()
    t = reference.time
    w = 2 * np.pi * FREQUENCY
    road, rate = 0.01 * np.sin(w * t), 0.01 * w * np.cos(w * t)
    counts, errors = {}, {}
    for stages in (2, 3):
        solver = SolverSettings(radau_stages=stages, radau_tolerance=1e-7)
        car = QuarterCar(LinearDamper(1500.0), QuarterCarConfig(solver=solver))
        result = car.simulate(t, road, rate, params)
        counts[stages] = car.stepper().stats["elements"]
        if stages == 3:  # RADAU5's transformed Newton solved (nearly) every element
            stats = car.stepper().stats
            assert stats["transformed_iterations"] > 0
            assert stats["transformed_fallbacks"] < 0.1 * counts[3]
        errors[stages] = np.max(np.abs(result.body_displacement - reference.body_displacement))
    assert errors[3] <= errors[2]
    assert counts[3] < 0.4 * counts[2]
