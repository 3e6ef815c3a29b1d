"""Profile likelihood: what the data really determine about each free parameter.

For a profiled parameter P the fit is repeated with P fixed on a grid and every other
free parameter (and each run's force offset) re-optimised; each grid point starts from the
solution at its neighbour, walking outward from the optimum in both directions (Raue et
al., Bioinformatics 25, 2009). With the force noise Gaussian of variance σ², estimated as
at the optimum by the fit's covariance (s² = ‖e‖²/dof, :mod:`fdident.identify.uncertainty`,
in the scaled residual units of the cost ½‖e‖²), twice the negative log-likelihood is
‖e‖²/s² up to a constant, so along the profile

    Δ(2·NLL)(P) = 2·(cost(P) − cost*) / s²,

and the 95 % likelihood interval is where Δ(2·NLL) < χ²₁(0.95) = 3.84. For a model linear
in its parameters this is exactly the Wald interval P̂ ± 1.96·SE of the covariance; where
the two differ, the linearisation behind the Wald interval is what fails.

The walk works in the coordinate u the fit uses (u = ln(P/P̂) for log-scaled parameters,
u = (P − P̂)/s for affine ones). Its first step is half the Wald standard error in u (0.1 when
that is not finite), then each step is sized so that √Δ(2·NLL) grows by about a quarter of
√3.84 (at most doubling or halving, at most ``max_step``). A side ends when Δ(2·NLL) crosses
3.84, at the parameter's bound, after ``max_points`` points, or when a point cannot be
computed. The interval end is interpolated linearly in √Δ(2·NLL) (exact for a parabola).

Verdicts: *identifiable* when both sides cross the threshold; *structurally
non-identifiable* when neither does, both reach the parameter's bounds and Δ(2·NLL) stays
below ``FLAT_TOLERANCE`` everywhere (the likelihood does not depend on P at all within its
bounds); *practically non-identifiable* when a side stays below the threshold up to the
bound but the profile is not flat; *not determined* when a side that did not cross ended
otherwise (``max_points`` reached, or a point could not be computed). The two sides of
every parameter are independent tasks for :func:`fdident.parallel.run_tasks`: serially, on a
process pool or on Dask, with identical results. Each side builds the fit's own problem once
(its free set, so its compiled sample map comes from the cache) and solves every point in it
by the fit's trust region with the profiled entry of θ held
(:func:`fdident.identify.solve.solve_with_fixed`); a fit made with IPOPT is profiled by the
trust region too.

A fit over a damper's settings (``--per-group``, :mod:`fdident.identify.conditions`) is
profiled value by value, named as the fit names them: a shared parameter by its key
(``A_PVO``), one group's value as ``A_BVO@click_12``, and a per-group parameter's key alone
(``A_BVO``) stands for its value in every group (:func:`resolve_profiled`). Each point fixes
that one value and re-fits every other one, the shared ones and every group's, with each run's
own conditions; the report lists the shared values once and the per-group ones per group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from fdident.errors import ConfigError, FdidentError, FitError
from fdident.identify.conditions import GROUP_SEPARATOR, label, parameter_of
from fdident.identify.groups import fitted_values
from fdident.identify.scaling import ParameterScaling
from fdident.parameters import SPECS, ParameterSet
from fdident.units import from_si

#: χ²(1) 95 % quantile: the Δ(2·NLL) threshold of a 95 % likelihood interval (3.841).
THRESHOLD = float(stats.chi2.ppf(0.95, 1))
#: A profile is flat where Δ(2·NLL) stays below this everywhere explored (the trust region's
#: restart tolerance, 1e-5 of the cost, is about 0.005 in Δ(2·NLL) on a 2-run data set).
FLAT_TOLERANCE = 0.1
#: Aimed growth of √Δ(2·NLL) per step: a quarter of √3.84, so about four steps to the threshold.
TARGET_INCREMENT = 0.25 * math.sqrt(THRESHOLD)
#: √THRESHOLD, and how near to it in √Δ(2·NLL) a point counts as at the crossing (±5 %).
ROOT_THRESHOLD = math.sqrt(THRESHOLD)
NEAR_THRESHOLD = 0.05 * ROOT_THRESHOLD
#: Extra fits at most to narrow a crossing bracket that is wider than two aimed steps.
MAX_REFINEMENTS = 6
#: First step [u] when the Wald standard error is not finite (an undetermined parameter).
UNDETERMINED_FIRST_STEP = 0.1
#: Points whose Δ(2·NLL) lies below this are a lower cost than the fit's own optimum.
BELOW_OPTIMUM = -FLAT_TOLERANCE

SIDES = ("lower", "upper")
VERDICTS = ("identifiable", "practically non-identifiable", "structurally non-identifiable",
            "not determined")  # fmt: skip


@dataclass(frozen=True)
class ProfileSettings:
    """How far and how finely each profile is walked.

    Attributes
    ----------
    max_points
        Points per side at most (each is a fit).
    first_step
        First step as a fraction of the Wald standard error in u [-].
    max_step
        Largest step in u (a factor e per step for a log-scaled parameter).
    """

    max_points: int = 20
    first_step: float = 0.5
    max_step: float = 1.0

    def validate(self) -> ProfileSettings:
        if int(self.max_points) != self.max_points or self.max_points < 1:
            raise ConfigError(f"max_points must be a whole number >= 1, got {self.max_points}",
                              location="--max-points")  # fmt: skip
        if not 0 < self.first_step <= 10:
            raise ConfigError(f"first_step must be in (0, 10] standard errors, got "
                              f"{self.first_step}")  # fmt: skip
        if not self.max_step > 0:
            raise ConfigError(f"max_step must be positive, got {self.max_step}")
        return self


@dataclass(frozen=True)
class ProfilePoint:
    """One fit of the profile: the profiled parameter fixed at ``value``."""

    u: float  # profile coordinate (module docstring)
    value: float  # profiled parameter [SI]
    cost: float  # ½‖e‖² of the fit with the parameter fixed
    converged: bool
    iterations: int
    parameters: dict[str, float]  # every free parameter at this point [SI]


@dataclass(frozen=True)
class Side:
    """One side (lower or upper) of a profile, as one independent task computes it."""

    points: tuple[ProfilePoint, ...]
    end: str  # "crossed", "bound", "range", "failed" or "at bound" (the estimate is there)
    message: str = ""


@dataclass(frozen=True)
class SideTask:
    """Everything one side needs, as plain picklable data (no CasADi objects)."""

    traces: object
    optimum: ParameterSet
    free: tuple[str, ...]
    fit_settings: object  # FitSettings
    name: str
    direction: int  # -1 lower, +1 upper
    first_step: float  # [u]
    bound: float  # [u]
    reference: float  # cost at the optimum
    variance: float  # s², scaled residual units
    settings: ProfileSettings
    run_weights: tuple | None = None  # the fit's per-run residual weights (weighted fit)
    conditions: object = None  # the runs' Conditions (conditions.csv) the fit was made with
    per_group: tuple[str, ...] = ()  # parameters fitted once per group (``free``: the shared)
    group_values: dict | None = None  # {group: {parameter: SI value}} at the optimum


def walk(evaluate, direction: int, first_step: float, bound: float, reference: float,
         variance: float, settings: ProfileSettings) -> Side:  # fmt: skip
    """Walk one side of a profile outward from the optimum (u = 0).

    Parameters
    ----------
    evaluate
        ``evaluate(u, warm) -> (value, cost, converged, iterations, parameters, warm)``: the
        fit with the profiled parameter at u (``value`` [SI]), started from ``warm`` (None: the
        optimum); ``parameters`` are the free ones there [SI]; the returned ``warm`` starts
        the next point.
    direction
        -1 (lower side) or +1 (upper side).
    first_step, bound
        First step and the parameter's bound, in u.
    reference, variance
        Cost at the optimum and s²: Δ(2·NLL) = 2·(cost − reference)/variance.
    settings
        :class:`ProfileSettings`.

    Returns
    -------
    Side
        The points ordered outward. A crossing whose bracket is wider than two aimed steps
        in √Δ(2·NLL) (a first step far too long, a kink) is narrowed by up to
        ``MAX_REFINEMENTS`` fits at the interpolated crossing, each from the nearer point
        below the threshold.
    """
    if direction * bound <= 0:
        return Side((), "at bound", "the estimate lies at this bound")
    points: list[ProfilePoint] = []

    def root(point):
        return math.sqrt(max(2.0 * (point.cost - reference) / variance, 0.0))

    attempted = [0.0]  # where the last fit was tried [u], for the message of a failure

    def run(target, warm):
        attempted[0] = target
        value, cost, converged, iterations, parameters, warm = evaluate(target, warm)
        others = {k: float(v) for k, v in parameters.items()}
        point = ProfilePoint(float(target), float(value), float(cost), bool(converged),
                             int(iterations), others)  # fmt: skip
        points.append(point)
        return point, warm

    def ordered(end, message=""):
        return Side(tuple(sorted(points, key=lambda p: direction * p.u)), end, message)

    below, below_warm, step = None, None, first_step  # the last point below the threshold
    try:
        while len(points) < settings.max_points:
            u = 0.0 if below is None else below.u
            target = u + direction * step
            at_bound = direction * (target - bound) >= 0
            target = bound if at_bound else target
            point, warm = run(target, below_warm)
            if root(point) >= ROOT_THRESHOLD:
                _refine(run, root, below, below_warm, point, settings.max_points - len(points))
                return ordered("crossed")
            if at_bound:
                return ordered("bound")
            increment = root(point) - (0.0 if below is None else root(below))
            factor = 2.0 if increment <= 0 else min(max(TARGET_INCREMENT / increment, 0.5), 2.0)
            step = min(step * factor, settings.max_step)
            below, below_warm = point, warm
    except FdidentError as exc:
        return ordered("failed", f"at u = {attempted[0]:.4g}: {exc}")
    return ordered("range")


def _refine(run, root, below, below_warm, above, budget: int) -> None:
    """Narrow the bracket (below, above) of the threshold crossing: regula falsi on
    √Δ(2·NLL) − √3.84 (Illinois variant: an end kept twice has its value halved)."""
    low_u = 0.0 if below is None else below.u
    f_low = (0.0 if below is None else root(below)) - ROOT_THRESHOLD
    high_u, f_high = above.u, root(above) - ROOT_THRESHOLD
    kept = None
    for _ in range(min(MAX_REFINEMENTS, budget)):
        if f_high - f_low <= 2 * TARGET_INCREMENT:
            return  # as narrow as a normal step
        if f_high <= NEAR_THRESHOLD or (below is not None and -f_low <= NEAR_THRESHOLD):
            return  # a point lies at the crossing already
        point, warm = run(low_u + f_low / (f_low - f_high) * (high_u - low_u), below_warm)
        f_new = root(point) - ROOT_THRESHOLD
        if f_new >= 0:
            high_u, f_high = point.u, f_new
            f_low = f_low / 2 if kept == "low" else f_low
            kept = "low"
        else:
            below, below_warm, low_u, f_low = point, warm, point.u, f_new
            f_high = f_high / 2 if kept == "high" else f_high
            kept = "high"


def profile_side(task: SideTask) -> Side:
    """Compute one side of one profile (the task :func:`profile_likelihood` distributes).

    One :class:`~fdident.identify.problem.ShootingProblem` is built at the optimum with the
    fit's own free set (so its compiled sample map is the fit's, from the cache) and serves
    every point: θ = 0 is the optimum, the profiled entry of θ is u, and each point is the
    trust-region solve (:func:`fdident.identify.solve.solve_with_fixed`) with that entry held,
    started from the neighbouring point's θ. The runs are first brought to the fit's model
    rate, as :func:`~fdident.identify.solve.fit` does.
    """
    from fdident.identify.problem import ShootingProblem
    from fdident.identify.solve import at_model_rate, solve_with_fixed

    settings = task.fit_settings
    runs, _ = at_model_rate(list(task.traces), settings.model_rate)
    mapping = None
    if task.conditions is not None:  # each run with its own row, as the fit had it
        from fdident.identify.conditions import ParameterMapping

        # Every fitted value starts at the optimum (θ = 0 there), each group's at its own.
        mapping = ParameterMapping.build([r.name for r in runs], task.optimum, list(task.free),
                                         task.per_group, task.conditions,
                                         task.group_values)  # fmt: skip
    problem = ShootingProblem(runs, task.optimum, list(task.free), settings, mapping=mapping)
    if task.run_weights is not None:  # the fit's cost, with its per-run weights
        problem.set_run_weights(task.run_weights)
    index = problem.free.index(task.name)

    def at(theta) -> dict[str, float]:
        return dict(zip(problem.free, problem.scaling.to_physical(theta), strict=True))

    if problem.n_free > 1:

        def evaluate(u, warm):
            theta0 = np.zeros(problem.n_free) if warm is None else warm.copy()
            theta0[index] = u
            theta, cost, success, jacobians = solve_with_fixed(problem, theta0, [index], settings)
            parameters = at(theta)
            return parameters[task.name], cost, success, jacobians, parameters, theta

    else:  # nothing else to re-optimise but the offsets, which are the mean residual per run

        def evaluate(u, warm):
            w = problem.initial_guess(np.array([u]))
            cost = 0.5 * float(np.sum(w[problem.index_e] ** 2))
            parameters = at([u])
            return parameters[task.name], cost, True, 0, parameters, None

    return walk(evaluate, task.direction, task.first_step, task.bound, task.reference,
                task.variance, task.settings)  # fmt: skip


@dataclass
class Profile:
    """The profile likelihood of one free parameter, with its interval and verdict."""

    name: str
    estimate: float  # [SI]
    kind: str  # "log" or "affine" (the profile coordinate u)
    slope: float  # dP/du at the estimate [SI]
    std_error: float  # Wald standard error [SI]
    wald: tuple[float, float]  # the fit's Wald 95 % interval [SI]
    sides: dict[str, Side]
    reference: float  # lowest cost found (the fit's, unless a profile point went lower)
    variance: float  # s²
    optimum_cost: float  # the fit's cost
    optimum: dict[str, float]  # the free parameters at the fit's optimum [SI]
    warnings: list[str] = field(default_factory=list)

    def delta(self, cost: float) -> float:
        """Δ(2·NLL) of a cost against the lowest found."""
        return 2.0 * (cost - self.reference) / self.variance

    @property
    def std_error_u(self) -> float:
        return self.std_error / self.slope if self.slope else math.nan

    def to_value(self, u: float) -> float:
        return self.estimate * math.exp(u) if self.kind == "log" else self.estimate + self.slope * u

    def to_u(self, value: float) -> float:
        if self.kind == "log":
            return math.log(value / self.estimate) if value > 0 else -math.inf
        return (value - self.estimate) / self.slope

    def end_u(self, side: str) -> float | None:
        """Where Δ(2·NLL) crosses the threshold on ``side`` [u], or None if it does not."""
        previous_u, previous = 0.0, self.delta(self.optimum_cost)
        for point in self.sides[side].points:
            delta = self.delta(point.cost)
            if delta >= THRESHOLD:
                low, high = math.sqrt(max(previous, 0.0)), math.sqrt(delta)
                fraction = (math.sqrt(THRESHOLD) - low) / (high - low) if high > low else 1.0
                return previous_u + fraction * (point.u - previous_u)
            previous_u, previous = point.u, delta
        return None

    def interval(self) -> tuple[float | None, float | None]:
        """The profile-likelihood 95 % interval [SI]; None where the threshold is not crossed."""
        ends = [self.end_u(side) for side in SIDES]
        return tuple(None if u is None else self.to_value(u) for u in ends)  # type: ignore

    def flat(self) -> bool:
        costs = [p.cost for side in self.sides.values() for p in side.points]
        return bool(costs) and max(self.delta(c) for c in costs) < FLAT_TOLERANCE

    @property
    def verdict(self) -> str:
        """One of :data:`VERDICTS`. A side that stays below the threshold must have reached
        the parameter's bound to count as non-identifiable; one that failed or ran out of
        points leaves the verdict "not determined"."""
        crossed = [self.end_u(side) is not None for side in SIDES]
        if all(crossed):
            return "identifiable"
        open_ended = [self.sides[s].end not in ("bound", "at bound") for s in SIDES]
        if any(o and not c for o, c in zip(open_ended, crossed, strict=True)):
            return "not determined"
        if not any(crossed) and self.flat():
            return "structurally non-identifiable"
        return "practically non-identifiable"

    def wald_ratios(self) -> tuple[float, float]:
        """Profile half-width / Wald half-width on the lower and upper side (in u; NaN where
        either is missing)."""
        out = []
        for side, wald_end in zip(SIDES, self.wald, strict=True):
            end = self.end_u(side)
            try:
                wald_u = self.to_u(wald_end)
            except (ValueError, ZeroDivisionError):
                wald_u = math.nan
            ok = end is not None and math.isfinite(wald_u) and wald_u != 0
            out.append(abs(end / wald_u) if ok else math.nan)
        return out[0], out[1]

    def agrees_with_wald(self, tolerance: float = 0.2) -> bool:
        """Both half-widths within ``tolerance`` (relative) of the Wald interval's."""
        return all(abs(r - 1.0) <= tolerance for r in self.wald_ratios())

    def points(self) -> list[tuple[str, ProfilePoint]]:
        """Every point with its side, ordered by value (the optimum included)."""
        optimum = ProfilePoint(0.0, self.estimate, self.optimum_cost, True, 0, self.optimum)
        rows = [("lower", p) for p in reversed(self.sides["lower"].points)]
        return [*rows, ("optimum", optimum), *(("upper", p) for p in self.sides["upper"].points)]


