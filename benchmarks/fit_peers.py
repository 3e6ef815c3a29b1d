"""The fit's peers and the set-up its benchmarks share: the synthetic Tab. 3 data, the start,
fdident's timed fit, the single-shooting peers (CVODES forward sensitivities and LSODA, each
with scipy's ``least_squares``) and the side-by-side table.

Used by ``bench_fit.py`` (fdident and both peers at several run counts), ``bench_fit_blind.py``
(blind starts) and ``bench_fit_rates.py`` (sampling rates); ``bench_design.py`` picks its
subsets with :func:`spread`. Not a script.

Data: synthetic Tab. 3 set (``fdident.synth.synthesize``: the runs within stroke, 2 cycles
each at 1 kHz, 1 % force noise, default displacement noise 1e-5 m, seed 0) from the Tab. 1
parameters. Start: 8 free parameters 30 % off (alternately x1.3 / x0.7). A subset of k runs
is spread evenly over the plan.

- fdident: ``fit(traces, start, free, FitSettings())`` (defaults unless ``--samples-per-cycle``
  / ``--interval`` / ``--solver`` / ``--max-iter``). The Radau step is compiled to C once per
  model and free set and cached; ``--cold`` starts from an empty cache.
- CVODES-sensitivity peer (``CvodesSensitivityPeer``), what a CasADi-literate user would
  write: single shooting of each run with a CasADi ``integrator(..., "cvodes", ...)`` over its
  samples (time counted in samples, the fit's sample inputs held per sample interval), MX
  functions built once per run length and ``map``-ed over the runs of that length on 2
  threads, the θ-Jacobian (fdident's log scaling) from CasADi's derivative of the integrator
  (its forward sensitivities; ``--sensitivities augmented``: the sensitivity equations
  integrated with the state), forces at fdident's residual samples, each run's force offset
  eliminated, ``least_squares(method="trf", x_scale="jac", ftol=xtol=gtol=1e-8)``. Each run
  starts from the periodic state of its first cycle at the current solve's parameters (CVODES
  pre-roll until the peaks settle to 0.5 N), re-pinned after each solve with fdident's rule
  (``--cvodes-start pinned``, default), or pre-rolled at every evaluation, value only
  (``--cvodes-start preroll``). It solves the same least-squares problem as fdident's trust
  region, so both can reach the same cost. A tolerance check against a CVODES 1e-10 / 1e-12
  reference at the true parameters and a finite-difference check of its Jacobian run once.
- LSODA peer: ``least_squares`` over the log parameters around single-shooting ``solve_ivp``
  (LSODA) simulations of each run through the same filtered measured displacement (cubic
  spline, velocity its derivative), each from rest with a periodic pre-roll of the record's
  first cycle until the peaks settle (0.5 N), a per-run force offset eliminated analytically,
  residuals at the same samples. Variants: ``default`` (LSODA rtol 1e-6 / atol 1e-8,
  least_squares defaults: 2-point finite differences) and ``tuned`` (LSODA rtol 1e-9 / atol
  1e-11, ``diff_step=1e-4``, ``x_scale='jac'``). Its smooth spline input is a slightly
  different model from the fit's sample inputs, so it also prints its SSE at the true
  parameters, the floor it can reach.
- comparison: every cost as a plain sum of squared force residuals Σ(F_model − F_meas)² [N²]
  over the same samples (fdident's from ``result.fitted_traces``), wall and process (CPU)
  time, and the wall time at which each method first reached fdident's final SSE +0.1 %.
- ``--blind N``: N dampers drawn with ``fdident.synth.perturbed(Tab. 1, the 14 valve and FD
  parameters of bench_blind.py, seed, factor=2)``, readings alternating, ``--blind-runs`` runs

Timings are noisy (other fits share the 2 cores): compare the ratios within one run.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares

from fdident.identify import FitSettings, fit
from fdident.identify.problem import MIN_INTERVAL_SAMPLES
from fdident.identify.scaling import ParameterScaling
from fdident.identify.solve import MAX_TRUST_REGION_SOLVES, REPIN_TOLERANCE, RESTART_TOLERANCE
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES, SPECS, ParameterSet
from fdident.rig.conditioning import condition_run
from fdident.simulate import sample_inputs

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "configs" / "tab3_plan.yaml"
FREE = ("g_PVR", "p_PVR_crack", "A_PVO", "g_BVC", "p_BVC_crack", "A_BVO", "A_CO", "p_FD_crack")
STEADY = 0.5  # [N], peak change between cycles in the peer's pre-roll
PEERS = {
    "default": {"rtol": 1e-6, "atol": 1e-8, "ls": {}},
    "tuned": {"rtol": 1e-9, "atol": 1e-11, "ls": {"diff_step": 1e-4, "x_scale": "jac"}},
}


def start_parameters(true: ParameterSet) -> ParameterSet:
    return true.replace(**{k: true[k] * (1.3 if i % 2 == 0 else 0.7) for i, k in enumerate(FREE)})


def spread(n_total: int, k: int) -> list[int]:
    """k run indices spread evenly over the plan (all of them if k >= n_total)."""
    if k >= n_total:
        return list(range(n_total))
    return sorted({int(round(i)) for i in np.linspace(0, n_total - 1, k)})


def sse_fdident(result) -> float:
    return float(
        sum(
            np.sum((df["fitted_force [N]"] - df["measured_force [N]"]) ** 2)
            for df in result.fitted_traces.values()
        )
    )


def parameter_errors(params: ParameterSet, true: ParameterSet) -> str:
    return ", ".join(f"{k} {100 * (params[k] / true[k] - 1):+.2f}%" for k in FREE)


# fdident ---------------------------------------------------------------------------------------


def run_fdident(runs, start, true, settings: FitSettings):
    iterations = []

    def progress(it, cost, violation, step):
        iterations.append((time.perf_counter(), it, cost, violation))

    started, cpu = time.perf_counter(), time.process_time()
    result = fit(runs, start, list(FREE), settings, progress=progress)
    result.cpu_time = time.process_time() - cpu
    iterations = [(t - started, it, cost, viol) for t, it, cost, viol in iterations]
    n_samples = sum(len(r.time) for r in runs)
    L = max(1, int(round(settings.interval * 1000)))
    n_intervals = sum(math.ceil((len(r.time) - 1) / L) for r in runs)
    n_res = sum(len(df) for df in result.fitted_traces.values())
    return result, n_samples, n_intervals, n_res, iterations


# Peer ------------------------------------------------------------------------------------------


class PeerTimeout(Exception):
    pass


class SingleShootingPeer:
    """least_squares over ln(p / p_start) around LSODA simulations of every run."""

    def __init__(self, runs, start: ParameterSet, residual_samples, rtol, atol, input_cutoff):
        self.model = DamperModel()
        self.start = start
        self.rtol, self.atol = rtol, atol
        self.index = [NAMES.index(k) for k in FREE]
        self.p0 = np.array(start.vector())
        self.y0 = self.model.initial_state(start)
        self.rhs_fn = self.model.rhs
        self.runs = []
        for run, samples in zip(runs, residual_samples, strict=True):
            t = np.asarray(run.time)
            x = condition_run(run, input_cutoff).displacement  # as the fit conditions it
            spline = CubicSpline(t, x)
            period = 1.0 / run.frequency
            n_cycle = int(np.searchsorted(t, t[0] + period))
            self.runs.append(
                {
                    "t": t,
                    "x": x,
                    "spline": spline,
                    "dspline": spline.derivative(),
                    "period": period,
                    "cycle_t": t[: n_cycle + 1],
                    "samples": samples,
                    "force": np.asarray(run.force)[samples],
                    "force_map": self.model.force.map(len(t)),
                    "cycle_map": self.model.force.map(n_cycle + 1),
                }
            )
        self.evaluations = 0
        self.history = []  # (elapsed, sse)
        self.deadline = math.inf
        self.started = time.perf_counter()
        self.last_sse = math.nan

    def params(self, theta) -> ca.DM:
        p = self.p0.copy()
        p[self.index] = self.p0[self.index] * np.exp(theta)
        return ca.DM(p)

    def _simulate(self, run, p, t_eval, y0, periodic):
        spline, dspline, period = run["spline"], run["dspline"], run["period"]
        rhs_fn = self.rhs_fn

        def fun(t, y):
            s = t % period if periodic else t  # pre-roll: the first cycle, repeated
            return np.asarray(rhs_fn(y, float(spline(s)), float(dspline(s)), p)).ravel()

        sol = solve_ivp(fun, (t_eval[0], t_eval[-1]), y0, method="LSODA", t_eval=t_eval,
                        rtol=self.rtol, atol=self.atol)  # fmt: skip
        if sol.status != 0:
            raise RuntimeError(sol.message)
        return sol.y

    def residuals(self, theta) -> np.ndarray:
        if time.perf_counter() > self.deadline:
            raise PeerTimeout
        p = self.params(theta)
        out = []
        for run in self.runs:
            try:
                t = run["t"]
                tc = run["cycle_t"]
                xc, vc = run["x"][: len(tc)], np.gradient(run["x"][: len(tc)], tc)
                state, previous = self.y0.copy(), None
                for _ in range(60):  # pre-roll of the first cycle until the peaks settle
                    states = self._simulate(run, p, tc, state, periodic=True)
                    force = np.asarray(run["cycle_map"](states, xc[None], vc[None], p)).ravel()
                    peaks = np.array([force.max(), force.min()])
                    state = states[:, -1]
                    if previous is not None and np.all(np.abs(peaks - previous) < STEADY):
                        break
                    previous = peaks
                states = self._simulate(run, p, t, state, periodic=False)
                x, v = run["x"], np.gradient(run["x"], t)
                force = np.asarray(run["force_map"](states, x[None], v[None], p)).ravel()
                r = force[run["samples"]] - run["force"]
            except RuntimeError:
                r = np.full(len(run["samples"]), 1e4)
            out.append(r - r.mean())  # per-run force offset, eliminated
        res = np.concatenate(out)
        self.evaluations += 1
        self.last_sse = float(res @ res)
        self.history.append((time.perf_counter() - self.started, self.last_sse))
        return res

    def bounds(self):
        low, high = [], []
        for k in FREE:
            spec, p0 = SPECS[k], self.start[k]
            low.append(math.log(spec.lower / p0) if spec.lower > 0 else -np.inf)
            high.append(math.log(spec.upper / p0))
        return np.array(low), np.array(high)

    def run(self, budget: float, ls_options: dict):
        self.started = time.perf_counter()
        self.deadline = self.started + budget
        self.history = []
        theta0 = np.zeros(len(FREE))
        try:
            sol = least_squares(self.residuals, theta0, bounds=self.bounds(), **ls_options)
            finished = True
        except PeerTimeout:
            sol, finished = None, False
        return sol, finished, time.perf_counter() - self.started


# CVODES-sensitivity peer ------------------------------------------------------------------------


def residual_samples(run, interval: float) -> np.ndarray:
    """fdident's residual samples of a run (``ShootingProblem._layout``, every sample): all
    after the first shooting interval (max(20, interval / dt) samples, its burn-in)."""
    dt = float(np.median(np.diff(run.time)))
    L = max(MIN_INTERVAL_SAMPLES, int(round(interval / dt)))
    return np.arange(L + 1, len(run.time))


class CvodesSensitivityPeer:
    """Single shooting of every run with a CasADi CVODES integrator, scipy least squares.

    Per run length (runs of one frequency share it) one ``integrator(..., "cvodes", dae, 0,
    grid)`` over the samples, u = (x_mid, v_mean, v_start, v_end, dt, k) per sample interval k
    and time counted in samples (as ``Simulator._sample_integrator``; grid 1..N-1, t0 kept out
    of it; the velocity within a sample is the fit's, ``fdident.simulate.sample_inputs``), wrapped
    in MX functions θ, x0, u -> forces at the residual samples (and their θ-Jacobian) and ``map``-ed
    over the runs of that length on ``threads`` threads. θ is fdident's log scaling of the free
    parameters. The Jacobian is either CasADi's derivative of the integrator (``casadi``: its
    forward sensitivities) or the forward-sensitivity equations dS/dt = f_x S + f_p dp/dθ
    integrated by CVODES with the state (``augmented``). Each run's force offset is eliminated
    (its mean residual removed, as fdident does). ``start``: ``pinned`` (each run starts from
    the periodic state of its first cycle at the parameters of the current solve, re-pinned
    after each solve until it moves < REPIN_TOLERANCE and the cost falls < RESTART_TOLERANCE,
    fdident's rule) or ``preroll`` (the periodic state at every evaluation, value only: the
    Jacobian treats the start as fixed).
    """

    def __init__(self, runs, start: ParameterSet, free, samples, *, rtol, atol, options=None,
                 input_cutoff=100.0, sensitivities="casadi", threads=2,
                 start_mode="pinned"):  # fmt: skip
        self.model = DamperModel(options)
        self.free, self.start_mode = list(free), start_mode
        self.scaling = ParameterScaling.build(self.free, start, "log")
        self.p_start = np.array(start.vector())
        self.index = [NAMES.index(k) for k in self.free]
        self.options = {"reltol": rtol, "abstol": atol, "max_num_steps": 50_000, "max_order": 2}
        self.sensitivities, self.threads = sensitivities, threads
        self.rest = self.model.initial_state(start)
        peak = max(float(np.max(np.abs(r.force))) for r in runs)
        self.force_scale = max(1.0, 0.01 * peak)  # as fdident's default residual scale
        self.runs, groups = [], {}
        for k, (run, s) in enumerate(zip(runs, samples, strict=True)):
            t = np.asarray(run.time)
            x = condition_run(run, input_cutoff).displacement  # as the fit conditions it
            u = np.vstack([sample_inputs(t, x), np.arange(len(t) - 1)])  # + interval start
            n_cycle = min(max(int(np.searchsorted(t, t[0] + 1.0 / run.frequency)), 2), len(t) - 1)
            self.runs.append({"u": u, "samples": np.asarray(s), "n_cycle": n_cycle,
                              "force": np.asarray(run.force)[s]})  # fmt: skip
            groups.setdefault((len(t), n_cycle, tuple(s)), []).append(k)
        self.groups = [self._group(key, members) for key, members in groups.items()]
        self.starts = np.tile(self.rest[:, None], len(self.runs))
        self.history = []  # (wall [s], process time [s], SSE [N^2]) per residual evaluation
        self.deadline, self.clock = math.inf, (time.perf_counter(), time.process_time())
        self.evaluations = self.jacobians = 0

    # Functions, built once per run length ---------------------------------------------------

    def _parameters(self, theta):
        """The full parameter vector (MX) with the free entries from θ."""
        values = self.scaling.to_physical([theta[i] for i in range(len(self.free))])
        free = dict(zip(self.index, values, strict=True))
        return ca.vertcat(*[free.get(i, float(v)) for i, v in enumerate(self.p_start)])

    def _integrator(self, name, n_intervals, augmented=False):
        m = self.model
        u, t = ca.SX.sym("u", 6), ca.SX.sym("t")
        tau = t - u[5]  # time within the sample interval [samples]
        v = (
            u[1] * 6 * tau * (1 - tau)
            + u[2] * (1 - 4 * tau + 3 * tau**2)
            + u[3] * (3 * tau**2 - 2 * tau)
        )  # the fit's velocity within a sample (== u[1] where u[2] = u[3] = u[1])
        ode = u[4] * m.rhs(m.state, u[0], v, m.p)
        dae = {"x": m.state, "t": t, "u": u, "p": m.p, "ode": ode}
        if augmented:  # forward-sensitivity equations with the state: dS/dt = f_x S + f_p P
            n_f = len(self.free)
            S, slope = ca.SX.sym("S", m.n_states, n_f), ca.SX.sym("slope", n_f)
            dS = ca.jacobian(ode, m.state) @ S + ca.jacobian(ode, m.p)[:, self.index] @ ca.diag(
                slope
            )
            dae = {"x": ca.vertcat(m.state, ca.vec(S)), "t": t, "u": u,
                   "p": ca.vertcat(m.p, slope), "ode": ca.vertcat(ode, ca.vec(dS))}  # fmt: skip
        grid = np.arange(1, n_intervals + 1, dtype=float)  # t0 = 0 kept out of the grid
        return ca.integrator(name, "cvodes", dae, 0.0, grid, self.options)

    def _group(self, key, members):
        n, n_cycle, samples = key
        m, n_x, n_f = self.model, self.model.n_states, len(self.free)
        theta, x0 = ca.MX.sym("theta", n_f), ca.MX.sym("x0", n_x)
        u, u_cycle = ca.MX.sym("u", 6, n - 1), ca.MX.sym("u", 6, n_cycle)
        p = self._parameters(theta)
        columns = [s - 1 for s in samples]  # the state after sample interval s - 1
        integrator = self._integrator(f"peer_run_{n}", n - 1)
        xf = integrator(x0=x0, p=p, u=u)["xf"]
        force = m.force.map(len(columns))(xf[:, columns], 0, 0, p).T
        value = ca.Function("peer_value", [theta, x0, u], [force])
        if self.sensitivities == "casadi":
            jac = ca.jacobian(force, theta)
        else:
            physical = ca.vertcat(*self.scaling.to_physical([theta[i] for i in range(n_f)]))
            slope = ca.diag(ca.jacobian(physical, theta))  # dp/dθ of the free parameters
            aug = self._integrator(f"peer_sens_{n}", n - 1, augmented=True)
            x0_aug = ca.vertcat(x0, ca.DM.zeros(n_x * n_f))
            xa = aug(x0=x0_aug, p=ca.vertcat(p, slope), u=u)["xf"][:, columns]
            xs, sens = ca.MX.sym("x", n_x), ca.MX.sym("S", n_x, n_f)
            ps, sl = ca.MX.sym("p", m.n_parameters), ca.MX.sym("slope", n_f)
            f = m.force(xs, 0, 0, ps)
            df = ca.jacobian(f, xs) @ sens + ca.jacobian(f, ps)[:, self.index] * sl.T
            per_sample = ca.Function("force_sens", [xs, sens, ps, sl], [df])
            sens_cols = ca.reshape(xa[n_x:, :], n_x, n_f * len(columns))
            jac = per_sample.map(len(columns))(xa[:n_x, :], sens_cols, p, slope)
            jac = ca.reshape(jac, n_f, len(columns)).T
        jacobian = ca.Function("peer_jacobian", [theta, x0, u], [force, jac])
        cycle_xf = self._integrator(f"peer_cycle_{n}", n_cycle)(x0=x0, p=p, u=u_cycle)["xf"]
        cycle = ca.Function("peer_cycle", [theta, x0, u_cycle],
                            [cycle_xf, m.force.map(n_cycle)(cycle_xf, 0, 0, p)])  # fmt: skip
        k = len(members)
        parallel = "thread" if k > 1 and self.threads > 1 else "serial"
        mapped = {name: f.map(k, parallel, self.threads) for name, f in
                  (("value", value), ("jacobian", jacobian), ("cycle", cycle))}  # fmt: skip
        return {"members": members, "n": n, "n_cycle": n_cycle, **mapped}

    # Evaluations ----------------------------------------------------------------------------

    def periodic_starts(self, theta) -> np.ndarray:
        """Each run's first cycle repeated from rest until both force peaks change by less than
        STEADY [N] (at most 60 cycles), at θ: the runs' start states (n_x, n_runs)."""
        starts = np.tile(self.rest[:, None], len(self.runs))
        for g in self.groups:
            members = g["members"]
            x = starts[:, members].copy()
            u = np.hstack([self.runs[k]["u"][:, : g["n_cycle"]] for k in members])
            active, previous = np.ones(len(members), bool), None
            for _ in range(60):
                states, force = (np.asarray(a) for a in g["cycle"](np.tile(theta[:, None],
                                 len(members)), x, u))  # fmt: skip
                ends = states.reshape(len(x), len(members), g["n_cycle"])[:, :, -1]
                x[:, active] = ends[:, active]
                force = force.reshape(len(members), g["n_cycle"])
                peaks = np.stack([force.max(axis=1), force.min(axis=1)], axis=1)
                if previous is not None:
                    active &= ~np.all(np.abs(peaks - previous) < STEADY, axis=1)
                    if not active.any():
                        break
                previous = peaks
            else:
                raise RuntimeError("the peer's pre-roll did not settle within 60 cycles")
            starts[:, members] = x
        return starts

    def _evaluate(self, theta, with_jacobian):
        if time.perf_counter() > self.deadline:
            raise PeerTimeout
        if self.start_mode == "preroll":
            self.starts = self.periodic_starts(theta)
        residuals = [None] * len(self.runs)
        jacobians = [None] * len(self.runs)
        for g in self.groups:
            members, k = g["members"], len(g["members"])
            args = (np.tile(theta[:, None], k), self.starts[:, members],
                    np.hstack([self.runs[j]["u"] for j in members]))  # fmt: skip
            if with_jacobian:
                force, jac = (np.asarray(a) for a in g["jacobian"](*args))
                jac = jac.reshape(jac.shape[0], k, len(self.free), order="C")
            else:
                force = np.asarray(g["value"](*args))
            for i, j in enumerate(members):
                r = (force[:, i] - self.runs[j]["force"]) / self.force_scale
                residuals[j] = r - r.mean()  # the run's force offset at its optimum
                if with_jacobian:
                    jj = jac[:, i, :] / self.force_scale
                    jacobians[j] = jj - jj.mean(axis=0)  # the same projection
        r = np.concatenate(residuals)
        sse = float(r @ r) * self.force_scale**2
        self.history.append((time.perf_counter() - self.clock[0],
                             time.process_time() - self.clock[1], sse))  # fmt: skip
        return r, (np.vstack(jacobians) if with_jacobian else None)

    def residuals(self, theta) -> np.ndarray:
        self.evaluations += 1
        return self._evaluate(np.asarray(theta, float), False)[0]

    def jacobian(self, theta) -> np.ndarray:
        self.jacobians += 1
        return self._evaluate(np.asarray(theta, float), True)[1]

    def sse(self, theta) -> float:
        r = self._evaluate(np.asarray(theta, float), False)[0]
        self.history.pop()
        return float(r @ r) * self.force_scale**2

    def run(self, budget: float, theta0=None):
        """The fit; returns (θ, converged, message, solves)."""
        self.clock = (time.perf_counter(), time.process_time())
        self.deadline, self.history = self.clock[0] + budget, []
        theta = np.zeros(len(self.free)) if theta0 is None else np.asarray(theta0, float)
        low, high = self.scaling.bounds()
        tol = 1e-8
        previous = cost = math.inf
        message = ""
        try:
            for solve in range(1, MAX_TRUST_REGION_SOLVES + 1):
                if self.start_mode == "pinned":
                    starts = self.periodic_starts(theta)
                    moved = float(np.max(np.abs(starts - self.starts))) if solve > 1 else math.inf
                    self.starts = starts
                    if moved < REPIN_TOLERANCE and previous - cost <= RESTART_TOLERANCE * cost:
                        return theta, True, message, solve - 1
                sol = least_squares(self.residuals, np.clip(theta, low, high), jac=self.jacobian,
                                    bounds=(low, high), method="trf", x_scale="jac", ftol=tol,
                                    xtol=tol, gtol=tol, max_nfev=150)  # fmt: skip
                theta, previous, cost, message = sol.x, cost, float(sol.cost), sol.message
                if sol.status <= 0 or self.start_mode == "preroll":
                    return theta, sol.status > 0, sol.message, solve
            return theta, False, "still improving after the last restart", solve
        except PeerTimeout:
            best = min(range(len(self.history)), key=lambda i: self.history[i][2])
            return None, False, f"stopped by the {budget:.0f} s budget (best SSE at eval {best})", 0

    def standard_errors(self, theta) -> dict:
        """Gauss-Newton standard errors of the free parameters [SI], from the peer's Jacobian."""
        r, jac = self._evaluate(np.asarray(theta, float), True)
        self.history.pop()
        dof = len(r) - len(self.free) - len(self.runs)
        try:
            cov = np.linalg.inv(jac.T @ jac) * float(r @ r) / dof
        except np.linalg.LinAlgError:
            return dict.fromkeys(self.free, math.nan)
        se = np.sqrt(np.clip(np.diag(cov), 0, None)) * self.scaling.derivative(theta)
        return dict(zip(self.free, se, strict=True))

    def parameters(self, theta, start: ParameterSet) -> ParameterSet:
        return start.replace(**dict(zip(self.free, self.scaling.to_physical(theta), strict=True)))


