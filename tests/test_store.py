"""HDF5 study store: exact round trip of traces, results and parameters; atomic writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdident import __version__
from fdident.errors import StoreError
from fdident.parameters import ParameterSet
from fdident.rig import read_measurements
from fdident.store import Result, Study, load_study, save_study, study_info

MR = Path(__file__).parents[1] / "measurements" / "labcontrol-mr-damper"


def test_study_round_trip_is_exact(tmp_path):
    traces = read_measurements(MR)
    params = ParameterSet.default().replace(A_CO=2.0e-7)
    simulation = Result(
        arrays={"time": traces[0].time, "force": traces[0].force * 0.9, "states": np.eye(3)},
        units={"time": "s", "force": "N"},
        attrs={"options": {"variant": "fd"}, "rtol": 1e-6, "settled": True, "note": None},
        parameters=params,
    )
    fit = Result(arrays={"cost": np.array([3.0, 2.0, 1.5]), "iteration": np.arange(3)}, attrs={})
    study = Study(
        traces=traces,
        results={"simulation/ensaio.A.1": simulation, "fit": fit},
        attrs={"study": "round trip", "cycles": [1, 2]},
    )
    path = save_study(tmp_path / "study.h5", study)
    back = load_study(path)
    assert back == study
    assert back.traces.data_hash() == traces.data_hash()
    assert back.results["simulation/ensaio.A.1"].parameters["A_CO"] == 2.0e-7
    assert back.results["fit"].arrays["iteration"].dtype == np.arange(3).dtype
    info = study_info(path)
    assert info["fdident_version"] == __version__
    assert info["data_hash"] == traces.data_hash()
    assert sorted(info["results"]) == ["fit", "simulation/ensaio.A.1"]
    assert [p.name for p in tmp_path.iterdir()] == ["study.h5"]  # no temporary file left


def test_store_units_are_attributes(tmp_path):
    import h5py

    path = save_study(
        tmp_path / "s.h5", Study(results={"r": Result({"f": np.ones(2)}, {"f": "N"})})
    )
    with h5py.File(path) as file:
        assert file["results/r/f"].attrs["unit"] == "N"


def test_failed_write_leaves_the_old_file(tmp_path):
    path = save_study(tmp_path / "s.h5", Study(attrs={"a": 1}))
    with pytest.raises(StoreError, match="not JSON-serialisable"):
        save_study(path, Study(attrs={"a": object()}))
    assert load_study(path).attrs == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["s.h5"]


def test_load_rejects_non_hdf5(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    with pytest.raises(StoreError, match="not an HDF5 file"):
        load_study(bad)
