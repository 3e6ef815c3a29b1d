"""The outcome of a fit: fitted parameters with uncertainty, YAML export and a report."""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from fdident import __version__
from fdident.errors import ConvergenceError
from fdident.identify.adequacy import Adequacy, assess
from fdident.identify.uncertainty import Uncertainty, t_quantile
from fdident.parameters import SPECS, ParameterSet, parameters_document, write_yaml
from fdident.units import from_si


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

    @property
    def warnings(self) -> list[str]:
        return self.uncertainty.warnings

    @classmethod
    def from_solution(cls, *, problem, w, analysis: Uncertainty, status, success, iterations,
                      initial_cost, final_cost, wall_time, settings) -> FitResult:  # fmt: skip
        theta = w[problem.index_theta]
        values = problem.scaling.to_physical(theta)
        fitted = ParameterSet(
            {**problem.start, **dict(zip(problem.free, values, strict=True))},
            source=f"fitted from {problem.start.source}",
        )
        slope = problem.scaling.derivative(theta)
        t = t_quantile(analysis.dof)
        std, ci = {}, {}
        for i, name in enumerate(problem.free):
            se = float(analysis.std_error_theta[i])
            std[name] = float(slope[i] * se)
            if problem.scaling.kinds[i] == "log":
                spread = math.exp(min(t * se, 700.0))  # an unresolved parameter: CI ~ (0, inf)
                ci[name] = (values[i] / spread, values[i] * spread)
            else:
                ci[name] = (values[i] - t * std[name], values[i] + t * std[name])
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
        return cls(
            start=problem.start,
            parameters=fitted,
            free=list(problem.free),
            std_error=std,
            ci95=ci,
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
            adequacy=assess(problem.runs, traces),
            settings=settings,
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
                "cost": "0.5 * sum(((F_model + offset - F_measured) / force_scale)^2)",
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
        for name in self.free:
            entry = doc["parameters"][name]
            unit = entry["unit"]
            entry["std_error"] = from_si(self.std_error[name], unit)
            entry["ci95"] = [from_si(v, unit) for v in self.ci95[name]]
            entry["start"] = from_si(self.start[name], unit)
        return doc

    def write_yaml(self, path: str | Path, data_hash: str = "", force: bool = False) -> Path:
        """Write ``fitted.yaml``; refuses a non-converged fit unless ``force``."""
        header = (
            "" if self.success else "# WARNING: the fit did NOT converge (written with --force)\n"
        )
        return write_yaml(path, self.document(data_hash, force), header)

    def report(self) -> str:
        """A readable Markdown summary."""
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
            "| parameter | unit | start | fitted | std. error | 95 % CI |",
            "|---|---|---|---|---|---|",
        ]
        for name in self.free:
            unit = SPECS[name].file_unit
            conv = lambda v, u=unit: from_si(v, u)  # noqa: E731
            low, high = self.ci95[name]
            lines.append(
                f"| {name} | {unit} | {conv(self.start[name]):.5g} | "
                f"{conv(self.parameters[name]):.5g} | {conv(self.std_error[name]):.3g} | "
                f"[{conv(low):.5g}, {conv(high):.5g}] |"
            )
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
        return "\n".join(lines) + "\n"
