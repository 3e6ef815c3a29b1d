"""Sine and measured-input simulation: steady state, energy, errata, analytic references, and
the compiled Radau simulation against CVODES at tight tolerance (an independent integrator)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fdident.errors import ConfigError, SimulationError, StrokeError
from fdident.plan import SineRun, load_plan
from fdident.simulate import SimulationSettings, Simulator, peaks_table

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def fd() -> Simulator:
    return Simulator()


@pytest.fixture(scope="module")
def tab3_results(fd, tab1):
    return fd.run_plan(tab1, load_plan(CONFIGS / "tab3_plan.yaml"))


def test_tab3_amplitudes_match_printed_table():
    plan = load_plan(CONFIGS / "tab3_plan.yaml")
    printed_row_05 = [79.6, 39.8, 26.5, 19.9, 15.9, 13.3, 11.4, 9.9, 8.8, 8.0, 7.2, 6.6, 6.1, 5.7]
    derived = [r.amplitude * 1e3 for r in plan.runs if r.peak_velocity == 0.5]
    np.testing.assert_allclose(derived[:14], printed_row_05, atol=0.051)
    assert len(plan.runs) == 75


def test_every_settled_tab3_run_dissipates_energy(tab3_results):
    ran = [e for e in tab3_results if e.result is not None]
    assert len(ran) == 74
    for entry in ran:
        r = entry.result
        energy = np.trapezoid(r.force, r.displacement)  # ∮F dx over the closed cycle [J]
        assert energy > 0, entry.run.name


def test_run_beyond_stroke_is_skipped_with_reason(tab3_results, fd, tab1):
    skipped = [e for e in tab3_results if e.result is None]
    assert [(e.run.frequency, e.run.peak_velocity) for e in skipped] == [(1.0, 0.5)]
    assert "stroke" in skipped[0].status
    with pytest.raises(StrokeError, match="usable stroke"):
        fd.run_sine(tab1, 1.0, 0.5)
    table = peaks_table(tab3_results)
    assert table["status"].str.startswith("skipped").sum() == 1


def test_steady_state_criterion_holds_for_the_returned_cycle(fd, tab1):
    r = fd.run_sine(tab1, 12.0, 0.15)
    assert r.cycles >= 2
    # One more cycle from the returned final state changes the peaks by less than 0.5 N.
    integrator_p = [*tab1.vector(), 0.15 / (2 * math.pi * 12.0), 12.0]
    xf = np.asarray(fd._sine_integrator(x0=r.final_state, p=integrator_p)["xf"])
    force = np.asarray(fd.model.force.map(xf.shape[1])(xf, 0, 0, tab1.vector())).ravel()
    assert abs(force.max() - r.peak_rebound_force) < 0.5
    assert abs(-force.min() - r.peak_compression_force) < 0.5


# Independent implementation of the corrected model (cross-check table of docs/model.md):
# peaks at 1 Hz for v = 0.05 / 0.15 / 0.25 / 0.35 m/s. (0.50 m/s at 1 Hz exceeds the stroke:
# see docs/model.md.)
CROSS_CHECK = [(0.05, 101, 172), (0.15, 900, 401), (0.25, 1278, 465), (0.35, 1421, 530)]


@pytest.mark.parametrize(("velocity", "rebound", "compression"), CROSS_CHECK)
def test_cross_check_against_independent_implementation(fd, tab1, velocity, rebound, compression):
    r = fd.run_sine(tab1, 1.0, velocity)
    assert r.peak_rebound_force == pytest.approx(rebound, rel=0.01)
    assert r.peak_compression_force == pytest.approx(compression, rel=0.01)


def test_printed_eq13_force_rises_with_frequency_corrected_falls(tab1):
    """Erratum 4 made executable (an independent audit: printed reading 1204 N -> 1635 N)."""
    printed = Simulator({"fd_opening": "printed"})
    low, high = (printed.run_sine(tab1, f, 0.5).peak_rebound_force for f in (2.0, 12.0))
    assert high > low + 300
    corrected = Simulator()
    low, high = (corrected.run_sine(tab1, f, 0.15).peak_rebound_force for f in (1.0, 12.0))
    assert high < low - 30


def test_linear_relief_law_reaches_paper_force_printed_saturates(tab1):
    """Erratum 7: the ~2350 N at 1 m/s implied by the paper needs the linear law."""
    conventional = {"variant": "conventional"}
    linear = Simulator(conventional).run_sine(tab1, 12.0, 1.0).peak_rebound_force
    printed = Simulator({**conventional, "relief_law": "printed"}).run_sine(tab1, 12.0, 1.0)
    assert linear == pytest.approx(2350, rel=0.03)
    assert printed.peak_rebound_force < 1400


def test_orifice_only_damper_follows_closed_form(tab1):
    """Relief valves and FD branch removed: quasi-static F(v) from Eq. 7 in both orifices."""
    params = tab1.replace(g_PVR=0.0, g_PVC=0.0, g_BVR=0.0, g_BVC=0.0)
    sim = Simulator({"variant": "conventional"})
    v = 0.05
    r = sim.run_sine(params, 0.5, v)
    rho, annulus, rod = params["rho"], params["A_p"] - params["A_pr"], params["A_pr"]
    piston_dp = rho / 2 * (annulus * v / (params["c_PVO"] * params["A_PVO"])) ** 2
    intake_dp = rho / 2 * (rod * v / (params["c_BVO"] * params["A_BVO"])) ** 2
    expected = annulus * piston_dp + rod * intake_dp  # rebound, at peak velocity
    assert r.peak_rebound_force == pytest.approx(expected, rel=0.01)


def test_smoothing_width_converges(tab1):
    forces = [
        Simulator({"smoothing": w}).run_sine(tab1, 6.0, 0.05).peak_rebound_force
        for w in (1e-2, 1e-3, 1e-4)
    ]
    assert abs(forces[1] - forces[2]) < abs(forces[0] - forces[1])
    assert abs(forces[1] - forces[2]) < 0.5


def test_cvodes_and_idas_agree(tab1):
    """The two SUNDIALS references themselves (not the compiled default) give one sine test."""
    results = {}
    for integrator, interface in (("cvodes", "CvodesInterface"), ("idas", "IdasInterface")):
        simulator = Simulator(settings=SimulationSettings(integrator=integrator))
        assert not simulator._compiled
        assert "_sine_integrator" not in simulator.__dict__  # built on first use, below
        results[integrator] = simulator.run_sine(tab1, 8.0, 0.25)
        assert simulator._sine_integrator.class_name() == interface  # what run_sine used
    a, b = results["cvodes"], results["idas"]
    assert a.peak_rebound_force == pytest.approx(b.peak_rebound_force, abs=1.0)
    assert a.peak_compression_force == pytest.approx(b.peak_compression_force, abs=1.0)
    assert 500 < a.peak_rebound_force < 5000  # a damper force, not two failures alike


def test_measured_sine_record_reproduces_sine_test(fd, tab1):
    f, v = 6.0, 0.25
    a = v / (2 * math.pi * f)
    t = np.arange(0, 3 / f, 1e-3)
    measured = fd.run_measured(tab1, t, a * np.sin(2 * math.pi * f * t), frequency=f)
    sine = fd.run_sine(tab1, f, v)
    # 1 kHz samples hit the peak within 1 - cos(pi/167) = 1.8e-4 of it (167 samples a cycle);
    # the velocity within each sample is that of the displacement's cubic Hermite interpolant.
    # Measured 4e-5 and 6e-5; a velocity delayed by half a sample would be off by percent.
    assert measured.peak_rebound_force == pytest.approx(sine.peak_rebound_force, rel=2e-4)
    assert measured.peak_compression_force == pytest.approx(sine.peak_compression_force, rel=2e-4)


def test_measured_input_beyond_stroke_is_refused(fd, tab1):
    t = np.linspace(0, 1, 1001)
    with pytest.raises(StrokeError):
        fd.run_measured(tab1, t, 0.08 * np.sin(2 * math.pi * t))


# The compiled Radau simulation (default) against CVODES at rtol 1e-10 / atol 1e-12 -------------

TIGHT = SimulationSettings(integrator="cvodes", rtol=1e-10, atol=1e-12, max_num_steps=10**6)


@pytest.fixture(scope="module")
def tight() -> Simulator:
    return Simulator(settings=TIGHT)


def test_default_simulator_is_compiled_and_cvodes_stays_available(fd, tight):
    assert fd._compiled
    assert not tight._compiled
    with pytest.raises(ConfigError, match="integrator"):
        SimulationSettings(integrator="lsoda").validate()
    with pytest.raises(ConfigError, match="sine_stages"):
        SimulationSettings(sine_stages=4).validate()


@pytest.mark.parametrize(("frequency", "velocity"), [(12.0, 0.5), (1.0, 0.15), (15.0, 0.05)])
def test_compiled_sine_test_matches_tight_cvodes(fd, tight, tab1, frequency, velocity):
    """Analytic sine at the stage times, 2 elements per output point: within 0.01 N (the
    plan's worst run, 12 Hz / 0.5 m/s, is 1e-3 N off; 1 element per point is 0.1 N off)."""
    compiled = fd.run_sine(tab1, frequency, velocity)
    reference = tight.run_sine(tab1, frequency, velocity)
    assert compiled.cycles == reference.cycles
    assert compiled.peak_rebound_force == pytest.approx(reference.peak_rebound_force, abs=0.01)
    assert compiled.peak_compression_force == pytest.approx(
        reference.peak_compression_force, abs=0.01
    )
    np.testing.assert_allclose(compiled.force, reference.force, atol=0.3)


@pytest.mark.parametrize(("frequency", "velocity"), [(12.0, 0.5), (15.0, 0.05)])
def test_order_5_sine_test_with_error_control_matches_tight_cvodes(tight, tab1, frequency,
                                                                  velocity):  # fmt: skip
    """3 stages, RADAU5's estimate at the default 3e-6 (1.7e-4 N off on the representative
    runs): within 0.01 N, every element converged and some rejected by the estimate."""
    order5 = Simulator(settings=SimulationSettings(sine_stages=3))
    compiled = order5.run_sine(tab1, frequency, velocity)
    reference = tight.run_sine(tab1, frequency, velocity)
    assert order5._sine_map.stages == 3 and order5._sine_map.stats["elements"] > 0
    assert compiled.cycles == reference.cycles
    assert compiled.peak_rebound_force == pytest.approx(reference.peak_rebound_force, abs=0.01)
    assert compiled.peak_compression_force == pytest.approx(
        reference.peak_compression_force, abs=0.01
    )
    np.testing.assert_allclose(compiled.force, reference.force, atol=0.3)


def test_compiled_plan_equals_its_runs_one_by_one(fd, tab3_results, tab1):
    """run_plan shares the runs out on threads; each result is the run's own."""
    for entry in tab3_results[::23]:
        if entry.result is None:
            continue
        alone = fd.run_sine(tab1, entry.run.frequency, entry.run.peak_velocity)
        np.testing.assert_array_equal(alone.force, entry.result.force)


def record(run: SineRun, rate: float, cycles: int = 2):
    t = np.arange(0.0, cycles / run.frequency + 0.5 / rate, 1.0 / rate)
    return t, run.amplitude * np.sin(2 * math.pi * run.frequency * t)


@pytest.mark.parametrize("run", [SineRun(14.0, 0.5), SineRun(4.0, 0.25)], ids=str)
def test_compiled_measured_input_matches_tight_cvodes_on_peaks(tab1, run):
    """1 kHz record with its periodic pre-roll, 3 elements per sample: peaks within 0.5 N of
    CVODES 1e-10 (Tab. 3 plan: worst 0.36 N at 14 Hz / 0.5 m/s; 2 elements gave 0.70 N).
    Both pre-rolls settle to 0.01 N here: with the default 0.5 N the two could stop a cycle
    apart and differ by that much for a reason that is not integration error."""
    settled = {"steady_tolerance": 0.01, "max_cycles": 200}
    compiled_sim = Simulator(settings=SimulationSettings(**settled))
    reference_sim = Simulator(settings=replace(TIGHT, **settled))
    t, x = record(run, 1000.0, cycles=1)
    compiled = compiled_sim.run_measured(tab1, t, x, frequency=run.frequency)
    reference = reference_sim.run_measured(tab1, t, x, frequency=run.frequency)
    assert compiled.peak_rebound_force == pytest.approx(reference.peak_rebound_force, abs=0.5)
    assert compiled.peak_compression_force == pytest.approx(
        reference.peak_compression_force, abs=0.5
    )
    scale = np.max(np.abs(reference.force))
    assert np.max(np.abs(compiled.force - reference.force)) < 0.005 * scale


def test_measured_input_elements_follow_the_sampling_rate(fd):
    """Elements of at most 1/3 ms: 3 per sample at 1 kHz, 2 at 2 kHz, 1 at 3 kHz and above."""
    assert [fd._sample_map(1.0 / rate).elements for rate in (1000, 2000, 3000, 10000)] == [
        3, 2, 1, 1,
    ]  # fmt: skip


def test_element_without_a_root_is_refined_not_failed(tab1):
    """With Eq. 13 as printed, 2 Hz / 0.5 m/s has output steps over which no Radau root exists
    (the fit's Newton fails there); the compiled run halves those steps and agrees with CVODES."""
    compiled_sim = Simulator({"fd_opening": "printed"})
    compiled = compiled_sim.run_sine(tab1, 2.0, 0.5)
    reference = Simulator({"fd_opening": "printed"}, TIGHT).run_sine(tab1, 2.0, 0.5)
    assert compiled_sim._sine_map.stats["refined_elements"] > 0
    assert compiled.peak_rebound_force == pytest.approx(reference.peak_rebound_force, abs=0.05)
    assert compiled.peak_compression_force == pytest.approx(
        reference.peak_compression_force, abs=0.05
    )


def test_non_converging_measured_input_raises(fd, tab1):
    t = np.linspace(0.0, 0.1, 101)
    x = 0.01 * np.sin(2 * math.pi * 10 * t)
    x[50] = np.nan  # a NaN velocity: no element converges from there on
    with pytest.raises(SimulationError, match="did not converge"):
        fd.run_measured(tab1, t, x)


def test_a_record_shorter_than_a_cycle_pre_rolls_only_its_own_samples(tab1):
    """The pre-roll repeats at most the record's own sample intervals: reading one past the
    inputs (a record 0.4 ms short of a full cycle) gave a result that depended on the memory
    after them (a gas volume of 640 cm³ in some runs). The compiled map refuses a longer one."""
    from fdident.compiled import SampleMap
    from fdident.simulate import cycle_samples, sample_inputs

    t = np.arange(0.0, 1 / 14 + 0.5e-3, 1e-3)  # 71 intervals, the cycle is 71.4 ms
    assert cycle_samples(t, 14.0) == t.size - 1
    x = 0.5 / (2 * math.pi * 14) * np.sin(2 * math.pi * 14 * t)
    model = Simulator().model
    sample_map = SampleMap(model, elements=3)
    inputs = sample_inputs(t, x)
    with pytest.raises(ValueError, match="pre-roll of 72 samples from a record of 71"):
        sample_map.run(model.initial_state(tab1), inputs, tab1.vector(), n_cycle=72)
