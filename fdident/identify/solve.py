"""The fit orchestrator: data + start parameters + free names -> :class:`FitResult`."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from fdident.errors import ConfigError, FitError
from fdident.identify.problem import ShootingProblem
from fdident.identify.result import FitResult
from fdident.identify.uncertainty import analyse
from fdident.model.damper import ModelOptions
from fdident.parameters import NAMES, SPECS, ParameterSet, read_yaml_mapping
from fdident.simulate import Simulator

HESSIANS = ("gauss-newton", "exact", "limited-memory")
NEWTON_WARNING = 1e-6  # largest acceptable Radau stage residual at the solution [MPa]
# Each run's first node is pinned at the periodic state of the parameters simulated; after a
# fit it is re-simulated at the fitted ones and the fit repeated while it moves by more than
# REPIN_TOLERANCE [MPa, cm³] (at most MAX_REPINNING times). Measured on the 74-run benchmark
# from 30 % off: the first re-pinning moved it by 0.62 MPa and lowered the cost; a second,
# by 2.6 kPa, changed the parameters by < 0.01 %. Without re-pinning, five multi-start fits
# of the example set ended at costs from 983 to 2330; with it, all at 902.80.
REPIN_TOLERANCE = 1e-2
MAX_REPINNING = 3


@dataclass
class FitSettings:
    """Settings of a fit (``configs/fit.yaml``).

    Attributes
    ----------
    interval
        Shooting-interval length [s] (rounded to whole samples).
    samples_per_cycle
        Residual budget per cycle: residuals at every k-th sample so that about this many
        remain per cycle (0 = every sample). The integration always uses every sample.
    force_offset
        Fit a force-sensor offset per run [N].
    input_cutoff
        Zero-phase low-pass of the measured displacement before it drives the model [Hz]
        (0 = none); see :func:`fdident.simulate.filter_displacement`.
    hessian
        ``gauss-newton`` (lifted, default), ``exact`` or ``limited-memory``.
    integrator
        Per sample: ``radau`` (Radau IIA, fixed steps, sensitivities from the implicit
        function theorem, compiled to C; default) or per shooting interval ``cvodes``
        (adaptive BDF with CasADi forward sensitivities).
    elements_per_sample
        Radau elements per sample interval.
    newton_iterations
        Damped Newton steps per Radau element (the largest remaining residual is reported).
    compile
        Compile the Radau step to C (cached; needs a C compiler, else it runs uncompiled).
    scaling
        ``log`` (default) or ``affine`` parameter scaling.
    rtol, atol
        CVODES tolerances inside the fit (tight: step-size noise floors the constraints).
    max_num_steps
        Step cap per interval.
    max_iter, tol, acceptable_tol, acceptable_iter
        IPOPT stopping rules.
    mu_strategy
        IPOPT barrier update: ``monotone`` (default) or ``adaptive``.
    force_scale
        Residual scale [N] (0 = 1 % of the largest measured force).
    threads
        Threads for the shooting intervals.
    model_options
        Model options (mapping of names to values).
    """

    interval: float = 0.02
    samples_per_cycle: int = 0
    force_offset: bool = True
    input_cutoff: float = 100.0
    hessian: str = "gauss-newton"
    integrator: str = "radau"
    elements_per_sample: int = 2
    newton_iterations: int = 8
    compile: bool = True
    scaling: str = "log"
    rtol: float = 1e-8
    atol: float = 1e-8
    max_num_steps: int = 20_000
    max_iter: int = 150
    tol: float = 1e-6
    acceptable_tol: float = 1e-5
    acceptable_iter: int = 3
    mu_strategy: str = "monotone"
    force_scale: float = 0.0
    threads: int = 2
    model_options: dict = field(default_factory=dict)

    def validate(self) -> FitSettings:
        if self.hessian not in HESSIANS:
            raise ConfigError(f"hessian {self.hessian!r} is not one of {', '.join(HESSIANS)}")
        if self.integrator not in ("radau", "cvodes"):
            raise ConfigError(f"integrator {self.integrator!r} is not radau or cvodes")
        if self.integrator == "radau" and self.hessian == "exact":
            raise ConfigError("hessian: exact needs integrator: cvodes (radau gives first "
                              "derivatives only)")  # fmt: skip
        if self.elements_per_sample < 1 or self.newton_iterations < 1:
            raise ConfigError("elements_per_sample and newton_iterations must be >= 1")
        if not self.interval > 0:
            raise ConfigError(f"interval must be positive, got {self.interval!r}")
        ModelOptions.from_mapping(self.model_options)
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
        progress=None, log_file: str | Path | None = None, message=None) -> FitResult:  # fmt: skip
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
    """
    settings = (settings or FitSettings()).validate()
    free = check_free(free)
    runs = list(traces)
    if not runs:
        raise FitError("no runs to fit")
    started = time.perf_counter()
    say = message or (lambda text: None)
    problem = ShootingProblem(runs, start, free, settings, progress=say)
    callback = None if progress is None else _IterationCallback(problem, progress)
    solver = _solver(problem, settings, callback, log_file)
    n_g = problem.g.shape[0]
    theta, iterations, pinned_at = np.zeros(problem.n_free), 0, None
    pinned = problem.first_node_indices()
    for attempt in range(MAX_REPINNING + 1):
        say(f"simulating {'the start' if attempt == 0 else 'the fit'} through {len(runs)} "
            "measured inputs")  # fmt: skip
        w0 = _initial_guess(problem, settings, theta)
        if attempt == 0:
            initial_cost = 0.5 * float(np.sum(w0[problem.index_e] ** 2))
        else:
            moved = float(np.max(np.abs(w0[pinned] - pinned_at)))
            if moved < REPIN_TOLERANCE:
                break
            say(f"re-pinning each run's first node at the fitted parameters (moved {moved:.2g})")
        if attempt == 1:  # close to the solution: start IPOPT with a small barrier parameter
            solver = _solver(problem, settings, callback, log_file, resolve=True)
        low, high = problem.bounds(w0)
        pinned_at = w0[pinned]
        solution = solver(x0=np.clip(w0, low, high), lbx=low, ubx=high,
                          lbg=np.zeros(n_g), ubg=np.zeros(n_g))  # fmt: skip
        stats = solver.stats()
        iterations += int(stats["iter_count"])
        w = np.asarray(solution["x"]).ravel()
        theta = w[problem.index_theta]
        if not stats["success"]:
            break
    analysis = analyse(problem, w)
    if settings.integrator == "radau":
        newton = problem.evaluate(w)[2]  # largest stage residual at the solution [MPa, cm³]
        if newton > NEWTON_WARNING:
            analysis.warnings.append(
                f"the Radau Newton iteration left a residual of {newton:.2g} at the solution: "
                "raise newton_iterations (or elements_per_sample)"
            )
    return FitResult.from_solution(
        problem=problem,
        w=w,
        analysis=analysis,
        status=stats["return_status"],
        success=bool(stats["success"]),
        iterations=iterations,
        initial_cost=initial_cost,
        final_cost=float(solution["f"]),
        wall_time=time.perf_counter() - started,
        settings=settings,
    )


