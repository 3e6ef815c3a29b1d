"""The heatmap report and the ``fdident heatmap`` command, with a fake simulator injected."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from fdident.analysis.report import REPORT_FILES, heatmap_report
from fdident.cli import main
from fdident.errors import ConfigError
from fdident.model.damper import ModelOptions
from fdident.parameters import ParameterSet, save_parameters
from fdident.rig import read_measurements

DATA = Path(__file__).parents[1] / "data"
GOOD = DATA / "good" / "minimal"


def fake_simulation(run, gain=0.8):
    return SimpleNamespace(
        time=run.time, displacement=run.displacement, velocity=run.velocity, force=gain * run.force
    )


def test_heatmap_report_writes_every_file(tmp_path):
    traces = read_measurements(GOOD)
    report = heatmap_report(traces, ParameterSet.default(), tmp_path / "out", fake_simulation)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(REPORT_FILES)
    errors = pd.read_csv(tmp_path / "out" / "errors.csv")
    assert errors.loc[0, "delta_rebound [%]"] == pytest.approx(20.0, rel=1e-4)
    assert errors.loc[0, "delta_compression [%]"] == pytest.approx(20.0, rel=1e-4)
    assert report.rebound_table.loc["Avg", "Avg"] == pytest.approx(20.0, rel=1e-4)
    assert "δ rebound" in (tmp_path / "out" / "report.md").read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # staging folder removed


def test_failed_simulation_writes_nothing(tmp_path):
    def failing(run):
        raise ConfigError("simulator broke")

    with pytest.raises(ConfigError):
        heatmap_report(read_measurements(GOOD), ParameterSet.default(), tmp_path / "out", failing)
    assert list(tmp_path.iterdir()) == []


class FakeSimulator:
    """Stands in for fdident.simulate.Simulator (same constructor and run_measured)."""

    options_seen: list = []

    def __init__(self, options=None, settings=None):
        FakeSimulator.options_seen.append(options)

    def run_measured(self, params, time, displacement, frequency=None, input_cutoff=None):
        return SimpleNamespace(
            time=time, displacement=displacement, velocity=0 * time + 1, force=0 * time + 1
        )


def test_cli_heatmap(tmp_path, monkeypatch, capsys):
    import fdident.simulate  # the command imports its simulator from here when it runs

    monkeypatch.setattr(fdident.simulate, "Simulator", FakeSimulator)
    params = save_parameters(ParameterSet.default(), tmp_path / "p.yaml")
    code = main(
        [
            "heatmap",
            str(GOOD),
            "--params",
            str(params),
            "--out",
            str(tmp_path / "o"),
            "--option",
            "variant=fd",
            "--option",
            "smoothing=1e-3",
        ]
    )
    assert code == 0
    assert FakeSimulator.options_seen[-1] == ModelOptions(variant="fd", smoothing=1e-3)
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted(REPORT_FILES)
    assert "1 runs" in capsys.readouterr().out
    report = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "## Input conditioning" in report and "auto: low-pass" in report
    code = main(["heatmap", str(GOOD), "--params", str(params), "--out", str(tmp_path / "f"),
                 "--input-cutoff", "15"])  # fmt: skip
    assert code == 0
    assert "fixed low-pass 15 Hz" in (tmp_path / "f" / "report.md").read_text(encoding="utf-8")
    code = main(["heatmap", str(GOOD), "--params", str(params), "--out", str(tmp_path / "x"),
                 "--input-cutoff", "fast"])  # fmt: skip
    assert code == 2 and not (tmp_path / "x").exists()


def test_cli_heatmap_validation_error_is_one_line_and_writes_nothing(tmp_path, capsys):
    params = save_parameters(ParameterSet.default(), tmp_path / "p.yaml")
    bad = DATA / "bad" / "plan_frequency_doubled"
    code = main(["heatmap", str(bad), "--params", str(params), "--out", str(tmp_path / "o")])
    error = capsys.readouterr().err
    assert code == 2
    assert error.count("\n") == 1 and "plan frequency 4 Hz" in error
    assert not (tmp_path / "o").exists()


def test_heatmap_report_with_the_real_simulator(tmp_path):
    from fdident.simulate import SimulationSettings, Simulator  # an import error fails here

    params = ParameterSet.default()
    simulator = Simulator(settings=SimulationSettings())
    report = heatmap_report(
        read_measurements(GOOD),
        params,
        tmp_path / "out",
        lambda run: simulator.run_measured(params, run.time, run.displacement, run.frequency),
    )
    simulated = report.errors.loc[0, "simulated_rebound [N]"]
    assert 0 < simulated < 5000  # a damper force, rebound positive
    assert report.errors.loc[0, "simulated_energy [J]"] > 0  # passive: dissipates


def test_loops_are_the_last_whole_cycle_the_displacement_shows():
    """A record whose plan frequency is far off (the rig ran at 0.95 of it, drifting): the
    loop spans the whole stroke and closes on itself."""
    from fdident.analysis.report import loop_cycle
    from fdident.rig import Run

    t = np.arange(0, 4.3, 1 / 300)
    x = 0.0185 * np.sin(2 * np.pi * 0.95 * t) + 0.0015 + 2e-4 * t
    v = np.gradient(x, t)
    run = Run("r", t, x, v, 2000 * v, 1.0, 0.11, 0.0185, "memory", True)
    cycle = loop_cycle(run, run)
    assert cycle.frequency == pytest.approx(0.95, rel=2e-3)
    # The whole stroke, less the drift between the crest and the trough half a cycle later.
    assert np.ptp(cycle.displacement) == pytest.approx(2 * 0.0185 - 2e-4 / 0.95 / 2, rel=1e-3)
    # Closes within the drift over the cycle and one sample's travel at the crossing.
    closure = 2e-4 / 0.95 + 2 * np.pi * 0.95 * 0.0185 / 300
    assert abs(cycle.displacement[-1] - cycle.displacement[0]) < closure
    assert cycle.time[-1] - cycle.time[0] == pytest.approx(1 / 0.95, abs=2 / 300)


def broken_falloff(path, **arguments):
    raise ConfigError("falloff broke", location="falloff")


@pytest.mark.parametrize("workers", [0, 2])
def test_a_figure_that_fails_writes_nothing(tmp_path, monkeypatch, workers):
    from fdident.analysis import plots

    monkeypatch.setattr(plots, "plot_falloff", broken_falloff)  # forked workers inherit it
    with pytest.raises(ConfigError, match="falloff broke"):
        heatmap_report(read_measurements(GOOD), ParameterSet.default(), tmp_path / "out",
                       fake_simulation, workers=workers)  # fmt: skip
    assert list(tmp_path.iterdir()) == []


#: Run in a fresh interpreter (one thread, as a command's process; a pytest-xdist worker
#: runs execnet's threads and would draw everything in process).
SIDE_BY_SIDE = """
import os, sys
os.environ["OPENBLAS_NUM_THREADS"] = "1"
from pathlib import Path
from fdident.analysis.report import REPORT_FILES, heatmap_report, start_side_workers
from fdident.commands.common import measured_run_simulator
from fdident.parameters import ParameterSet
from fdident.rig import read_measurements
from fdident.simulate import Simulator

