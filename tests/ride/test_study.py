"""The study orchestrator (fdident.ride.study), its CLI and parallel runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fdident.cli import main
from fdident.errors import ConfigError
from fdident.ride.config import QuarterCarConfig, SolverSettings
from fdident.ride.study import (
    StudySettings,
    load_study_settings,
    parse_roads,
    parse_seeds,
    parse_speeds,
    run_study,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_argument_parsers():
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4)
    assert parse_seeds("1,3-4") == (1, 3, 4)
    assert parse_roads("a-b, C–D") == ("A-B", "C-D")
    assert parse_speeds("10,20.5") == (10.0, 20.5)
    for parser, text in ((parse_seeds, "4-1"), (parse_seeds, "x"), (parse_roads, "C-E")):
        with pytest.raises(ConfigError):
            parser(text)
    with pytest.raises(ConfigError, match="positive"):
        parse_speeds("10,-5")


def test_study_file_loads():
    settings = load_study_settings(CONFIGS / "qcm_study.yaml")
    assert settings.roads == ("A-B", "C-D", "E-F")
    assert settings.speeds == (10.0, 20.0, 30.0)
    assert settings.distance == 300.0


@pytest.mark.parametrize(
    "flags",
    [
        ["--roads", "C-Q"],
        ["--speeds", "-10"],
        ["--seeds", "3-1"],
        ["--seeds", "a-b"],
        ["--distance", "-5"],
    ],
)
def test_cli_rejects_bad_arguments_without_output(tmp_path, capsys, flags):
    out = tmp_path / "study"
    code = main(["qcm", "--params", str(CONFIGS / "paper_tab1.yaml"), "--out", str(out), *flags])
    assert code == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("fdident qcm: error:") and "\n" not in message
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


SMALL = StudySettings(roads=("C-D",), speeds=(20.0,), seeds=(0, 1), distance=15.0)


@pytest.fixture(scope="module")
def serial_study(tab1):
    return run_study(tab1, SMALL, workers=1)


def _values(result):
    """The numeric columns (everything after road, speed and seed)."""
    return result.table.iloc[:, 3:].to_numpy(dtype=float)


def test_cli_small_study_writes_every_output(tmp_path, capsys):
    out = tmp_path / "study"
    params = str(CONFIGS / "paper_tab1.yaml")
    flags = ["--roads", "C-D", "--speeds", "20", "--seeds", "0", "--distance", "10"]
    assert main(["qcm", "--params", params, "--out", str(out), "--workers", "1", *flags]) == 0
    names = sorted(path.name for path in out.iterdir())
    assert names == ["fig15_time_history.png", "fig16_rms.png", "qcm.csv", "summary.md"]
    assert "[2/2]" in capsys.readouterr().err
    assert "δ RMS z̈1 (Eq. 26) [%]" in (out / "summary.md").read_text(encoding="utf-8")


def test_study_pairs_dampers_and_keeps_the_history_case(serial_study):
    table = serial_study.table
    assert len(table) == 2  # one row per road x speed x seed
    assert set(serial_study.histories) == {"fd", "conventional"}
    expected = 100 * (
        1
        - table["fd_body_acceleration_rms [m/s^2]"]
        / table["conventional_body_acceleration_rms [m/s^2]"]
    )
    np.testing.assert_allclose(table["delta_body_acceleration_rms [%]"], expected)
    assert len(serial_study.summary) == 1


def test_threads_equal_serial(tab1, serial_study):
    threaded = run_study(tab1, SMALL, workers=2)  # the compiled integrator runs on threads
    np.testing.assert_array_equal(_values(threaded), _values(serial_study))


def test_process_pool_equals_serial_with_cvodes(tab1):
    config = QuarterCarConfig(solver=SolverSettings(method="cvodes"))
    settings = StudySettings(roads=("C-D",), speeds=(20.0,), seeds=(0,), distance=5.0)
    serial = run_study(tab1, settings, config, workers=1)
    pooled = run_study(tab1, settings, config, workers=2)
    np.testing.assert_array_equal(_values(pooled), _values(serial))


def test_dask_cluster_equals_serial(tab1, serial_study):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        on_dask = run_study(tab1, SMALL, scheduler=cluster.scheduler_address)
    np.testing.assert_array_equal(_values(on_dask), _values(serial_study))


def test_import_fdident_stays_light():
    code = (
        "import sys, fdident, fdident.ride.metrics, fdident.ride.roads, fdident.ride.config,"
        " fdident.ride.quarter_car, fdident.ride.study, fdident.ride.plots, fdident.parallel;"
        "bad = [m for m in ('matplotlib', 'h5py', 'dask', 'distributed') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stdout + completed.stderr