# Side by side ----------------------------------------------------------------------------------


def reached(history, target: float):
    """(wall, process time) of the first evaluation with SSE <= target, or (nan, nan)."""
    for wall, cpu, sse in history:
        if sse <= target:
            return wall, cpu
    return math.nan, math.nan


def cvodes_checks(subset, start, true, samples, args, cutoff) -> None:
    """CVODES tolerance against a 1e-10 / 1e-12 reference at the true parameters (same starts),
    and the peer's Jacobian against central differences once (at the start, shortest run)."""
    free = list(FREE)
    ref = CvodesSensitivityPeer(subset, true, free, samples, rtol=1e-10, atol=1e-12,
                                input_cutoff=cutoff)  # fmt: skip
    zero = np.zeros(len(free))
    ref.starts = ref.periodic_starts(zero)
    started = time.perf_counter()
    r_ref = ref.residuals(zero) * ref.force_scale
    print(f"\nCVODES tolerance check on {len(subset)} runs at the true parameters, same starts "
          f"(reference rtol 1e-10 / atol 1e-12: {time.perf_counter() - started:.1f} s per "
          f"evaluation; SSE {float(r_ref @ r_ref):.6g} N^2):")  # fmt: skip
    sigma = 0.01 * max(float(np.max(np.abs(r.force))) for r in subset)
    for rtol, atol in [(1e-4, 1e-6), (1e-6, 1e-8), (1e-8, 1e-10)]:
        peer = CvodesSensitivityPeer(subset, true, free, samples, rtol=rtol, atol=atol,
                                     input_cutoff=cutoff)  # fmt: skip
        peer.starts = ref.starts
        started = time.perf_counter()
        try:
            r = peer.residuals(zero) * peer.force_scale
        except RuntimeError as exc:
            print(f"  rtol {rtol:.0e} / atol {atol:.0e}: failed ({str(exc)[-80:]})")
            continue
        wall = time.perf_counter() - started
        d = r - r_ref
        print(
            f"  rtol {rtol:.0e} / atol {atol:.0e}: {wall:.2f} s per evaluation, force error "
            f"max {np.max(np.abs(d)):.3g} N, RMS {np.sqrt(np.mean(d**2)):.3g} N (largest "
            f"force noise sigma {sigma:.3g} N); SSE {float(r @ r):.8g} vs "
            f"{float(r_ref @ r_ref):.8g} N^2 ({float(r @ r) / float(r_ref @ r_ref) - 1:+.2e})"
        )
    shortest = min(range(len(subset)), key=lambda i: len(subset[i].time))
    # At 1e-10 / 1e-12, so that the integration error (~1e-2 N at 1e-6) does not swamp the
    # central differences (measured at 1e-6: column errors up to 14 %, all of them FD noise).
    peer = CvodesSensitivityPeer([subset[shortest]], start, free, [samples[shortest]],
                                 rtol=1e-10, atol=1e-12, input_cutoff=cutoff,
                                 sensitivities=args.sensitivities)  # fmt: skip
    peer.starts = peer.periodic_starts(zero)
    started = time.perf_counter()
    jac = peer.jacobian(zero)
    t_jac = time.perf_counter() - started
    h = 1e-3
    fd = np.column_stack([(peer.residuals(zero + h * e) - peer.residuals(zero - h * e)) / (2 * h)
                          for e in np.eye(len(free))])  # fmt: skip
    err = np.linalg.norm(fd - jac, axis=0) / np.maximum(np.linalg.norm(fd, axis=0), 1e-12)
    print(f"  Jacobian ({args.sensitivities}) vs central differences (h = {h:g} in ln p) on "
          f"{subset[shortest].name}, at the start: relative column error max {err.max():.2g} "
          f"({', '.join(f'{k} {e:.1e}' for k, e in zip(free, err, strict=True))}); one Jacobian "
          f"{t_jac:.2f} s")  # fmt: skip