data, out = Path(sys.argv[1]), Path(sys.argv[2])
traces = read_measurements(data)
params = ParameterSet.default()
simulate_run = measured_run_simulator(Simulator(), params, "auto")
side = start_side_workers(traces)
print("workers", side.count)
with side:
    heatmap_report(traces, params, out / "side", simulate_run, workers=side)
heatmap_report(traces, params, out / "here", simulate_run, workers=0)
"""


def test_the_side_workers_write_the_same_files_as_this_process(tmp_path):
    """Noise floor and figures in forked workers, or all here: byte for byte the same report
    (real simulations of the example set, one of its runs' loops drawn first)."""
    import os
    import subprocess
    import sys

    data = Path(__file__).parents[2] / "measurements" / "example-fd-damper"
    done = subprocess.run([sys.executable, "-c", SIDE_BY_SIDE, str(data), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert f"workers {2 if (os.cpu_count() or 1) >= 2 else 0}" in done.stdout
    for name in REPORT_FILES:
        side, here = (tmp_path / tree / name for tree in ("side", "here"))
        assert side.read_bytes() == here.read_bytes(), name
    report = (tmp_path / "here" / "report.md").read_text()
    conditioned = [line.split(":")[0][2:] for line in report.splitlines()
                   if line.startswith("- ") and ": auto:" in line]  # fmt: skip
    assert conditioned == list(read_measurements(data).names)  # records' order, loops first


def test_cli_heatmap_draws_beside_itself(tmp_path, monkeypatch):
    """``fdident heatmap`` forks a drawing worker at its start and the report adds the one
    that reads the noise floor: two workers (byte for byte the report drawn here: above)."""
    import os

    from fdident.analysis import report
    from fdident.identify.radau import stop_threads

    stop_threads()  # an earlier test's fit leaves its sample map's threads in this process
    seen, start = [], report.start_side_workers

    def kept(*args, **kwargs):
        side = start(*args, **kwargs)
        seen.append((side.count, side.floor_worker, [p for p, _ in side._workers]))
        return side

    monkeypatch.setattr(report, "start_side_workers", kept)
    params = save_parameters(ParameterSet.default(), tmp_path / "p.yaml")
    assert main(["heatmap", str(GOOD), "--params", str(params), "--out", str(tmp_path / "o")]) == 0
    forks = not os.environ.get("PYTEST_XDIST_WORKER")  # its worker runs execnet's threads
    # (no drawing worker forked: the report draws here and adds none)
    assert [(count, reader) for count, reader, _ in seen] == ([(2, 1)] if forks else [])
    processes = [process for _, _, forked in seen for process in forked]
    assert all(process.exitcode == 0 for process in processes)  # each asked to stop, and did
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted(REPORT_FILES)


#: A floor handed to a worker early (read_floor_beside) and the report of those records or of
#: others (in a fresh interpreter, which can fork).
FLOOR_BESIDE = """
import os, sys
os.environ["OPENBLAS_NUM_THREADS"] = "1"
from pathlib import Path
import fdident.analysis.report as report
from fdident.analysis.report import drawing_workers, floor_frame, heatmap_report
from fdident.analysis.report import read_floor_beside
from fdident.commands.common import measured_run_simulator
from fdident.parameters import ParameterSet
from fdident.rig import Traces, read_measurements
from fdident.simulate import Simulator

data, out = Path(sys.argv[1]), Path(sys.argv[2])
traces = read_measurements(data)
others = Traces(tuple(traces)[1:], traces.name, traces.metadata, traces.warnings)
params = ParameterSet.default()
simulate_run = measured_run_simulator(Simulator(), params, "auto")
expected = {"same": floor_frame(traces), "others": floor_frame(others)}
row = report._floor_row
for case, records in (("same", traces), ("others", others)):
    with drawing_workers(1) as side:
        read_floor_beside(side, traces)
        print(case, "workers", side.count, flush=True)
        if case == "same":  # the floor must come from the worker: here it would fail
            report._floor_row = None
        got = heatmap_report(records, params, out / case, simulate_run, workers=side).floor
        report._floor_row = row
    print(case, "floor as expected", got.equals(expected[case]), flush=True)
"""


def test_a_floor_read_early_serves_the_report_of_those_records_only(tmp_path):
    """The noise floor handed to a worker before the report (a fit's start) is the report's
    for the same records, and is not taken for other records (the report reads theirs)."""
    import os
    import subprocess
    import sys

    if (os.cpu_count() or 1) < 2:
        pytest.skip("the side workers fork only on a machine with more than one core")
    data = Path(__file__).parents[2] / "measurements" / "example-fd-damper"
    done = subprocess.run([sys.executable, "-c", FLOOR_BESIDE, str(data), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "same workers 1" in done.stdout and "others workers 1" in done.stdout
    assert "same floor as expected True" in done.stdout
    assert "others floor as expected True" in done.stdout


def test_same_parameters_is_bit_for_bit():
    from fdident.analysis.report import same_parameters

    base = ParameterSet.default()
    value = base["A_PVO"]
    assert same_parameters(base, ParameterSet(dict(base)))
    assert not same_parameters(base, base.replace(A_PVO=float(np.nextafter(value, 2 * value))))
    assert not same_parameters({"a": 1.0}, {"a": 1.0, "b": 2.0})
