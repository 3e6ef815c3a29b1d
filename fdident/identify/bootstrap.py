"""Bootstrap intervals of a fit: refits of resampled data, started at the fit.

Two resampling schemes:

- ``runs`` (the pairs bootstrap over runs): each replicate draws as many runs as the data
  hold, with replacement, and fits them. Every run keeps its own noise, its own systematic
  misfit and its own force offset, so the spread of the refits counts the runs'
  disagreement — what a model that is only approximately right leaves between tests.
- ``cycles`` (a wild bootstrap over cycle blocks): each replicate is the fitted force plus
  the fit's residual, cycle by cycle multiplied by a random sign (Rademacher), so that the
  residual's correlation within a cycle is kept; the displacement is the measured one.

Each replicate is a full :func:`fdident.identify.solve.fit` (noise weights included, so the
whole estimator is resampled) from the fitted parameters, run as a task of
:func:`fdident.parallel.run_tasks` (local processes or Dask). A replicate that fails or does
not converge is counted and left out. Percentile intervals are the 2.5 % and 97.5 %
quantiles of the converged replicates.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fdident.errors import FitError
from fdident.parameters import SPECS
from fdident.units import from_si

SCHEMES = ("runs", "cycles")


@dataclass
class BootstrapResult:
    """Parameters of every bootstrap replicate [SI] (NaN where a refit failed)."""

    names: list[str]
    scheme: str
    samples: np.ndarray  # (replicates, n_free)
    estimate: dict[str, float]  # the fit's values [SI]

    @property
    def replicates(self) -> int:
        return int(self.samples.shape[0])

    @property
    def converged(self) -> int:
        return int(np.sum(np.all(np.isfinite(self.samples), axis=1)))

    def percentile_intervals(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Percentile intervals of the converged replicates [SI]."""
        good = self.samples[np.all(np.isfinite(self.samples), axis=1)]
        if good.shape[0] < 2:
            return {name: (math.nan, math.nan) for name in self.names}
        low, high = np.quantile(good, [0.5 - level / 2, 0.5 + level / 2], axis=0)
        return {n: (float(a), float(b)) for n, a, b in zip(self.names, low, high, strict=True)}

    def write(self, folder: str | Path) -> list[Path]:
        """``bootstrap.csv`` (one row per replicate, file units) and one histogram PNG per
        parameter (``bootstrap_<name>.png``) into ``folder``."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        units = [SPECS[n].file_unit for n in self.names]
        path = folder / "bootstrap.csv"
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            header = [f"{n} [{u}]" for n, u in zip(self.names, units, strict=True)]
            writer.writerow(["replicate", *header])
            for k, row in enumerate(self.samples):
                writer.writerow([k, *(f"{from_si(v, u):.8g}" if math.isfinite(v) else ""
                                      for v, u in zip(row, units, strict=True))])  # fmt: skip
        written = [path]
        intervals = self.percentile_intervals()
        for j, (name, unit) in enumerate(zip(self.names, units, strict=True)):
            values = np.array([from_si(v, unit) for v in self.samples[:, j] if math.isfinite(v)])
            fig, ax = plt.subplots(figsize=(5, 3.2))
            if values.size:
                ax.hist(values, bins=max(5, min(40, values.size // 3)), color="0.6")
            low, high = (from_si(v, unit) for v in intervals[name])
            for v in (low, high):
                ax.axvline(v, color="C0", ls="--", lw=1)
            ax.axvline(from_si(self.estimate[name], unit), color="C3", lw=1.5, label="fit")
            ax.set_xlabel(f"{name} [{unit}]")
            ax.set_ylabel("replicates")
            ax.set_title(f"{self.scheme} bootstrap: {self.converged} of {self.replicates}, "
                         "95 % percentile interval dashed", fontsize=8)  # fmt: skip
            ax.legend(fontsize=8)
            fig.tight_layout()
            png = folder / f"bootstrap_{name}.png"
            fig.savefig(png, dpi=110)
            plt.close(fig)
            written.append(png)
        return written


def _replicate(task: dict) -> list[float] | None:
    """One refit (a task of run_tasks): the free parameters [SI], or None if it failed."""
    from fdident.identify.solve import fit

    try:
        result = fit(task["runs"], task["start"], task["free"], task["settings"])
    except Exception:  # noqa: BLE001 (a failed replicate is counted as such)
        return None
    if not result.success:
        return None
    return [float(result.parameters[n]) for n in task["free"]]


def resample(result, traces, scheme: str, rng: np.random.Generator) -> list:
    """One resampled data set (a list of runs) of the fit ``result`` of ``traces``."""
    from fdident.identify.solve import at_model_rate

    runs = list(traces)
    if scheme == "runs":
        picks = rng.integers(0, len(runs), len(runs))
        seen: dict[str, int] = {}
        out = []
        for i in picks:
            run = runs[int(i)]
            seen[run.name] = seen.get(run.name, 0) + 1
            name = run.name if seen[run.name] == 1 else f"{run.name}#{seen[run.name]}"
            out.append(replace(run, name=name))
        return out
    rate = getattr(result.settings, "model_rate", 0.0)
    runs, _ = at_model_rate(runs, rate)
    out = []
    for run in runs:
        frame = result.fitted_traces[run.name]
        times = frame["time [s]"].to_numpy()
        samples = np.searchsorted(np.asarray(run.time), times)
        fitted = frame["fitted_force [N]"].to_numpy()
        residual = frame["measured_force [N]"].to_numpy() - fitted
        cycle = np.floor((times - run.time[0]) * run.frequency + 1e-9).astype(int)
        signs = rng.choice([-1.0, 1.0], cycle.max() + 1)
        force = np.array(run.force, dtype=float)
        force[samples] = fitted + signs[cycle] * residual
        out.append(replace(run, force=force))
    return out


def bootstrap(result, traces, replicates: int, *, scheme: str = "runs", seed: int = 0,
              workers: int = 1, scheduler=None, progress=None) -> BootstrapResult:  # fmt: skip
    """``replicates`` refits of resampled data, each started at ``result``'s parameters.

    Parameters
    ----------
    result
        The :class:`fdident.identify.result.FitResult` of ``traces``.
    traces
        The data it was fitted to.
    replicates
        Number of refits (>= 2).
    scheme
        ``runs`` or ``cycles`` (module text).
    seed
        Seed of the resampling (one seed, one set of replicates).
    workers, scheduler
        Where the refits run (:func:`fdident.parallel.run_tasks`).
    progress
        Called once per finished refit as ``progress(done, total, index, values)``.
    """
    if scheme not in SCHEMES:
        raise FitError(f"bootstrap scheme {scheme!r} is not one of {', '.join(SCHEMES)}",
                       location="--bootstrap-scheme")  # fmt: skip
    if not isinstance(replicates, int) or replicates < 2:
        raise FitError(f"the bootstrap needs at least 2 replicates, got {replicates!r}",
                       location="--bootstrap")  # fmt: skip
    if not result.success:
        raise FitError("the fit did not converge: nothing to bootstrap around")
    from fdident.parallel import run_tasks

    rng = np.random.default_rng(seed)
    settings = result.settings
    if scheme == "cycles" and getattr(settings, "model_rate", 0.0):
        settings = replace(settings, model_rate=0.0)  # the replicates are at the fit's rate
    if getattr(settings, "held_tolerance", None) or getattr(settings, "held_sensitivity", None):
        settings = replace(settings, held_tolerance={}, held_sensitivity=[])  # the fit's own
    tasks = [
        {"runs": resample(result, traces, scheme, rng), "start": result.parameters,
         "free": list(result.free), "settings": settings}
        for _ in range(replicates)
    ]  # fmt: skip
    values = run_tasks(_replicate, tasks, workers=workers, scheduler=scheduler,
                       progress=progress)  # fmt: skip
    samples = np.array([v if v is not None else [math.nan] * len(result.free) for v in values])
    return BootstrapResult(list(result.free), scheme, samples,
                           {n: float(result.parameters[n]) for n in result.free})  # fmt: skip
