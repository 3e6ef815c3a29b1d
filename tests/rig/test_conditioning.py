"""Input conditioning chosen from the record (fdident.rig.conditioning).

The records are built in memory with a known motion, so that what the conditioning
leaves can be compared with the motion the force responded to.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fdident.errors import ConfigError, TraceError
from fdident.rig import Run, conditioning
from fdident.rig.conditioning import (
    AUTO,
    check_setting,
    clear_cache,
    condition_run,
    line_candidates,
    measured_frequency,
    periodic_lowpass,
    remove_lines,
    significant_harmonics,
)

DAMPING = 2000.0  # [N s/m], a linear damper for the force the rod's motion makes


def record(frequency=1.0, amplitude=0.017, rate=300.0, cycles=3, *, line=0.0,
           line_frequency=52.0, line_is_motion=False, crank=0.0, jitter=0.0,
           quantisation=0.0, noise=1.0, seed=0, velocity_lag=0.0):  # fmt: skip
    """A run whose force is DAMPING × the real velocity (+ noise [N]), and the real motion."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.arange(int(cycles * rate / frequency) + 1) * dt
    t = t + np.clip(rng.normal(0.0, jitter * dt, t.size), -0.45 * dt, 0.45 * dt)
    t -= t[0]

    def motion(time):
        theta = 2 * np.pi * frequency * time
        x = amplitude * np.sin(theta)
        if crank:
            x += amplitude / crank * (np.sqrt(1 - (crank * np.cos(theta)) ** 2) - 1)
        if line_is_motion:
            x += line * np.sin(2 * np.pi * line_frequency * time + 0.3)
        return x

    h = 1e-6
    real_velocity = (motion(t + h) - motion(t - h)) / (2 * h)
    force = DAMPING * real_velocity + rng.normal(0.0, noise, t.size)
    x = motion(t)
    if line and not line_is_motion:
        x = x + line * np.sin(2 * np.pi * line_frequency * t + 0.3)
    if quantisation:
        x = quantisation * np.round(x / quantisation)
    velocity = (motion(t - velocity_lag + h) - motion(t - velocity_lag - h)) / (2 * h)
    run = Run("r", t, x, velocity, force, frequency, 2 * np.pi * frequency * amplitude,
              amplitude, "memory", velocity_derived=velocity_lag == 0.0)  # fmt: skip
    clean = motion(t) if not line_is_motion else motion(t)
    return run, clean


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def test_a_line_without_counterpart_is_removed_and_reported():
    run, clean = record(line=19e-6, quantisation=1.5e-6, jitter=0.02)
    auto = condition_run(run)
    removed = [line for line in auto.lines if line.removed]
    assert len(removed) == 1
    assert removed[0].frequency == pytest.approx(52.0, abs=0.05)
    assert removed[0].amplitude == pytest.approx(19e-6, rel=0.05)
    assert "52.00 Hz line of 19" in auto.describe()
    # What drives the model is the motion: the line, quantisation and jitter gone.
    inner = slice(30, -30)
    assert rms((auto.displacement - clean)[inner]) < 1.0e-6
    # The former fixed 100 Hz low-pass lets the line through.
    fixed = condition_run(run, 100.0)
    assert fixed.lines == () and fixed.cutoff == 100.0
    assert rms((fixed.displacement - clean)[inner]) > 10e-6


def test_a_line_the_force_responded_to_is_kept_and_passed():
    run, clean = record(line=19e-6, line_is_motion=True)
    auto = condition_run(run)
    assert not any(line.removed for line in auto.lines)
    assert auto.cutoff >= 100.0  # twice the kept line's frequency
    inner = slice(30, -30)
    assert rms((auto.displacement - clean)[inner]) < 2.0e-6


def test_the_cutoff_follows_the_tests_own_harmonics():
    sine = condition_run(record(frequency=2.0, amplitude=0.01, rate=1000.0)[0])
    assert sine.harmonics == 1
    assert sine.cutoff == pytest.approx(4 * 2.0, rel=1e-3)
    run, clean = record(frequency=2.0, amplitude=0.04, rate=1000.0, crank=0.25)
    crank = condition_run(run)
    assert crank.harmonics >= 2
    assert crank.cutoff >= 2 * 2 * crank.harmonics * 0.999
    # The slider crank's 2nd harmonic (λ/4 of the stroke) passes unchanged.
    assert rms((crank.displacement - clean)[100:-100]) < 1e-4 * 0.04


def test_jittered_time_stamps_are_conditioned_on_their_own_times():
    run, clean = record(frequency=6.0, amplitude=0.01, jitter=0.02, noise=0.0)
    auto = condition_run(run)
    inner = slice(20, -20)
    assert rms((auto.displacement - clean)[inner]) < 2e-4 * 0.01
    # Filtering the jittered samples as if uniform moves each by its timing error.
    from fdident.simulate import filter_displacement

    naive = filter_displacement(run.time, np.asarray(run.displacement), auto.cutoff)
    assert rms((naive - clean)[inner]) > 5 * rms((auto.displacement - clean)[inner])


