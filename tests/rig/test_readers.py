"""Readers: canonical folder, loose run table, writer round trip, units, sign conventions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdident.errors import TraceError
from fdident.rig import (
    DatasetMeta,
    Traces,
    read_measurements,
    read_run_table,
    write_measurements,
)
from fdident.rig.signals import derivative_window, derive_velocity

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
MR_SUBSET = ROOT / "measurements" / "labcontrol-mr-damper"
# The full 64-run set lives outside the repository, in shared/ beside the checkout.
MR_FULL = HERE.resolve().parents[1].parent / "shared" / "external-data" / "labcontrol-mr-damper"
GOOD = HERE.parent / "data" / "good"


def test_real_mr_subset_reads_in_si_with_gas_force_removed():
    traces = read_measurements(MR_SUBSET)
    assert len(traces) == 10 and traces.name == "labcontrol-mr-damper"
    assert traces.metadata["synthetic"] is False
    assert traces.metadata["force_kind"] == "raw" and traces.metadata["gas_force"] == 113.0
    first = traces["ensaio.A.1"]
    # first data line of the file: 0.00,<x mm>,<v m/s>,<F N>
    line = (MR_SUBSET / "ensaio.A.1.csv").read_text().splitlines()[1].split(",")
    assert first.time[0] == float(line[0])
    assert first.displacement[0] == pytest.approx(float(line[1]) * 1e-3, rel=1e-15)
    assert first.force[0] == pytest.approx(float(line[3]) + 113.0, rel=1e-15)
    assert first.sample_time == pytest.approx(0.01)
    assert first.frequency == 0.8430 and first.amplitude == pytest.approx(8.561e-3)
    # gas force removed: each loop is centred within +-25 N of zero
    assert all(abs(np.median(run.force)) < 60 for run in traces)
    assert "run_details.csv" in traces.warnings[0]
    assert traces.metadata["provenance_line"].startswith("labcontrol-mr-damper")


@pytest.mark.skipif(not MR_FULL.is_dir(), reason="shared external data not mounted")
def test_full_real_mr_data_set_validates_without_edits():
    traces = read_measurements(MR_FULL)
    assert len(traces) == 64
    assert traces.metadata["force_kind"] == "damping"  # no dataset.yaml: defaults


def test_traces_container_and_hash(sine_run):
    runs = (sine_run("a"), sine_run("b", frequency=3.0))
    traces = Traces(runs, name="demo")
    assert len(traces) == 2 and traces[1] is runs[1] and traces["b"] is runs[1]
    assert [run.name for run in traces] == ["a", "b"]
    with pytest.raises(KeyError):
        traces["c"]
    same = Traces((sine_run("a"), sine_run("b", frequency=3.0)), name="other", metadata={"x": 1})
    assert traces.data_hash() == same.data_hash()
    changed = Traces((sine_run("a"), sine_run("b", frequency=3.0, damping=2001.0)), name="demo")
    assert traces.data_hash() != changed.data_hash()
    with pytest.raises(TraceError, match="duplicated run names"):
        Traces((sine_run("a"), sine_run("a")), name="demo")


def test_run_rejects_unequal_lengths(sine_run):
    with pytest.raises(TraceError, match="unequal lengths"):
        sine_run(force=np.zeros(3))


def test_write_read_round_trip(tmp_path, sine_run):
    runs = [sine_run("low", 1.0, 0.05), sine_run("high", 6.0, 0.25, rate=1000.0)]
    folder = write_measurements(
        runs, tmp_path / "set", "# synthetic test set\n", {"synthetic": True}
    )
    traces = read_measurements(folder)
    assert traces.names == ("low", "high") and traces.metadata["synthetic"] is True
    for original, back in zip(runs, traces, strict=True):
        for channel in ("time", "displacement", "velocity", "force"):
            np.testing.assert_allclose(
                getattr(back, channel), getattr(original, channel), rtol=1e-11, atol=1e-15
            )
        assert back.frequency == pytest.approx(original.frequency, rel=1e-12)
    assert not list(tmp_path.glob(".set*")), "temporary folder left behind"
    with pytest.raises(FileExistsError):
        write_measurements(runs, folder, "# again\n")
    write_measurements(runs[:1], folder, "# replaced\n", overwrite=True)
    assert read_measurements(folder).names == ("low",)


def test_compression_positive_twin_reads_equal(tmp_path, sine_run):
    runs = [sine_run("a", 2.0, 0.1), sine_run("b", 4.0, 0.2)]
    rebound = read_measurements(write_measurements(runs, tmp_path / "rebound", "# twin\n"))
    meta = DatasetMeta(sign_convention="compression-positive")
    compression = read_measurements(
        write_measurements(runs, tmp_path / "compression", "# twin\n", meta)
    )
    first_line = (tmp_path / "compression" / "a.csv").read_text().splitlines()[2].split(",")
    assert float(first_line[2]) < 0  # the file really is compression positive
    assert compression.metadata["sign_convention"] == "compression-positive"
    for one, two in zip(rebound, compression, strict=True):
        for channel in ("displacement", "velocity", "force"):
            np.testing.assert_array_equal(getattr(one, channel), getattr(two, channel))


def test_raw_force_with_gas_force_is_corrected_once(tmp_path, sine_run):
    runs = [sine_run("a")]
    meta = DatasetMeta(force="raw", gas_force=150.0)
    folder = write_measurements(runs, tmp_path / "raw", "# raw\n", meta)
    raw_first = float((folder / "a.csv").read_text().splitlines()[1].split(",")[3])
    assert raw_first == pytest.approx(runs[0].force[0] - 150.0)
    back = read_measurements(folder)
    np.testing.assert_allclose(back["a"].force, runs[0].force, rtol=1e-11, atol=1e-9)


def test_raw_force_without_gas_force_warns(tmp_path, sine_run):
    folder = write_measurements([sine_run("a")], tmp_path / "raw", "# raw\n", {"force": "raw"})
    assert any("include the static gas force" in w for w in read_measurements(folder).warnings)


def test_units_are_converted_once(tmp_path, sine_run):
    run = sine_run("a", 2.0, 0.1)
    folder = tmp_path / "units"
    folder.mkdir()
    rows = [
        f"{t * 1e3:.17g},{x:.17g},{v * 1e3:.17g},{f * 1e-3:.17g}"
        for t, x, v, f in zip(run.time, run.displacement, run.velocity, run.force, strict=True)
    ]
    (folder / "a.csv").write_text(
        "time [ms],displacement [m],velocity [mm/s],force [kN]\n" + "\n".join(rows) + "\n"
    )
    (folder / "plan.csv").write_text(
        "file,frequency [Hz],peak_velocity [mm/s],amplitude [m]\n"
        f"a.csv,2,100,{run.amplitude:.17g}\n"
    )
    (folder / "README.md").write_text("# units test\n")
    back = read_measurements(folder)["a"]
    np.testing.assert_allclose(back.time, run.time, rtol=1e-14)
    np.testing.assert_allclose(back.velocity, run.velocity, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(back.force, run.force, rtol=1e-14)
    assert back.peak_velocity == pytest.approx(0.1)


def test_missing_velocity_is_derived(tmp_path, sine_run):
    run = sine_run("a", 2.0, 0.1, rate=500.0, cycles=4)
    folder = tmp_path / "novelocity"
    folder.mkdir()
    rows = [
        f"{t:.17g},{x * 1e3:.17g},{f:.17g}"
        for t, x, f in zip(run.time, run.displacement, run.force, strict=True)
    ]
    (folder / "a.csv").write_text("time [s],displacement [mm],force [N]\n" + "\n".join(rows) + "\n")
    (folder / "plan.csv").write_text(
        "file,frequency [Hz],peak_velocity [m/s],amplitude [mm]\n"
        f"a.csv,2,0.1,{run.amplitude * 1e3:.17g}\n"
    )
    (folder / "README.md").write_text("# derived velocity\n")
    back = read_measurements(folder)["a"]
    assert back.velocity_derived
    np.testing.assert_allclose(back.velocity, run.velocity, atol=1e-4 * 0.1)


def test_derivative_window_is_a_twentieth_of_the_period():
    assert derivative_window(1e-3, 1.0) == 51
    assert derivative_window(1e-3, 15.0) == 5  # 3.3 samples -> at least 5
    assert derivative_window(0.01, 1.0) == 5
    time = np.arange(2001) * 1e-3
    slope = derive_velocity(time, 0.01 * time**3, 1.0)
    np.testing.assert_allclose(slope, 0.03 * time**2, atol=1e-12)  # cubic: exact


def test_run_table_with_row_plan_equals_canonical_folder():
    table = read_run_table(GOOD / "minimal_table.csv")
    folder = read_measurements(GOOD / "minimal")
    assert table.metadata["format"] == "run-table"
    assert table.data_hash() == folder.data_hash()


def test_run_table_with_plan_file_aliases_and_units(tmp_path, sine_run):
    runs = [sine_run("r1", 2.0, 0.1), sine_run("r2", 3.0, 0.15)]
    lines = []
    for run in runs:
        for t, x, f in zip(run.time, run.displacement, run.force, strict=True):
            lines.append(f"{run.name},{t:.17g},{x * 1e3:.17g},{f * 1e-3:.17g}")
    export = tmp_path / "export.csv"
    export.write_text("Run,t (s),Position (mm),Force (kN)\n" + "\n".join(lines) + "\n")
    plan = tmp_path / "plan.csv"
    plan.write_text(
        "run,frequency [Hz],peak_velocity [m/s],amplitude [mm]\n"
        + "\n".join(
            f"{r.name},{r.frequency},{r.peak_velocity},{r.amplitude * 1e3:.17g}" for r in runs
        )
        + "\n"
    )
    dataset = tmp_path / "meta.yaml"
    dataset.write_text("sign_convention: compression-positive\nsynthetic: true\n")
    traces = read_run_table(export, plan=plan, dataset=dataset)
    assert traces.names == ("r1", "r2")
    for run, back in zip(runs, traces, strict=True):
        np.testing.assert_allclose(back.displacement, -run.displacement, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(back.force, -run.force, rtol=1e-13)
        assert back.velocity_derived
    assert traces.metadata["synthetic"] is True