def run_cvodes_peer(subset, start, true, samples, args, cutoff, free=FREE, options=None,
                    budget=None):  # fmt: skip
    """Builds and runs the CVODES-sensitivity peer; returns (peer, θ, converged, message, wall,
    process time)."""
    peer = CvodesSensitivityPeer(subset, start, list(free), samples, rtol=args.cvodes_rtol,
                                 atol=args.cvodes_atol, options=options, input_cutoff=cutoff,
                                 sensitivities=args.sensitivities, threads=args.threads,
                                 start_mode=args.cvodes_start)  # fmt: skip
    wall0, cpu0 = time.perf_counter(), time.process_time()
    theta, ok, message, solves = peer.run(args.max_cvodes_seconds if budget is None else budget)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return peer, theta, ok, f"{message} ({solves} solves)", wall, cpu


def summary_row(method, runs, sse, fd_sse, wall, cpu, reach, fd_wall, note=""):
    ratio = reach[0] / fd_wall if math.isfinite(reach[0]) else math.nan
    reach_text = f"{reach[0]:.1f} / {reach[1]:.1f}" if math.isfinite(reach[0]) else "not reached"
    return (f"| {method} | {runs} | {sse:.6g} | {sse / fd_sse:.5f} | {wall:.1f} | {cpu:.1f} | "
            f"{reach_text} | {ratio:.1f}x | {note} |" if math.isfinite(ratio) else
            f"| {method} | {runs} | {sse:.6g} | {sse / fd_sse:.5f} | {wall:.1f} | {cpu:.1f} | "
            f"{reach_text} | > {wall / fd_wall:.1f}x | {note} |")  # fmt: skip


