"""The validated rig data every reader returns: :class:`Run` and :class:`Traces`.

Everything here is in SI and in the rebound-positive convention: displacement
and velocity positive in extension (rebound), force positive in tension. The
force is the damping force (the declared gas force removed) unless the data
set's metadata says ``force_kind: raw`` without a gas force.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from fdident.errors import TraceError

#: The four channels of a run, in file order.
CHANNELS = ("time", "displacement", "velocity", "force")


@dataclass(frozen=True, eq=False)
class Run:
    """One rig test run: a sine (or near-sine) stroke at one frequency and peak velocity.

    Attributes
    ----------
    name
        Run name (the file stem, or the ``run`` value of a run table).
    time
        Sample times [s], starting wherever the file starts.
    displacement
        Rod displacement [m], rebound (extension) positive.
    velocity
        Rod velocity [m/s], rebound positive (measured, or derived from the
        displacement: see ``velocity_derived``).
    force
        Rod force [N], rebound (tension) positive; the damping force (gas force
        removed) if the data set declared one.
    frequency
        Excitation frequency from the plan [Hz].
    peak_velocity
        Peak velocity from the plan [m/s].
    amplitude
        Displacement amplitude from the plan [m].
    source
        Path of the file the run came from.
    velocity_derived
        True if the file had no velocity column and it was derived from the
        displacement (Savitzky-Golay derivative, see :mod:`fdident.rig.signals`).
    """

    name: str
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    frequency: float
    peak_velocity: float
    amplitude: float
    source: str
    velocity_derived: bool = False

    def __post_init__(self) -> None:
        for channel in CHANNELS:
            array = np.array(getattr(self, channel), dtype=float)
            array.setflags(write=False)
            object.__setattr__(self, channel, array)
        lengths = {channel: len(getattr(self, channel)) for channel in CHANNELS}
        if len(set(lengths.values())) != 1:
            raise TraceError(
                f"channels have unequal lengths {lengths}", file=self.source, location=self.name
            )

    @property
    def sample_time(self) -> float:
        """Median sampling interval [s]."""
        return float(np.median(np.diff(self.time)))

    @property
    def period(self) -> float:
        """Excitation period from the plan [s]."""
        return 1.0 / self.frequency

    def __len__(self) -> int:
        return len(self.time)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Run):
            return NotImplemented
        scalars = ("name", "frequency", "peak_velocity", "amplitude", "source", "velocity_derived")
        return all(getattr(self, key) == getattr(other, key) for key in scalars) and all(
            np.array_equal(getattr(self, c), getattr(other, c)) for c in CHANNELS
        )

    __hash__ = None  # type: ignore[assignment]

    def plan(self) -> dict[str, float]:
        """The plan entry of this run in SI: frequency [Hz], peak_velocity [m/s], amplitude [m]."""
        return {
            "frequency": self.frequency,
            "peak_velocity": self.peak_velocity,
            "amplitude": self.amplitude,
        }


@dataclass(frozen=True, eq=False)
class Traces:
    """A validated rig data set: its runs, metadata and the warnings found while reading.

    Attributes
    ----------
    runs
        The runs, in plan order.
    name
        Data-set name (the folder name unless ``dataset.yaml`` gives one).
    metadata
        What was read about the data set: ``sign_convention`` (as in the files),
        ``force_kind`` (as in the files, ``raw`` or ``damping``), ``gas_force``
        [N] (subtracted, or None), ``synthetic``, ``provenance`` (first line of
        the README), ``format``, ``source``...
    warnings
        Everything suspicious that did not stop the reading (jitter, ignored
        columns, plan and measured peak velocity far apart, ...).
    """

    runs: tuple[Run, ...]
    name: str
    metadata: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", tuple(self.runs))
        object.__setattr__(self, "warnings", tuple(self.warnings))
        names = [run.name for run in self.runs]
        duplicated = sorted({name for name in names if names.count(name) > 1})
        if duplicated:
            raise TraceError(f"duplicated run names {duplicated}", location=self.name)

    def __iter__(self) -> Iterator[Run]:
        return iter(self.runs)

    def __len__(self) -> int:
        return len(self.runs)

    def __getitem__(self, key: int | str) -> Run:
        if isinstance(key, str):
            for run in self.runs:
                if run.name == key:
                    return run
            raise KeyError(key)
        return self.runs[key]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Traces):
            return NotImplemented
        return (
            self.name == other.name
            and self.runs == other.runs
            and self.metadata == other.metadata
            and self.warnings == other.warnings
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def names(self) -> tuple[str, ...]:
        """Run names, in order."""
        return tuple(run.name for run in self.runs)

    def data_hash(self) -> str:
        """SHA-256 (hex) over run names, plan values and the SI arrays (float64, little endian).

        Stable across platforms and independent of file formatting, paths and
        metadata: two readings of the same numbers give the same hash.
        """
        digest = hashlib.sha256()
        for run in self.runs:
            digest.update(run.name.encode("utf-8") + b"\0")
            plan = np.array([run.frequency, run.peak_velocity, run.amplitude], dtype="<f8")
            digest.update(plan.tobytes())
            for channel in CHANNELS:
                digest.update(np.ascontiguousarray(getattr(run, channel), dtype="<f8").tobytes())
        return digest.hexdigest()