def _initial_guess(problem: ShootingProblem, settings: FitSettings, theta) -> np.ndarray:
    """Node states, offsets and residuals from simulating the parameters θ."""
    if settings.integrator == "radau":
        return problem.initial_guess(theta=theta)  # the fit's own sample map: no gaps at start
    params = ParameterSet(dict(zip(NAMES, problem.parameter_values(theta), strict=True)))
    simulator = Simulator(settings.model_options)  # default tolerances
    return problem.initial_guess(
        lambda run: simulator.run_measured(params, run.time, run.displacement, run.frequency,
                                           input_cutoff=settings.input_cutoff),
        theta=theta,
    )  # fmt: skip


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
    if settings.integrator == "radau":
        options["jac_g"] = _RadauJacobian(problem)
        # The compiled step has no CasADi derivatives: nothing may ask for them.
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
    solver._callbacks = [options.get("iteration_callback"), options.get("jac_g")]  # keep alive
    return solver


class _RadauJacobian(ca.Callback):
    """g(w) and ∂g/∂w assembled from the Radau sensitivities (:meth:`ShootingProblem.evaluate`)."""

    def __init__(self, problem: ShootingProblem):
        ca.Callback.__init__(self)
        self.problem = problem
        self.construct("radau_jac_g", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "p")[i]

    def get_name_out(self, i):
        return ("g", "jac_g_x")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.n_w, 1) if i == 0 else ca.Sparsity(0, 1)

    def get_sparsity_out(self, i):
        if i == 0:
            return ca.Sparsity.dense(self.problem.g.shape[0], 1)
        return self.problem.jacobian_sparsity

    def eval(self, arg):
        g, values, _ = self.problem.evaluate(np.asarray(arg[0]).ravel())
        return [ca.DM(g), ca.DM(self.problem.jacobian_sparsity, values)]


class _IterationCallback(ca.Callback):
    """Reports cost, constraint violation and step length at every IPOPT iteration."""

    def __init__(self, problem: ShootingProblem, progress):
        ca.Callback.__init__(self)
        self.n_w, self.n_g = problem.n_w, problem.g.shape[0]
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
