"""The 2-DOF quarter car (fdident.ride.quarter_car) against closed forms and invariants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdident.errors import ConfigError
from fdident.model.damper import DamperModel
from fdident.ride.config import QuarterCarConfig, QuarterCarParameters, load_quarter_car
from fdident.ride.quarter_car import LinearDamper, QuarterCar
from fdident.ride.reference import linear_frequency_response, single_dof_transmissibility
from fdident.ride.roads import synthesize_profile

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
TAB2 = QuarterCarParameters()  # 720 kg, 30 kg, 200 kN/m, 15 kN/m


def sine_response(car, params, frequency, amplitude=0.002, duration=16.0, settle=12.0):
    """Drive a sine road; return complex amplitudes (body acceleration, dynamic tyre force)."""
    time = np.arange(int(duration * 1000) + 1) / 1000.0
    omega = 2 * np.pi * frequency
    result = car.simulate(
        time, amplitude * np.sin(omega * time), amplitude * omega * np.cos(omega * time), params
    )
    steady = time >= settle
    basis = np.column_stack([np.sin(omega * time[steady]), np.cos(omega * time[steady])])

    def phasor(signal):
        (sine, cosine), *_ = np.linalg.lstsq(basis, signal[steady], rcond=None)
        return complex(sine, cosine) / amplitude  # x0 = Im(X0 e^{jωt}) with X0 = amplitude

    dynamic_tyre = result.tyre_force - result.static_tyre_load
    return phasor(result.body_acceleration), phasor(dynamic_tyre)


@pytest.mark.parametrize("frequency", [0.7, 3.0, 12.0])
def test_linear_quarter_car_matches_its_transfer_function(tab1, frequency):
    damping = 1500.0
    car = QuarterCar(LinearDamper(damping))
    body, tyre = sine_response(car, tab1, frequency)
    expected = linear_frequency_response(frequency, TAB2, damping)
    assert abs(body) == pytest.approx(abs(expected["body_acceleration"]), rel=2e-3)
    assert abs(tyre) == pytest.approx(abs(expected["dynamic_tyre_force"]), rel=2e-3)
    assert np.angle(body / expected["body_acceleration"]) == pytest.approx(0, abs=5e-3)


def test_printed_signs_would_be_unstable(tab1):
    # Eqs. 22-23 as printed: M_b z1'' = +k_s (z1 - z2) ...: a positive real eigenvalue.
    mb, mw, ks, kt, c = 720.0, 30.0, 15e3, 200e3, 1500.0
    printed = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [ks / mb, -ks / mb, -c / mb, c / mb],
            [-ks / mw, (kt + ks) / mw, -c / mw, c / mw],
        ]
    )
    assert np.max(np.linalg.eigvals(printed).real) > 0.1
    car = QuarterCar(LinearDamper(c))  # the corrected model settles after a bump
    time = np.arange(4001) / 1000.0
    road = 0.01 * (1 - np.exp(-time / 0.05))  # a smooth 10 mm step
    velocity = 0.01 / 0.05 * np.exp(-time / 0.05)
    result = car.simulate(time, road, velocity, tab1)
    assert abs(result.body_displacement[-1] - 0.01) < 1e-3


@pytest.mark.parametrize("damping_ratio", [0.1, 0.3, 0.7])
def test_one_dof_transmissibility_and_invariant_point(tab1, damping_ratio):
    """Fig. 1: a rigid, light wheel makes the quarter car a 1-DOF oscillator on the road.
    At ω0·√2 |H| = 1 for every damping ratio."""
    vehicle = QuarterCarParameters(body_mass=720.0, wheel_mass=0.1, tyre_stiffness=1e8)
    omega0 = np.sqrt(vehicle.spring_stiffness / vehicle.body_mass)
    damping = 2 * damping_ratio * np.sqrt(vehicle.spring_stiffness * vehicle.body_mass)
    car = QuarterCar(LinearDamper(damping), QuarterCarConfig(vehicle=vehicle))
    for ratio in (1.0, np.sqrt(2.0), 3.0):
        frequency = ratio * omega0 / (2 * np.pi)
        body_acceleration, _ = sine_response(car, tab1, frequency, duration=30.0, settle=22.0)
        gain = abs(body_acceleration) / (ratio * omega0) ** 2  # displacement transmissibility
        expected = single_dof_transmissibility(ratio, damping_ratio)
        assert gain == pytest.approx(expected, rel=0.01)
    assert single_dof_transmissibility(np.sqrt(2.0), damping_ratio) == pytest.approx(1.0)


def test_fd_and_conventional_agree_on_a_road_too_smooth_to_open_the_fd_valve(tab1):
    profile = synthesize_profile(1e-8, 30.0, 0)  # G_d(n0) 1e-8 m^3: mm-scale road
    fd_model = DamperModel({"variant": "fd"})
    fd = QuarterCar(fd_model).drive(profile, 10.0, 30.0, 1000.0, tab1)
    conventional = QuarterCar(DamperModel({"variant": "conventional"})).drive(
        profile, 10.0, 30.0, 1000.0, tab1
    )
    travel_velocity = fd.body_velocity - fd.wheel_velocity
    outputs = fd_model.evaluate_outputs(
        fd.damper_states, fd.suspension_travel, travel_velocity, tab1.vector()
    )
    assert np.max(outputs["fd_opening"]) == 0.0
    # Not bit-identical: the control orifice still trades oil with the accumulator.
    rms = [np.sqrt(np.mean(r.body_acceleration**2)) for r in (fd, conventional)]
    assert rms[0] == pytest.approx(rms[1], rel=1e-3)
    force_scale = np.max(np.abs(conventional.damper_force))
    assert np.max(np.abs(fd.damper_force - conventional.damper_force)) < 0.02 * force_scale


def test_end_stops_engage_on_a_rough_road_instead_of_failing(tab1):
    config = load_quarter_car(CONFIGS / "qcm_tab2.yaml")
    car = QuarterCar(DamperModel({"variant": "fd"}), config)
    result = car.drive(synthesize_profile("E-F", 60.0, 0), 30.0, 60.0, 1000.0, tab1)
    assert result.end_stop_fraction > 0.05
    assert result.over_stroke_fraction == 0.0  # chamber volumes stay positive
    assert np.max(np.abs(result.stop_force)) > 1e4
    assert 0 < result.lift_off_fraction < 1


def test_same_seed_gives_identical_runs(tab1):
    car = QuarterCar(DamperModel({"variant": "fd"}))
    runs = [
        car.drive(synthesize_profile("C-D", 20.0, 4), 20.0, 20.0, 1000.0, tab1) for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].body_acceleration, runs[1].body_acceleration)
    np.testing.assert_array_equal(runs[0].tyre_force, runs[1].tyre_force)


def test_tab2_file_loads_in_si_and_rejects_unknown_keys(tmp_path):
    config = load_quarter_car(CONFIGS / "qcm_tab2.yaml")
    assert config.vehicle.tyre_stiffness == 200e3
    assert config.vehicle.static_tyre_load == pytest.approx(750 * 9.81)
    assert config.end_stops.stiffness == pytest.approx(2e6)
    bad = tmp_path / "qcm.yaml"
    bad.write_text("quarter_car:\n  body_mas: {value: 720, unit: kg}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="body_mas") as error:
        load_quarter_car(bad)
    assert str(bad) in str(error.value)
    bad.write_text("quarter_car:\n  body_mass: {value: 720, unit: N}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not compatible"):
        load_quarter_car(bad)


def test_unilateral_tyre_never_pulls(tab1):
    config = QuarterCarConfig(tyre="unilateral")
    car = QuarterCar(LinearDamper(1500.0), config)
    result = car.drive(synthesize_profile("E-F", 30.0, 1), 30.0, 30.0, 1000.0, tab1)
    assert result.lift_off_fraction > 0
    assert np.min(result.tyre_force) >= 0.0
    assert np.min(result.linear_tyre_force) < 0.0


def test_solver_settings_read_exponent_floats_and_name_a_non_number(tmp_path):
    """``1e-4`` is a float in YAML 1.2 but text in PyYAML's YAML 1.1: it must load as the
    number a user means; a word must be a named error with the file, not a TypeError."""
    good = tmp_path / "qcm.yaml"
    good.write_text("solver:\n  radau_tolerance: 1e-4\n  max_step: 5E-4\n", encoding="utf-8")
    config = load_quarter_car(good)
    assert config.solver.radau_tolerance == 1e-4 and config.solver.max_step == 5e-4
    bad = tmp_path / "bad.yaml"
    bad.write_text("solver:\n  radau_tolerance: tight\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="radau_tolerance must be a number") as error:
        load_quarter_car(bad)
    assert str(bad) in str(error.value)