def profile_likelihood(
    traces,
    result,
    names: list[str],
    settings: ProfileSettings | None = None,
    *,
    workers: int = 1,
    scheduler=None,
    progress=None,
) -> list[Profile]:
    """Profile the likelihood of each named fitted value around a converged fit.

    Parameters
    ----------
    traces
        The data the fit was made to (:class:`fdident.rig.traces.Traces`).
    result
        The converged :class:`fdident.identify.result.FitResult` (optimum, cost, s², Wald),
        or :class:`fdident.identify.groups.GroupFitResult` of a fit with conditions.
    names
        Fitted values to profile: free parameters; after a per-group fit also
        ``NAME@GROUP`` and a per-group ``NAME`` alone for every group's
        (:func:`resolve_profiled`).
    settings
        :class:`ProfileSettings`.
    workers, scheduler
        Where the sides run (:func:`fdident.parallel.run_tasks`).
    progress
        ``progress(done, total, name, side, Side)`` per finished side.

    Raises
    ------
    FitError
        For a name that is not fitted in ``result`` (or a group it does not have), a fit
        that did not converge, or a residual variance that is not positive.
    """
    from fdident.parallel import run_tasks

    settings = (settings or ProfileSettings()).validate()
    conditions = getattr(result, "conditions", None)
    per_group = tuple(getattr(result, "per_group", None) or ())
    names = resolve_profiled(names, list(result.free), per_group)
    if not result.success:
        raise FitError(f"the fit did not converge ({result.status}): nothing to profile around")
    variance = float(result.uncertainty.residual_variance)
    if not (math.isfinite(variance) and variance > 0):
        raise FitError(f"the fit's residual variance is {variance}: cannot scale the likelihood")
    kind = getattr(result.settings, "scaling", "log")
    # The profile is compared with the Wald interval (ci95 may hold another method's).
    wald_se = getattr(result, "interval_std_error", {}).get("wald", result.std_error)
    wald_ci = getattr(result, "intervals", {}).get("wald", result.ci95)
    noise = getattr(result, "noise", None)
    weights = None if noise is None else tuple(float(v) for v in noise.weights)
    optimum = fitted_values(result)
    shared = tuple(result.shared if per_group else result.free)
    group_values = result.mapping.by_group(list(optimum.values())) if per_group else None
    tasks, meta = [], []
    for name in names:
        key = parameter_of(name)
        scaling = ParameterScaling.build([key], ParameterSet({key: optimum[name]}), kind)
        low, high = scaling.bounds()
        slope = float(scaling.derivative([0.0])[0])
        se_u = wald_se[name] / slope
        determined = math.isfinite(se_u) and se_u > 0
        first = min(settings.first_step * se_u, settings.max_step) if determined else math.nan
        first = first if determined else UNDETERMINED_FIRST_STEP
        for direction, bound in ((-1, float(low[0])), (1, float(high[0]))):
            tasks.append(SideTask(traces, result.parameters, shared, result.settings,
                                  name, direction, first, bound, result.final_cost, variance,
                                  settings, weights, conditions, per_group,
                                  group_values))  # fmt: skip
        meta.append((name, scaling.kinds[0], slope))

    def report(done, total, index, side):
        if progress is not None:
            task = tasks[index]
            progress(done, total, task.name, SIDES[(task.direction + 1) // 2], side)

    sides = run_tasks(profile_side, tasks, workers=workers, scheduler=scheduler,
                      progress=report)  # fmt: skip
    costs = [p.cost for s in sides for p in s.points]
    reference = min([result.final_cost, *costs])
    profiles = []
    for k, (name, kind_u, slope) in enumerate(meta):
        profile = Profile(name, optimum[name], kind_u, slope, wald_se[name],
                          tuple(wald_ci[name]), dict(zip(SIDES, sides[2 * k : 2 * k + 2],
                                                             strict=True)),
                          reference, variance, result.final_cost, dict(optimum))  # fmt: skip
        _check(profile)
        profiles.append(profile)
    return profiles


def resolve_profiled(names: list[str], fitted: list[str], per_group=()) -> list[str]:
    """The fitted values to profile, in the order given (a per-group key: its groups in order).

    ``names`` may hold a fitted value's name (``A_PVO``, ``A_BVO@click_12``) or a per-group
    parameter's key alone (``A_BVO``: its value in every group).

    Raises
    ------
    FitError
        No name; a name unknown, not fitted (not free), a group the fit does not have, or a
        value named twice (location ``--profile``).
    """
    if not names:
        raise FitError("no parameters to profile given", location="--profile")
    fitted, per_group = list(fitted), list(per_group)
    groups = [name.split(GROUP_SEPARATOR, 1)[1] for name in fitted if GROUP_SEPARATOR in name]
    groups = list(dict.fromkeys(groups))
    chosen: list[str] = []
    for name in names:
        key, _, group = name.partition(GROUP_SEPARATOR)
        if key not in SPECS:
            raise FitError(f"unknown parameter {key!r} to profile; see fdident.parameters",
                           location="--profile")  # fmt: skip
        if name in fitted:
            chosen.append(name)
        elif group and key in per_group:
            raise FitError(f"{name}: the fit has no group {group!r} (its groups: "
                           f"{', '.join(groups)})", location="--profile")  # fmt: skip
        elif group:
            raise FitError(f"{name}: {key} is not fitted per group (--per-group "
                           f"{','.join(per_group) or 'none'})", location="--profile")  # fmt: skip
        elif key in per_group:
            chosen += [label(key, g) for g in groups]
        else:
            shared = [n for n in fitted if GROUP_SEPARATOR not in n]
            raise FitError(f"{[name]} to profile are not free (--free {','.join(shared)}"
                           + (f", --per-group {','.join(per_group)}" if per_group else "")
                           + "): a profile re-optimises the fitted values around a fitted one",
                           location="--profile")  # fmt: skip
    repeated = sorted({n for n in chosen if chosen.count(n) > 1})
    if repeated:
        raise FitError(f"parameters to profile repeated: {repeated}", location="--profile")
    return chosen


def check_profiled(names: list[str], free: list[str], per_group=(), groups=()) -> list[str]:
    """Validate the names to profile before a fit: known, not repeated, and fitted (free, or
    per group: ``NAME@GROUP`` or ``NAME`` for every group of ``groups``); see
    :func:`resolve_profiled`."""
    fitted = [*free, *(label(n, g) for g in groups for n in per_group)]
    return resolve_profiled(names, fitted, per_group)


def _check(profile: Profile) -> None:
    """Say loudly what makes a profile less than trustworthy."""
    name = profile.name
    below = profile.delta(profile.optimum_cost)
    if below > -BELOW_OPTIMUM:
        profile.warnings.append(
            f"a profile point reached a cost Δ(2·NLL) = {below:.3g} below the fit's: the fit had "
            "not reached the minimum; every Δ is measured from the lowest cost found"
        )
    for side_name, side in profile.sides.items():
        failed = [p for p in side.points if not p.converged]
        if failed:
            values = ", ".join(f"{_in_file_unit(name, p.value):.4g}" for p in failed)
            profile.warnings.append(
                f"{name} {side_name} side: the re-optimisation did not converge at {values} "
                f"{_unit(name)}; those costs are upper bounds of the profile"
            )
        if side.end == "failed":
            profile.warnings.append(f"{name} {side_name} side stopped: {side.message}")
        elif side.end == "range" and profile.end_u(side_name) is None:
            last = side.points[-1].value
            profile.warnings.append(
                f"{name} {side_name} side: still below the threshold at "
                f"{_in_file_unit(name, last):.4g} {_unit(name)} after "
                f"{len(side.points)} points (raise max_points to walk further)"
            )


def _unit(name: str) -> str:
    """The file unit of a fitted value (``A_BVO@click_12``: that of A_BVO)."""
    return SPECS[parameter_of(name)].file_unit


def _in_file_unit(name: str, value: float) -> float:
    return from_si(value, _unit(name))


# Output ---------------------------------------------------------------------------------------


def group_of(name: str) -> str:
    """The group of a fitted value's name ("" for a shared one)."""
    return name.partition(GROUP_SEPARATOR)[2]


def profiles_table(profiles: list[Profile]) -> pd.DataFrame:
    """``profiles.csv``: one row per point, values in file units, ordered by value; every
    fitted value at each point, named as the fit names it (``A_BVO@click_12``)."""
    seen = list(dict.fromkeys(k for pr in profiles for _, p in pr.points() for k in p.parameters))
    order = list(SPECS)
    free = sorted(seen, key=lambda k: (order.index(parameter_of(k)), seen.index(k)))
    rows = []
    for profile in profiles:
        unit = _unit(profile.name)
        for side, point in profile.points():
            row = {
                "parameter": profile.name,
                "unit": unit,
                "side": side,
                "value": _in_file_unit(profile.name, point.value),
                "delta_2nll": profile.delta(point.cost),
                "wald_delta_2nll": (point.u / profile.std_error_u) ** 2,
                "cost": point.cost,
                "converged": point.converged,
                "iterations": point.iterations,
            }
            for k in free:
                value = point.parameters.get(k)
                row[f"{k} [{_unit(k)}]"] = math.nan if value is None else _in_file_unit(k, value)
            rows.append(row)
    return pd.DataFrame(rows)


def summary_table(profiles: list[Profile]) -> pd.DataFrame:
    """One row per profiled value: estimate, Wald and profile intervals, verdict; ``group``
    is the group of a per-group value (empty for a shared one)."""
    rows = []
    for profile in profiles:
        unit = _unit(profile.name)
        low, high = profile.interval()
        ratio_low, ratio_high = profile.wald_ratios()

        def conv(v, name=profile.name):
            return math.nan if v is None else _in_file_unit(name, v)

        rows.append({
            "parameter": profile.name, "key": parameter_of(profile.name),
            "group": group_of(profile.name), "unit": unit, "estimate": conv(profile.estimate),
            "wald_low": conv(profile.wald[0]), "wald_high": conv(profile.wald[1]),
            "profile_low": conv(low), "profile_high": conv(high),
            "lower_end": profile.sides["lower"].end, "upper_end": profile.sides["upper"].end,
            "ratio_lower": ratio_low, "ratio_upper": ratio_high, "verdict": profile.verdict,
        })  # fmt: skip
    return pd.DataFrame(rows)


def _summary_lines(rows, profiles, first: str) -> list[str]:
    head = f"| {first} | unit | estimate | Wald 95 % CI | profile 95 % CI | ratio lower / upper "
    lines = [head + "| verdict |", "|---|---|---|---|---|---|---|"]
    for row, profile in zip(rows, profiles, strict=True):
        ends = []
        for value, side in ((row.profile_low, "lower"), (row.profile_high, "upper")):
            end = profile.sides[side].end
            ends.append(f"{value:.5g}" if math.isfinite(value) else f"none ({end})")
        ratios = " / ".join("-" if not math.isfinite(r) else f"{r:.2f}"
                            for r in (row.ratio_lower, row.ratio_upper))  # fmt: skip
        wald = (f"[{row.wald_low:.5g}, {row.wald_high:.5g}]"
                if math.isfinite(row.wald_low) and math.isfinite(row.wald_high)
                else "undetermined")  # fmt: skip
        name = row.group if first == "group" else row.parameter
        lines.append(
            f"| {name} | {row.unit} | {row.estimate:.5g} | {wald} | "
            f"[{ends[0]}, {ends[1]}] | {ratios} | **{row.verdict}** |"
        )
    return lines


def report(profiles: list[Profile]) -> str:
    """``profile_report.md``: the intervals, the verdicts and the plots; after a per-group
    fit the shared values once, then each per-group parameter with one row per group."""
    first = profiles[0]
    lines = [
        "# Profile likelihood",
        "",
        f"Each profiled value is fixed on a grid and every other fitted value (shared and "
        f"per group) and the force offsets re-fitted, each point from its neighbour. "
        f"Δ(2·NLL) = 2·(cost − cost*)/s² "
        f"with the fit's residual variance s² = {first.variance:.4g} (scaled units, as in its "
        f"covariance) and cost* = {first.reference:.8g}; the 95 % interval is where "
        f"Δ(2·NLL) < {THRESHOLD:.3f} (χ² with one degree of freedom). The Wald interval is the "
        "fit's (covariance); the ratios are profile / Wald half-widths (1 = the linearisation "
        "holds).",
        "",
    ]
    rows = list(summary_table(profiles).itertuples())
    shared = [k for k, p in enumerate(profiles) if not group_of(p.name)]
    keys = list(dict.fromkeys(parameter_of(p.name) for p in profiles if group_of(p.name)))
    if shared:
        if keys:
            lines += ["## Shared parameters", ""]
        lines += _summary_lines([rows[k] for k in shared], [profiles[k] for k in shared],
                                "parameter")  # fmt: skip
        lines.append("")
    for key in keys:
        chosen = [k for k, p in enumerate(profiles) if group_of(p.name)
                  and parameter_of(p.name) == key]  # fmt: skip
        lines += [f"## {key} per group", ""]
        lines += _summary_lines([rows[k] for k in chosen], [profiles[k] for k in chosen], "group")
        lines += ["", f"![{key} per group](profile_groups_{key}.png)", ""]
    lines += ["Side ends: crossed (the threshold), bound (the parameter's declared bound "
              "reached below the threshold), range (max_points reached), failed.", ""]  # fmt: skip
    warnings = [w for p in profiles for w in p.warnings]
    lines += ["## Warnings", "", *([f"- {w}" for w in warnings] or ["- none"]), ""]
    lines += ["## Profiles", ""]
    lines += [f"![{p.name}](profile_{p.name}.png)" for p in profiles]
    return "\n".join(lines) + "\n"


def plot_groups(profiles: list[Profile], key: str, path, dpi: int = 100):
    """The per-group values of ``key``: each group's estimate with its Wald and its profile
    95 % interval side by side (an open end drawn to the last point explored, dashed)."""
    from fdident.analysis.plots import new_figure, save_figure

    chosen = [p for p in profiles if group_of(p.name) and parameter_of(p.name) == key]
    unit = SPECS[key].file_unit
    figure = new_figure((max(5.0, 1.2 * len(chosen) + 2.0), 4.0), dpi)
    axes = figure.subplots()
    for i, profile in enumerate(chosen):
        estimate = _in_file_unit(profile.name, profile.estimate)
        wald = [_in_file_unit(profile.name, v) for v in profile.wald]
        axes.errorbar(
            [i - 0.1],
            [estimate],
            yerr=[[estimate - wald[0]], [wald[1] - estimate]],
            fmt="o",
            color="C1",
            capsize=4,
            label="Wald 95 %" if i == 0 else None,
        )
        ends, open_ends = [], []
        for side, end in zip(SIDES, profile.interval(), strict=True):
            points = profile.sides[side].points
            last = points[-1].value if points else profile.estimate
            open_ends.append(end is None)
            ends.append(_in_file_unit(profile.name, last if end is None else end))
        axes.errorbar([i + 0.1], [estimate], yerr=[[estimate - ends[0]], [ends[1] - estimate]],
                      fmt="s", color="C0", capsize=4,
                      linestyle="none", label="profile 95 %" if i == 0 else None)  # fmt: skip
        if any(open_ends):
            axes.plot([i + 0.1] * 2, ends, ":", color="C3")
    axes.set_xticks(range(len(chosen)), [group_of(p.name) for p in chosen])
    axes.set_xlabel("group")
    axes.set_ylabel(f"{key} [{unit}]")
    axes.set_title(f"{key} per group: Wald and profile-likelihood intervals", fontsize=9)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    return save_figure(figure, path)


def plot_profile(profile: Profile, path, size=(7.0, 4.5), dpi: int = 100):
    """One profile: Δ(2·NLL) against the parameter, the threshold and the Wald parabola.

    The axes show the points up to 4× the threshold (a far first step of an undetermined
    Wald error would squeeze the rest); the x axis is logarithmic for a log-scaled parameter
    explored over more than a factor 3.
    """
    from fdident.analysis.plots import new_figure, save_figure

    unit = _unit(profile.name)
    figure = new_figure(size, dpi)
    axes = figure.subplots()
    points = profile.points()
    u = np.array([p.u for _, p in points])
    x = np.array([_in_file_unit(profile.name, p.value) for _, p in points])
    delta = np.array([profile.delta(p.cost) for _, p in points])
    shown = delta <= 4 * THRESHOLD
    axes.plot(x, delta, "o-", color="C0", markersize=4, label="profile (re-optimised)")
    bad = np.array([not p.converged for _, p in points])
    if bad.any():
        axes.plot(x[bad], delta[bad], "x", color="C3", markersize=8, label="not converged")
    se = profile.std_error_u
    if math.isfinite(se) and se > 0:
        grid = np.linspace(u[shown].min(), u[shown].max(), 200)
        wald_x = [_in_file_unit(profile.name, profile.to_value(g)) for g in grid]
        axes.plot(wald_x, (grid / se) ** 2, "--", color="C1", label="Wald parabola")
    else:
        axes.plot([], [], " ", label="Wald: undetermined")
    axes.axhline(THRESHOLD, color="0.3", linewidth=1, label=f"95 % threshold {THRESHOLD:.2f}")
    for end in profile.interval():
        if end is not None:
            axes.axvline(_in_file_unit(profile.name, end), color="C0", linestyle=":")
    low, high = float(x[shown].min()), float(x[shown].max())
    logarithmic = profile.kind == "log" and low > 0 and high / low > 3
    if logarithmic:
        axes.set_xscale("log")
        axes.set_xlim(low / 1.1, high * 1.1)
    elif high > low:
        axes.set_xlim(low - 0.05 * (high - low), high + 0.05 * (high - low))
    top = max(1.5 * THRESHOLD, float(np.max(delta[shown]))) * 1.05
    axes.set_ylim(-0.05 * top, top)
    axes.set_xlabel(f"{profile.name} [{unit}]")
    axes.set_ylabel("Δ(2·NLL)")
    axes.set_title(f"{profile.name}: {profile.verdict}")
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8, loc="best")
    return save_figure(figure, path)


def write_profiles(profiles: list[Profile], out_dir) -> list:
    """Write ``profiles.csv``, ``profile_summary.csv``, ``profile_report.md``, one PNG per
    profiled value and, per per-group parameter, ``profile_groups_<name>.png`` into
    ``out_dir`` (a staging folder)."""
    from pathlib import Path

    out_dir = Path(out_dir)
    written = [out_dir / "profiles.csv", out_dir / "profile_summary.csv",
               out_dir / "profile_report.md"]  # fmt: skip
    profiles_table(profiles).to_csv(written[0], index=False, float_format="%.10g")
    summary_table(profiles).to_csv(written[1], index=False, float_format="%.8g")
    written[2].write_text(report(profiles), encoding="utf-8")
    for profile in profiles:
        written.append(plot_profile(profile, out_dir / f"profile_{profile.name}.png"))
    for key in dict.fromkeys(parameter_of(p.name) for p in profiles if group_of(p.name)):
        written.append(plot_groups(profiles, key, out_dir / f"profile_groups_{key}.png"))
    return written
