"""Multi-start: the same fit from seeded Latin-hypercube starts, and the spread of the optima.

The starts fill a box around the given start in the scaled variables θ, cut to the
declared bounds: log-scaled parameters within a factor ``spread`` of their start value,
affine ones within ±(spread − 1)·|start|. A single well-determined optimum shows as optima
that agree within their confidence intervals; distinct costs point to local minima.
The starts are independent tasks (:func:`fdident.parallel.run_tasks`).

A fit over a damper's settings (``--per-group``, :mod:`fdident.identify.conditions`) is
started from boxes around every fitted value, each group's value of a per-group parameter
within its own box around that group's start (:func:`group_hypercube_starts`); the table and
report list every fitted value by the fit's name (``A_BVO@click_12``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd

from fdident.errors import FitError
from fdident.identify.conditions import parameter_of
from fdident.identify.groups import fitted_values, start_values
from fdident.identify.result import FitResult
from fdident.identify.scaling import ParameterScaling
from fdident.parameters import SPECS, ParameterSet
from fdident.units import from_si


def latin_hypercube_starts(
    start: ParameterSet,
    free: list[str],
    n: int,
    seed: int = 0,
    spread: float = 2.0,
    scaling: str = "log",
) -> list[ParameterSet]:
    """``n`` seeded Latin-hypercube start parameter sets (see the module docstring)."""
    points = _hypercube(free, [start[k] for k in free], n, seed, spread, scaling)
    return [start.replace(**dict(zip(free, values, strict=True))) for values in points]


def group_hypercube_starts(start: ParameterSet, free: list[str], group_start: dict, n: int,
                           seed: int = 0, spread: float = 2.0, scaling: str = "log",
                           ) -> list[tuple[ParameterSet, dict]]:  # fmt: skip
    """``n`` seeded Latin-hypercube starts of a per-group fit: (the shared start set, its
    {group: {parameter: SI value}}), the box around every fitted value (module docstring)."""
    per = [(group, name) for group, values in group_start.items() for name in values]
    keys = [*free, *(name for _, name in per)]
    values = [*(start[k] for k in free), *(group_start[g][k] for g, k in per)]
    out = []
    for point in _hypercube(keys, values, n, seed, spread, scaling):
        groups: dict[str, dict[str, float]] = {group: {} for group in group_start}
        for (group, name), value in zip(per, point[len(free) :], strict=True):
            groups[group][name] = float(value)
        out.append((start.replace(**dict(zip(free, point[: len(free)], strict=True))), groups))
    return out


def _hypercube(keys, values, n, seed, spread, scaling) -> list[list[float]]:
    """``n`` Latin-hypercube points [SI] in the box around ``values`` of parameters ``keys``
    (a key may repeat: one box per entry)."""
    if n < 1:
        raise FitError(f"the number of starts must be >= 1, got {n}")
    if not spread > 1:
        raise FitError(f"the start spread must be a factor > 1, got {spread}")
    parts = [ParameterScaling.build([k], ParameterSet({k: v}), scaling)
             for k, v in zip(keys, values, strict=True)]  # fmt: skip
    box = ParameterScaling(tuple(keys), tuple(float(v) for v in values),
                           tuple(p.kinds[0] for p in parts),
                           tuple(p.scales[0] for p in parts))  # fmt: skip
    low, high = box.bounds()
    half = np.array([math.log(spread) if k == "log" else spread - 1.0 for k in box.kinds])
    low, high = np.maximum(low, -half), np.minimum(high, half)
    from scipy.stats import qmc  # here: scipy.stats takes 0.5 s to import

    unit = qmc.LatinHypercube(d=len(keys), seed=seed).random(n)
    return [box.to_physical(low + u * (high - low)) for u in unit]


@dataclass
class MultiStart:
    """Fits from several starts; ``best`` is the converged one of lowest cost."""

    results: list[FitResult]
    labels: list[str]

    @property
    def converged(self) -> list[FitResult]:
        return [r for r in self.results if r.success]

    @property
    def best(self) -> FitResult:
        pool = self.converged or self.results
        # Each fit weights its runs by its own residuals: compare the unweighted cost.
        return min(pool, key=lambda r: r.unweighted_cost)

    def table(self) -> pd.DataFrame:
        """One row per start: status, cost and start/fitted values in file units."""
        rows = []
        for label, r in zip(self.labels, self.results, strict=True):
            row = {"start": label, "converged": r.success, "status": r.status,
                   "iterations": r.iterations, "final_cost": r.final_cost}  # fmt: skip
            starts, values = start_values(r), fitted_values(r)
            for name in r.free:
                unit = SPECS[parameter_of(name)].file_unit
                row[f"{name}_start [{unit}]"] = from_si(starts[name], unit)
                row[f"{name} [{unit}]"] = from_si(values[name], unit)
            rows.append(row)
        return pd.DataFrame(rows)

    def agreement(self) -> dict[str, tuple[float, float, bool]]:
        """Per free parameter: (smallest, largest) converged optimum [SI] and whether all lie
        inside the best fit's 95 % interval."""
        best, out = self.best, {}
        for name in best.free:
            values = [fitted_values(r)[name] for r in self.converged] or [
                fitted_values(best)[name]]  # fmt: skip
            low, high = best.ci95[name]
            out[name] = (min(values), max(values), all(low <= v <= high for v in values))
        return out

    def report(self) -> str:
        """A Markdown section for the fit report."""
        costs = [r.final_cost for r in self.converged]
        lines = ["## Multi-start", "",
                 f"{len(self.converged)} of {len(self.results)} starts converged"]  # fmt: skip
        if costs:
            lines[-1] += f"; final costs {min(costs):.6g} … {max(costs):.6g}."
        lines += ["", "| parameter | unit | smallest optimum | largest optimum | spread | "
                  "all inside the best 95 % CI |", "|---|---|---|---|---|---|"]  # fmt: skip
        best, agreement = self.best, self.agreement()
        fitted = fitted_values(best)
        for name, (low, high, inside) in agreement.items():
            unit = SPECS[parameter_of(name)].file_unit
            spread = (high - low) / abs(fitted[name]) if fitted[name] else 0.0
            lines.append(f"| {name} | {unit} | {from_si(low, unit):.5g} | "
                         f"{from_si(high, unit):.5g} | {100 * spread:.2g} % | "
                         f"{'yes' if inside else '**no**'} |")  # fmt: skip
        if not all(inside for *_, inside in agreement.values()):
            lines += [
                "",
                "The optima disagree beyond their intervals: the cost has more than one "
                "minimum within the start box, or some starts stopped early.",
            ]
        return "\n".join(lines) + "\n"


