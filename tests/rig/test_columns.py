"""Column names as rig software writes them, the ``columns:`` map, and a robust peak velocity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdident.errors import ConfigError, MissingColumnError
from fdident.rig import Run, canonical, read_measurements, read_run_table, run_table
from fdident.rig.csvfile import CHANNEL_ALIASES, channel_specs
from fdident.rig.dataset import meta_from_mapping, parse_columns
from fdident.rig.signals import derive_velocity, estimate_peak_velocity
from fdident.rig.validate import check_plan

DATA = Path(__file__).parent.parent / "data"
GOOD = DATA / "good"


def test_both_readers_share_one_alias_table():
    for channel, aliases in CHANNEL_ALIASES.items():
        assert canonical.COLUMNS[channel].aliases == aliases
        assert run_table.COLUMNS[channel].aliases == aliases
    for name in ("position", "stroke", "disp", "x"):
        assert name in CHANNEL_ALIASES["displacement"]
    assert "load" in CHANNEL_ALIASES["force"]


def test_folder_with_alias_names_reads_like_the_canonical_one():
    reference = read_measurements(GOOD / "minimal")[0]
    traces = read_measurements(GOOD / "aliases")
    assert traces.names == ("position", "stroke", "disp", "x")
    assert traces.warnings == ()
    for run in traces:
        assert run.velocity_derived
        np.testing.assert_allclose(run.displacement, reference.displacement, rtol=1e-12)
        np.testing.assert_allclose(run.force, reference.force, rtol=1e-6)  # kN, 6 decimals


def test_columns_map_renames_and_ignores_the_rest():
    reference = read_measurements(GOOD / "minimal")[0]
    traces = read_measurements(GOOD / "column_map")
    run = traces[0]
    np.testing.assert_array_equal(run.force, reference.force)
    np.testing.assert_array_equal(run.velocity, reference.velocity)
    assert not run.velocity_derived
    # 'load' would be the force by alias, but the map names the force column
    assert any("ignored columns ['load [N]']" in w for w in traces.warnings)
    assert traces.metadata["columns"] == {
        "Zeit": "time",
        "Weg": "displacement",
        "Geschw": "velocity",
        "Kraft": "force",
    }


def test_columns_map_applies_to_the_run_table(tmp_path):
    source = (GOOD / "minimal_table.csv").read_text().splitlines()
    header = source[0].replace("force", "Kraft")
    export = tmp_path / "export.csv"
    export.write_text("\n".join([header, *source[1:]]) + "\n")
    dataset = tmp_path / "dataset.yaml"
    dataset.write_text("columns:\n  Kraft: force\n")
    renamed = read_run_table(export, dataset=dataset)
    np.testing.assert_array_equal(
        renamed[0].force, read_run_table(GOOD / "minimal_table.csv")[0].force
    )
    dataset.write_text("columns:\n  Last: force\n")
    with pytest.raises(MissingColumnError, match="key 'columns: Last'"):
        read_run_table(export, dataset=dataset)


def test_columns_map_validation():
    assert parse_columns({"Weg [mm]": "Displacement"}) == {"Weg": "displacement"}
    with pytest.raises(ConfigError, match="mapped twice"):
        parse_columns({"Weg": "displacement", "weg": "force"})
    with pytest.raises(ConfigError, match="must be text"):
        parse_columns({"Weg": 3})
    assert meta_from_mapping({"columns": {"Kraft": "force"}}).columns == {"Kraft": "force"}
    specs = channel_specs({"load": "displacement"})
    assert specs["displacement"].aliases == ("load",)
    assert "load" not in specs["force"].aliases


def test_written_folder_drops_the_columns_map(tmp_path):
    from fdident.rig import write_measurements

    traces = read_measurements(GOOD / "column_map")
    meta = {"synthetic": True, "columns": {"Kraft": "force"}}
    out = write_measurements(traces, tmp_path / "copy", "# copy\n", meta)
    assert "columns" not in (out / "dataset.yaml").read_text()
    copy = read_measurements(out)[0]
    np.testing.assert_allclose(copy.force, traces[0].force, rtol=1e-11)
    np.testing.assert_allclose(copy.displacement, traces[0].displacement, rtol=1e-11)


# Peak velocity -------------------------------------------------------------------------------


def _noisy_run(frequency, peak_velocity, *, rate=2000.0, cycles=3, noise=2e-5, seed=0,
               derived=True, velocity_scale=1.0, plan_velocity=None):  # fmt: skip
    """Sine displacement with white noise [m]; velocity derived (reader) or by np.gradient."""
    rng = np.random.default_rng(seed)
    amplitude = peak_velocity / (2 * np.pi * frequency)
    time = np.arange(int(round(cycles * rate / frequency)) + 1) / rate
    clean = amplitude * np.sin(2 * np.pi * frequency * time)
    displacement = clean + rng.normal(0.0, noise, time.size)
    if derived:
        velocity = derive_velocity(time, displacement, frequency)
    else:
        velocity = velocity_scale * np.gradient(displacement, time)
    force = 2000.0 * np.gradient(clean, time)
    return Run("r", time, displacement, velocity, force, frequency,
               plan_velocity or peak_velocity, amplitude, "memory/r.csv", derived)  # fmt: skip


@pytest.mark.parametrize("derived", [True, False])
@pytest.mark.parametrize(("frequency", "peak_velocity"), [(15.0, 0.05), (10.0, 0.05), (5.0, 0.03)])
def test_noisy_small_amplitude_run_does_not_warn(frequency, peak_velocity, derived):
    run = _noisy_run(frequency, peak_velocity, derived=derived)
    raw = float(np.max(np.abs(run.velocity)))
    assert raw / peak_velocity - 1 > 0.3  # the maximum of the samples: a false warning
    assert check_plan(run) == []
    measured = None if derived else run.velocity
    estimate = estimate_peak_velocity(run.time, run.displacement, measured, frequency)
    assert estimate == pytest.approx(peak_velocity, rel=0.05)


def test_peak_velocity_still_warns_when_really_off():
    (warning,) = check_plan(_noisy_run(10.0, 0.05, plan_velocity=0.1))
    assert "peak velocity" in warning
    (warning,) = check_plan(_noisy_run(10.0, 0.05, derived=False, velocity_scale=1.6))
    assert "measured peak velocity 0.08" in warning


def test_peak_velocity_of_a_distorted_clean_motion():
    time = np.arange(4001) / 1000.0
    phase = 2 * np.pi * 2.0 * time
    displacement = 0.01 * np.sin(phase) + 0.002 * np.sin(3 * phase)
    velocity = np.gradient(displacement, time)
    exact = float(
        np.max(np.abs(2 * np.pi * 2.0 * (0.01 * np.cos(phase) + 0.006 * np.cos(3 * phase))))
    )
    for measured in (None, velocity):
        estimate = estimate_peak_velocity(time, displacement, measured, 2.0)
        assert estimate == pytest.approx(exact, rel=2e-3)
