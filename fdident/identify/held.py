"""What the parameters held at catalogue values do to the fitted ones (consider covariance).

A fit frees some parameters and holds the others at the values of the start file, usually
catalogue values. When a held value is wrong, the free parameters absorb its error: the fit
can stay adequate (its residual at the noise level, nothing repeating every cycle) while the
fitted values lie many standard errors from the truth, since the statistical intervals count
the noise only. This module gives what a held value's error does to the fitted ones, the
consider analysis of orbit determination (Schmidt; Tapley, Schutz & Born, Statistical Orbit
Determination, Sec. 6.2):

    S = ∂θ̂_f/∂θ_h = −(J_fᵀWJ_f)⁺·J_fᵀW·J_h,     C_held = S·diag(σ_h²)·Sᵀ,

at the fit's optimum, with J_f and J_h the weighted residual sensitivities to the free and
held parameters (each run's mean removed: the force offsets eliminated, as in
:mod:`fdident.identify.uncertainty`), from the same sample map and the same single shooting
from the pinned periodic starts as the fit's own Jacobian. θ is the fit's scaled variable:
ln p for a log-scaled parameter, (p − p₀)/|p₀| for an affine one, so for either a held
parameter's θ_h is its relative error to first order, and S is an elasticity (per cent of
the free parameter per per cent of the held one).

σ_h is the held parameter's **tolerance**: its relative standard uncertainty (1 σ), taken as
the standard deviation of ln p_h (0.1: ±10 % one sigma; a factor 2 either way, log-uniform,
is σ = ln 2/√3 = 0.40). It comes from the fit settings (``held_tolerance``); the held value
is the best guess (the error has zero mean) and the held errors are independent of each
other and of the noise, so the covariances add: an interval that counts both is

    Cov = C_stat + (z/t)²·C_held,   half-width t·√Cov_ii = √((t·se_stat)² + (z·se_held)²)

(z = 1.96 the normal quantile of a tolerance, t the statistical interval's Student quantile),
which is what :func:`combined` returns for any of the fit's interval methods.

The sensitivity is a linearisation at the optimum. For tolerances as large as a factor 2
the fitted values may move nonlinearly; ``benchmarks/bench_held.py`` measures refits with
the held value moved against S·Δ (docs/model.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fdident.errors import ConfigError
from fdident.parameters import SPECS
from fdident.units import from_si

KEY = "held_tolerance"
SENSITIVITY_KEY = "held_sensitivity"
Z95 = 1.959963984540054  # normal 97.5 % quantile: a tolerance is a known, not estimated, σ
HELD = "held"  # the interval method of the held term alone
SUFFIX = "+held"  # a statistical or model-form interval with the held term added
ALL = "all"  # held_sensitivity: every held parameter the model uses (and is not zero)
NEGLIGIBLE = 1e-9  # an elasticity below this is rounding (the parameter does not enter there)

DESCRIPTION = (
    "the held parameters' tolerances alone (consider covariance, Schmidt): S·diag(σ_h²)·Sᵀ "
    "with S = −(J_fᵀWJ_f)⁺J_fᵀWJ_h the shift of each fitted value per relative error of a "
    "held one (linearised at the optimum), σ_h the relative 1-σ tolerance of fit setting "
    "held_tolerance; normal quantile"
)


def describe_method(method: str) -> str:
    """The text of an interval method: :data:`fdident.identify.uncertainty.METHODS`, or the
    held term (``held`` alone, ``METHOD+held`` added to a method)."""
    from fdident.identify.uncertainty import METHODS

    if method in METHODS:
        return METHODS[method]
    if method == HELD:
        return DESCRIPTION
    if method.endswith(SUFFIX):
        return (f"{describe_method(method[: -len(SUFFIX)])}; plus the held parameters' "
                "tolerances (consider covariance): Cov + (z/t)²·S·diag(σ_h²)·Sᵀ, i.e. the "
                "half-widths added in quadrature, √((t·se)² + (1.96·se_held)²)")  # fmt: skip
    return method


def check_settings(tolerance, sensitivity, file=None) -> tuple[dict[str, float], list | str]:
    """``held_tolerance`` and ``held_sensitivity`` of the fit settings, checked on their own
    (names declared, tolerances finite and >= 0); the free set is checked by
    :func:`check_against`. Raises :class:`ConfigError` naming ``file`` and the key."""
    if tolerance is None:
        tolerance = {}
    if not isinstance(tolerance, dict):
        raise ConfigError(f"{KEY} must map held parameter names to relative 1-σ tolerances "
                          f"(e.g. {{k_a: 0.3}}), got {tolerance!r}", file=file,
                          location=f"key '{KEY}'")  # fmt: skip
    out = {}
    for name, value in tolerance.items():
        where = f"key '{KEY}.{name}'"
        if name not in SPECS:
            raise ConfigError(f"{name!r} is not a damper parameter (see fdident.parameters)",
                              file=file, location=where)  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"the tolerance must be a number (relative 1 σ, e.g. 0.3 for "
                              f"30 %), got {value!r}", file=file, location=where)  # fmt: skip
        if not math.isfinite(value) or value < 0:
            raise ConfigError(f"the tolerance must be finite and >= 0 (relative 1 σ), got "
                              f"{value!r}", file=file, location=where)  # fmt: skip
        out[name] = float(value)
    if sensitivity is None:
        sensitivity = []
    if sensitivity == ALL:
        return out, sensitivity
    if not isinstance(sensitivity, list | tuple):
        raise ConfigError(f"{SENSITIVITY_KEY} must be a list of parameter names or {ALL!r}, "
                          f"got {sensitivity!r}", file=file,
                          location=f"key '{SENSITIVITY_KEY}'")  # fmt: skip
    for name in sensitivity:
        if name not in SPECS:
            raise ConfigError(f"{name!r} is not a damper parameter (see fdident.parameters)",
                              file=file, location=f"key '{SENSITIVITY_KEY}'")  # fmt: skip
    return out, list(sensitivity)


def check_against(settings, free, start, file=None, model_options=None) -> list[str]:
    """The held parameters of a fit (tolerance first, then the other ones asked for), refused
    before any fit: a held name that is free, a parameter the model does not use with these
    options, or one whose held value is 0 (a relative tolerance of 0 means nothing)."""
    from fdident.model.damper import ModelOptions

    tolerance, sensitivity = check_settings(settings.held_tolerance, settings.held_sensitivity,
                                            file)  # fmt: skip
    options = ModelOptions.from_mapping(settings.model_options if model_options is None
                                        else model_options)  # fmt: skip
    unused = set(options.unused_parameters())
    free = set(free)
    for name in tolerance:
        where = f"key '{KEY}.{name}'"
        if name in free:
            raise ConfigError(f"{name} is free in this fit: a tolerance is for a held "
                              "parameter (remove it from --free or from the tolerances)",
                              file=file, location=where)  # fmt: skip
        if name in unused:
            raise ConfigError(f"{name} is not used by the model with these options",
                              file=file, location=where)  # fmt: skip
        if start[name] == 0:
            raise ConfigError(f"{name} is held at 0: a relative tolerance of it means nothing",
                              file=file, location=where)  # fmt: skip
    if sensitivity == ALL:
        others = [n for n in SPECS if n not in free and n not in unused and start[n] != 0]
    else:
        for name in sensitivity:
            if name in free:
                raise ConfigError(f"{name} is free in this fit, not held", file=file,
                                  location=f"key '{SENSITIVITY_KEY}'")  # fmt: skip
        others = [n for n in sensitivity if n not in unused and start[n] != 0]
    return list(tolerance) + [n for n in others if n not in tolerance]


@dataclass
class HeldTerm:
    """The held parameters' effect on a fit (module docstring).

    ``sensitivity`` (n_free, n_held): S = ∂θ̂_f/∂θ_h in the scaled variables (an elasticity
    for log-scaled ones). ``tolerance``: relative 1-σ per held parameter (those without one
    are in the sensitivity table only). ``std_error_theta``: the statistical standard error of
    each free θ the table divides by (the fit's ``ci95`` method before the held term)."""

    free: list[str]
    held: list[str]
    values: dict[str, float]  # the held values [SI]
    sensitivity: np.ndarray
    tolerance: dict[str, float]
    std_error_theta: np.ndarray
    base_method: str
    wall_time: float = 0.0
    notes: list[str] = field(default_factory=list)

    def covariance(self) -> np.ndarray:
        """C_held = S·diag(σ_h²)·Sᵀ over the held parameters with a tolerance (θ units)."""
        sigma = np.array([self.tolerance.get(n, 0.0) for n in self.held])
        s = np.nan_to_num(self.sensitivity)
        cov = (s * sigma**2) @ s.T
        bad = ~np.all(np.isfinite(self.sensitivity[:, sigma > 0]), axis=1)
        cov[bad, :] = cov[:, bad] = np.nan
        return cov

    def std_error(self) -> np.ndarray:
        """se_held of each free θ."""
        return np.sqrt(np.clip(np.diag(self.covariance()), 0, None))

    def shares(self) -> dict[str, np.ndarray]:
        """Per held parameter with a tolerance: |S_ih|·σ_h, its part of se_held (θ units)."""
        return {h: np.abs(self.sensitivity[:, j]) * self.tolerance[h]
                for j, h in enumerate(self.held) if self.tolerance.get(h, 0.0) > 0}  # fmt: skip

    def in_standard_errors(self, percent: float = 1.0) -> np.ndarray:
        """The shift of each free parameter, in its statistical standard errors, by a
        ``percent`` % error of each held one (n_free, n_held)."""
        se = np.where(self.std_error_theta > 0, self.std_error_theta, np.nan)
        return self.sensitivity * (percent / 100.0) / se[:, None]

    def as_dict(self) -> dict:
        """fitted.yaml's ``fit.held``."""
        table = self.in_standard_errors()
        se_held = self.std_error()

        def number(v):
            return None if not np.isfinite(v) else float(f"{v:.6g}")

        return {
            "meaning": "consider analysis (docs/model.md, 'Held parameters'): sensitivity = "
            "d ln p_free / d ln p_held (scaled variables, an elasticity) at the optimum; "
            "tolerance = relative 1-sigma of each held value (std of ln p); se_held = the "
            "resulting standard error of ln p_free; se_per_percent = shift of each free "
            f"parameter in its statistical standard errors ({self.base_method}) per 1 % "
            "error of the held one",
            "held_values": {
                h: {
                    "value": from_si(self.values[h], SPECS[h].file_unit),
                    "unit": SPECS[h].file_unit,
                }
                for h in self.held
            },  # fmt: skip
            "tolerance": {h: self.tolerance[h] for h in self.held if h in self.tolerance},
            "sensitivity": {
                f: {h: number(self.sensitivity[i, j]) for j, h in enumerate(self.held)}
                for i, f in enumerate(self.free)
            },  # fmt: skip
            "se_per_percent": {
                f: {h: number(table[i, j]) for j, h in enumerate(self.held)}
                for i, f in enumerate(self.free)
            },  # fmt: skip
            "se_held": {f: number(se_held[i]) for i, f in enumerate(self.free)}
            if self.tolerance
            else {},
            "statistical_method": self.base_method,
            "notes": list(self.notes),
        }

    def report_lines(self) -> list[str]:
        """The fit report's section on the held parameters."""
        table = self.in_standard_errors()
        lines = ["", "## Held parameters", "",
                 "The parameters held at their start values move the fitted ones when those "
                 "values are wrong: the fit absorbs the error and can stay adequate "
                 "(consider analysis, docs/model.md). Each cell is the shift of the free "
                 "parameter, in its statistical standard errors "
                 f"({self.base_method}), by a 1 % error of the held one, and in brackets "
                 "the elasticity (% per %), linearised at the optimum; the held parameters "
                 "that matter most first.", "",
                 "| held | value | " + " | ".join(self.free) + " |",
                 "|---" * (len(self.free) + 2) + "|"]  # fmt: skip
        order = np.argsort(-np.nanmax(np.abs(np.nan_to_num(table, nan=0.0)), axis=0),
                           kind="stable")  # fmt: skip
        for j in order:
            name = self.held[j]
            unit = SPECS[name].file_unit
            cells = [
                "n/a" if not np.isfinite(table[i, j])
                else "0" if abs(self.sensitivity[i, j]) < NEGLIGIBLE
                else f"{table[i, j]:+.3g} ({self.sensitivity[i, j]:+.3g})"
                for i in range(len(self.free))
            ]  # fmt: skip
            value = f"{from_si(self.values[name], unit):.5g} {unit}"
            lines.append(f"| {name} | {value} | " + " | ".join(cells) + " |")
        if self.tolerance:
            shares = self.shares()
            se_held = self.std_error()
            tol = ", ".join(f"{h} {100 * t:g} %" for h, t in self.tolerance.items())
            lines += ["", f"Tolerances (relative 1 σ, fit setting {KEY}): {tol}. What they "
                      "add to each fitted value (standard errors of ln p, i.e. relative; "
                      "the statistical one beside it):", "",
                      "| free | statistical se | se_held | se_held / se | largest part |",
                      "|---|---|---|---|---|"]  # fmt: skip
            for i, name in enumerate(self.free):
                se = float(self.std_error_theta[i])
                part = max(shares, key=lambda h, i=i: shares[h][i]) if shares else "-"
                ratio = se_held[i] / se if se > 0 else math.inf
                lines.append(f"| {name} | {100 * se:.3g} % | {100 * se_held[i]:.3g} % | "
                             f"{ratio:.3g} | {part} |")  # fmt: skip
        else:
            lines += ["", f"No tolerances given (fit setting {KEY}, e.g. "
                      f"`{KEY}: {{{self.held[0]}: 0.2}}` for 20 % one sigma): the intervals "
                      "above do not count the held values' errors."]  # fmt: skip
        if self.notes:
            lines += ["", *(f"- {n}" for n in self.notes)]
        return lines


def sensitivity(problem, w: np.ndarray, held: list[str], inverse: np.ndarray,
                projected: np.ndarray) -> np.ndarray:  # fmt: skip
    """S = −(J_fᵀWJ_f)⁺·J_fᵀW·J_h at the solution ``w`` of ``problem``.

    ``inverse`` is (J_fᵀWJ_f)⁺ and ``projected`` J_f (rows weighted, run means removed) of the
    fit (:class:`fdident.identify.misfit.FitArrays`). J_h comes from a problem over the same
    runs with the held parameters free as well (its own compiled sample map), started at
    the fitted values, evaluated once by single shooting from the fit's pinned starts with
    the fit's run weights."""
    return consider(inverse, projected, held_jacobian(problem, w, held))


def consider(inverse: np.ndarray, jac_free: np.ndarray, jac_held: np.ndarray) -> np.ndarray:
    """S = −(J_fᵀWJ_f)⁺·J_fᵀW·J_h from ``inverse`` = (J_fᵀWJ_f)⁺ and the weighted Jacobians
    (rows already carry √W): the Gauss–Newton shift of the least-squares optimum of the free
    parameters per unit change of each held one."""
    return -inverse @ (np.asarray(jac_free).T @ np.asarray(jac_held))


def held_jacobian(problem, w: np.ndarray, held: list[str]) -> np.ndarray:
    """J_h: the fit's weighted, projected residual sensitivities to ``held`` in their scaled
    variables (ln p, or (p − p_h)/|p_h|), at the solution ``w``."""
    from fdident.identify.problem import ShootingProblem

    if not problem.mapping.is_plain:
        raise ConfigError("held parameters' tolerances are not computed for a fit with "
                          "conditions.csv or --per-group", location=f"key '{KEY}'")  # fmt: skip
    values = problem.scaling.to_physical(w[problem.index_theta])
    at_fit = problem.start.replace(**dict(zip(problem.free, values, strict=True)))
    wider = ShootingProblem(problem.runs, at_fit, list(problem.free) + list(held),
                            problem.settings)  # fmt: skip
    wider.set_run_weights(problem.run_weights)
    theta = np.zeros(wider.n_free)
    _, jac = wider.single_shooting(theta, problem.pinned_starts(w))
    return wider.project(jac[:, problem.n_free :])


def held_term(problem, w, analysis, held, tolerance, base_method, se_theta) -> HeldTerm:
    """The :class:`HeldTerm` of a fit's solution (``analysis``: its
    :class:`fdident.identify.uncertainty.Uncertainty`)."""
    import time

    started = time.perf_counter()
    inverse = np.nan_to_num(analysis.methods["wald"].covariance_theta) / analysis.residual_variance
    s = sensitivity(problem, w, held, inverse, analysis.arrays.jac)
    undetermined = np.array([n in analysis.undetermined for n in problem.free])
    s[undetermined, :] = np.nan
    values = {h: float(problem.start[h]) for h in held}
    term = HeldTerm(list(problem.free), list(held), values, s, dict(tolerance),
                    np.asarray(se_theta, dtype=float), base_method)  # fmt: skip
    term.wall_time = time.perf_counter() - started
    large = [h for h, t in tolerance.items() if t > 0.2]
    if large:
        term.notes.append(
            f"tolerances above 20 % ({', '.join(large)}): the fitted values may move "
            "nonlinearly with the held ones; the interval is a linearisation "
            "(benchmarks/bench_held.py measures how far it holds: README 'Uncertainty')"
        )
    return term


def combined(covariance_theta: np.ndarray, dof: int, held_covariance: np.ndarray,
             t_quantile) -> np.ndarray:  # fmt: skip
    """A method's covariance with the held term added: C + (z/t)²·C_held, so that its
    t-quantile half-width is √((t·se)² + (z·se_held)²)."""
    t = t_quantile(dof)
    return np.asarray(covariance_theta) + (Z95 / t) ** 2 * held_covariance


def attach(result, problem, w, settings) -> None:
    """Add the held term to a fit's ``result`` (fit settings ``held_tolerance``,
    ``held_sensitivity``): ``result.held`` (the table), and with tolerances the interval
    ``held`` (the term alone) and ``METHOD+held`` (ci95's method with it), which then goes in
    ``ci95``."""
    from fdident.bands import covariance_entry
    from fdident.identify.result import _intervals
    from fdident.identify.uncertainty import Covariance, t_quantile

    held = check_against(settings, problem.free, problem.start)
    if not held:
        return
    tolerance = {h: t for h, t in check_settings(settings.held_tolerance, [])[0].items()}
    analysis = result.uncertainty
    base = result.interval_method
    methods = analysis.methods
    base_cov = methods[base] if base in methods else methods["wald"]
    term = held_term(problem, w, analysis, held, tolerance, base, base_cov.std_error_theta)
    result.held = term
    result.provenance["held"] = term.as_dict()
    if not any(t > 0 for t in tolerance.values()):
        return
    theta = w[problem.index_theta]
    values = problem.scaling.to_physical(theta)
    slope = problem.scaling.derivative(theta)
    scaling = problem.scaling
    held_cov = term.covariance()
    alone = Covariance(HELD, held_cov, 10**9)  # a tolerance is a known σ: normal quantile
    both = Covariance(base + SUFFIX, combined(base_cov.covariance_theta, base_cov.dof, held_cov,
                                              t_quantile), base_cov.dof)  # fmt: skip
    for cov in (alone, both):
        errors, intervals = _intervals(problem, values, slope, cov)
        result.intervals[cov.method] = intervals
        result.interval_std_error[cov.method] = errors
        result.covariances[cov.method] = covariance_entry(problem.free, scaling.kinds,
                                                          scaling.scales, cov.covariance_theta,
                                                          cov.dof)  # fmt: skip
    result.interval_method = both.method
    result.ci95 = result.intervals[both.method]
    result.std_error = result.interval_std_error[both.method]


def reason(result) -> str:
    """Why ``ci95`` holds ``METHOD+held``: the reason for METHOD and the held term."""
    from dataclasses import replace

    base = result.interval_method[: -len(SUFFIX)]
    tol = ", ".join(f"{h} {100 * t:g} %" for h, t in result.held.tolerance.items() if t > 0)
    return (f"{replace(result, interval_method=base).method_reason()}; with the error of the "
            f"parameters held at their start values added in quadrature (consider "
            f"covariance; tolerances, relative 1 σ: {tol})")  # fmt: skip


def not_counted(result) -> list[str]:
    """The report's line for a fit without held settings: the intervals do not count the
    held values' errors, and how to see which matter."""
    from fdident.model.damper import ModelOptions

    free = set(getattr(result, "free", ()))
    options = getattr(result.settings, "model_options", None) or {}
    unused = set(ModelOptions.from_mapping(options).unused_parameters())
    held = [n for n in SPECS if n not in free and n not in unused]
    return ["", "## Held parameters", "",
            f"{len(held)} parameters are held at their start "
            "values; the intervals above do not count their errors. Fit setting "
            f"`{SENSITIVITY_KEY}: all` tabulates what a 1 % error of each does to the fitted "
            f"values, `{KEY}: {{NAME: relative 1 σ}}` adds it to ci95 (docs/model.md, "
            "'Held parameters')."]  # fmt: skip
