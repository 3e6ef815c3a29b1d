"""The outcome of a fit: fitted parameters with uncertainty, YAML export and a report."""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from fdident import __version__
from fdident.bands import covariance_entry
from fdident.errors import ConvergenceError
from fdident.identify.adequacy import Adequacy, assess
from fdident.identify.held import describe_method as describe
from fdident.identify.uncertainty import (
    FALLBACK_METHOD,
    MIN_BLOCKS,
    MIN_JACKKNIFE_RUNS,
    MODEL_FORM_METHODS,
    STATISTICAL_METHOD,
    Covariance,
    Uncertainty,
    t_quantile,
)
from fdident.parameters import SPECS, ParameterSet, parameters_document, write_yaml
from fdident.units import from_si

# A Wald interval the report does not trust (it suggests ``fdident profile`` for it): one that
# spans more than a factor WIDE_FACTOR (log-scaled parameters) or more than ±WIDE_RELATIVE of
# the value (affine ones), a correlation beyond ±SUSPECT_CORRELATION with another free
# parameter, or an estimate or interval at or beyond a declared bound.
WIDE_FACTOR = 2.0
WIDE_RELATIVE = 0.5
SUSPECT_CORRELATION = 0.9


def fitted_parameters(problem, w: np.ndarray) -> ParameterSet:
    """The fitted parameter set at the lifted problem's point ``w``: the start with the
    shared fitted values (:meth:`FitResult.from_solution`'s ``parameters``)."""
    values = problem.scaling.to_physical(w[problem.index_theta])
    return ParameterSet({**problem.start, **problem.mapping.shared(values)},
                        source=f"fitted from {problem.start.source}")  # fmt: skip


