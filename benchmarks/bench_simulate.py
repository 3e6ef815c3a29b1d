"""Wall time of the Tab. 3 plan to periodic steady state: fdident (compiled Radau, and its CVODES
reference path) vs scipy solve_ivp.

Run: ``.venv/bin/python benchmarks/bench_simulate.py`` (about 2–5 minutes).

- fdident: ``Simulator().run_plan`` with default settings (compiled fixed-step Radau IIA, 2
  elements per output point with the analytic sine at the stage times, every element converged
  to 1e-10, the cycle loop in C, runs handed to 2 threads as each is free; 400 output points
  per cycle, peaks settle to 0.5 N). The library is compiled once per model and cached; the
  cold figure loads it from the cache.
- fdident 3 stages: the same with ``SimulationSettings(sine_stages=3)`` (order 5, RADAU5's
  error estimate at ``sine_tolerance``, elements of at most ``sine_max_element`` output
  intervals, dense output), timed and checked in the same run.
- fdident CVODES: the same with ``SimulationSettings(integrator="cvodes")`` (rtol 1e-6 / atol
  1e-8, one integrator call per cycle, SX rhs in CasADi's virtual machine), the former default.
- peer: the same equations (``DamperModel.rhs``) through ``scipy.integrate.solve_ivp`` with
  LSODA and BDF, optionally with the analytic Jacobian from CasADi, driven by the same
  cycle-by-cycle loop (one ``solve_ivp`` call per cycle, forces on the same 401-point grid,
  same 0.5 N peak criterion).
- equal accuracy: a CVODES reference (rtol 1e-10 / atol 1e-12) gives the peak forces of every
  cycle of a few representative runs; a method's error is the difference of its final peaks
  from the reference peaks *of the same cycle* (so it measures integration error, not the
  steady-state criterion). The scipy tolerance is the loosest of a ladder whose error is
  <= fdident's own error.

Timings on a shared 2-core machine are noisy (other processes run fits): treat them as such.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from fdident.model.damper import DamperModel
from fdident.parameters import ParameterSet
from fdident.plan import SineRun, load_plan
from fdident.simulate import SimulationSettings, Simulator

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "configs" / "tab3_plan.yaml"
REPRESENTATIVE = ((1.0, 0.15), (6.0, 0.25), (12.0, 0.5), (15.0, 0.05))
POINTS = SimulationSettings().points_per_cycle  # output points per cycle, as fdident
STEADY = SimulationSettings().steady_tolerance  # [N]
MAX_CYCLES = SimulationSettings().max_cycles
REF_CYCLES = 12  # reference cycles per representative run (every method settles before)
RTOL_LADDER = (1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 1e-9)
ATOL_RATIO = 1e-2  # atol = rtol * ATOL_RATIO on the scaled states (fdident: 1e-6 / 1e-8)


# Shared pieces ---------------------------------------------------------------------------------


class Peer:
    """What a user would write: a Python rhs around the CasADi function, fed to solve_ivp."""

    def __init__(self, model: DamperModel, params: ParameterSet):
        self.model = model
        self.params = params
        self.p = ca.DM(params.vector())  # pre-converted once (the cheapest honest call)
        self.rhs_fn = model.rhs
        jac = ca.jacobian(model.state_derivative, model.state)
        args = [model.state, model.displacement, model.velocity, model.p]
        self.jac_fn = ca.Function("damper_jac", args, [jac])
        self.force_grid = model.force.map(POINTS + 1)
        self.y0 = model.initial_state(params)

    def call_overhead(self, n: int = 3000) -> float:
        """Seconds per rhs call from Python."""
        y = self.y0
        started = time.perf_counter()
        for _ in range(n):
            np.asarray(self.rhs_fn(y, 0.01, 0.1, self.p)).ravel()
        return (time.perf_counter() - started) / n

    def run(self, run: SineRun, method: str, rtol: float, atol: float, jac: bool,
            fixed_cycles: int | None = None):  # fmt: skip
        """Cycle by cycle to steady state (or ``fixed_cycles``): (cycles, peaks per cycle, nfev)."""
        a, f = run.amplitude, run.frequency
        w = 2 * math.pi * f
        p, rhs_fn, jac_fn = self.p, self.rhs_fn, self.jac_fn

        def fun(t, y):
            return np.asarray(rhs_fn(y, a * math.sin(w * t), a * w * math.cos(w * t), p)).ravel()

        def jacobian(t, y):
            return np.asarray(jac_fn(y, a * math.sin(w * t), a * w * math.cos(w * t), p))

        tau = np.arange(POINTS + 1) / POINTS
        x = a * np.sin(2 * math.pi * tau)
        v = a * w * np.cos(2 * math.pi * tau)
        state, previous, peaks_all, nfev = self.y0.copy(), None, [], 0
        for cycle in range(1, (fixed_cycles or MAX_CYCLES) + 1):
            t0 = (cycle - 1) / f
            grid = t0 + tau / f
            options = {"jac": jacobian} if jac else {}
            sol = solve_ivp(fun, (grid[0], grid[-1]), state, method=method, t_eval=grid,
                            rtol=rtol, atol=atol, **options)  # fmt: skip
            if sol.status != 0:
                raise RuntimeError(f"{method} failed on {run.name}: {sol.message}")
            nfev += sol.nfev
            force = np.asarray(self.force_grid(sol.y, x[None, :], v[None, :], p)).ravel()
            peaks = np.array([force.max(), force.min()])
            peaks_all.append(peaks)
            state = sol.y[:, -1]
            if fixed_cycles is None and previous is not None:
                if np.all(np.abs(peaks - previous) < STEADY):
                    return cycle, np.array(peaks_all), nfev
            previous = peaks
        if fixed_cycles is None:
            raise RuntimeError(f"{method} did not settle on {run.name}")
        return fixed_cycles, np.array(peaks_all), nfev


def reference_peaks(model: DamperModel, params: ParameterSet, run: SineRun) -> np.ndarray:
    """Peak forces (max, min) of each of REF_CYCLES cycles, CVODES rtol 1e-10 / atol 1e-12."""
    t = ca.SX.sym("t")
    a, f = run.amplitude, run.frequency
    w = 2 * math.pi * f
    ode = model.rhs(model.state, a * ca.sin(w * t), a * w * ca.cos(w * t), ca.DM(params.vector()))
    tau = np.arange(POINTS + 1) / POINTS
    options = {"abstol": 1e-12, "reltol": 1e-10, "max_num_steps": 10**6}
    dae = {"x": model.state, "t": t, "ode": ode}
    x = a * np.sin(2 * math.pi * tau)
    v = a * w * np.cos(2 * math.pi * tau)
    force_grid = model.force.map(POINTS + 1)
    state, out = model.initial_state(params), []
    for cycle in range(REF_CYCLES):
        t0 = cycle / f
        integ = ca.integrator("ref", "cvodes", dae, t0, t0 + tau[1:] / f, options)
        xf = np.asarray(integ(x0=state)["xf"])
        states = np.hstack([state[:, None], xf])
        force = np.asarray(force_grid(states, x[None, :], v[None, :], params.vector())).ravel()
        out.append([force.max(), force.min()])
        state = xf[:, -1]
    return np.array(out)


def peak_error(cycles: int, peaks: np.ndarray, ref: np.ndarray) -> float:
    """Max |peak − reference peak of the same cycle| [N]."""
    if cycles > len(ref):
        raise RuntimeError(f"settled after {cycles} cycles, beyond the {len(ref)} of the reference")
    return float(np.max(np.abs(np.asarray(peaks) - ref[cycles - 1])))


def import_time(repeats: int = 3) -> float:
    code = "import time; t=time.perf_counter(); import fdident; print(time.perf_counter()-t)"
    times = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, cwd=ROOT)  # fmt: skip
        times.append(float(out.stdout.strip()))
    return min(times)


# Main ------------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of fdident's plan")
    parser.add_argument("--peer-budget", type=float, default=60.0,
                        help="if a peer's full plan is estimated above this [s], time a "
                             "representative subset and extrapolate")  # fmt: skip
    parser.add_argument("--no-jac", action="store_true", help="skip the analytic-Jacobian peers")
    parser.add_argument("--no-peers", action="store_true", help="skip the scipy peers")
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")

    params = ParameterSet.default()
    plan = load_plan(PLAN)
    print("timings on a shared 2-core machine (other fits running): noisy, take as indicative")

    # 1. fdident: import, construction, first call, warm plan ---------------------------------
    print(f"\nimport fdident (fresh interpreter, min of 3): {import_time():.3f} s")
    started = time.perf_counter()
    sim = Simulator()
    t_construct = time.perf_counter() - started
    first = SineRun(*REPRESENTATIVE[1])
    started = time.perf_counter()
    sim.run_sine(params, first.frequency, first.peak_velocity)
    t_first = time.perf_counter() - started
    started = time.perf_counter()
    sim.run_sine(params, first.frequency, first.peak_velocity)
    t_second = time.perf_counter() - started
    print(f"Simulator() (SX model build): {t_construct * 1e3:.1f} ms")
    print(f"first run_sine {first.name} (incl. integrator + output-map construction): "
          f"{t_first * 1e3:.1f} ms; second call {t_second * 1e3:.1f} ms; "
          f"first-call build cost ~{(t_first - t_second) * 1e3:.1f} ms")  # fmt: skip

    cold = Simulator()
    started = time.perf_counter()
    fd_results = cold.run_plan(params, plan)
    t_cold = time.perf_counter() - started
    plan_times = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        fd_results = sim.run_plan(params, plan)
        plan_times.append(time.perf_counter() - started)
    ok = [r for r in fd_results if r.result is not None]
    runs = [r.run for r in ok]
    fd_cycles = {r.run: r.result.cycles for r in ok}
    fd_peaks = {r.run: (r.result.peak_rebound_force, -r.result.peak_compression_force) for r in ok}
    simulated = sum(fd_cycles[r] / r.frequency for r in runs)
    t_fd = min(plan_times)
    print(f"plan: {len(runs)} runs within stroke ({len(fd_results) - len(runs)} skipped), "
          f"{sum(fd_cycles.values())} cycles, {simulated:.1f} s simulated")  # fmt: skip
    print(f"fdident plan, cold (new Simulator, incl. build): {t_cold:.3f} s")
    print(f"fdident plan, warm: min {t_fd:.3f} s, median {statistics.median(plan_times):.3f} s "
          f"over {args.repeats} (target <= 0.15 s)")  # fmt: skip
    order5 = Simulator(settings=SimulationSettings(sine_stages=3))
    order5.run_plan(params, plan)  # compile (cached), warm
    cvodes = Simulator(settings=SimulationSettings(integrator="cvodes"))
    cvodes_times, order5_times, cpu = [], [], {"fd": [], "order5": [], "cvodes": []}
    for _ in range(args.repeats):  # interleaved: the load changes alike for all three
        for simulator, times, key in ((sim, plan_times, "fd"), (order5, order5_times, "order5"),
                                      (cvodes, cvodes_times, "cvodes")):  # fmt: skip
            started, cpu_started = time.perf_counter(), time.process_time()
            simulator.run_plan(params, plan)
            times.append(time.perf_counter() - started)
            cpu[key].append(time.process_time() - cpu_started)
    t_fd, t_cvodes, t_order5 = min(plan_times), min(cvodes_times), min(order5_times)
    print(f"fdident plan, warm, interleaved: 2 stages min {t_fd:.3f} s "
          f"({min(cpu['fd']):.3f} s CPU), 3 stages min {t_order5:.3f} s "
          f"({min(cpu['order5']):.3f} s CPU)")  # fmt: skip
    print(f"fdident CVODES plan, warm: min {t_cvodes:.3f} s ({min(cpu['cvodes']):.3f} s CPU; "
          f"{t_cvodes / t_fd:.1f}x the compiled wall, "
          f"{min(cpu['cvodes']) / min(cpu['fd']):.1f}x its CPU)")  # fmt: skip

    # 2. reference and fdident's own error ---------------------------------------------------
    model = sim.model
    rep = [SineRun(f, v) for f, v in REPRESENTATIVE]
    started = time.perf_counter()
    refs = {r: reference_peaks(model, params, r) for r in rep}
    print(f"\nreference (CVODES rtol 1e-10 / atol 1e-12, {REF_CYCLES} cycles per run): "
          f"{time.perf_counter() - started:.1f} s")  # fmt: skip
    fd_err, cvodes_err, order5_err = {}, {}, {}
    for r in rep:
        for simulator, errors in ((sim, fd_err), (cvodes, cvodes_err), (order5, order5_err)):
            result = simulator.run_sine(params, r.frequency, r.peak_velocity)
            peaks = (result.peak_rebound_force, -result.peak_compression_force)
            errors[r] = peak_error(result.cycles, peaks, refs[r])
        ref = refs[r][result.cycles - 1]
        print(f"  {r.name:>18}: ref peaks at cycle {result.cycles} = {ref[0]:8.2f} / "
              f"{ref[1]:8.2f} N; fdident error {fd_err[r]:.2e} N, "
              f"3 stages {order5_err[r]:.2e} N, CVODES {cvodes_err[r]:.2e} N")  # fmt: skip
    fd_max_err = max(fd_err.values())
    print(f"fdident (compiled Radau, 2 elements per point) max peak error: {fd_max_err:.3e} N; "
          f"fdident CVODES (rtol 1e-6 / atol 1e-8): {max(cvodes_err.values()):.3e} N")  # fmt: skip

    s3 = order5.settings
    print(
        f"fdident 3 stages (rtol {s3.sine_tolerance:g}, at most {s3.sine_max_element:g} "
        f"output intervals per element) max peak error: {max(order5_err.values()):.3e} N"
    )
    if args.no_peers:
        print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        return

    # 3. scipy peers: tolerance for equal accuracy, then the plan ------------------------------
    peer = Peer(model, params)
    print(f"\npeer rhs call from Python: {peer.call_overhead() * 1e6:.1f} us per call")
    methods = [("LSODA", False), ("BDF", False)]
    if not args.no_jac:
        methods += [("LSODA", True), ("BDF", True)]
    rows = [
        ("fdident compiled Radau", "2 el./point, 1e-10", t_fd, fd_max_err, 1.0, "measured"),
        ("fdident compiled Radau, 3 stages", f"{s3.sine_tolerance:g}", t_order5,
         max(order5_err.values()), t_order5 / t_fd, "measured"),
        ("fdident CVODES", "1e-6/1e-8", t_cvodes, max(cvodes_err.values()), t_cvodes / t_fd,
         "measured"),
    ]  # fmt: skip
    for method, jac in methods:
        label = f"scipy {method}" + (" +jac" if jac else "")
        chosen = None
        for rtol in RTOL_LADDER:
            atol = rtol * ATOL_RATIO
            started = time.perf_counter()
            try:
                errs = []
                for r in rep:
                    cycles, peaks, _ = peer.run(r, method, rtol, atol, jac)
                    errs.append(peak_error(cycles, peaks[-1], refs[r]))
            except RuntimeError as exc:
                print(f"  {label} rtol {rtol:.0e}: failed ({exc})")
                continue
            t_rep = time.perf_counter() - started
            err = max(errs)
            print(f"  {label} rtol {rtol:.0e} atol {atol:.0e}: max peak error {err:.3e} N "
                  f"(representative runs {t_rep:.2f} s)")  # fmt: skip
            if err <= fd_max_err:
                chosen = (rtol, atol, err, t_rep)
                break
        if chosen is None:
            rows.append((label, "none matched", math.nan, math.nan, math.nan, "-"))
            continue
        rtol, atol, err, t_rep = chosen
        # Estimate the full plan from the representative runs (by simulated time).
        rep_sim = sum(fd_cycles[r] / r.frequency for r in rep)
        estimate = t_rep * simulated / rep_sim
        if estimate <= args.peer_budget:
            subset, how = runs, "measured"
        else:
            subset = [r for i, r in enumerate(runs) if i % 5 == 0]
            how = f"extrapolated from {len(subset)} runs"
        started = time.perf_counter()
        max_dev = 0.0
        for r in subset:
            _, peaks, _ = peer.run(r, method, rtol, atol, jac)
            max_dev = max(max_dev, float(np.max(np.abs(peaks[-1] - fd_peaks[r]))))
        t_sub = time.perf_counter() - started
        if subset is runs:
            t_plan = t_sub
        else:
            t_plan = t_sub * simulated / sum(fd_cycles[r] / r.frequency for r in subset)
        print(f"  {label} plan at rtol {rtol:.0e}: {t_plan:.2f} s ({how}); "
              f"max |peak − fdident peak| over those runs {max_dev:.2f} N")  # fmt: skip
        rows.append((label, f"{rtol:.0e}/{atol:.0e}", t_plan, err, t_plan / t_fd, how))

    print("\n| method | rtol/atol | plan wall time [s] | max peak error [N] | ratio to fdident |"
          " plan time |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for label, tol, t_plan, err, ratio, how in rows:
        print(f"| {label} | {tol} | {t_plan:.3f} | {err:.2e} | {ratio:.1f}x | {how} |")
    lsoda = [row for row in rows if row[0] == "scipy LSODA"]
    if lsoda and math.isfinite(lsoda[0][4]):
        verdict = "met" if lsoda[0][4] >= 100 and t_fd <= 0.15 else "NOT met"
        print(f"\ntarget (plan <= 0.15 s and >= 100x faster than LSODA at equal accuracy): "
              f"{verdict} (plan {t_fd:.3f} s, {lsoda[0][4]:.1f}x)")  # fmt: skip
    # Where the compiled plan's time goes: Newton steps per element, and the C vs Python share.
    stats = dict(sim._sine_map.stats)
    elements = sum(fd_cycles.values()) * POINTS * sim.settings.elements_per_point
    started = time.process_time()
    sim.run_plan(params, plan)
    cpu = time.process_time() - started
    steps = sim._sine_map.stats["newton_iterations"] - stats["newton_iterations"]
    held = sim._sine_map.stats["simplified_iterations"] - stats["simplified_iterations"]
    print(f"profile: {elements} elements per plan, {steps / elements:.2f} Newton steps with a "
          f"new dG/dX and {held / elements:.2f} with held factors each, "
          f"{cpu / elements * 1e6:.2f} us CPU per element including Python "
          f"({cpu:.3f} s CPU per plan on {sim.settings.threads} threads)")  # fmt: skip


if __name__ == "__main__":
    main()
