"""Batch fits: several dampers fitted one by one, and which of them stand out.

A supplier tests a batch of nominally identical dampers; an OEM compares suppliers. Every
data set is fitted on its own, as an independent task (:class:`FitRequest`,
:func:`fit_request`, run through :func:`fdident.parallel.run_tasks`), and the fitted
parameters are then compared across the batch (:func:`compare_batch`).

The comparison, per free parameter, over the converged dampers whose standard error is
finite (m of them):

- the comparison scale y: ln p for a parameter fitted on the log scale (its CI is
  symmetric there, SE_y = SE_p / p), else p itself;
- the inverse-variance weighted mean ȳ = Σ w_i y_i / Σ w_i, w_i = 1 / SE_i²;
- Cochran's Q = Σ w_i (y_i − ȳ)², χ² with m − 1 degrees of freedom if the dampers are one
  damper measured m times, and its p-value;
- the between-damper spread τ (DerSimonian–Laird: τ² = max(0, (Q − (m − 1)) /
  (Σ w − Σ w² / Σ w))), the part of the scatter the standard errors do not explain, and
  I² = max(0, (Q − (m − 1)) / Q);
- per damper i, the leave-one-out deviation (Viechtbauer & Cheung, Res. Synth. Methods
  2010, externally studentized residual): mean μ₋ᵢ and spread τ₋ᵢ from the *other*
  dampers (random-effects weights 1 / (SE_j² + τ₋ᵢ²)), and
  z_i = (y_i − μ₋ᵢ) / √(SE_i² + τ₋ᵢ² + Var μ₋ᵢ). Leaving the damper out keeps a deviating
  damper from widening the spread that is meant to judge it.

A damper is flagged for a parameter when |z_i| exceeds the two-sided 5 % quantile of the
normal distribution, Bonferroni-corrected over every damper and parameter compared
(|z| > Φ⁻¹(1 − 0.05 / (2 m k)) for k parameters), so that a batch of identical dampers is
flagged anywhere with at most 5 % probability. The rule needs m ≥ 3: with two dampers Q
still says whether they agree, but not which of them deviates.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from fdident.errors import ConfigError
from fdident.identify.conditions import parameter_of
from fdident.identify.groups import fitted_values, start_values
from fdident.identify.result import FitResult
from fdident.identify.scaling import ParameterScaling
from fdident.identify.solve import FitSettings, fit
from fdident.parameters import SPECS, ParameterSet
from fdident.units import from_si

#: Family-wise false-alarm probability of the deviation flags of one batch.
ALPHA = 0.05


# One data set's fit -------------------------------------------------------------------------


@dataclass
class FitRequest:
    """Everything one data set's fit needs; plain picklable data, so it can be sent to a worker.

    Attributes
    ----------
    name
        The data set's name (its folder name).
    traces
        :class:`fdident.rig.traces.Traces`, read and validated.
    start, free, settings
        As for :func:`fdident.identify.solve.fit`.
    candidates
        Model readings to compare by BIC (:func:`fdident.identify.select.parse_candidates`),
        or None.
    starts, seed, spread
        Multi-start: further Latin-hypercube starts (0 = none), their seed and box factor.
    measurements, out_dir
        The data folder (default: the one the traces were read from) and the folder the
        fit's outputs go to: the paths of the ``fdident profile`` command that
        ``fit_report.md`` suggests (placeholders where unknown).
    fit_options
        Passed to every fit of this data set: its ``conditions`` (its own
        ``conditions.csv``), ``per_group`` and ``group_start``
        (:func:`fdident.identify.solve.fit`); empty for a plain fit.
    """

    name: str
    traces: object
    start: ParameterSet
    free: list[str]
    settings: FitSettings
    candidates: dict | None = None
    starts: int = 0
    seed: int = 0
    spread: float = 2.0
    measurements: Path | None = None
    out_dir: Path | None = None
    fit_options: dict = field(default_factory=dict)

    def report(self, result: FitResult) -> str:
        """``fit_report.md`` of ``result``, its profile command with this data set's paths."""
        measurements = self.measurements or getattr(self.traces, "metadata", {}).get("source")
        return result.report(measurements, self.out_dir)