def test_a_velocity_column_is_named_and_its_lag_measured():
    run, _ = record(frequency=2.0, amplitude=0.01, rate=1000.0, velocity_lag=2e-3)
    note = condition_run(run).drive
    assert "not the record's velocity column" in note
    lag = float(note.split("lags dx/dt by ")[1].split(" ms")[0])
    assert lag == pytest.approx(2.0, abs=0.1)
    derived, _ = record(frequency=2.0, amplitude=0.01, rate=1000.0)
    assert "no velocity column" in condition_run(derived).drive


def test_the_measured_frequency_not_the_plans():
    run, _ = record(frequency=2.02, amplitude=0.01, rate=1000.0, cycles=5)
    planned = Run(run.name, run.time, run.displacement, run.velocity, run.force, 2.0,
                  run.peak_velocity, run.amplitude, run.source, True)  # fmt: skip
    assert condition_run(planned).frequency == pytest.approx(2.02, rel=2e-3)


def test_settings_are_checked():
    assert check_setting("auto") == AUTO and check_setting("AUTO") == AUTO
    assert check_setting(15) == 15.0 and check_setting("0") == 0.0
    for bad in ("fast", -1.0, float("nan"), None):
        with pytest.raises(ConfigError, match="input_cutoff"):
            check_setting(bad)


def test_a_record_shorter_than_a_cycle_or_without_motion_is_refused():
    short, _ = record(frequency=1.0, cycles=0.8)
    with pytest.raises(TraceError, match="shorter than one cycle"):
        condition_run(short)
    run, _ = record(frequency=1.0, cycles=3)
    still = Run(run.name, run.time, np.full(run.time.size, 0.001), run.velocity, run.force,
                1.0, run.peak_velocity, run.amplitude, run.source, True)  # fmt: skip
    with pytest.raises(TraceError, match="no motion at the plan frequency"):
        condition_run(still)
    wrong = Run(run.name, run.time, run.displacement, run.velocity, run.force, 3.0,
                run.peak_velocity, run.amplitude, run.source, True)  # fmt: skip
    with pytest.raises(TraceError, match="no motion at the plan frequency"):
        condition_run(wrong)


# Each record conditioned once, with the numbers of conditioning it fit by fit --------------
#
# condition_run builds one harmonic basis per record for all its least-squares fits, finds
# line candidates for every bin at once, and remembers what it returned by the record's
# content. Each must leave every number as it was: the references are the per-fit path (a
# basis per fit, the public functions) and the bin-by-bin search.

CASES = {
    "clean": {},
    "line removed": {"line": 19e-6, "quantisation": 1.5e-6},
    "line removed, jittered stamps": {"line": 19e-6, "jitter": 0.02},
    "line kept (real motion)": {"line": 19e-6, "line_is_motion": True, "line_frequency": 13.0},
    "velocity column": {"velocity_lag": 0.004, "crank": 0.25},
    "fast test, 1 kHz": {"frequency": 12.0, "rate": 1000.0, "cycles": 8, "line": 20e-6},
    "slow test, short windows": {"frequency": 0.5, "rate": 100.0, "cycles": 4},
}


@pytest.fixture
def fresh_cache():
    clear_cache()
    yield
    clear_cache()


def _bin_by_bin_candidates(time, x, frequency):
    """The line search one spectral bin after another (each window's median on its own)."""
    c = conditioning
    n_harmonics = min(c._harmonic_count(time, frequency), 2 * c.PROTECTED_HARMONICS)
    coefficients, design = c._fit(time, x, [k * frequency for k in range(1, n_harmonics + 1)])
    grid, xu = c._uniform(time, x - c._apply(design, coefficients))
    n = xu.size
    rate = (n - 1) / (grid[-1] - grid[0])
    spectrum = np.abs(np.fft.rfft(xu * np.hanning(n)))
    freqs = np.fft.rfftfreq(n, 1.0 / rate)
    bin_width = freqs[1]
    half = max(8, int(c.LINE_WINDOW / bin_width))
    found = []
    for i in range(2, spectrum.size - 2):
        f = freqs[i]
        if f < 1.5 * frequency or f > 0.48 * rate:
            continue
        if spectrum[i] < spectrum[i - 1] or spectrum[i] < spectrum[i + 1]:
            continue
        k = round(f / frequency)
        if 1 <= k <= c.PROTECTED_HARMONICS and abs(f - k * frequency) <= 0.5 * bin_width:
            continue
        window = spectrum[max(0, i - half) : i + half + 1]
        if spectrum[i] >= c.LINE_PROMINENCE * float(np.median(window)):
            found.append((spectrum[i], f))
    return [f for _, f in sorted(found, reverse=True)[: c.MAX_LINES]]


