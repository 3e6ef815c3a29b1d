"""The quarter car's compiled Radau integrator (fdident.ride.radau_car) against CVODES."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fdident.errors import ConfigError, SimulationError
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES
from fdident.ride.config import RADAU_TOLERANCES, QuarterCarConfig, SolverSettings
from fdident.ride.quarter_car import QuarterCar
from fdident.ride.radau_car import (
    element_functions,
    elevation_at,
    jac_second_order_rows,
    library_sources,
    second_order_rows,
)
from fdident.ride.roads import (
    REFERENCE_SPATIAL_FREQUENCY,
    WAVINESS,
    displacement_psd,
    road_level,
    synthesize_profile,
)

CVODES_TIGHT = SolverSettings(
    relative_tolerance=1e-10, absolute_tolerance=1e-12, max_steps=10**6, method="cvodes"
)


@pytest.fixture(scope="module")
def fd_model():
    return DamperModel({"variant": "fd"})


@pytest.mark.parametrize(
    "radau",
    [SolverSettings(), SolverSettings(radau_stages=2)],
    ids=["3 stages, default", "2 stages, its default"],
)
def test_radau_is_as_accurate_as_cvodes_at_its_default_tolerances(tab1, fd_model, radau):
    # E-F at 20 m/s: the wheel lifts off and the end stops engage (the hardest case).
    profile = synthesize_profile("E-F", 20.0, 3)

    def drive(solver):
        car = QuarterCar(fd_model, QuarterCarConfig(solver=solver))
        return car.drive(profile, 20.0, 20.0, 1000.0, tab1)

    reference = drive(CVODES_TIGHT)
    assert np.max(np.abs(reference.stop_force)) > 1e3  # the stops were reached
    body = np.max(np.abs(reference.body_acceleration))
    tyre_rms = np.sqrt(np.mean(reference.tyre_force**2))

    def errors(result):
        return (
            np.max(np.abs(result.damper_force - reference.damper_force)),  # [N]
            np.max(np.abs(result.body_acceleration - reference.body_acceleration)) / body,
            abs(np.sqrt(np.mean(result.tyre_force**2)) / tyre_rms - 1),
        )

    radau, cvodes = errors(drive(radau)), errors(drive(SolverSettings(method="cvodes")))
    assert radau[0] < 2.0 and radau[1] < 1e-4 and radau[2] < 1e-6
    for ours, theirs in zip(radau, cvodes, strict=True):
        assert ours <= 1.2 * theirs


def test_elements_the_transformed_newton_does_not_solve_are_retried_shorter(tab1, fd_model):
    """With 3 stages an element whose transformed Newton fails (held and fresh matrices) is
    rejected and retried a quarter as long, as RADAU5 does: on E-F at 20 m/s (the stops
    engage) some are, none reaches full Newton, and the run stays within CVODES's error."""
    profile = synthesize_profile("E-F", 20.0, 3)
    car = QuarterCar(fd_model, QuarterCarConfig(solver=SolverSettings()))
    result = car.drive(profile, 20.0, 20.0, 1000.0, tab1)
    stats = car.stepper().stats
    assert stats["transformed_fallbacks"] > 0
    assert stats["rejected_elements"] >= stats["transformed_fallbacks"]
    assert stats["newton_iterations"] == 0  # no element left to refreshing_newton
    reference = QuarterCar(fd_model, QuarterCarConfig(solver=CVODES_TIGHT))
    expected = reference.drive(profile, 20.0, 20.0, 1000.0, tab1).damper_force
    assert np.max(np.abs(result.damper_force - expected)) < 2.0  # [N]


def test_conservation_form_is_the_cvodes_ode(tab1, fd_model):
    car = QuarterCar(fd_model)
    rng = np.random.default_rng(0)
    carp = car.car_vector(tab1)
    for _ in range(5):
        state = np.concatenate(
            [rng.normal(0, 0.02, 2), rng.normal(0, 0.5, 2), 2.0 + rng.uniform(-1, 3, 3), [0.5]]
        )
        y = ca.SX.sym("y", car.n_states)
        storage, flux = car.balances(y, 0.01, carp, tab1.vector())
        jacobian = ca.Function("m", [y], [ca.jacobian(storage, y), flux])(state)
        derivative = np.linalg.solve(np.asarray(jacobian[0]), np.asarray(jacobian[1]).ravel())
        ode = ca.Function("f", [car._dae["x"], car._dae["u"], car._dae["p"], car._dae["t"]],
                          [car._dae["ode"]])  # fmt: skip
        expected = np.asarray(
            ode(state, [0, 0.01, 0, 0, 0], np.concatenate([carp, tab1.vector()]), 0.0)
        ).ravel()
        np.testing.assert_allclose(derivative, expected, rtol=1e-9, atol=1e-9)