@dataclass
class FitOutcome:
    """A data set's fit with what its output folder needs.

    Attributes
    ----------
    name
        The data set's name.
    result
        The fit kept: the best reading and the best start, if asked for.
    report
        ``fit_report.md``.
    readings
        ``compare_options.csv`` (the reading selection), or None.
    multistart
        ``multistart.csv``, or None.
    log
        The solver's log (``fit.log``) when the fit ran where the output folder is not.
    """

    name: str
    result: FitResult
    report: str
    readings: pd.DataFrame | None = None
    multistart: pd.DataFrame | None = None
    log: str = ""


def fit_request(request: FitRequest, fit_function=fit, *, progress=None, log_file=None,
                message=None, workers: int = 1, scheduler=None) -> FitOutcome:  # fmt: skip
    """Fit one data set: the reading selection and multi-start too, if requested.

    Parameters
    ----------
    request
        What to fit.
    fit_function
        :func:`fdident.identify.solve.fit` or a function with its signature (picklable if
        the multi-start runs elsewhere than in this process).
    progress, log_file, message
        Passed to the fit (per-iteration progress, solver log, set-up messages).
    workers, scheduler
        Where the multi-start starts run (:func:`fdident.parallel.run_tasks`).
    """
    from fdident.identify.groups import group_starts
    from fdident.identify.multistart import multistart
    from fdident.identify.select import compare_readings

    traces, start, free = request.traces, request.start, request.free
    settings, readings, table = request.settings, None, None
    if request.fit_options:  # the data set's conditions, per-group parameters and starts
        fit_function = partial(fit_function, **request.fit_options)
    if request.candidates:
        selection = compare_readings(fit_function, traces, start, free, settings,
                                     request.candidates, message=message, progress=progress,
                                     log_file=log_file)  # fmt: skip
        readings = selection.table
        result = selection.best
        # A reading may free more; after a per-group fit the shared ones are ``free``.
        settings, free = result.settings, list(getattr(result, "shared", result.free))
        result.provenance["reading_selection"] = {
            "kept": str(readings.iloc[0]["reading"]), "margin": selection.margin(),
            "candidates": [
                {k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
                for row in readings.to_dict(orient="records")
            ],
        }  # fmt: skip
        if message is not None:
            message(f"kept {readings.iloc[0]['reading']} ({selection.margin()})")
        report = request.report(result) + selection.report()
    else:
        result = fit_function(traces, start, free, settings, progress=progress,
                              log_file=log_file, message=message)  # fmt: skip
        report = request.report(result)
    if request.starts:
        starts = multistart(fit_function, traces, start, free, request.starts, request.seed,
                            request.spread, settings, first=result, message=message,
                            workers=workers, scheduler=scheduler,
                            group_start=group_starts(result))  # fmt: skip
        table = starts.table()
        result = starts.best
        report = request.report(result) + "\n" + starts.report()
        if message is not None:
            message(f"multi-start: {len(starts.converged)} of {len(starts.results)} converged; "
                    f"best cost {result.final_cost:.6g}")  # fmt: skip
    return FitOutcome(request.name, result, report, readings, table)


def fit_in_worker(request: FitRequest, fit_function=fit) -> FitOutcome:
    """:func:`fit_request` as a batch task: silent, serial inside, the solver's log returned
    as text (a worker of a remote cluster does not see the output folder)."""
    with tempfile.TemporaryDirectory(prefix="fdident-fit-") as folder:
        log_file = Path(folder) / "fit.log"
        outcome = fit_request(request, fit_function, log_file=log_file)
        if log_file.exists():
            outcome.log = log_file.read_text(encoding="utf-8")
    return outcome


# Comparing the dampers of a batch ------------------------------------------------------------


def consistency(values, std_errors) -> dict:
    """Cochran's Q, the between-damper spread and the leave-one-out deviations (module text).

    Parameters
    ----------
    values
        y_i on the comparison scale, one per damper.
    std_errors
        Their standard errors, finite and positive.

    Returns
    -------
    dict
        ``weighted_mean``, ``q``, ``dof``, ``p_value``, ``tau`` (between-damper standard
        deviation, on the comparison scale), ``i2`` and ``z`` (leave-one-out deviation per
        damper; NaN for fewer than three dampers).
    """
    from scipy.stats import chi2  # here: scipy.stats takes 0.5 s to import

    y, se = np.asarray(values, float), np.asarray(std_errors, float)
    m = y.size
    mean, q, tau2 = _random_effects(y, se)
    z = np.full(m, math.nan)
    if m >= 3:
        for i in range(m):
            others = np.arange(m) != i
            mu, _, tau2_i = _random_effects(y[others], se[others])
            weights = 1.0 / (se[others] ** 2 + tau2_i)
            z[i] = (y[i] - mu) / math.sqrt(se[i] ** 2 + tau2_i + 1.0 / weights.sum())
    dof = m - 1
    return {
        "weighted_mean": mean,
        "q": q,
        "dof": dof,
        "p_value": float(chi2.sf(q, dof)) if dof > 0 else math.nan,
        "tau": math.sqrt(tau2),
        "i2": max(0.0, (q - dof) / q) if q > 0 else 0.0,
        "z": z,
    }


def _random_effects(y: np.ndarray, se: np.ndarray) -> tuple[float, float, float]:
    """(random-effects mean, Cochran's Q, DerSimonian–Laird τ²) of y with standard errors se."""
    w = 1.0 / se**2
    fixed = float(w @ y / w.sum())
    q = float(w @ (y - fixed) ** 2)
    denominator = w.sum() - (w @ w) / w.sum()
    tau2 = max(0.0, (q - (y.size - 1)) / denominator) if denominator > 0 else 0.0
    w_random = 1.0 / (se**2 + tau2)
    return float(w_random @ y / w_random.sum()), q, tau2


def z_threshold(n_tests: int, alpha: float = ALPHA) -> float:
    """|z| above which a damper is flagged: two-sided level ``alpha``, Bonferroni-corrected
    over ``n_tests`` (damper, parameter) comparisons."""
    from scipy.stats import norm  # here: scipy.stats takes 0.5 s to import

    return float(norm.isf(alpha / (2 * max(n_tests, 1))))


@dataclass
class BatchComparison:
    """The fitted parameters of a batch side by side, and the dampers that stand out.

    Attributes
    ----------
    table
        One row per damper and free parameter (``batch.csv``): value, standard error and
        95 % CI in file units, convergence, whether it was compared (converged, with a
        finite standard error), the leave-one-out deviation z and whether it is flagged,
        and the parameter's batch statistics (``between_sd`` on the comparison scale).
    summary
        One row per free parameter: batch mean and sample standard deviation (file units),
        weighted mean, between-damper spread τ, Cochran's Q and its p-value, I², and the
        flagged dampers.
    threshold
        The |z| flag threshold.
    not_converged
        Names of the dampers whose fit did not converge (left out of the statistics).
    """

    table: pd.DataFrame
    summary: pd.DataFrame
    threshold: float
    not_converged: list[str] = field(default_factory=list)

    @property
    def flagged(self) -> dict[str, list[str]]:
        """Damper name -> the parameters it is flagged for (only dampers with a flag)."""
        out: dict[str, list[str]] = {}
        for row in self.table[self.table["flagged"]].itertuples():
            out.setdefault(row.damper, []).append(row.parameter)
        return out

    def report(self) -> str:
        """``batch_report.md``."""
        dampers = list(dict.fromkeys(self.table["damper"]))
        lines = ["# Batch fit report", "",
                 f"{len(dampers)} dampers, each fitted on its own (one folder each); "
                 f"{len(dampers) - len(self.not_converged)} converged."]  # fmt: skip
        if self.not_converged:
            lines += ["", "**Not converged** (no fitted.yaml unless --force; left out of the "
                      "batch statistics): " + ", ".join(self.not_converged) + "."]  # fmt: skip
        lines += ["", "## Parameters per damper", "", "Fitted value and 95 % CI; z is the "
                  "damper's deviation from the other dampers, in units of what its standard "
                  "error and their spread explain.", ""]  # fmt: skip
        lines += ["| damper | converged | " + " | ".join(
            f"{name} [{SPECS[parameter_of(name)].file_unit}]"
            for name in self.summary["parameter"]) + " |",
            "|---|---|" + "---|" * len(self.summary)]  # fmt: skip
        for damper in dampers:
            rows = self.table[self.table["damper"] == damper].set_index("parameter")
            cells = []
            for name in self.summary["parameter"]:
                if name not in rows.index:  # a group this damper was not tested at
                    cells.append("-")
                    continue
                r = rows.loc[name]
                cell = f"{r['value']:.5g} [{r['ci_low']:.5g}, {r['ci_high']:.5g}]"
                if math.isfinite(r["z"]):
                    cell += f", z {r['z']:+.2f}" + (" **flagged**" if r["flagged"] else "")
                elif r["converged"] and not r["compared"]:
                    cell += ", no standard error: not compared"
                cells.append(cell)
            converged = "yes" if rows["converged"].iloc[0] else "**no**"
            lines.append(f"| {damper} | {converged} | " + " | ".join(cells) + " |")
        lines += ["", "## Batch", "",
                  "Mean and sample standard deviation over the converged dampers; the "
                  "inverse-variance weighted mean (geometric for log-scaled parameters) and the "
                  "between-damper spread τ, the scatter beyond the standard errors (relative "
                  "for log-scaled parameters).", "",
                  "| parameter | unit | mean | SD | weighted mean | τ | Cochran's Q (dof) | "
                  "p | I² | flagged |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for s in self.summary.itertuples():
            tau = f"{100 * s.tau:.3g} %" if s.scale == "log" else f"{s.tau:.3g}"
            lines.append(
                f"| {s.parameter} | {s.unit} | {s.mean:.5g} | {s.sd:.3g} | "
                f"{s.weighted_mean:.5g} | {tau} | {s.q:.3g} ({s.dof}) | {s.p_value:.3g} | "
                f"{100 * s.i2:.0f} % | {s.flagged or '–'} |"
            )
        flagged = self.flagged
        lines += ["", "## Dampers outside the batch spread", ""]
        n_compared = int(self.summary["dampers"].max()) if len(self.summary) else 0
        if n_compared < 3:
            lines.append(f"Only {n_compared} converged dampers with standard errors: "
                         "Cochran's Q tells whether they agree, but no damper can be singled "
                         "out (that needs at least three).")  # fmt: skip
        elif flagged:
            lines += [f"- **{name}**: {', '.join(params)}" for name, params in flagged.items()]
        else:
            lines.append("None: every damper lies within what its standard errors and the "
                         "other dampers' spread explain.")  # fmt: skip
        lines += ["", f"Rule: flagged when |z| > {self.threshold:.3g}, the two-sided 5 % "
                  "threshold Bonferroni-corrected over every damper and parameter compared; "
                  "z_i = (y_i − μ₋ᵢ) / √(SE_i² + τ₋ᵢ² + Var μ₋ᵢ), with the random-effects mean "
                  "μ₋ᵢ and the DerSimonian–Laird spread τ₋ᵢ of the other dampers, y = ln p for "
                  "log-scaled parameters (see fdident.identify.batch)."]  # fmt: skip
        return "\n".join(lines) + "\n"


def compare_batch(results: dict[str, FitResult]) -> BatchComparison:
    """Compare the fits of a batch (see the module docstring for the rule).

    Parameters
    ----------
    results
        Damper name -> its fit, all with the same free parameters.
    """
    names = list(results)
    # Every fitted value of any damper (after per-group fits, A_BVO@click_12 of each group
    # there is), each compared over the dampers that fitted it.
    free = list(dict.fromkeys(p for n in names for p in results[n].free))
    values = {n: fitted_values(results[n]) for n in names}
    has = {p: [n for n in names if p in values[n]] for p in free}
    not_converged = [n for n in names if not results[n].success]
    usable = {p: [n for n in has[p] if _comparable(results[n], p)] for p in free}
    threshold = z_threshold(sum(len(v) for v in usable.values() if len(v) >= 3))
    rows, summary = [], []
    for p in free:
        unit = SPECS[parameter_of(p)].file_unit
        log = all(_log_scaled(results[n], p) for n in has[p])
        stats = _parameter_statistics(results, p, usable[p], log)
        z = dict(zip(usable[p], stats["z"], strict=True))
        flagged = [n for n in usable[p] if abs(z[n]) > threshold]
        converged = [from_si(values[n][p], unit) for n in has[p] if results[n].success]
        batch = {
            "scale": "log" if log else "linear",
            "batch_mean": float(np.mean(converged)) if converged else math.nan,
            "batch_sd": float(np.std(converged, ddof=1)) if len(converged) > 1 else math.nan,
            "weighted_mean": from_si(stats["weighted_mean"], unit),
            "between_sd": stats["tau"],
            "q": stats["q"],
            "q_p_value": stats["p_value"],
        }
        for n in has[p]:
            r = results[n]
            low, high = r.ci95[p]
            rows.append({
                "damper": n, "converged": bool(r.success), "status": r.status,
                "parameter": p, "unit": unit, "value": from_si(values[n][p], unit),
                "std_error": from_si(r.std_error[p], unit), "ci_low": from_si(low, unit),
                "ci_high": from_si(high, unit), "compared": n in usable[p],
                "z": float(z.get(n, math.nan)), "flagged": n in flagged, **batch,
            })  # fmt: skip
        summary.append({
            "parameter": p, "unit": unit, "scale": batch["scale"], "dampers": len(usable[p]),
            "mean": batch["batch_mean"], "sd": batch["batch_sd"],
            "weighted_mean": batch["weighted_mean"], "tau": stats["tau"], "q": stats["q"],
            "dof": stats["dof"], "p_value": stats["p_value"], "i2": stats["i2"],
            "flagged": ", ".join(flagged),
        })  # fmt: skip
    return BatchComparison(pd.DataFrame(rows), pd.DataFrame(summary), threshold, not_converged)


def _comparable(result: FitResult, name: str) -> bool:
    """A converged fit with a finite, positive standard error of ``name``."""
    se = result.std_error.get(name, math.nan)
    return bool(result.success) and math.isfinite(se) and se > 0


def _parameter_statistics(results, name: str, usable: list[str], log: bool) -> dict:
    """:func:`consistency` of one parameter over the ``usable`` dampers; the weighted mean
    back on the physical scale [SI]."""
    if not usable:
        return {"weighted_mean": math.nan, "q": math.nan, "dof": 0, "p_value": math.nan,
                "tau": math.nan, "i2": math.nan, "z": []}  # fmt: skip
    values = np.array([fitted_values(results[n])[name] for n in usable])
    errors = np.array([results[n].std_error[name] for n in usable])
    # Log scale: y = ln p, SE_y = SE_p / p (the fit's SE is slope · SE_θ with slope p).
    stats = consistency(np.log(values), errors / values) if log else consistency(values, errors)
    if log:
        stats["weighted_mean"] = math.exp(stats["weighted_mean"])
    return stats


def _log_scaled(result: FitResult, name: str) -> bool:
    """Whether the fit varied ``name`` on the log scale (its CI is symmetric in ln p)."""
    kind = getattr(result.settings, "scaling", "log")
    key, start = parameter_of(name), start_values(result)[name]
    box = ParameterScaling.build([key], ParameterSet({key: start}), kind)
    return box.kinds[0] == "log" and fitted_values(result)[name] > 0


def batch_names(folders) -> list[str]:
    """The name of each data set: its folder name, which names its output folder.

    Raises
    ------
    ConfigError
        When two data sets have the same name (their outputs would collide).
    """
    names, seen = [], {}
    for folder in map(Path, folders):
        name = folder.name or folder.resolve().name
        if name in seen:
            raise ConfigError(
                f"two data sets have the same name {name!r} ({seen[name]} and {folder}): each "
                "is written to its own folder named after it; rename or copy one of them",
                location="MEASUREMENTS_DIR",
            )
        seen[name] = folder
        names.append(name)
    return names