def _per_fit_conditioning(run):
    """The auto conditioning from the public functions, each fit with its own basis."""
    time, x = np.asarray(run.time, dtype=float), np.asarray(run.displacement, dtype=float)
    frequency = measured_frequency(run)
    x_lines, lines = remove_lines(time, x, np.asarray(run.force, dtype=float), frequency)
    harmonics = significant_harmonics(time, x_lines, frequency)
    rate = 1.0 / float(np.median(np.diff(time)))
    kept = [line.frequency for line in lines if not line.removed]
    c = conditioning
    cutoff = min(max(c.CUTOFF_PER_HARMONIC * harmonics * frequency,
                     c.MIN_CUTOFF_HARMONICS * frequency,
                     c.CUTOFF_PER_HARMONIC * max(kept, default=0.0)),
                 c.MAX_CUTOFF_RATE * rate)  # fmt: skip
    x_out = periodic_lowpass(time, x_lines, frequency, cutoff)
    return x_out, cutoff, lines, harmonics, c._drive_note(run, time, x_out, frequency)


@pytest.mark.parametrize("case", CASES)
def test_line_candidates_are_the_bin_by_bin_search(case, fresh_cache):
    run, _ = record(**CASES[case])
    time, x = np.asarray(run.time), np.asarray(run.displacement)
    frequency = measured_frequency(run)
    expected = _bin_by_bin_candidates(time, x, frequency)
    assert line_candidates(time, x, frequency) == expected
    if CASES[case].get("line"):
        assert expected, "a record with a line shows a candidate"


@pytest.mark.parametrize("seed", range(4))
def test_every_window_median_is_the_bin_by_bin_one(seed, monkeypatch):
    """With a low prominence and no limit on their number, hundreds of peaks of a noisy
    spectrum are candidates, many at the threshold and near both ends: the same ones."""
    monkeypatch.setattr(conditioning, "LINE_PROMINENCE", 1.2)
    monkeypatch.setattr(conditioning, "MAX_LINES", 100_000)
    run, _ = record(frequency=2.0, rate=200.0 + 50 * seed, cycles=5, seed=seed)
    rng = np.random.default_rng(seed)
    x = np.asarray(run.displacement) + rng.normal(0.0, 2e-6, run.time.size)
    time = np.asarray(run.time)
    expected = _bin_by_bin_candidates(time, x, 2.0)
    assert len(expected) > 20
    assert line_candidates(time, x, 2.0) == expected


@pytest.mark.parametrize("case", CASES)
def test_one_basis_per_record_gives_the_per_fit_numbers_exactly(case, fresh_cache):
    run, _ = record(**CASES[case])
    x_out, cutoff, lines, harmonics, drive = _per_fit_conditioning(run)
    conditioned = condition_run(run)
    assert np.array_equal(conditioned.displacement, x_out)  # bit for bit
    assert (conditioned.cutoff, conditioned.harmonics, conditioned.drive) == (
        cutoff, harmonics, drive)  # fmt: skip
    assert conditioned.lines == tuple(lines)
    if CASES[case].get("quantisation"):
        assert any(line.removed for line in lines)
    if CASES[case].get("line_is_motion"):
        assert lines and not any(line.removed for line in lines)


def test_a_record_is_conditioned_once_and_a_changed_one_anew(conditioning_calls, fresh_cache):
    calls = conditioning_calls
    run, _ = record(line=19e-6)
    first = condition_run(run)
    copy = replace(run, time=np.array(run.time), force=np.array(run.force))  # same content
    assert condition_run(copy) is first and condition_run(run, "auto") is first
    assert calls == ["r"]
    force = np.array(run.force)
    force[100] += 1e-9  # one sample of one channel
    changed = condition_run(replace(run, force=force))
    assert changed is not first and calls == ["r", "r"]
    assert condition_run(run, 15.0).cutoff == 15.0 and calls == ["r", "r", "r"]
    renamed = condition_run(replace(run, name="s"))  # errors name the run: its own entry
    assert renamed is not first and np.array_equal(renamed.displacement, first.displacement)


def test_what_is_shared_cannot_be_changed(fresh_cache):
    run, _ = record()
    for setting in (AUTO, 0.0, 20.0):
        conditioned = condition_run(run, setting)
        with pytest.raises(ValueError, match="read-only"):
            conditioned.displacement[0] = 1.0


def test_the_cache_holds_at_most_its_samples(monkeypatch, conditioning_calls, fresh_cache):
    monkeypatch.setattr(conditioning, "CACHE_SAMPLES", 2500)
    calls = conditioning_calls
    runs = [record(seed=seed)[0] for seed in range(3)]  # 901 samples each
    for run in runs:
        condition_run(run)
    assert len(conditioning._CACHE) == 2
    condition_run(runs[2])
    condition_run(runs[0])  # the oldest was forgotten
    assert len(calls) == 4
    assert math.isclose(sum(c.displacement.size for c in conditioning._CACHE.values()), 1802)