SUMMARY_HEADER = (
    "| method | runs | final SSE [N^2] | SSE / fdident's | wall [s] | CPU [s] | wall / CPU to "
    "fdident's SSE +0.1 % [s] | time ratio (to fdident's SSE vs fdident's wall) | status |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def add_cvodes_arguments(parser) -> None:
    """The CVODES-sensitivity peer's flags (``bench_fit.py`` and ``bench_fit_blind.py``)."""
    cv = parser.add_argument_group("CVODES-sensitivity peer")
    cv.add_argument("--skip-cvodes", action="store_true", help="no CVODES-sensitivity peer")
    cv.add_argument("--cvodes-runs", default="5,25", help="its run counts, e.g. 5,25,74")
    cv.add_argument("--max-cvodes-seconds", type=float, default=600.0,
                    help="stop each of its fits after this budget [s]")  # fmt: skip
    cv.add_argument("--cvodes-rtol", type=float, default=1e-6)
    cv.add_argument("--cvodes-atol", type=float, default=1e-8)
    cv.add_argument("--sensitivities", choices=("casadi", "augmented"), default="casadi",
                    help="casadi: CasADi's derivative of the integrator; augmented: the "
                    "sensitivity equations integrated with the state")  # fmt: skip
    cv.add_argument("--cvodes-start", choices=("pinned", "preroll"), default="pinned")
    cv.add_argument("--threads", type=int, default=2, help="map threads per run length")
    cv.add_argument("--skip-checks", action="store_true",
                    help="no tolerance / finite-difference check")  # fmt: skip