def multistart(
    fit_function,
    traces,
    start: ParameterSet,
    free: list[str],
    n: int,
    seed: int = 0,
    spread: float = 2.0,
    settings=None,
    first: FitResult | None = None,
    message=None,
    workers: int = 1,
    scheduler=None,
    group_start: dict | None = None,
    **fit_options,
) -> MultiStart:
    """Fit from ``n`` Latin-hypercube starts (plus ``first``, a fit already made from
    ``start``).

    Parameters
    ----------
    fit_function
        :func:`fdident.identify.solve.fit`, or a function with its signature.
    traces, start, free, settings
        As for the fit; ``start`` is the centre of the start box.
    n, seed, spread
        Number of starts, seed of the Latin hypercube and the box factor
        (:func:`latin_hypercube_starts`).
    first
        A fit already made from ``start``: listed first, as ``given``.
    message
        Called with a line of text as each start finishes.
    workers, scheduler
        Where the starts run (:func:`fdident.parallel.run_tasks`): each start is an
        independent task, so the results are the same serially, on a process pool or on a
        Dask cluster. Anything but ``workers=1`` without a scheduler needs a picklable
        ``fit_function`` (a module-level function) and ``fit_options``.
    group_start
        {group: {parameter: SI value}}: the per-group starts of a per-group fit (the centre
        of each group's box, :func:`group_hypercube_starts`); each start's own go to
        ``fit_function`` as ``group_start``.
    **fit_options
        Passed to every ``fit_function`` call.
    """
    from fdident.parallel import run_tasks

    scaling = getattr(settings, "scaling", "log")
    if group_start:
        starts = group_hypercube_starts(start, free, group_start, n, seed, spread, scaling)
    else:
        starts = latin_hypercube_starts(start, free, n, seed, spread, scaling)
    results, labels = ([first], ["given"]) if first is not None else ([], [])

    def report(done, total, index, result):
        if message is not None:
            state = "converged" if result.success else f"not converged ({result.status})"
            message(f"multi-start {done}/{total}: lhs{index + 1} {state}, "
                    f"cost {result.final_cost:.6g}")  # fmt: skip

    task = partial(_fit_from, fit_function, traces, free, settings, fit_options)
    results += run_tasks(task, starts, workers=workers, scheduler=scheduler, progress=report)
    labels += [f"lhs{index + 1}" for index in range(n)]
    return MultiStart(results, labels)


def _fit_from(fit_function, traces, free, settings, fit_options, start) -> FitResult:
    """One multi-start task: the fit from ``start`` (a parameter set, or one with its
    per-group starts; module level, so that it pickles)."""
    if isinstance(start, tuple):
        start, groups = start
        return fit_function(traces, start, free, settings, group_start=groups, **fit_options)
    return fit_function(traces, start, free, settings, **fit_options)
