"""Multi-start: the same fit from seeded Latin-hypercube starts, and the spread of the optima.

The starts fill a box around the given start in the scaled variables θ, cut to the
declared bounds: log-scaled parameters within a factor ``spread`` of their start value,
affine ones within ±(spread − 1)·|start|. A single well-determined optimum shows as optima
that agree within their confidence intervals; distinct costs point to local minima.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import qmc

from fdident.errors import FitError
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
    if n < 1:
        raise FitError(f"the number of starts must be >= 1, got {n}")
    if not spread > 1:
        raise FitError(f"the start spread must be a factor > 1, got {spread}")
    box = ParameterScaling.build(free, start, scaling)
    low, high = box.bounds()
    half = np.array([math.log(spread) if k == "log" else spread - 1.0 for k in box.kinds])
    low, high = np.maximum(low, -half), np.minimum(high, half)
    unit = qmc.LatinHypercube(d=len(free), seed=seed).random(n)
    return [start.replace(**dict(zip(free, box.to_physical(low + u * (high - low)), strict=True)))
            for u in unit]  # fmt: skip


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
        return min(pool, key=lambda r: r.final_cost)

    def table(self) -> pd.DataFrame:
        """One row per start: status, cost and start/fitted values in file units."""
        rows = []
        for label, r in zip(self.labels, self.results, strict=True):
            row = {"start": label, "converged": r.success, "status": r.status,
                   "iterations": r.iterations, "final_cost": r.final_cost}  # fmt: skip
            for name in r.free:
                unit = SPECS[name].file_unit
                row[f"{name}_start [{unit}]"] = from_si(r.start[name], unit)
                row[f"{name} [{unit}]"] = from_si(r.parameters[name], unit)
            rows.append(row)
        return pd.DataFrame(rows)

    def agreement(self) -> dict[str, tuple[float, float, bool]]:
        """Per free parameter: (smallest, largest) converged optimum [SI] and whether all lie
        inside the best fit's 95 % interval."""
        best, out = self.best, {}
        for name in best.free:
            values = [r.parameters[name] for r in self.converged] or [best.parameters[name]]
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
        for name, (low, high, inside) in agreement.items():
            unit = SPECS[name].file_unit
            spread = (high - low) / abs(best.parameters[name]) if best.parameters[name] else 0.0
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


def multistart(fit_function, traces, start: ParameterSet, free: list[str], n: int,
               seed: int = 0, spread: float = 2.0, settings=None, first: FitResult | None = None,
               message=None, **fit_options) -> MultiStart:  # fmt: skip
    """Fit from ``n`` Latin-hypercube starts (plus ``first``, a fit already made from
    ``start``). ``fit_function`` is :func:`fdident.identify.solve.fit`."""
    scaling = getattr(settings, "scaling", "log")
    starts = latin_hypercube_starts(start, free, n, seed, spread, scaling)
    results, labels = ([first], ["given"]) if first is not None else ([], [])
    for index, candidate in enumerate(starts):
        if message is not None:
            message(f"multi-start {index + 1}/{n}")
        results.append(fit_function(traces, candidate, free, settings, **fit_options))
        labels.append(f"lhs{index + 1}")
    return MultiStart(results, labels)
