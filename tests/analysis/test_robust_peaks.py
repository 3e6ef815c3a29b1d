"""Honest peaks for Eq. 24: at the exact synthetic truth, δ drops to the noise floor."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from fdident.analysis.metrics import (
    compare_run,
    harmonic_count,
    noise_floor,
    peak_forces,
    periodic_window,
    phase_average,
    robust_peak_forces,
    series_peaks,
)
from fdident.analysis.report import floor_frame, heatmap_report
from fdident.commands.common import measured_run_simulator
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.rig.signals import last_cycle_slice
from fdident.simulate import Simulator
from fdident.synth import synthesize

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_phase_average_of_a_noisy_sine_with_offset():
    rng = np.random.default_rng(1)
    time = np.arange(0, 2.0, 1e-3)  # 2 cycles at 1 Hz; 3.7 Hz: not a whole number of samples
    for frequency in (1.0, 3.7):
        clean = 1000 * np.sin(2 * np.pi * frequency * time) + 200 * np.sin(
            4 * np.pi * frequency * time
        )
        force = clean + 12.0 + rng.normal(0, 10.0, time.size)
        rebound, compression = robust_peak_forces(time, force, frequency, offset=12.0)
        raw = peak_forces(force)
        assert rebound == pytest.approx(clean.max(), abs=6.0)
        assert compression == pytest.approx(-clean.min(), abs=6.0)
        assert raw[0] - 12.0 > clean.max() + 10.0  # the raw maximum is biased upward
        phase, curve = phase_average(time, force - 12.0, frequency)
        assert phase.size == curve.size and np.argmax(curve) != 0
    series = SimpleNamespace(time=time, force=force, displacement=time, velocity=time)
    assert series_peaks(series, 3.7, "raw", offset=12.0)[0] == pytest.approx(
        peak_forces(force[-271:])[0] - 12.0, abs=1e-9
    )
    with pytest.raises(ValueError, match="peak method"):
        series_peaks(series, 3.7, "median")


@pytest.fixture(scope="module")
def at_truth():
    """Fig. 9 set, the example plan's runs at 6 and 12 Hz and >= 0.15 m/s (those Eq. 24 is
    read on; 2 Hz at 10 kHz took most of the time), 1 % noise, against its own generating
    parameters."""
    params = load_parameters(CONFIGS / "paper_fig9_fit.yaml")
    plan = TestPlan.grid([6.0, 12.0], [0.15, 0.5], name="example, 6 and 12 Hz")
    simulate = measured_run_simulator(Simulator(), params)
    out = {}
    for rate in (1000.0, 10000.0):
        traces, _ = synthesize(params, plan, noise=0.01, seed=3, force_offset=5.0, sample_rate=rate)
        offsets = traces.metadata["force_offsets"]
        simulations = {run.name: simulate(run) for run in traces}
        out[rate] = (params, traces, simulations, offsets)
    return out


def _mean_delta(traces, simulations, offsets, peaks):
    rows = [
        compare_run(run, simulations[run.name], peaks=peaks, offset=offsets[run.name])
        for run in traces
        if run.peak_velocity >= 0.15
    ]
    return np.mean([r.delta_rebound for r in rows]), np.mean([r.delta_compression for r in rows])


@pytest.mark.slow
def test_delta_at_the_truth_drops_to_the_noise_floor(at_truth):
    floors = {}
    for rate, (_, traces, simulations, offsets) in at_truth.items():
        raw = _mean_delta(traces, simulations, offsets, "raw")
        robust = _mean_delta(traces, simulations, offsets, "robust")
        assert min(raw) > 1.0  # the raw maximum: ~1.5-4 %
        assert max(robust) < 0.75  # well under 1 %
        assert all(r < w / 2 for r, w in zip(robust, raw, strict=True))
        fast = [run for run in traces if run.peak_velocity >= 0.15]
        columns = ["floor_rebound [%]", "floor_compression [%]"]
        floors[rate] = {
            peaks: float(np.mean(floor_frame(fast, peaks)[columns].to_numpy()))
            for peaks in ("raw", "robust")
        }
        print(rate, "raw", raw, "robust", robust, "floors", floors[rate])
    # the raw floor grows with the sampling rate (more noisy samples near the peak) ...
    assert floors[10000.0]["raw"] > 1.2 * floors[1000.0]["raw"]
    # ... the robust one does not (more samples average out)
    assert floors[10000.0]["robust"] <= floors[1000.0]["robust"]
    assert floors[1000.0]["robust"] < floors[1000.0]["raw"] / 3


@pytest.mark.slow
def test_heatmap_report_prints_the_floor_and_takes_offsets(at_truth, tmp_path):
    params, traces, simulations, offsets = at_truth[1000.0]
    report = heatmap_report(
        traces, params, tmp_path / "out", lambda run: simulations[run.name], offsets=offsets
    )
    assert report.peaks == "robust"
    text = (tmp_path / "out" / "report.md").read_text()
    assert "noise floor of δ" in text and f"force offsets removed: {len(traces)} runs" in text
    assert len(traces) == 4
    errors = pd.read_csv(tmp_path / "out" / "errors.csv")
    fast = errors["peak_velocity [m/s]"] >= 0.15
    assert errors.loc[fast, "delta_rebound [%]"].mean() < 0.5
    raw = heatmap_report(
        traces, params, tmp_path / "raw", lambda run: simulations[run.name], peaks="raw"
    )
    assert raw.errors["delta_compression [%]"].mean() > errors["delta_compression [%]"].mean()
    assert noise_floor(traces[0].time, traces[0].force, traces[0].frequency, 0.0) == (0.0, 0.0)


@pytest.mark.parametrize("crank", [0.0, 0.25])
def test_a_plan_frequency_off_by_one_percent_gives_the_same_robust_peaks(crank):
    """The peaks of a record whose plan says 6 Hz while the rig ran at 6.06 Hz are those read
    at the true frequency within 0.2 % (read at the plan's they were up to 0.68 % off)."""
    from fdident.analysis.metrics import compare_run, robust_peak_forces
    from fdident.synth import RigArtefacts

    plan = TestPlan.grid([6.0], [0.5])
    rig = RigArtefacts(frequency_error=0.01, crank_ratio=crank, drift=1e-3)
    tab1 = load_parameters(CONFIGS / "paper_tab1.yaml")
    traces, _ = synthesize(tab1, plan, noise=0.01, displacement_noise=0.0, cycles=4,
                           sample_rate=300.0, seed=3, rig=rig)  # fmt: skip
    run = traces[0]
    true = robust_peak_forces(run.time, run.force, 6.06)
    plan_read = robust_peak_forces(run.time, run.force, 6.0)
    assert abs(plan_read[0] / true[0] - 1) > 0.002  # the plan's frequency would not do
    comparison = compare_run(run, run)
    assert comparison.measured_rebound == pytest.approx(true[0], rel=0.002)
    assert comparison.measured_compression == pytest.approx(true[1], rel=0.002)


def _basis(phase, harmonics):
    k = np.arange(1, harmonics + 1)
    return np.hstack([np.ones((phase.size, 1)), np.cos(np.outer(phase, k)),
                      np.sin(np.outer(phase, k))])  # fmt: skip


def _floor_draw_by_draw(time, force, frequency, sigma, method, draws=20, seed=0):
    """The noise floor as documented, one draw after another, each peak read on its own with
    numpy's SVD least squares: the reference for the batched :func:`noise_floor`."""
    time = np.asarray(time, dtype=float)
    per_period = 1.0 / (frequency * float(np.median(np.diff(time))))
    rows = periodic_window(time, frequency)
    count = harmonic_count(per_period, int(per_period // 2))
    basis = _basis(2 * np.pi * frequency * (time - time[rows][0]), count)
    coefficients, *_ = np.linalg.lstsq(basis[rows], force[rows], rcond=None)
    clean = basis @ coefficients

    def peaks(values):
        if method == "raw":
            cycle = values[last_cycle_slice(time, frequency)]
            return np.array([cycle.max(), -cycle.min()])
        window = periodic_window(time, frequency)
        small = _basis(2 * np.pi * frequency * (time[window] - time[window][0]), 12)
        c, *_ = np.linalg.lstsq(small, values[window], rcond=None)
        phase = np.linspace(0.0, 2 * np.pi, int(16 * np.ceil(per_period)), endpoint=False)
        curve = _basis(phase, 12) @ c
        return np.array([curve.max(), -curve.min()])

    rng = np.random.default_rng(seed)
    truth = peaks(clean)
    errors = [np.abs(truth - peaks(clean + rng.normal(0.0, sigma, time.size))) / truth * 100
              for _ in range(draws)]  # fmt: skip
    return np.mean(errors, axis=0)


@pytest.mark.parametrize("method", ["robust", "raw"])
@pytest.mark.parametrize("frequency", [1.0, 3.0, 14.0])  # 1000, 333.3 and 71.4 samples a period
def test_batched_noise_floor_equals_the_draw_by_draw_reading(frequency, method):
    time = np.arange(0.0, 2.0 / frequency + 0.5e-3, 1e-3)
    phase = 2 * np.pi * frequency * time
    force = 900 * np.sin(phase) + 150 * np.sin(3 * phase + 0.4) + 40 * np.cos(7 * phase)
    force = np.where(force > 0, force, 0.6 * force)  # a valve-like kink, every harmonic
    reference = _floor_draw_by_draw(time, force, frequency, 6.0, method)
    batched = noise_floor(time, force, frequency, 6.0, method)
    np.testing.assert_allclose(batched, reference, rtol=1e-9)
    assert min(batched) > 0.01  # the noise matters: the comparison is not of zeros


def test_periodic_least_squares_falls_back_to_the_svd_when_not_proven_well_conditioned():
    from fdident.analysis.metrics import _least_squares

    rng = np.random.default_rng(1)
    near_orthogonal = _basis(np.linspace(0, 4 * np.pi, 400, endpoint=False), 10)
    values = rng.normal(size=(400, 3))
    np.testing.assert_allclose(_least_squares(near_orthogonal, values),
                               np.linalg.lstsq(near_orthogonal, values, rcond=None)[0],
                               rtol=1e-12, atol=1e-14)  # fmt: skip
    # two nearly equal columns: the Gershgorin test fails, the SVD answers
    collinear = np.column_stack(
        [near_orthogonal[:, 1], near_orthogonal[:, 1] + 1e-9 * values[:, 0]]
    )
    svd, *_ = np.linalg.lstsq(collinear, values[:, 1], rcond=None)
    np.testing.assert_array_equal(_least_squares(collinear, values[:, 1]), svd)


def test_a_run_read_once_for_its_peaks_and_its_noise_floor_gives_the_same_numbers():
    """The report builds each run's robust reading once, for compare_run and noise_floor: the
    numbers of each building its own, bit for bit; a reading of another frequency or time
    grid is not used (the numbers stay those of the run's own)."""
    from dataclasses import asdict

    from fdident.analysis.metrics import PeriodicReading
    from fdident.rig.signals import run_frequency

    params = load_parameters(CONFIGS / "paper_fig9_fit.yaml")
    plan = TestPlan.grid([3.0], [0.25])
    traces, _ = synthesize(params, plan, noise=0.01, seed=5, force_offset=3.0, cycles=3)
    run = traces[0]
    force = np.asarray(run.force) * 1.01
    simulated = SimpleNamespace(time=run.time, displacement=run.displacement,
                                velocity=run.velocity, force=force)  # fmt: skip
    frequency = run_frequency(run)
    own = compare_run(run, simulated, offset=3.0)
    own_floor = noise_floor(run.time, run.force, frequency, 2.0)
    shared = PeriodicReading(run.time, frequency)
    wrong = PeriodicReading(run.time, frequency * 1.001)
    shorter = PeriodicReading(run.time[:-7], frequency)
    for reading in (shared, wrong, shorter):
        assert asdict(compare_run(run, simulated, offset=3.0, reading=reading)) == asdict(own)
        assert noise_floor(run.time, run.force, frequency, 2.0, reading=reading) == own_floor
    assert not wrong.reads(run.time, frequency) and not shorter.reads(run.time, frequency)
    assert shared.reads(run.time, frequency)
    # the wrong reading would have given other peaks: using it would show
    assert wrong.peaks(run.force, 3.0) != (own.measured_rebound, own.measured_compression)


def test_readings_of_one_plan_frequency_share_their_output_phases():
    """Two runs at nearly the same frequency (the cycles their displacements show differ by
    0.1 %) share the output phases and their basis: the same arrays, read-only, and the same
    numbers as the harmonic basis computed anew."""
    from fdident.analysis.metrics import PeriodicReading, harmonic_basis

    time = np.arange(2001) / 1000.0
    first, second = PeriodicReading(time, 3.0), PeriodicReading(time, 3.003)
    assert first.phase_basis is second.phase_basis and first.phase is second.phase
    assert not first.phase_basis.flags.writeable and not first.phase.flags.writeable
    points = int(16 * np.ceil(1000.0 / 3.0))
    phase = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    np.testing.assert_array_equal(first.phase, phase)
    np.testing.assert_array_equal(first.phase_basis,
                                  harmonic_basis(phase, harmonic_count(1000.0 / 3.0)))  # fmt: skip
    phase_out, _ = phase_average(time, np.sin(6 * np.pi * time), 3.0)
    phase_out[0] = 1.0  # the caller's own copy
    assert first.phase[0] == 0.0
