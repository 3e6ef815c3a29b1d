"""Choose the model reading from the data: fit each candidate, compare by BIC.

When the structure is uncertain (``accumulator_reference``, ``relief_law``, ``fd_area``, …),
every combination of the candidate option values is fitted with the same data, start and
free parameters, except for the parameters an option value brings into the model
(:data:`fdident.model.damper.COMPARED_FREE`): a reading with ``friction=coulomb`` frees F_c
and c_v as well, and a reading without it leaves out any free parameter it does not use
(:func:`reading_free`). Each fit is scored by its Gaussian likelihood with each run's
noise level unknown (maximised over it, σ̂_run² = RSS_run / n_run):

    D = Σ_runs n_run·ln(RSS_run / n_run),   AIC = D + 2k,   BIC = D + k·ln n,

with RSS_run the run's residual sum of squares, n its residual samples, k the reading's
free parameters plus the offsets plus one noise level per run. The χ² against the noise
estimated from each record (:func:`fdident.analysis.noise.estimate_noise`) is reported
beside it but does not rank: where the model leaves a misfit larger than the noise, a χ²
at the noise level counts every small change of that misfit as evidence. Measured on a
friction-free synthetic damper whose 0.05 m/s runs kept a residual of 3× their noise
(errors in the displacement): the coulomb reading lowered χ² by 34 with F_c = 0.27 ±
0.50 N and won by 16 on a χ²-based BIC; by D it loses by 14. Where the model is adequate
(RSS_run ≈ n_run·σ_run²) the two agree: a change ΔRSS moves D by ΔRSS / σ̂_run². The
converged fit of lowest BIC is kept; how much it won by is reported as ΔBIC to the
runner-up (> 10: very strong evidence).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from fdident.analysis.noise import estimate_noise
from fdident.errors import FitError
from fdident.model.damper import ModelOptions


def parse_candidates(pairs: list[str]) -> dict[str, list[str]]:
    """``["accumulator_reference=absolute,compression", ...]`` -> {name: [values]}."""
    candidates: dict[str, list[str]] = {}
    for pair in pairs:
        name, sep, values = pair.partition("=")
        name = name.strip()
        choices = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not name or not choices:
            raise FitError(f"--compare-options {pair!r} is not of the form name=value1,value2")
        if name in candidates:
            raise FitError(f"--compare-options names {name!r} twice")
        if len(set(choices)) != len(choices):
            raise FitError(f"--compare-options {pair!r} repeats a value")
        for value in choices:  # validate every candidate before any fitting
            ModelOptions.from_mapping({name: value})
        candidates[name] = choices
    if not candidates:
        raise FitError("--compare-options needs at least one name=value1,value2")
    return candidates


def reading_free(free: list[str], options: ModelOptions) -> list[str]:
    """The free parameters of one reading: ``free`` without the parameters its options do not
    use, then the ones its options free for a comparison (:meth:`ModelOptions.compared_free`)."""
    unused = options.unused_parameters()
    kept = [name for name in free if name not in unused]
    return kept + [name for name in options.compared_free() if name not in kept]


@dataclass
class Selection:
    """Every candidate's fit and score; ``best`` is the converged fit of lowest BIC."""

    results: list
    table: pd.DataFrame
    best: object

    def report(self) -> str:
        lines = ["", "## Model reading chosen from the data", "",
                 "| reading | converged | cost | χ² | RMS residual / noise | D | k | AIC | BIC "
                 "| ΔBIC |",
                 "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for _, row in self.table.iterrows():
            lines.append(
                f"| {row['reading']} | {'yes' if row['converged'] else 'no'} | "
                f"{row['cost']:.6g} | {row['chi2']:.6g} | {row['noise_ratio']:.3f} | "
                f"{row['deviance']:.6g} | {row['k']} | "
                f"{row['aic']:.6g} | {row['bic']:.6g} | {row['delta_bic']:.3g} |"
            )
        lines += ["", "D = Σ_runs n·ln(RSS/n), the likelihood with each run's noise level "
                  "unknown; BIC = D + k·ln n ranks. χ² is against the noise estimated from each "
                  "record. k: free parameters (a reading's option may free more, e.g. "
                  "friction=coulomb frees F_c and c_v), the force offsets and a noise level per "
                  "run.",
                  "", f"Kept: **{self.table.iloc[0]['reading']}** ({self.margin()})."]  # fmt: skip
        return "\n".join(lines) + "\n"

    def margin(self) -> str:
        if len(self.table) < 2 or not np.isfinite(self.table.iloc[1]["delta_bic"]):
            return "the only converged candidate"
        return f"ΔBIC {self.table.iloc[1]['delta_bic']:.3g} to {self.table.iloc[1]['reading']}"


def compare_readings(fit, traces, start, free, settings, candidates: dict[str, list[str]],
                     message=None, **fit_kwargs) -> Selection:  # fmt: skip
    """Fit every combination of the candidate option values with ``fit(traces, start, free,
    settings, **fit_kwargs)`` and rank them by BIC."""
    say = message or (lambda text: None)
    sigma = {run.name: max(estimate_noise(run).sigma, 1e-12) for run in traces}
    names = list(candidates)
    results, rows = [], []
    for values in itertools.product(*(candidates[n] for n in names)):
        reading = dict(zip(names, values, strict=True))
        label = ", ".join(f"{k}={v}" for k, v in reading.items())
        say(f"fitting with {label}")
        options = ModelOptions.from_mapping({**settings.model_options, **reading})
        free_here = reading_free(free, options)
        if free_here != list(free):
            say(f"free with {label}: {', '.join(free_here)}")
        result = fit(traces, start, free_here, replace(settings, model_options=options.as_dict()),
                     message=message, **fit_kwargs)  # fmt: skip
        chi2, deviance, n = 0.0, 0.0, 0
        for name, frame in result.fitted_traces.items():
            r = frame["fitted_force [N]"].to_numpy() - frame["measured_force [N]"].to_numpy()
            chi2 += float(np.sum((r / sigma[name]) ** 2))
            deviance += r.size * math.log(max(float(np.mean(r**2)), 1e-300))
            n += r.size
        # Every fitted value counts (a per-group parameter once per group).
        k = len(result.free) + len(result.offsets) + len(result.fitted_traces)
        ratio = result.adequacy.ratio if result.adequacy is not None else math.nan
        results.append(result)
        rows.append({"reading": label, "converged": result.success, "cost": result.final_cost,
                     "chi2": chi2, "noise_ratio": ratio, "deviance": deviance, "k": k,
                     "aic": deviance + 2 * k, "bic": deviance + k * math.log(max(n, 1)),
                     "index": len(results) - 1})  # fmt: skip
    table = pd.DataFrame(rows)
    table["rank_bic"] = np.where(table["converged"], table["bic"], np.inf)
    table = table.sort_values("rank_bic", kind="stable").reset_index(drop=True)
    table["delta_bic"] = table["rank_bic"] - table["rank_bic"].iloc[0]
    best = results[int(table.iloc[0]["index"])]
    return Selection(results, table.drop(columns=["rank_bic", "index"]), best)
