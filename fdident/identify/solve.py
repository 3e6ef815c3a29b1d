"""The fit orchestrator: data + start parameters + free names -> :class:`FitResult`."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from fdident.errors import ConfigError, FitError
from fdident.identify import gauss_newton, held, weights
from fdident.identify.problem import ShootingProblem
from fdident.identify.result import FitResult, fitted_parameters
from fdident.identify.uncertainty import analyse
from fdident.model.damper import ModelOptions
from fdident.parameters import SPECS, ParameterSet, read_yaml_mapping
from fdident.rig.conditioning import check_setting
from fdident.rig.signals import decimate_run

HESSIANS = ("gauss-newton", "limited-memory")
SOLVERS = ("trust-region", "gauss-newton", "ipopt")
NEWTON_WARNING = 1e-8  # largest acceptable stage residual of the sample map [MPa, cm³]
# Each run's first node is pinned at the periodic state of the parameters simulated; after a
# fit it is re-simulated at the fitted ones and the fit repeated while it moves by more than
# REPIN_TOLERANCE [MPa, cm³] (at most MAX_REPINNING times). Measured on the 74-run benchmark
# from 30 % off: the first re-pinning moved it by 0.62 MPa and lowered the cost; a second,
# by 2.6 kPa, changed the parameters by < 0.01 %. Without re-pinning, five multi-start fits
# of the example set ended at costs from 983 to 2330; with it, all at 902.80.
REPIN_TOLERANCE = 1e-2
MAX_REPINNING = 3
# The trust region stops early in the long, curved valley of the FD branch (p_FD_crack, F_0a,
# p_max correlated): its radius shrinks where the Gauss-Newton model is poor and its own
# `ftol` test then ends the solve. Measured on a blind damper: one solve stopped at cost
# 3691.8; restarted from each solution (fresh radius and Jacobian scaling), the costs were
# 7868, 4357, 3862, 3719, 3683, ... and after 12 solves 3662.45, at the optimum found from the
# truth (3662.6). With ftol 1e-13 instead, one solve crept along the valley and ran out of
# evaluations at 150. So each solution is restarted until the cost falls by less than
# RESTART_TOLERANCE (relative) and the pinned first nodes stay (MAX_TRUST_REGION_SOLVES).
RESTART_TOLERANCE = 1e-5
MAX_TRUST_REGION_SOLVES = 20


@dataclass
class FitSettings:
    """Settings of a fit (``configs/fit.yaml``).

    Attributes
    ----------
    interval
        Shooting-interval length [s], rounded to whole samples and at least 20 of them (the
        first interval of each run is burn-in, without residuals).
    model_rate
        Highest sampling rate the model is run at [Hz]: a record sampled faster is
        low-passed and decimated by the largest whole factor that stays at or above it
        (:func:`fdident.rig.signals.decimate_run`), so that the fit's cost grows with the
        test's duration, not with the rig's sampling rate (0 = every sample).
    samples_per_cycle
        Residual budget per cycle: residuals at every k-th sample so that about this many
        remain per cycle (0 = every sample). The integration always uses every sample.
    force_offset
        Fit a force-sensor offset per run [N].
    input_cutoff
        Conditioning of the measured displacement before it drives the model: ``auto``
        (default: lines without a counterpart in the force removed and a low-pass placed
        from the test's own harmonics, per run), a fixed zero-phase low-pass cutoff [Hz], or
        0 for none; see :mod:`fdident.rig.conditioning`.
    solver
        ``trust-region`` (default): single shooting of each run from its periodic start,
        scipy's trust-region reflective least squares with the sample map's exact
        sensitivities. ``gauss-newton``: the lifted multiple-shooting problem solved by a
        constrained Gauss–Newton with a trust region (:mod:`fdident.identify.gauss_newton`).
        ``ipopt``: the same lifted problem solved by IPOPT with the lifted Gauss–Newton
        Hessian; it converges only linearly, at the Gauss–Newton contraction factor, and can
        end in a cycle or at its iteration limit (docs/model.md, "The solver").
    step_tolerance
        ``trust-region``: stop when cost, step or gradient change by less than this
        (relative).
    hessian
        ``ipopt``: ``gauss-newton`` (lifted, default) or ``limited-memory``.
    elements_per_sample
        Radau IIA elements per sample interval (:mod:`fdident.identify.radau`; each solved
        to convergence).
    scaling
        ``log`` (default) or ``affine`` parameter scaling.
    max_iter, tol, acceptable_tol, acceptable_iter
        IPOPT stopping rules (``max_iter`` is also the trust region's evaluations per solve
        and the Gauss–Newton's sample-map calls per solve; ``gauss-newton`` has converged
        when the continuity gaps are closed and the full Gauss–Newton step promises a
        relative cost decrease below ``tol``).
    mu_strategy
        IPOPT barrier update: ``monotone`` (default) or ``adaptive``.
    ipopt_options
        Further IPOPT options, passed on as they are (e.g. ``nlp_scaling_method: none``,
        ``bound_push: 1e-8``); they override the ones above.
    force_scale
        Residual scale [N] (0 = 1 % of the largest measured force).
    threads
        Threads for the shooting intervals.
    noise_weights
        Weight each run's residuals by 1/σ_eff, its noise estimated from the data: force
        noise and the displacement noise propagated through the model
        (:mod:`fdident.identify.weights`). False: one noise level for all runs.
    model_options
        Model options (mapping of names to values).
    held_tolerance
        Relative 1-σ tolerance of parameters held at their start values (e.g. catalogue
        values), ``{k_a: 0.3}`` for 30 % (the standard deviation of ln p): the fit reports
        what they do to the fitted values and adds it to ``ci95``
        (:mod:`fdident.identify.held`, consider covariance). Empty: none.
    held_sensitivity
        Further held parameters for the report's sensitivity table only (no tolerance): a
        list of names, or ``all`` for every held parameter the model uses.
    """

    interval: float = 0.02
    model_rate: float = 2000.0
    samples_per_cycle: int = 0
    force_offset: bool = True
    input_cutoff: float | str = "auto"
    solver: str = "trust-region"
    step_tolerance: float = 1e-8
    hessian: str = "gauss-newton"
    elements_per_sample: int = 2
    scaling: str = "log"
    max_iter: int = 150
    tol: float = 1e-6
    acceptable_tol: float = 1e-5
    acceptable_iter: int = 3
    mu_strategy: str = "monotone"
    ipopt_options: dict = field(default_factory=dict)
    force_scale: float = 0.0
    threads: int = 2
    noise_weights: bool = True
    model_options: dict = field(default_factory=dict)
    held_tolerance: dict = field(default_factory=dict)
    held_sensitivity: list | str = field(default_factory=list)

    def validate(self) -> FitSettings:
        if self.solver not in SOLVERS:
            raise ConfigError(f"solver {self.solver!r} is not one of {', '.join(SOLVERS)}")
        if self.hessian not in HESSIANS:
            raise ConfigError(f"hessian {self.hessian!r} is not one of {', '.join(HESSIANS)}")
        if self.elements_per_sample < 1:
            raise ConfigError("elements_per_sample must be >= 1")
        if not self.interval > 0:
            raise ConfigError(f"interval must be positive, got {self.interval!r}")
        self.input_cutoff = check_setting(self.input_cutoff)
        if not self.model_rate >= 0:
            raise ConfigError(f"model_rate must be >= 0 Hz, got {self.model_rate!r}")
        ModelOptions.from_mapping(self.model_options)
        if not isinstance(self.ipopt_options, dict) or not all(
            isinstance(k, str) and isinstance(v, (str, int, float))
            for k, v in self.ipopt_options.items()
        ):
            raise ConfigError(f"ipopt_options must map option names to values, got "
                              f"{self.ipopt_options!r}")  # fmt: skip
        self.held_tolerance, self.held_sensitivity = held.check_settings(
            self.held_tolerance, self.held_sensitivity
        )
        return self

    @classmethod
    def load(cls, path: str | Path) -> FitSettings:
        data = read_yaml_mapping(path, error=ConfigError)
        known = set(cls.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown fit settings {sorted(unknown)}", file=path)
        try:
            return cls(**data).validate()
        except TypeError as exc:
            raise ConfigError(str(exc), file=path) from None
        except ConfigError as exc:  # name the file
            if exc.file is not None:
                raise
            raise ConfigError(exc.message, file=path, location=exc.location) from None

    def as_dict(self) -> dict:
        return asdict(self)


def check_free(free: list[str]) -> list[str]:
    """Validate the names of the free parameters."""
    if not free:
        raise FitError("no free parameters given")
    unknown = [n for n in free if n not in SPECS]
    if unknown:
        raise FitError(f"unknown free parameter(s) {unknown}; see fdident.parameters")
    if len(set(free)) != len(free):
        raise FitError(f"free parameters repeated: {free}")
    return list(free)


def fit(traces, start: ParameterSet, free: list[str], settings: FitSettings | None = None,
        progress=None, log_file: str | Path | None = None, message=None, *, conditions=None,
        per_group=(), group_start=None, on_solved=None) -> FitResult:  # fmt: skip
    """Fit the free parameters to every run of ``traces`` at once.

    Parameters
    ----------
    traces
        :class:`fdident.rig.traces.Traces` (or a sequence of runs).
    start
        Start values; the parameters not in ``free`` stay at these values.
    free
        Names of the free parameters.
    settings
        :class:`FitSettings`.
    progress
        Called as ``progress(iteration, cost, constraint_violation, step)`` per IPOPT iteration.
    log_file
        Where IPOPT writes its own log.
    message
        Called with a line of text before the slow set-up steps (compiling, simulating).
    conditions, per_group, group_start
        The runs' :class:`fdident.rig.conditions.Conditions` (per-run fixed values and
        groups), the parameters fitted once per group, and optional per-group start values
        ({group: {name: SI value}}); see :mod:`fdident.identify.conditions`. With them the
        result is a :class:`fdident.identify.groups.GroupFitResult`.
    on_solved
        Called with the fitted :class:`ParameterSet` (the result's ``parameters``) as soon as
        the last solve succeeded, before the covariance, the Newton check and the fitted
        traces (e.g. to start simulating the report's runs beside them); not with
        ``conditions`` or ``per_group``.
    """
    settings = (settings or FitSettings()).validate()
    free = check_free(free) if free or not per_group else []
    runs = list(traces)
    if not runs:
        raise FitError("no runs to fit")
    started = time.perf_counter()
    say = message or (lambda text: None)
    runs, decimated = at_model_rate(runs, settings.model_rate)
    if decimated:
        say(f"{decimated}; the fit runs at the decimated rate (FitSettings.model_rate)")
    mapping = None
    if conditions is not None or per_group:
        from fdident.identify.conditions import ParameterMapping

        mapping = ParameterMapping.build([r.name for r in runs], start, free, per_group,
                                         conditions, group_start)  # fmt: skip
    holds = settings.held_tolerance or settings.held_sensitivity
    if holds:  # refused before any fit
        held.check_against(settings, free, start)
        if mapping is not None:
            raise ConfigError("held_tolerance and held_sensitivity are not computed for a fit "
                              "with conditions.csv or --per-group", location="key "
                              f"'{held.KEY}'")  # fmt: skip
    problem = ShootingProblem(runs, start, free, settings, progress=say, mapping=mapping)
    noise = None
    if settings.noise_weights:  # per-run weights from the force noise, then σ_eff at the fit
        noise = weights.force_noise(problem)
        problem.set_run_weights(noise.weights)
    solve = {"trust-region": _trust_region, "gauss-newton": _gauss_newton, "ipopt": _ipopt}[
        settings.solver
    ]
    w, status, success, iterations, initial_cost, final_cost = solve(
        problem, settings, progress, say, log_file
    )
    # The weights from the effective noise need a second solve, from the first one's optimum
    # (every solver: the same least-squares problem whichever solves it).
    if noise is not None and success:
        noise = weights.effective_noise(problem, w, noise)
        problem.set_run_weights(noise.weights)
        say("weights from the effective noise (force and propagated displacement noise)")
        w, status, success, more, _, final_cost = solve(
            problem, settings, progress, say, log_file, theta0=w[problem.index_theta]
        )
        iterations += more
    if on_solved is not None and success and mapping is None:
        on_solved(fitted_parameters(problem, w))
    problem.bounds(w)  # the pinned first nodes, which the covariance leaves out
    analysis = analyse(problem, w)
    newton = problem.evaluate(w, jacobian=False)[2]  # largest stage residual [MPa, cm³]
    if newton > NEWTON_WARNING:
        analysis.warnings.append(
            f"the sample map's Newton iteration did not converge at every sample of the "
            f"solution (largest residual {newton:.2g}): the fit is not trustworthy"
        )
    result_type = FitResult
    if mapping is not None:
        from fdident.identify.groups import GroupFitResult as result_type
    result = result_type.from_solution(
        problem=problem,
        w=w,
        analysis=analysis,
        status=status,
        success=success,
        iterations=iterations,
        initial_cost=initial_cost,
        final_cost=final_cost,
        wall_time=time.perf_counter() - started,
        settings=settings,
    )
    result.noise = noise
    if holds and success:
        say("the held parameters' sensitivities (fdident.identify.held)")
        held.attach(result, problem, w, settings)
    if decimated:
        result.provenance["decimated"] = decimated
    if mapping is not None:
        result.attach(mapping, conditions, problem.scaling.to_physical(w[problem.index_theta]))
    result.provenance["input_conditioning"] = {
        name: conditioned.describe() for name, conditioned in problem.conditioning.items()
    }
    return result


def at_model_rate(runs: list, model_rate: float) -> tuple[list, str]:
    """The runs decimated to at most ``model_rate`` [Hz] and a line saying what was done."""
    if not model_rate:
        return runs, ""
    factors = [max(1, int(1.0 / (run.sample_time * model_rate) + 1e-9)) for run in runs]
    if max(factors) == 1:
        return runs, ""
    fast = [(run, k) for run, k in zip(runs, factors, strict=True) if k > 1]
    rates = ", ".join(sorted({f"{1.0 / run.sample_time:.0f}" for run, _ in fast}))
    by = ", ".join(sorted({str(k) for _, k in fast}))
    text = (
        f"{len(fast)} of {len(runs)} records sampled at {rates} Hz low-passed and decimated by {by}"
    )
    return [decimate_run(run, k) for run, k in zip(runs, factors, strict=True)], text


@dataclass
class _Solved:
    """One solve of the lifted problem from one pinning of the first nodes."""

    w: np.ndarray
    status: str
    success: bool
    iterations: int
    cost: float


def _repinned(problem: ShootingProblem, say, solve_once, theta0=None):
    """The lifted problem solved from θ0 (default: the start) by ``solve_once(attempt, w0)``
    -> :class:`_Solved`, with each run's first node re-pinned at the fitted parameters and
    the problem solved again until the pinned nodes move by less than REPIN_TOLERANCE.

    Both multiple-shooting solvers use it. Still moving after MAX_REPINNING re-pinnings is a
    failed fit, and its status says so (with how far they moved); a failed solve ends it.
    Returns (w, status, success, iterations, initial cost, final cost).
    """
    pinned = problem.first_node_indices()
    theta = np.zeros(problem.n_free) if theta0 is None else np.asarray(theta0, dtype=float)
    iterations, pinned_at, solved = 0, None, None
    for attempt in range(MAX_REPINNING + 2):
        say(f"simulating {'the start' if attempt == 0 else 'the fit'} through {len(problem.runs)} "
            "measured inputs")  # fmt: skip
        w0 = problem.initial_guess(theta)
        if attempt == 0:
            initial_cost = 0.5 * float(np.sum(w0[problem.index_e] ** 2))
        else:
            moved = float(np.max(np.abs(w0[pinned] - pinned_at)))
            if moved < REPIN_TOLERANCE:
                # Settled. The result is the fit simulated from its own periodic start (w0),
                # as the trust region returns it, so the three solvers report one cost.
                cost = 0.5 * float(np.sum(w0[problem.index_e] ** 2))
                solved = _Solved(w0, solved.status, solved.success, 0, cost)
                break
            if attempt > MAX_REPINNING:
                assert solved is not None  # attempt 0 solved
                solved.success = False
                solved.status = (
                    f"Not_Converged (first nodes still moving after {MAX_REPINNING} "
                    f"re-pinnings: by {moved:.2g}, tolerance {REPIN_TOLERANCE:g})"
                )
                break
            say(f"re-pinning each run's first node at the fitted parameters (moved {moved:.2g})")
        pinned_at = w0[pinned]
        solved = solve_once(attempt, w0)
        iterations += solved.iterations
        theta = solved.w[problem.index_theta]
        if not solved.success:
            break
    return solved.w, solved.status, solved.success, iterations, initial_cost, solved.cost


def _ipopt(problem: ShootingProblem, settings: FitSettings, progress, say, log_file,
           theta0=None):  # fmt: skip
    """The lifted multiple-shooting problem solved by IPOPT, re-pinned until it settles."""
    callback = None if progress is None else _IterationCallback(problem, progress)
    solvers = {}
    n_g = problem.n_g

    def once(attempt, w0):
        # Close to the solution (a re-pinned or a weighted second solve): a small barrier.
        resolve = attempt > 0 or theta0 is not None
        if resolve not in solvers:
            solvers[resolve] = _solver(problem, settings, callback, log_file, resolve=resolve)
        solver = solvers[resolve]
        low, high = problem.bounds(w0)
        solution = solver(x0=np.clip(w0, low, high), lbx=low, ubx=high,
                          lbg=np.zeros(n_g), ubg=np.zeros(n_g))  # fmt: skip
        stats = solver.stats()
        return _Solved(np.asarray(solution["x"]).ravel(), stats["return_status"],
                       bool(stats["success"]), int(stats["iter_count"]),
                       float(solution["f"]))  # fmt: skip

    return _repinned(problem, say, once, theta0)


def _gauss_newton(problem: ShootingProblem, settings: FitSettings, progress, say, log_file,
                  theta0=None):  # fmt: skip
    """The lifted multiple-shooting problem solved by constrained Gauss–Newton
    (:mod:`fdident.identify.gauss_newton`), re-pinned until the pinned first nodes settle."""
    log = None if log_file is None else Path(log_file)
    if log is not None:  # a second solve (from theta0) goes on in the same log
        with log.open("w" if theta0 is None else "a", encoding="utf-8") as out:
            out.write("multiple-shooting constrained Gauss-Newton (condensed, trust region)"
                      f"{'' if theta0 is None else ', from the previous solution'}"
                      "\niter cost max_gap max_step radius promised\n")  # fmt: skip
    count = [-1]

    def report(iteration, cost, gap, step, radius, promised):
        count[0] += 1
        if log is not None:
            with log.open("a", encoding="utf-8") as out:
                out.write(
                    f"{count[0]} {cost:.10g} {gap:.3g} {step:.4g} {radius:.3g} {promised:.3g}\n"
                )
        if progress is not None:
            progress(count[0], cost, gap, step)

    def once(attempt, w0):
        solution = gauss_newton.solve(problem, w0, settings.max_iter, settings.tol, report)
        say(f"Gauss-Newton: {solution.status} ({solution.iterations} sample-map calls, "
            f"cost {solution.cost:.8g})")  # fmt: skip
        return _Solved(solution.w, solution.status, solution.success, solution.iterations,
                       solution.cost)  # fmt: skip

    return _repinned(problem, say, once, theta0)


def solve_with_fixed(problem: ShootingProblem, theta0: np.ndarray, fixed, settings: FitSettings,
                     say=None) -> tuple[np.ndarray, float, bool, int]:  # fmt: skip
    """The trust-region solve of a built problem from ``theta0`` with ``theta[fixed]`` held
    at ``theta0[fixed]`` (re-pinning and restarts as in a fit; no covariance, no adequacy).

    For profile likelihoods: one problem (one compiled map) serves every point. Returns θ
    (full length), the final cost ½‖e‖² with the offsets at their optimum, success and the
    number of Jacobians.
    """
    w, _, success, iterations, _, cost = _trust_region(
        problem, settings, None, say or (lambda text: None), None, theta0, fixed
    )
    return w[problem.index_theta], cost, success, iterations


def _trust_region(problem: ShootingProblem, settings: FitSettings, progress, say, log_file,
                  theta0=None, fixed=()):  # fmt: skip
    """Single shooting of every run from its pinned periodic start, solved by scipy's
    trust-region reflective least squares with the sample map's exact sensitivities.

    Between solves each run's start is re-simulated at the fitted parameters (as for IPOPT).
    The result is returned as the lifted problem's w (nodes and residuals simulated), so the
    covariance and the report are those of the multiple-shooting problem at that point.
    ``theta0`` (default 0: the start) and ``fixed`` (indices held at ``theta0``): see
    :func:`solve_with_fixed`.
    """
    pinned = problem.first_node_indices()
    theta = np.zeros(problem.n_free) if theta0 is None else np.array(theta0, dtype=float)
    free = np.ones(problem.n_free, dtype=bool)
    free[list(fixed)] = False
    iterations, pinned_at = 0, None
    low, high = (bound[free] for bound in problem.scaling.bounds())
    counter = _Counter(progress, log_file)
    previous = cost = math.inf  # so that the first solve is always followed by a restart
    for attempt in range(MAX_TRUST_REGION_SOLVES):
        say(f"simulating {'the start' if attempt == 0 else 'the fit'} through "
            f"{len(problem.runs)} measured inputs")  # fmt: skip
        w0 = problem.initial_guess(theta)
        if attempt == 0:
            initial_cost = 0.5 * float(np.sum(w0[problem.index_e] ** 2))
        else:
            moved = float(np.max(np.abs(w0[pinned] - pinned_at)))
            if moved < REPIN_TOLERANCE and previous - cost <= RESTART_TOLERANCE * cost:
                break  # w0 is the fit's point: simulated at the final θ
            costs = f"{cost:.8g}" if math.isinf(previous) else f"{previous:.8g} -> {cost:.8g}"
            say(f"restarting from the fit: first nodes re-pinned (moved {moved:.2g}), cost "
                f"{costs}")  # fmt: skip
        pinned_at = w0[pinned]
        shooting = _SingleShooting(problem, problem.pinned_starts(w0), counter, theta, free)
        tol = settings.step_tolerance
        result = least_squares(shooting.residual, np.clip(theta[free], low, high),
                               jac=shooting.jacobian, bounds=(low, high), method="trf",
                               x_scale="jac", ftol=tol, xtol=tol, gtol=tol,
                               max_nfev=settings.max_iter)  # fmt: skip
        iterations += int(result.njev)
        theta = shooting.full(result.x)
        previous, cost = cost, float(result.cost)
        say(f"trust region: {result.message} (status {result.status}, {result.nfev} evaluations)")
        w0 = None  # simulated before this solve, stale now
        success = result.status > 0
        if not success:
            break
    else:
        success = False  # still moving after MAX_TRUST_REGION_SOLVES solves
        result.message = f"still improving after {MAX_TRUST_REGION_SOLVES} restarts"
    # Simulated at θ, with each run's offset at its optimum and the residuals that follow.
    w = problem.initial_guess(theta) if w0 is None else w0
    status = "Solve_Succeeded" if success else f"Not_Converged ({result.message})"
    final_cost = 0.5 * float(np.sum(w[problem.index_e] ** 2))
    return w, status, success, iterations, initial_cost, final_cost


class _SingleShooting:
    """The trust region's residuals and Jacobian: every run shot from its pinned start, the
    offsets eliminated (:meth:`ShootingProblem.offsets_eliminated`), so that the solver sees
    the free parameters only and the least-squares problem is the same. The Jacobian comes
    with each residual: most trial points are accepted, and then it is asked for. The
    solver's z are the entries ``free`` of θ; the others stay as in ``theta``."""

    def __init__(self, problem: ShootingProblem, starts: np.ndarray, counter, theta, free):
        self.problem, self.starts, self.counter = problem, starts, counter
        self.theta, self.free = np.array(theta, dtype=float), free
        self.z = self.r = self.jac = None

    def full(self, z: np.ndarray) -> np.ndarray:
        theta = self.theta.copy()
        theta[self.free] = z
        return theta

    def residual(self, z: np.ndarray) -> np.ndarray:
        self.r, jac = self.problem.offsets_eliminated(self.full(z), self.starts)
        self.jac, self.z = jac[:, self.free], z.copy()
        return self.r

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        if self.z is None or not np.array_equal(z, self.z):
            self.residual(z)
        self.counter(0.5 * float(self.r @ self.r), z)
        return self.jac


class _Counter:
    """Reports each trust-region iteration like an IPOPT one (no constraints: violation 0),
    and logs it to ``log_file``."""

    def __init__(self, progress, log_file=None):
        self.progress, self.iteration, self.previous = progress, -1, None
        self.log = None if log_file is None else Path(log_file)
        if self.log is not None:
            self.log.write_text("trust-region least squares (scipy trf)\n"
                                "iter cost max_step\n", encoding="utf-8")  # fmt: skip

    def __call__(self, cost, z):
        self.iteration += 1
        step = 0.0 if self.previous is None else float(np.max(np.abs(z - self.previous)))
        self.previous = z.copy()
        if self.log is not None:
            with self.log.open("a", encoding="utf-8") as log:
                log.write(f"{self.iteration} {cost:.10g} {step:.4g}\n")
        if self.progress is not None:
            self.progress(self.iteration, cost, 0.0, step)


def _solver(problem: ShootingProblem, settings: FitSettings, callback, log_file,
            resolve: bool = False):  # fmt: skip
    ipopt = {
        "max_iter": settings.max_iter,
        "tol": settings.tol,
        "acceptable_tol": settings.acceptable_tol,
        "acceptable_iter": settings.acceptable_iter,
        "print_level": 5 if log_file else 0,
        "sb": "yes",
        "mu_strategy": settings.mu_strategy,
    }
    options: dict = {"print_time": False, "ipopt": ipopt}
    if log_file:
        ipopt["output_file"] = str(log_file)
        ipopt["file_print_level"] = 5
        ipopt["print_level"] = 0
        ipopt["file_append"] = "yes" if resolve else "no"
    if resolve:
        ipopt["mu_init"] = 1e-5
    ipopt.update(settings.ipopt_options)
    options["jac_g"] = problem.constraint_jacobian
    # The compiled sample map has no CasADi derivatives: nothing may ask for them.
    options.update(no_nlp_grad=True, calc_lam_p=False)
    if settings.hessian == "gauss-newton":
        options["hess_lag"] = problem.gauss_newton_hessian()
        ipopt["hessian_constant"] = "yes"
    elif settings.hessian == "limited-memory":
        ipopt["hessian_approximation"] = "limited-memory"
    if callback is not None:  # one callback for every solve: the iterations count on
        options["iteration_callback"] = callback
        options["iteration_callback_ignore_errors"] = False
    nlp = {"x": problem.w, "f": problem.f, "g": problem.g}
    try:
        solver = ca.nlpsol("fit", "ipopt", nlp, options)
    except RuntimeError as exc:  # pragma: no cover - CasADi construction failure
        raise FitError(f"could not build the NLP: {exc}") from None
    solver._callbacks = [callback, problem.constraints, problem.constraint_jacobian]  # alive
    return solver


class _IterationCallback(ca.Callback):
    """Reports cost, constraint violation and step length at every IPOPT iteration."""

    def __init__(self, problem: ShootingProblem, progress):
        ca.Callback.__init__(self)
        self.n_w, self.n_g = problem.n_w, problem.n_g
        self.progress = progress
        self.iteration = -1
        self.previous = None
        self.construct("fit_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        sizes = {"f": (1, 1), "x": (self.n_w, 1), "lam_x": (self.n_w, 1), "g": (self.n_g, 1),
                 "lam_g": (self.n_g, 1), "p": (0, 1), "lam_p": (0, 1)}  # fmt: skip
        return ca.Sparsity.dense(*sizes[name])

    def eval(self, arg):
        names = [ca.nlpsol_out(i) for i in range(ca.nlpsol_n_out())]
        values = dict(zip(names, arg, strict=True))
        x = np.asarray(values["x"]).ravel()
        step = 0.0 if self.previous is None else float(np.max(np.abs(x - self.previous)))
        self.previous = x
        self.iteration += 1
        violation = float(np.max(np.abs(np.asarray(values["g"])))) if self.n_g else 0.0
        self.progress(self.iteration, float(values["f"]), violation, step)
        return [0]