@dataclass
class FitResult:
    """Fitted parameters, their statistics, and how the solver got there."""

    start: ParameterSet
    parameters: ParameterSet
    free: list[str]
    std_error: dict[str, float]  # [SI]
    ci95: dict[str, tuple[float, float]]  # [SI]
    correlation: np.ndarray
    offsets: dict[str, float]  # per-run force offset [N]
    offset_std_error: dict[str, float]
    uncertainty: Uncertainty
    status: str
    success: bool
    iterations: int
    initial_cost: float
    final_cost: float
    wall_time: float
    force_scale: float
    run_rms: dict[str, float]  # per-run RMS residual [N]
    fitted_traces: dict[str, pd.DataFrame] = field(repr=False)
    adequacy: Adequacy | None = None
    settings: object = None
    provenance: dict = field(default_factory=dict)  # more entries for fitted.yaml's ``fit``
    # Every interval method (fdident.identify.uncertainty.METHODS): method -> name -> [SI]
    intervals: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)
    interval_std_error: dict[str, dict[str, float]] = field(default_factory=dict)
    interval_method: str = "wald"  # the one in ci95 and std_error
    noise: object = None  # fdident.identify.weights.RunNoise of a weighted fit
    # method -> fitted.yaml's covariance entry (fdident.bands.covariance_entry), for bands
    covariances: dict[str, dict] = field(default_factory=dict)
    held: object = None  # fdident.identify.held.HeldTerm: what the held parameters do

    @property
    def warnings(self) -> list[str]:
        return self.uncertainty.warnings

    @property
    def unweighted_cost(self) -> float:
        """½·Σ((F_model + offset − F_measured) / force_scale)², the cost without the per-run
        weights: comparable between fits that weighted their runs differently."""
        total = 0.0
        for frame in self.fitted_traces.values():
            r = frame["fitted_force [N]"].to_numpy() - frame["measured_force [N]"].to_numpy()
            total += float(np.sum((r / self.force_scale) ** 2))
        return 0.5 * total

    @classmethod
    def from_solution(cls, *, problem, w, analysis: Uncertainty, status, success, iterations,
                      initial_cost, final_cost, wall_time, settings) -> FitResult:  # fmt: skip
        theta = w[problem.index_theta]
        values = problem.scaling.to_physical(theta)
        fitted = fitted_parameters(problem, w)
        slope = problem.scaling.derivative(theta)
        methods = analysis.methods or {"wald": Covariance("wald", analysis.covariance_theta,
                                                          analysis.dof)}  # fmt: skip
        intervals, errors, covariances = {}, {}, {}
        scaling = problem.scaling
        for method, cov in methods.items():
            errors[method], intervals[method] = _intervals(problem, values, slope, cov)
            covariances[method] = covariance_entry(problem.free, scaling.kinds, scaling.scales,
                                                   cov.covariance_theta, cov.dof,
                                                   cov.shift)  # fmt: skip
        offsets = w[problem.index_offsets]
        names = [lay.name for lay in problem.layouts]
        model_force, measured = problem.model_forces(w)
        traces, rms = {}, {}
        for run, lay in zip(problem.runs, problem.layouts, strict=True):
            sel = lay.residual_slice
            traces[lay.name] = pd.DataFrame(
                {
                    "time [s]": np.asarray(run.time)[lay.residual_samples],
                    "displacement [mm]": np.asarray(run.displacement)[lay.residual_samples] * 1e3,
                    "measured_force [N]": measured[sel],
                    "fitted_force [N]": model_force[sel],
                }
            )
            rms[lay.name] = float(np.sqrt(np.mean((model_force[sel] - measured[sel]) ** 2)))
        adequacy = assess(problem.runs, traces)
        method = choose_method(adequacy, intervals, methods)
        return cls(
            start=problem.start,
            parameters=fitted,
            free=list(problem.free),
            std_error=errors[method],
            ci95=intervals[method],
            correlation=analysis.correlation,
            offsets=dict(zip(names, map(float, offsets), strict=False)) if len(offsets) else {},
            offset_std_error=dict(zip(names, map(float, analysis.std_error_offsets), strict=False)),
            uncertainty=analysis,
            status=status,
            success=success,
            iterations=iterations,
            initial_cost=initial_cost,
            final_cost=final_cost,
            wall_time=wall_time,
            force_scale=problem.force_scale,
            run_rms=rms,
            fitted_traces=traces,
            adequacy=adequacy,
            settings=settings,
            intervals=intervals,
            interval_std_error=errors,
            interval_method=method,
            covariances=covariances,
        )

    # Output ---------------------------------------------------------------------------------

    def document(self, data_hash: str = "", force: bool = False) -> dict:
        """The ``fitted.yaml`` document (a valid parameter file)."""
        if not self.success and not force:
            raise ConvergenceError(f"the fit did not converge ({self.status}); no fitted.yaml")
        settings = getattr(self.settings, "as_dict", dict)()
        doc = parameters_document(
            self.parameters,
            converged=bool(self.success),
            description="parameters identified by fdident fit",
            fit={
                "status": self.status,
                "iterations": self.iterations,
                "initial_cost": self.initial_cost,
                "final_cost": self.final_cost,
                "cost": "0.5 * sum((weight_run * (F_model + offset - F_measured) / force_scale)^2)"
                if self.noise is not None
                else "0.5 * sum(((F_model + offset - F_measured) / force_scale)^2)",
                "intervals": {
                    "ci95": self.interval_method,
                    "methods": {m: describe(m) for m in self.intervals},
                    "why": self.method_reason(),
                    # for prediction bands (fdident.bands): ln p for log-scaled parameters,
                    # p [SI] for the others
                    "covariance": self.covariances,
                },
                "run_noise": None if self.noise is None else self.noise.as_dict(),
                "force_scale_N": self.force_scale,
                "free": self.free,
                "correlation": {
                    "names": self.free,
                    "matrix": [[round(float(c), 6) for c in row] for row in self.correlation],
                },
                "force_offsets_N": self.offsets,
                "run_rms_residual_N": self.run_rms,
                "adequacy": None
                if self.adequacy is None
                else {
                    "adequate": self.adequacy.adequate,
                    "rms_residual_over_noise": round(self.adequacy.ratio, 4),
                    "verdict": self.adequacy.verdict(),
                },
                "warnings": list(self.warnings),
                "model_options": settings.get("model_options", {}),
                "settings": settings,
                "data_hash": data_hash,
                "fdident_version": __version__,
                "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "wall_time_s": round(self.wall_time, 2),
                **self.provenance,
            },
        )
        from fdident.model.damper import ModelOptions, option_of

        options = ModelOptions.from_mapping(settings.get("model_options", {}))
        for name in options.unused_parameters():  # e.g. F_c of a fit without friction
            doc["parameters"][name]["note"] = f"not used by this fit ({option_of(name)} is off)"
        for name in self.free:
            entry = doc["parameters"][name]
            unit = entry["unit"]
            entry["std_error"] = from_si(self.std_error[name], unit)
            entry["ci95"] = [from_si(v, unit) for v in self.ci95[name]]
            entry["method"] = self.interval_method
            entry["intervals"] = {m: [from_si(v, unit) for v in ci[name]]
                                  for m, ci in self.intervals.items()}  # fmt: skip
            entry["start"] = from_si(self.start[name], unit)
        return doc

    def write_yaml(self, path: str | Path, data_hash: str = "", force: bool = False) -> Path:
        """Write ``fitted.yaml``; refuses a non-converged fit unless ``force``."""
        header = (
            "" if self.success else "# WARNING: the fit did NOT converge (written with --force)\n"
        )
        return write_yaml(path, self.document(data_hash, force), header)

    def report(self, measurements=None, fit_dir=None) -> str:
        """A readable Markdown summary; ``measurements`` and ``fit_dir`` (the data folder and
        the folder of this report) complete the suggested ``fdident profile`` command."""
        lines = [
            "# Fit report",
            "",
            f"- status: **{self.status}** ({'converged' if self.success else 'NOT converged'}), "
            f"{self.iterations} iterations, {self.wall_time:.1f} s",
            f"- cost: {self.initial_cost:.6g} -> {self.final_cost:.6g} "
            f"(force scale {self.force_scale:.3g} N)",
            f"- residual standard deviation: "
            f"{math.sqrt(self.uncertainty.residual_variance) * self.force_scale:.3g} N "
            f"({self.uncertainty.dof} degrees of freedom)",
            "",
            "## Free parameters",
            "",
            f"95 % intervals: **{self.interval_method}** ({self.method_reason()}).",
            "",
            "| parameter | unit | start | fitted | std. error | 95 % CI | method |",
            "|---|---|---|---|---|---|---|",
        ]
        for name in self.free:
            unit = SPECS[name].file_unit
            conv = lambda v, u=unit: from_si(v, u)  # noqa: E731
            low, high = self.ci95[name]
            lines.append(
                f"| {name} | {unit} | {conv(self.start[name]):.5g} | "
                f"{conv(self.parameters[name]):.5g} | {conv(self.std_error[name]):.3g} | "
                f"[{conv(low):.5g}, {conv(high):.5g}] | {self.interval_method} |"
            )
        lines += self.intervals_section()
        if self.held is not None:
            lines += self.held.report_lines()
        else:
            from fdident.identify.held import not_counted

            lines += not_counted(self)
        if self.adequacy is not None:
            lines += ["", "## Adequacy", "", f"- {self.adequacy.verdict()}"]
        lines += ["", "## Identifiability and warnings", ""]
        lines += [f"- {w}" for w in self.warnings] or ["- no warnings"]
        if len(self.free) > 1:
            lines += ["", "Correlation matrix:", "", "| | " + " | ".join(self.free) + " |"]
            lines.append("|---" * (len(self.free) + 1) + "|")
            for name, row in zip(self.free, self.correlation, strict=True):
                lines.append(f"| {name} | " + " | ".join(f"{c:+.2f}" for c in row) + " |")
        lines += [
            "",
            "## Runs",
            "",
            "Noise σ is estimated from each record alone (fdident.analysis.noise); the ratios "
            "are RMS residual / σ overall, in rebound (F > 0) and in compression, and of the "
            "residual that repeats every cycle (systematic; fdident.identify.adequacy).",
            "",
            "| run | RMS residual [N] | noise σ [N] | ratio | rebound | compression "
            "| systematic | force offset [N] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        table = None if self.adequacy is None else self.adequacy.table.set_index("run")
        for name, rms in self.run_rms.items():
            offset = self.offsets.get(name)
            shown = "-" if offset is None else f"{offset:+.2f} ± {self.offset_std_error[name]:.2f}"
            if table is None:
                noise = "- | - | - | - | -"
            else:
                row = table.loc[name]
                flag = " **misfit**" if row["misfit"] else ""
                ratios = (f"{row['ratio_rebound']:.2f} | {row['ratio_compression']:.2f} | "
                          f"{row['systematic']:.2f}{flag}")  # fmt: skip
                noise = f"{row['noise_sigma [N]']:.3g} | {row['ratio']:.2f} | {ratios}"
            lines.append(f"| {name} | {rms:.3g} | {noise} | {shown} |")
        lines += conditioning_lines(self.provenance.get("input_conditioning"))
        lines += ["", *self.profile_section(measurements, fit_dir)]
        return "\n".join(lines) + "\n"

    def method_reason(self) -> str:
        """Why ``ci95`` holds the interval it holds."""
        if self.interval_method.endswith("+held"):
            from fdident.identify.held import reason

            return reason(self)
        shows = ""
        if self.adequacy is not None:
            shows = (", which counts the model-form error this fit's residual shows"
                     if not self.adequacy.adequate else "")  # fmt: skip
        if self.interval_method == "floor-quadrature":
            return ("the fit is not adequate: its residual repeats every cycle, a model-form "
                    "error, so the interval combines the runs' disagreement with the largest "
                    "shift of each parameter by a discrepancy as large as that systematic "
                    "misfit (1.2 times, in quadrature); chosen by measurement "
                    "(benchmarks/bench_coverage.py)")  # fmt: skip
        if self.interval_method == "set-membership":
            return ("the fit is not adequate: its residual repeats every cycle, a model-form "
                    "error, so the interval holds every parameter set whose fit is worse by "
                    f"less than that systematic misfit (fewer than {MIN_JACKKNIFE_RUNS} runs "
                    "for the bias-bounded jackknife); chosen by measurement "
                    "(benchmarks/bench_coverage.py)")  # fmt: skip
        if self.interval_method in ("jackknife-runs", "jackknife-floor"):
            floor = (", never narrower than Wald (a jackknife over few runs is itself "
                     "uncertain)" if self.interval_method == "jackknife-floor" else "")  # fmt: skip
            return ("how far the estimate moves when one run is left out: the runs' "
                    f"disagreement{floor}{shows}; chosen by measurement "
                    "(benchmarks/bench_coverage.py)")  # fmt: skip
        if self.interval_method == "wald" and len(self.intervals) > 1:
            return (f"fewer than {MIN_JACKKNIFE_RUNS} runs and {MIN_BLOCKS} cycles: too few "
                    "blocks for a robust covariance; residuals taken as independent")  # fmt: skip
        if self.interval_method == FALLBACK_METHOD:
            return (f"fewer than {MIN_JACKKNIFE_RUNS} runs for the run jackknife: residuals "
                    "correlated within a cycle counted, a model-form error not")  # fmt: skip
        return "the only covariance computed"

    def intervals_section(self) -> list[str]:
        """Every interval method side by side, one sentence each."""
        if len(self.intervals) < 2:
            return []
        methods = list(self.intervals)
        lines = ["", "## Intervals by method", "",
                 "| parameter | " + " | ".join(methods) + " |",
                 "|---" * (len(methods) + 1) + "|"]  # fmt: skip
        for name in self.free:
            unit = SPECS[name].file_unit
            cells = [
                "[{:.5g}, {:.5g}]".format(*(from_si(v, unit) for v in self.intervals[m][name]))
                for m in methods
            ]
            lines.append(f"| {name} [{unit}] | " + " | ".join(cells) + " |")
        lines += ["", *(f"- {m}: {describe(m)}." for m in methods)]
        if self.noise is not None:
            lines += ["", "Per-run noise (fdident.identify.weights): force σ_F, displacement σ_x, "
                      "its effect on the model force σ_xF, the RMS residual and the run's "
                      "weight (1 / the larger of σ_eff and the RMS residual, normalised):", "",
                      "| run | σ_F [N] | σ_x [mm] | σ_xF [N] | RMS residual [N] | weight |",
                      "|---|---|---|---|---|---|"]  # fmt: skip
            for run, e in self.noise.as_dict().items():
                lines.append(f"| {run} | {e['force_noise_N']:.3g} | "
                             f"{e['displacement_noise_mm']:.3g} | {e['propagated_noise_N']:.3g} "
                             f"| {e['residual_rms_N']:.3g} | {e['weight']:.3g} |")  # fmt: skip
        return lines

    def distrusted_intervals(self) -> dict[str, list[str]]:
        """The free parameters whose 95 % interval (``ci95``) is suspect, each with the reasons."""
        out: dict[str, list[str]] = {}
        for i, name in enumerate(self.free):
            reasons = []
            value, se, (low, high) = self.parameters[name], self.std_error[name], self.ci95[name]
            spec = SPECS[name]
            if not math.isfinite(se):
                reasons.append("its standard error is undetermined")
            elif low > 0 and high / low > WIDE_FACTOR:
                reasons.append(f"its 95 % interval spans a factor {high / low:.3g}")
            elif low <= 0 < value and (high - low) / 2 > WIDE_RELATIVE * abs(value):
                reasons.append(f"its 95 % interval is ±{50 * (high - low) / abs(value):.0f} %")
            if name in self.uncertainty.at_bound:
                reasons.append("it ended at or near its bound")
            elif math.isfinite(se) and (low < spec.lower or high > spec.upper):
                reasons.append("its interval reaches beyond a declared bound")
            for j, other in enumerate(self.free):
                c = self.correlation[i, j] if self.correlation.size else math.nan
                if j != i and math.isfinite(c) and abs(c) > SUSPECT_CORRELATION:
                    reasons.append(f"correlated with {other} ({c:+.2f})")
            if reasons:
                out[name] = reasons
        return out

    def _beyond_noise(self) -> str:
        """What ``ci95`` counts that a likelihood of the noise alone does not ('' if nothing)."""
        if self.interval_method.endswith("+held"):
            return "the errors of the parameters held at their given values"
        if self.adequacy is not None and not self.adequacy.adequate:
            return "the model-form misfit"
        return ""

    def profile_section(self, measurements=None, fit_dir=None) -> list[str]:
        """The report's pointer to ``fdident profile``: the command for the parameters whose
        95 % intervals are suspect, and the link to its report in ``profile/`` beside this one.

        ``measurements`` and ``fit_dir`` fill in the command's paths when known.
        """
        from fdident.model.damper import ModelOptions

        suspect = self.distrusted_intervals()
        names = list(suspect) or list(self.free)
        settings = getattr(self.settings, "as_dict", dict)()
        defaults = ModelOptions().as_dict()
        options = [f"--option {k}={v}" for k, v in settings.get("model_options", {}).items()
                   if defaults.get(k) != v]  # fmt: skip
        folder = "FIT_DIR" if fit_dir is None else str(fit_dir)
        command = " ".join([
            "fdident profile", "MEASUREMENTS_DIR" if measurements is None else str(measurements),
            f"--params {folder}/fitted.yaml", f"--free {','.join(self.free)}",
            f"--profile {','.join(names)}", *options, f"--out {folder}/profile",
        ])  # fmt: skip
        lines = ["## Profile likelihood", ""]
        if suspect:
            lines += [f"The 95 % intervals above ({self.interval_method}) are a linearisation "
                      "at the optimum. They are not to be trusted here:", ""]  # fmt: skip
            lines += [f"- {name}: {'; '.join(why)}" for name, why in suspect.items()]
            lines += ["", "The profile likelihood tells what the data determine about them "
                      "(each fixed on a grid, the others re-fitted):"]  # fmt: skip
            counted = self._beyond_noise()
            if counted:
                lines[-1] = (f"{lines[-1][:-1]}. It counts the force noise only, not "
                             f"{counted}, which the intervals above include: where one is wide "
                             "for that reason, the profile is narrower and does not replace "
                             "it:")  # fmt: skip
        else:
            lines += ["No 95 % interval above looks suspect (none wide, correlated beyond "
                      f"±{SUSPECT_CORRELATION} or at a bound). The profile likelihood checks "
                      "them without the linearisation:"]  # fmt: skip
        if self.settings is not None and _non_default_settings(self.settings):
            lines[-1] += " (with this fit's --config)"
        lines += ["", f"    {command}", "",
                  "Its results, when written there: "
                  "[profile/profile_report.md](profile/profile_report.md)."]  # fmt: skip
        return lines


def conditioning_lines(conditioning) -> list[str]:
    """The report section on what drove the model per run (:mod:`fdident.rig.conditioning`)."""
    if not conditioning:
        return []
    lines = ["", "## Input conditioning", "",
             "What drove the model per run (fdident.rig.conditioning): the cutoff and any line "
             "removed from the displacement.", ""]  # fmt: skip
    return lines + [f"- {name}: {text}" for name, text in conditioning.items()]


#: The largest |ln factor| of a log-scaled parameter's interval that is formed (e^700 is near
#: the largest double): a wider spread, or a shift that moves the centre further, leaves the
#: interval unresolved, (0, ∞).
LOG_FACTOR_LIMIT = 700.0


def _intervals(problem, values, slope, cov: Covariance):
    """Standard errors [SI] and 95 % intervals of the free parameters from one covariance:
    symmetric in the scaled θ (a log-scaled parameter's interval is a factor either way)
    about the estimate, or about the estimate + ``cov.shift`` (θ) when the method has one."""
    t = t_quantile(cov.dof)
    std, ci = {}, {}
    for i, name in enumerate(problem.free):
        se = float(cov.std_error_theta[i]) if np.isfinite(cov.covariance_theta[i, i]) else math.nan
        std[name] = float(slope[i] * se)
        shift = 0.0 if cov.shift is None else float(cov.shift[i])
        if problem.scaling.kinds[i] == "log":
            shift = shift if math.isfinite(shift) else 0.0
            if abs(shift) > LOG_FACTOR_LIMIT:  # a centre e^shift beyond floating point
                ci[name] = (0.0, math.inf)  # unresolved
                continue
            centre = values[i] * math.exp(shift)
            spread = math.exp(min(t * se, LOG_FACTOR_LIMIT)) if math.isfinite(se) else math.inf
            ci[name] = (centre / spread, centre * spread)  # unresolved: (0, inf)
        else:
            centre = values[i] + slope[i] * shift if math.isfinite(shift) else values[i]
            ci[name] = (centre - t * std[name], centre + t * std[name])
    return std, ci


def choose_method(adequacy: Adequacy | None, intervals: dict, methods: dict) -> str:
    """The interval in ``ci95``: the model-form one when the data show model-form error (the
    fit is not adequate; floor-quadrature, with fewer than MIN_JACKKNIFE_RUNS runs set
    membership), else the statistical default (both chosen by measurement,
    benchmarks/bench_coverage.py); with fewer than MIN_JACKKNIFE_RUNS runs the cycle
    sandwich, and with fewer than MIN_BLOCKS cycles Wald (a covariance estimated from a
    handful of blocks is itself too uncertain)."""
    if adequacy is not None and not adequacy.adequate:
        for method in MODEL_FORM_METHODS:
            if method in intervals:
                return method
    if STATISTICAL_METHOD in intervals:
        return STATISTICAL_METHOD
    fallback = methods.get(FALLBACK_METHOD)
    if fallback is not None and fallback.dof + 1 >= MIN_BLOCKS:
        return FALLBACK_METHOD
    return "wald"


def _non_default_settings(settings) -> bool:
    """Whether fit settings other than the model options differ from the defaults."""
    mine = {k: v for k, v in settings.as_dict().items() if k != "model_options"}
    defaults = {k: v for k, v in type(settings)().as_dict().items() if k != "model_options"}
    return mine != defaults
