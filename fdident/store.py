"""HDF5 store: one ``.h5`` file per study with traces, simulation results and fit results.

Layout::

    /                      attrs: fdident_version, created_by, attrs_json (study attrs)
    /traces                attrs: name, metadata_json, warnings_json, data_hash
    /traces/runs/<i>       attrs: name, frequency [Hz], peak_velocity [m/s], amplitude [m],
                                  source, velocity_derived
                           datasets time, displacement, velocity, force, each with attr unit
    /results/<name>        attrs: attrs_json, parameters_json (SI values + source), data_hash
                           datasets: the named arrays, each with attr unit

A result is generic (:class:`Result`: named arrays with units, an attrs dict and
optionally the :class:`~fdident.parameters.ParameterSet` used), so simulation
and fit code can store whatever they produce. Attribute dicts are stored as
JSON so that they read back exactly. Writing is atomic: a temporary file next
to the target, renamed over it at the end. h5py is imported inside the
functions only.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fdident.errors import StoreError
from fdident.parameters import ParameterSet
from fdident.rig.traces import CHANNELS, Run, Traces

_UNITS = {"time": "s", "displacement": "m", "velocity": "m/s", "force": "N"}
_RUN_SCALARS = ("frequency", "peak_velocity", "amplitude")


@dataclass(frozen=True, eq=False)
class Result:
    """Named arrays with units and attributes: a simulation or fit result to store.

    Attributes
    ----------
    arrays
        Name -> numpy array (any shape and numeric dtype).
    units
        Name -> unit string (e.g. ``"N"``); arrays without an entry are stored
        with unit ``"-"``.
    attrs
        JSON-serialisable attributes (settings, options, cost, status, ...).
    parameters
        The parameter set used, or None.
    """

    arrays: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)
    parameters: ParameterSet | None = None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Result):
            return NotImplemented
        return (
            set(self.arrays) == set(other.arrays)
            and all(
                np.array_equal(np.asarray(self.arrays[k]), np.asarray(other.arrays[k]))
                and np.asarray(self.arrays[k]).dtype == np.asarray(other.arrays[k]).dtype
                for k in self.arrays
            )
            and {k: self.unit(k) for k in self.arrays} == {k: other.unit(k) for k in other.arrays}
            and dict(self.attrs) == dict(other.attrs)
            and self.parameters == other.parameters
            and getattr(self.parameters, "source", None)
            == getattr(other.parameters, "source", None)
        )

    __hash__ = None  # type: ignore[assignment]

    def unit(self, name: str) -> str:
        """Unit of array ``name`` (``"-"`` if not declared)."""
        return self.units.get(name, "-")


@dataclass(frozen=True, eq=False)
class Study:
    """Everything in one study file.

    Attributes
    ----------
    traces
        The measurements, or None.
    results
        Result name -> :class:`Result` (e.g. ``"simulation/ensaio.A.1"``, ``"fit"``;
        ``/`` makes nested groups).
    attrs
        Study-level JSON-serialisable attributes.
    """

    traces: Traces | None = None
    results: Mapping[str, Result] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Study):
            return NotImplemented
        return (
            self.traces == other.traces
            and dict(self.results) == dict(other.results)
            and dict(self.attrs) == dict(other.attrs)
        )

    __hash__ = None  # type: ignore[assignment]


def _json(value: Any, what: str) -> str:
    try:
        return json.dumps(value, sort_keys=True, allow_nan=True)
    except TypeError as exc:
        raise StoreError(f"{what} is not JSON-serialisable: {exc}") from None


def _parameters_json(parameters: ParameterSet | None) -> str:
    if parameters is None:
        return "null"
    return json.dumps({"source": parameters.source, "values": dict(parameters.items())})


def _write_traces(group, traces: Traces) -> None:
    group.attrs["name"] = traces.name
    group.attrs["metadata_json"] = _json(traces.metadata, "traces metadata")
    group.attrs["warnings_json"] = _json(list(traces.warnings), "traces warnings")
    group.attrs["data_hash"] = traces.data_hash()
    runs = group.create_group("runs")
    for index, run in enumerate(traces):
        item = runs.create_group(f"{index:04d}")
        item.attrs["name"] = run.name
        item.attrs["source"] = run.source
        item.attrs["velocity_derived"] = bool(run.velocity_derived)
        for key in _RUN_SCALARS:
            item.attrs[key] = float(getattr(run, key))
        for channel in CHANNELS:
            dataset = item.create_dataset(channel, data=getattr(run, channel))
            dataset.attrs["unit"] = _UNITS[channel]


def _read_traces(group) -> Traces:
    runs = []
    for key in sorted(group["runs"]):
        item = group["runs"][key]
        runs.append(
            Run(
                name=str(item.attrs["name"]),
                source=str(item.attrs["source"]),
                velocity_derived=bool(item.attrs["velocity_derived"]),
                **{k: float(item.attrs[k]) for k in _RUN_SCALARS},
                **{c: item[c][()] for c in CHANNELS},
            )
        )
    traces = Traces(
        runs=tuple(runs),
        name=str(group.attrs["name"]),
        metadata=json.loads(group.attrs["metadata_json"]),
        warnings=tuple(json.loads(group.attrs["warnings_json"])),
    )
    if traces.data_hash() != group.attrs["data_hash"]:
        raise StoreError("stored traces do not match their data hash", location="/traces")
    return traces


def save_study(path: str | Path, study: Study) -> Path:
    """Write a study to one HDF5 file, atomically (temporary file, then rename).

    Provenance written: the fdident version (file attrs), the data hash of the
    traces (on ``/traces`` and on every result), and the parameters of each result.

    Parameters
    ----------
    path
        Target ``.h5`` file; replaced if it exists.
    study
        What to store.
    """
    import h5py

    from fdident import __version__

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    try:
        with h5py.File(temporary, "w") as file:
            file.attrs["fdident_version"] = __version__
            file.attrs["attrs_json"] = _json(dict(study.attrs), "study attrs")
            data_hash = study.traces.data_hash() if study.traces is not None else ""
            if study.traces is not None:
                _write_traces(file.create_group("traces"), study.traces)
            results = file.create_group("results")
            for name, result in study.results.items():
                group = results.create_group(name)
                group.attrs["attrs_json"] = _json(dict(result.attrs), f"attrs of result {name!r}")
                group.attrs["parameters_json"] = _parameters_json(result.parameters)
                group.attrs["data_hash"] = data_hash
                group.attrs["fdident_version"] = __version__
                for array_name, values in result.arrays.items():
                    dataset = group.create_dataset(array_name, data=np.asarray(values))
                    dataset.attrs["unit"] = result.unit(array_name)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def _result_groups(group, prefix: str = ""):
    """(name, group) of every result group: groups holding datasets or result attrs."""
    import h5py

    for key, item in group.items():
        if isinstance(item, h5py.Group):
            name = f"{prefix}{key}"
            if "attrs_json" in item.attrs:
                yield name, item
            else:
                yield from _result_groups(item, f"{name}/")


def load_study(path: str | Path) -> Study:
    """Read a study file written by :func:`save_study` back into the same objects.

    Raises
    ------
    StoreError
        If the file is missing, not HDF5, or not in the expected layout.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise StoreError("study file not found", file=path)
    try:
        file = h5py.File(path, "r")
    except OSError as exc:
        raise StoreError(f"not an HDF5 file ({exc})", file=path) from None
    with file:
        try:
            traces = _read_traces(file["traces"]) if "traces" in file else None
            results = {}
            for name, group in _result_groups(file["results"]):
                parameters = json.loads(group.attrs["parameters_json"])
                results[name] = Result(
                    arrays={key: item[()] for key, item in group.items()},
                    units={key: str(item.attrs["unit"]) for key, item in group.items()},
                    attrs=json.loads(group.attrs["attrs_json"]),
                    parameters=None
                    if parameters is None
                    else ParameterSet(parameters["values"], source=parameters["source"]),
                )
            attrs = json.loads(file.attrs["attrs_json"])
        except KeyError as exc:
            raise StoreError(f"unexpected layout: {exc}", file=path) from None
    return Study(traces=traces, results=results, attrs=attrs)


def study_info(path: str | Path) -> dict[str, Any]:
    """Provenance of a study file without loading arrays: version, data hash, result names."""
    import h5py

    with h5py.File(path, "r") as file:
        return {
            "fdident_version": str(file.attrs["fdident_version"]),
            "data_hash": str(file["traces"].attrs["data_hash"]) if "traces" in file else None,
            "results": [name for name, _ in _result_groups(file["results"])],
        }
