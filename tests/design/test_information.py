"""Information of a sine test: its sensitivities against finite differences of the simulator,
and the noise model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdident.design.information import (
    PERIODIC_TOLERANCE,
    NoiseModel,
    Sampling,
    SineTask,
    sine_information,
)
from fdident.simulate import SimulationSettings, Simulator

FREE = ("A_CO", "p_max", "p_PVR_crack")


def test_information_matches_finite_differences_of_the_simulated_periodic_cycle(fig9):
    # 12 Hz / 0.5 m/s opens the FD valve and the rebound relief valve of the Fig. 9 set. The
    # simulator (CVODES through the exact sine, independent of the fit's Radau map) is run to
    # its periodic cycle at ±1 % of each parameter; the central differences of its force give
    # G, and G^T G / n must match the design's information (offsets eliminated in both). At
    # 336 samples per cycle the map's held velocity per sample costs about 1 %.
    f, v, n = 12.0, 0.5, 336
    a = v / (2 * math.pi * f)
    task = SineTask(f, a, n, tuple(fig9.vector()), FREE, (), force_offset=True)
    info = sine_information(task)
    assert info.periodic_mismatch < PERIODIC_TOLERANCE
    settings = SimulationSettings(rtol=1e-10, atol=1e-12, points_per_cycle=n,
                                  steady_tolerance=1e-5, max_cycles=200)  # fmt: skip
    simulator = Simulator(settings=settings)
    step = 0.01  # in θ = ln p
    columns = []
    for name in FREE:
        forces = [
            simulator.run_sine(fig9.replace(**{name: fig9[name] * math.exp(s)}), f, v).force[1:]
            for s in (step, -step)
        ]
        columns.append((forces[0] - forces[1]) / (2 * step))
    g = np.column_stack(columns)
    g -= g.mean(axis=0)
    reference = g.T @ g / n
    scale = np.sqrt(np.outer(np.diag(reference), np.diag(reference)))
    assert np.max(np.abs(info.per_sample - reference) / scale) < 0.02
    peak = np.max(np.abs(simulator.run_sine(fig9, f, v).force))
    assert info.peak_force == pytest.approx(peak, rel=0.01)


def test_without_the_offset_the_mean_force_sensitivity_counts(fig9):
    task = dict(frequency=6.0, amplitude=0.2 / (2 * math.pi * 6.0), cycle_samples=167,
                parameters=tuple(fig9.vector()), free=FREE, options=())  # fmt: skip
    with_offset = sine_information(SineTask(**task, force_offset=True)).per_sample
    without = sine_information(SineTask(**task, force_offset=False)).per_sample
    # eliminating a nuisance parameter can only lose information: without - with is PSD
    assert np.min(np.linalg.eigvalsh(without - with_offset)) > -1e-9 * np.trace(without)
    assert np.trace(without) > np.trace(with_offset)


def test_recorded_samples_follow_the_fit_burn_in_and_stride():
    s = Sampling(sample_rate=1000.0, cycles=2.0)
    assert s.record_samples(10.0) == 201
    assert s.residual_samples(10.0) == 201 - 21  # first interval (20 samples) is burn-in
    strided = Sampling(1000.0, 2.0, samples_per_cycle=50)
    assert strided.residual_samples(1.0) == len(range(21, 2001, 20))


def test_noise_model_is_fitted_when_the_peaks_span_enough():
    peaks = np.array([100.0, 300.0, 1000.0, 2500.0])
    sigmas = 0.02 * peaks + 3.0
    model = NoiseModel.from_runs(peaks, sigmas)
    assert model.fraction == pytest.approx(0.02)
    assert model.floor == pytest.approx(3.0)
    narrow = NoiseModel.from_runs([100.0, 120.0, 150.0], [1.2, 1.3, 1.6])
    assert narrow.floor == 0.0
    assert narrow.fraction == pytest.approx(np.median([0.012, 1.3 / 120, 1.6 / 150]))
    assert NoiseModel(0.01, 1.0).sigma(2000.0) == pytest.approx(21.0)


@pytest.fixture(scope="module")
def fig9():
    from fdident.parameters import load_parameters
    from tests.conftest import CONFIGS

    return load_parameters(CONFIGS / "paper_fig9_fit.yaml")