def test_the_transformed_newton_matrices_are_taken_at_the_elements_end(tab1, fd_model):
    """car_jac (3 stages): A = M(y_in)⁻¹·M(Y₃) and B = M(y_in)⁻¹·∂F/∂y(Y₃) of the FD car, the
    matrices of I⊗A − hA⊗B, from the balances directly. At y_in they differ (checked), so
    matrices taken there would fail this test."""
    car = QuarterCar(fd_model)
    jac = element_functions(car, 3)[4]
    carp = car.car_vector(tab1)
    p = np.concatenate([carp, tab1.vector()])
    y = ca.SX.sym("y", car.n_states)
    road, h = np.array([0.01, 0.2, -3.0, 40.0]), 2e-3
    matrices = {}
    for name, elevation in (("in", road[0]), ("end", elevation_at(road, h))):
        storage, flux = car.balances(y, elevation, carp, tab1.vector())
        matrices[name] = ca.Function(name, [y], [ca.jacobian(storage, y), ca.jacobian(flux, y)])
    rng = np.random.default_rng(1)
    for _ in range(3):
        y_in = np.concatenate(
            [rng.normal(0, 0.02, 2), rng.normal(0, 0.5, 2), 2.0 + rng.uniform(-1, 3, 3), [0.5]]
        )
        end = y_in + np.concatenate([[0.001, 0.002, 0.3, -0.4], rng.uniform(-0.8, 0.8, 3), [0.05]])
        X = np.concatenate([y_in + (end - y_in) / 3, y_in + 2 * (end - y_in) / 3, end])
        mass, jacobian = (np.asarray(v) for v in jac(X, y_in, road, p, h, 0.0))
        m_in, f_in = (np.asarray(v) for v in matrices["in"](y_in))
        m_end, f_end = (np.asarray(v) for v in matrices["end"](end))
        np.testing.assert_allclose(mass, np.linalg.solve(m_in, m_end), rtol=1e-9, atol=1e-12)
        assert np.abs(mass - np.eye(car.n_states)).max() > 1e-3  # M(Y₃) is not M(y_in)
        expected = np.linalg.solve(m_in, f_end)
        np.testing.assert_allclose(
            jacobian, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max()
        )
        at_start = np.linalg.solve(m_in, f_in)
        assert np.abs(at_start - expected).max() > 1e-3 * np.abs(expected).max()


def test_the_displacement_rows_are_eliminated_from_the_transformed_systems(fd_model):
    """car_jac's A and B (3 stages) hold the rows of z1' = v1 and z2' = v2, so the library is
    built with them eliminated from the transformed Newton's systems (SECOND_ORDER_ROWS 2, of
    order 6 instead of 8); rows that are not of that form are not counted."""
    car = QuarterCar(fd_model)
    assert jac_second_order_rows(element_functions(car, 3)[4]) == 2
    assert "#define SECOND_ORDER_ROWS 2\n" in library_sources(car, 3)["radau_car.c"]
    x = ca.SX.sym("x", 4)
    b = ca.SX(4, 4)
    b[0, 2], b[1, 3], b[2, :], b[3, :] = 1, 1, x.T, 2 * x.T
    assert second_order_rows(ca.SX.eye(4), b) == 2
    b[1, 0] = x[0]  # z2' = v2 + f(z1): not a second-order row
    assert second_order_rows(ca.SX.eye(4), b) == 0
    b[1, 0] = 0
    a = ca.SX.eye(4)
    a[0, 3] = x[1]  # the storage of z1 depends on another state
    assert second_order_rows(a, b) == 0
    single = ca.SX(2, 2)
    single[0, 1], single[1, :] = 1, x[:2].T
    assert second_order_rows(ca.SX.eye(2), single) == 1


def test_the_default_element_tolerance_follows_the_stages():
    """Unset, radau_tolerance is the ladder's choice for the stage count (RADAU_TOLERANCES);
    set, it is used as given, with either stage count."""
    assert SolverSettings().radau_stages == 3
    assert SolverSettings().element_tolerance == RADAU_TOLERANCES[3] == 6e-5
    assert SolverSettings(radau_stages=2).element_tolerance == RADAU_TOLERANCES[2] == 2.5e-5
    for stages in (2, 3):
        solver = SolverSettings(radau_stages=stages, radau_tolerance=3e-5)
        solver.validate()
        assert solver.element_tolerance == 3e-5


class NanDamper:
    """A damper whose pressure rate is not a number: no integrator can step it."""

    n_states = 1

    def __init__(self):
        s, x, v, p = ca.SX.sym("s", 1), ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("p", len(NAMES))
        self.rhs = ca.Function("nan_rhs", [s, x, v, p], [ca.sqrt(-1 - s**2)])
        self.force = ca.Function("nan_force", [s, x, v, p], [100 * v])

    def initial_state(self, params):
        return np.zeros(1)

    def stroke(self, params):
        return (-0.08, 0.08)


@pytest.mark.parametrize("stages", [2, 3])
def test_an_element_that_does_not_converge_stops_the_run_loudly(tab1, stages):
    car = QuarterCar(NanDamper(), QuarterCarConfig(solver=SolverSettings(radau_stages=stages)))
    time = np.arange(11) / 1000.0
    with pytest.raises(SimulationError, match=r"did not converge at t = 0 s"):
        car.simulate(time, np.zeros(11), np.zeros(11), tab1)


def test_solver_settings_reject_unknown_methods_and_bad_tolerances():
    with pytest.raises(ConfigError, match="method"):
        SolverSettings(method="euler").validate()
    with pytest.raises(ConfigError, match="radau_tolerance"):
        SolverSettings(radau_tolerance=0.0).validate()
    with pytest.raises(ConfigError, match="max_step"):
        SolverSettings(max_step=-1e-3).validate()
    with pytest.raises(ConfigError, match="radau_stages"):
        SolverSettings(radau_stages=4).validate()


def test_profile_by_fft_equals_the_direct_cosine_sum():
    profile = synthesize_profile("C-D", 50.0, 7)
    low, high = profile.band
    step = 1.0 / 50.0
    n = low + step * (np.arange(int(round((high - low) / step))) + 0.5)
    amplitude = np.sqrt(
        2 * displacement_psd(n, road_level("C-D"), REFERENCE_SPATIAL_FREQUENCY, WAVINESS) * step
    )
    phase = np.random.default_rng(7).uniform(0, 2 * np.pi, n.size)
    direct = np.cos(2 * np.pi * n[None, :] * profile.distance[:, None] + phase) @ amplitude
    np.testing.assert_allclose(profile.elevation, direct, rtol=0, atol=1e-14)
