"""The report path of ``fdident fit``: its heatmap report drives the model with the inputs the
fit conditioned (each record conditioned once in the whole command)."""

from __future__ import annotations

import os
from pathlib import Path

from fdident.cli import main
from fdident.rig import conditioning, read_measurements

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "measurements" / "example-fd-damper"


def test_the_fits_heatmap_report_conditions_no_record_again(tmp_path, conditioning_calls):
    conditioning.clear_cache()
    calls = conditioning_calls
    out = tmp_path / "fit"
    assert main(["fit", str(DATA), "--params", str(ROOT / "configs" / "example_fit_start.yaml"),
                 "--free", "A_PVO", "--out", str(out), "--quiet"]) == 0  # fmt: skip
    names = sorted(read_measurements(DATA).names)
    assert sorted(calls) == names  # the fit's set-up, once per record; the report none
    report = (out / "heatmap" / "report.md").read_text(encoding="utf-8")
    section = report.split("## Input conditioning", 1)[1]
    assert all(f"- {name}: auto: low-pass" in section for name in names)
    conditioning.clear_cache()


def test_the_fitted_traces_are_written_as_pandas_writes_them(tmp_path):
    import numpy as np
    import pandas as pd

    from fdident.commands.fit import write_float_csv

    rng = np.random.default_rng(4)
    values = rng.normal(0.0, 1.0, (500, 4)) * np.array([1e-3, 1.0, 1e4, 1e-12])
    values[0] = [0.0, -0.0, 1e20, -5e-300]
    frames = {
        "floats": pd.DataFrame(values, columns=["time [s]", "displacement [mm]",
                                                "measured_force [N]", "fitted_force [N]"]),
        "empty": pd.DataFrame(np.zeros((0, 2)), columns=["a", "b"]),
        "with NaN": pd.DataFrame({"a": [1.0, np.nan], "b": [2.0, 3.0]}),  # pandas' own path
        "integers": pd.DataFrame({"a": [1, 2], "b": [0.5, 1.5]}),
        "quoted name": pd.DataFrame({"a,b": [1.0], 'say "x"': [2.0]}),
    }  # fmt: skip
    for name, frame in frames.items():
        ours, theirs = tmp_path / f"{name}.ours.csv", tmp_path / f"{name}.pandas.csv"
        write_float_csv(frame, ours)
        frame.to_csv(theirs, index=False, float_format="%.8g")
        assert ours.read_bytes() == theirs.read_bytes(), name


def test_the_fits_side_workers_write_the_report_drawn_in_process(tmp_path, monkeypatch):
    """The fit's side workers (one forked at its start, which reads the noise floor while the
    fit sets up, and one added after the solve, its idle threads ended) draw the fit's
    heatmap report byte for byte as the fit's process draws it alone."""
    from fdident.analysis import report, workers

    seen, draw = [], report.heatmap_report

    def counted(*args, **kwargs):
        side = kwargs.get("workers")
        seen.append(None if side is None else (side.count, side.floor is not None))
        return draw(*args, **kwargs)

    monkeypatch.setattr(report, "heatmap_report", counted)
    argv = ["fit", str(DATA), "--params", str(ROOT / "configs" / "example_fit_start.yaml"),
            "--free", "A_PVO", "--quiet", "--out"]  # fmt: skip
    assert main([*argv, str(tmp_path / "side")]) == 0
    monkeypatch.setattr(workers, "can_fork", lambda: False)
    assert main([*argv, str(tmp_path / "here")]) == 0
    forks = not os.environ.get("PYTEST_XDIST_WORKER")  # its worker runs execnet's threads
    # forked: the start's worker with the floor and the one added; else the report's own
    assert seen == [(2, True) if forks else None, None]
    files = sorted(p.name for p in (tmp_path / "here" / "heatmap").iterdir())
    assert files == sorted(report.REPORT_FILES)
    for name in files:
        side, here = (tmp_path / tree / "heatmap" / name for tree in ("side", "here"))
        assert side.read_bytes() == here.read_bytes(), name


class _FakeSide:
    """Side workers that record what they were handed (nothing forked)."""

    count = 1

    def __init__(self):
        self.first, self.tasks = [], []

    def add(self, task):
        self.tasks.append(task)
        self.first.append(len(self.first) + 100)
        return len(self.first) - 1

    def result(self, ticket):
        return {"ticket": ticket}


def test_the_report_takes_the_runs_simulated_beside_only_for_its_parameters(monkeypatch):
    """The fit's report uses the runs simulated beside its covariance only when they were
    simulated with the parameters, model options and input conditioning it reports (bit for
    bit); with any of them different it simulates its runs itself."""
    from dataclasses import replace

    import numpy as np

    from fdident.analysis.report import simulate_records
    from fdident.commands.fit import _ReportBeside
    from fdident.identify import radau
    from fdident.identify.solve import FitSettings
    from fdident.parameters import ParameterSet

    monkeypatch.setattr(radau, "stop_threads", lambda: None)
    traces = read_measurements(DATA)
    settings = FitSettings()
    fitted = ParameterSet.default().replace(A_PVO=1.234e-6)
    side = _FakeSide()
    beside = _ReportBeside(side, traces, settings)
    beside.start(fitted)
    assert side.tasks[0][0] is simulate_records and side.tasks[0][1][1] is traces
    assert beside.simulations(fitted, settings) == {"ticket": 100}
    assert beside.simulations(ParameterSet(dict(fitted)), settings) == {"ticket": 100}
    off_by_one_bit = fitted.replace(A_PVO=float(np.nextafter(1.234e-6, 1.0)))
    assert beside.simulations(off_by_one_bit, settings) is None
    other_cutoff = replace(settings, input_cutoff=40.0)
    assert beside.simulations(fitted, other_cutoff) is None
    assert _ReportBeside(_FakeSide(), traces, settings).simulations(fitted, settings) is None


def test_with_simulations_returns_those_given_and_conditions_every_run():
    from fdident.analysis.report import with_simulations

    traces = read_measurements(DATA)
    names = list(traces.names)
    simulated, conditioned = [], {}

    def simulate_run(run):  # as measured_run_simulator's: conditioned, then simulated
        condition(run)
        simulated.append(run.name)
        return f"simulated {run.name}"

    def condition(run):
        conditioned[run.name] = f"conditioned {run.name}"
        return conditioned[run.name]

    simulate_run.conditioning, simulate_run.conditioned = conditioned, condition
    given = {name: f"beside {name}" for name in names[1:]}
    simulate = with_simulations(simulate_run, given)
    out = [simulate(run) for run in traces]
    assert out == [f"simulated {names[0]}", *(f"beside {n}" for n in names[1:])]
    assert simulated == [names[0]]
    assert sorted(simulate.conditioning) == sorted(names) == sorted(conditioned)
