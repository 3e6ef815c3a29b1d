"""Each validation rule on in-memory runs: passes on a clean run, fails on the broken one."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.errors import (
    ClippedSignalError,
    NonFiniteError,
    SignalMismatchError,
    SignConventionError,
    StrokeError,
    TimeAxisError,
)
from fdident.rig.validate import (
    check_clipping,
    check_finite,
    check_plan,
    check_signs,
    check_time,
    validate_run,
)


def test_clean_run_passes_every_rule(sine_run):
    assert validate_run(sine_run(), stroke=0.1) == []


def test_finite_names_line_and_column():
    values = np.array([0.0, 1.0, np.nan, 3.0])
    with pytest.raises(NonFiniteError, match=r"line 7, column 'force \[N\]'"):
        check_finite({"force [N]": values}, file="f.csv", lines=[4, 5, 7, 8])


def test_time_rules():
    regular = np.arange(100) * 0.01
    assert check_time(regular, file="f.csv") == []
    with pytest.raises(TimeAxisError, match="sample 5: time is not strictly increasing"):
        check_time(np.r_[regular[:5], regular[4], regular[6:]], file="f.csv")
    with pytest.raises(TimeAxisError, match="gap in sampling"):
        check_time(np.r_[regular[:50], regular[52:]], file="f.csv")
    jitter = regular + np.r_[0, 0.0003, np.zeros(98)]  # 3 % of the interval on one sample
    (warning,) = check_time(jitter, file="f.csv", run="r1")
    assert "jitter 3.0 %" in warning
    small = regular + np.r_[0, 0.00005, np.zeros(98)]  # 0.5 %: within tolerance
    assert check_time(small, file="f.csv") == []


def test_frequency_tolerance_is_five_percent(sine_run):
    run = sine_run(cycles=8)
    with pytest.raises(SignalMismatchError, match="plan frequency 2.12 Hz"):
        check_plan(run.__class__(**{**vars(run), "frequency": 2.12}))
    assert check_plan(run.__class__(**{**vars(run), "frequency": 2.08})) == []  # 4 %: accepted


def test_amplitude_tolerance_is_fifteen_percent(sine_run):
    run = sine_run()
    assert check_plan(run.__class__(**{**vars(run), "amplitude": run.amplitude * 1.14})) == []
    with pytest.raises(SignalMismatchError, match="tolerance 15 %"):
        check_plan(run.__class__(**{**vars(run), "amplitude": run.amplitude * 1.2}))


def test_rest_period_and_drift_are_tolerated(sine_run):
    run = sine_run(cycles=6)
    rest = run.time < 0.5
    displacement = np.where(rest, 0.0, run.displacement) + 0.3 * run.amplitude * run.time
    moved = run.__class__(**{**vars(run), "displacement": displacement})
    assert check_plan(moved) == []


def test_fewer_than_one_cycle(sine_run):
    with pytest.raises(SignalMismatchError, match="fewer than one full cycle"):
        check_plan(sine_run(cycles=0.9))


def test_stroke(sine_run):
    run = sine_run()
    assert check_plan(run, stroke=run.amplitude * 1.01) == []
    with pytest.raises(StrokeError, match="exceeds the stroke"):
        check_plan(run, stroke=run.amplitude * 0.99)


def test_peak_velocity_far_from_plan_warns(sine_run):
    run = sine_run()
    (warning,) = check_plan(run.__class__(**{**vars(run), "peak_velocity": 0.05}))
    assert "peak velocity" in warning


def test_signs(sine_run):
    run = sine_run()
    check_signs(run)  # raises or returns nothing; the whole validator must not warn either
    assert validate_run(run) == []
    with pytest.raises(SignConventionError, match="velocity"):
        check_signs(run.__class__(**{**vars(run), "velocity": -run.velocity}))
    with pytest.raises(SignConventionError, match="generates energy"):
        check_signs(run.__class__(**{**vars(run), "force": -run.force}))
    offset = run.__class__(**{**vars(run), "force": run.force - 500.0})  # static force is fine
    check_signs(offset)
    assert validate_run(offset) == []


def test_clipping(sine_run):
    run = sine_run(rate=1000.0)
    check_clipping(run)
    assert validate_run(run) == []
    limit = 0.9 * run.force.max()
    clipped = run.__class__(**{**vars(run), "force": np.minimum(run.force, limit)})
    with pytest.raises(ClippedSignalError, match="clipped at its maximum"):
        check_clipping(clipped)
    low = run.__class__(**{**vars(run), "force": np.maximum(run.force, -limit)})
    with pytest.raises(ClippedSignalError, match="minimum"):
        check_clipping(low)
