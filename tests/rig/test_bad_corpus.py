"""Every deliberately broken file in tests/data/bad raises its named error with a clear message."""

from pathlib import Path

import pytest

from fdident import errors
from fdident.parameters import load_parameters
from fdident.rig import read_measurements, read_run_table

BAD = Path(__file__).parent.parent / "data" / "bad"
GOOD = Path(__file__).parent.parent / "data" / "good"

# case (path under tests/data/bad) -> expected exception -> substring of its message
CASES = [
    ("missing_force_column", errors.MissingColumnError, "missing column 'force'"),
    ("missing_time_column", errors.MissingColumnError, "missing column 'time'"),
    ("duplicate_column", errors.TraceError, "column 'force' appears 2 times"),
    ("force_unit_is_length", errors.UnitError, "'mm' is not compatible with 'N'"),
    ("unit_typo", errors.UnitError, "unknown unit 'Nn'"),
    ("unit_missing", errors.UnitError, "column 'displacement': no unit given"),
    ("velocity_unit_is_acceleration", errors.UnitError, "'m/s^2' is not compatible"),
    ("nan_row", errors.NonFiniteError, "line 22, column 'displacement [mm]'"),
    ("inf_force", errors.NonFiniteError, "line 32, column 'force [N]'"),
    ("duplicated_timestamp", errors.TimeAxisError, "line 12: time is not strictly increasing"),
    ("reversed_timestamps", errors.TimeAxisError, "decreasing time stamp 0.2 s after 0.22 s"),
    ("gap_in_time", errors.TimeAxisError, "line 42: gap in sampling"),
    ("truncated_last_line", errors.RowError, "line 77"),
    ("empty_run_file", errors.EmptyFileError, "r1.csv: file is empty"),
    ("header_only", errors.EmptyFileError, "header only, no data rows"),
    ("non_utf8_bytes", errors.EncodingError, "line 6: not UTF-8 text (byte 0xff"),
    ("latin1_header", errors.EncodingError, "line 1: not UTF-8 text (byte 0xb5"),
    ("string_in_number_column", errors.RowError, "line 17, column 'displacement [mm]'"),
    ("no_plan", errors.PlanError, "no plan.csv"),
    ("plan_missing_file", errors.PlanError, "plan.csv, line 2: plan names 'r2.csv'"),
    ("plan_frequency_doubled", errors.SignalMismatchError, "plan frequency 4 Hz"),
    ("plan_frequency_halved", errors.SignalMismatchError, "(x2.00; tolerance 5 %)"),
    ("plan_amplitude_off", errors.SignalMismatchError, "run 'r1': plan amplitude 11.9"),
    ("plan_negative_frequency", errors.PlanError, "frequency must be a positive number"),
    ("plan_duplicate_row", errors.PlanError, "'r1.csv' appears twice"),
    ("plan_string_frequency", errors.RowError, "value 'two' is not a number"),
    ("plan_missing_amplitude", errors.MissingColumnError, "missing column 'amplitude'"),
    ("too_short_one_cycle", errors.SignalMismatchError, "fewer than one full cycle"),
    ("stroke_exceeded", errors.StrokeError, "exceeds the stroke 5 mm"),
    ("mixed_sign_velocity", errors.SignConventionError, "velocity has the opposite sign"),
    ("mixed_sign_force", errors.SignConventionError, "generates energy"),
    ("clipped_force", errors.ClippedSignalError, "clipped at its maximum 1200 N"),
    ("dataset_unknown_key", errors.ConfigError, "unknown keys ['sign_conventoin']"),
    ("dataset_bad_sign_convention", errors.ConfigError, "'tension-positive' is not one of"),
    ("dataset_gas_force_with_damping", errors.ConfigError, "declare force: raw"),
    ("dataset_gas_force_wrong_unit", errors.ConfigError, "key 'gas_force': unit 'mm'"),
    ("dataset_negative_gas_force", errors.ConfigError, "must be a magnitude >= 0 N"),
    ("dataset_synthetic_string", errors.ConfigError, "synthetic must be true or false"),
    ("dataset_not_a_mapping", errors.ConfigError, "top level must be a mapping"),
    ("dataset_invalid_yaml", errors.ConfigError, "line 2: invalid YAML"),
    (
        "dataset_columns_unknown_channel",
        errors.ConfigError,
        "key 'columns: Weg': unknown channel 'stroke_length'",
    ),
    (
        "dataset_columns_duplicate",
        errors.ConfigError,
        "key 'columns: Hub': columns 'Weg' and 'Hub' are both mapped to 'displacement'",
    ),
    ("dataset_columns_not_a_mapping", errors.ConfigError, "key 'columns': columns must be a"),
    ("columns_mapped_missing", errors.MissingColumnError, "r1.csv, header, key 'columns: Kraft'"),
    ("tables/run_table_plan_changes_within_run.csv", errors.PlanError, "frequency changes"),
    ("tables/run_table_no_plan.csv", errors.PlanError, "no plan: the export lacks columns"),
    ("tables/run_table_missing_run_column.csv", errors.MissingColumnError, "column 'run'"),
    ("tables/run_table_interleaved_runs.csv", errors.PlanError, "line 82: rows of run 'r1'"),
    ("parameters/negative_area.yaml", errors.ParameterError, "key 'A_p': -0.0010174 m^2"),
    ("parameters/area_in_volume_units.yaml", errors.ParameterError, "'mm^3' is not compatible"),
    ("parameters/unknown_parameter.yaml", errors.ParameterError, "unknown parameter 'A_piston'"),
    ("parameters/string_value.yaml", errors.ParameterError, "value 'large' is not a number"),
    ("parameters/unknown_top_level_key.yaml", errors.ParameterError, "unknown top-level keys"),
]


def _reader(path: Path):
    if path.parent.name == "parameters":
        return load_parameters
    if path.parent.name == "tables":
        return read_run_table
    return read_measurements


@pytest.mark.parametrize(("case", "exception", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_raises_named_error(case, exception, message):
    path = BAD / case
    with pytest.raises(exception) as caught:
        _reader(path)(path)
    text = str(caught.value)
    assert message in text
    assert str(path) in text or path.name in text  # the message names the file


def test_every_case_in_the_corpus_is_tested():
    on_disk = {
        p.name for p in BAD.iterdir() if p.is_dir() and p.name not in {"tables", "parameters"}
    }
    on_disk |= {
        f"{p.parent.name}/{p.name}"
        for p in BAD.glob("*/*")
        if p.parent.name in {"tables", "parameters"}
    }
    assert on_disk == {case for case, _, _ in CASES}
    assert len(CASES) >= 30


def test_the_unbroken_twins_read_cleanly():
    """The broken cases are edits of these files, which read without error or warning."""
    assert read_measurements(GOOD / "minimal").warnings == ()
    assert read_run_table(GOOD / "minimal_table.csv").warnings == ()
