"""Wall time of a multiple-shooting fit (fdident) vs the scipy single-shooting peer.

Run (in parts; each part is a few minutes on a shared 2-core machine)::

    .venv/bin/python benchmarks/bench_fit.py --runs 5,25 --skip-peer
    .venv/bin/python benchmarks/bench_fit.py --runs 5 --peer default --max-peer-seconds 240
    .venv/bin/python benchmarks/bench_fit.py --runs 75 --samples-per-cycle 100 --skip-peer
    .venv/bin/python benchmarks/bench_fit.py --runs 75 --skip-peer --cold

Data: synthetic Tab. 3 set (``fdident.synth.synthesize``: the runs within stroke, 2 cycles
each at 1 kHz, 1 % force noise, default displacement noise 1e-5 m, seed 0) from the Tab. 1
parameters. Start: 8 free parameters 30 % off (alternately x1.3 / x0.7). A subset of k runs
is spread evenly over the plan.

- fdident: ``fit(traces, start, free, FitSettings(...))`` (lifted Gauss-Newton multiple
  shooting, defaults unless ``--samples-per-cycle`` / ``--interval`` / ``--solver``).
  The Radau step is compiled to C once per model and free set and cached; ``--cold``
  starts from an empty cache so that the wall time includes the compilation.
- peer: what a user would otherwise write: ``scipy.optimize.least_squares`` over the log
  parameters around single-shooting ``solve_ivp`` (LSODA) simulations of each run through the
  same filtered measured displacement (cubic spline, velocity its derivative), each from rest
  with a periodic pre-roll of the record's first cycle until the peaks settle (0.5 N), a
  per-run force offset eliminated analytically (as fdident fits one per run), residuals at
  the same samples as fdident's. Variants: ``default`` (LSODA rtol 1e-6 / atol 1e-8,
  least_squares defaults: 2-point finite differences with the default step) and ``tuned``
  (LSODA rtol 1e-9 / atol 1e-11, ``diff_step=1e-4``, ``x_scale='jac'``).
- comparison: both costs as a plain sum of squared force residuals Σ(F_model − F_meas)² [N²]
  over the same samples (fdident's from ``result.fitted_traces``). Caveat: fdident (and the
  synthetic data) hold the mean velocity of each 1 ms sample interval; the smooth spline input
  is a slightly different model (at the true parameters, 7 Hz / 0.25 m/s: 15.4 N RMS residual
  vs fdident's 13.6 N; delaying the spline by dt/2 gave 18.7 N; holding the velocity per sample
  inside LSODA matched, 13.6 N, but cost 125 s per evaluation of that one run). So the script
  also prints the peer's SSE at the true parameters, the floor it can reach.

Timings are noisy (other fits share the 2 cores).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares

from fdident.identify import FitSettings, fit
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES, SPECS, ParameterSet
from fdident.plan import load_plan
from fdident.simulate import filter_displacement
from fdident.synth import synthesize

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

    started = time.perf_counter()
    result = fit(runs, start, list(FREE), settings, progress=progress)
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
            x = filter_displacement(t, np.asarray(run.displacement), input_cutoff)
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


# Main ------------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="5,25,75", help="run counts, e.g. 5,25,75")
    parser.add_argument("--skip-peer", action="store_true", help="fdident only")
    parser.add_argument("--skip-fdident", action="store_true", help="peer only")
    parser.add_argument("--peer", default="default,tuned", help="peer variants: default,tuned")
    parser.add_argument("--peer-runs", type=int, default=5, help="run count of the peer fit")
    parser.add_argument(
        "--max-peer-seconds",
        type=float,
        default=240.0,
        help="stop each peer variant after this budget (reported unfinished)",
    )
    parser.add_argument(
        "--samples-per-cycle",
        type=int,
        default=0,
        help="FitSettings.samples_per_cycle (0 = every sample)",
    )
    parser.add_argument("--interval", type=float, default=0.02, help="FitSettings.interval [s]")
    parser.add_argument("--solver", default="trust-region", help="trust-region or ipopt")
    parser.add_argument(
        "--cold", action="store_true",
        help="compile the Radau step afresh (an empty FDIDENT_CACHE): wall time includes it",
    )  # fmt: skip
    parser.add_argument("--max-iter", type=int, default=100, help="FitSettings.max_iter")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()  # fmt: skip
    if args.cold:
        os.environ["FDIDENT_CACHE"] = tempfile.mkdtemp(prefix="fdident-cold-")

    true = ParameterSet.default()
    start = start_parameters(true)
    plan = load_plan(PLAN)
    print("timings on a shared 2-core machine (other fits running): noisy, take as indicative")
    started = time.perf_counter()
    traces, skipped = synthesize(true, plan, noise=0.01, seed=args.seed, cycles=2)
    all_runs = list(traces)
    print(f"synthetic Tab. 3 data: {len(all_runs)} runs ({len(skipped)} beyond stroke skipped: "
          f"{', '.join(skipped)}), {sum(len(r.time) for r in all_runs)} samples, "
          f"synthesized in {time.perf_counter() - started:.1f} s")  # fmt: skip
    print(f"free: {', '.join(FREE)}; start 30 % off: {parameter_errors(start, true)}")
    settings = FitSettings(samples_per_cycle=args.samples_per_cycle, interval=args.interval,
                           solver=args.solver, max_iter=args.max_iter)  # fmt: skip
    print(
        f"FitSettings: solver={settings.solver}, interval={settings.interval} s, "
        f"samples_per_cycle={settings.samples_per_cycle}, threads={settings.threads}, "
        f"max_iter={settings.max_iter}"
    )

    counts = [int(c) for c in args.runs.split(",") if c.strip()]
    fd, fd_plateau = {}, {}
    if not args.skip_fdident:
        rows = []
        for k in counts:
            subset = [all_runs[i] for i in spread(len(all_runs), k)]
            names = ", ".join(r.name for r in subset) if len(subset) <= 5 else "spread"
            print(f"\nfdident fit, {len(subset)} runs ({names}) ...", flush=True)
            result, n_samples, n_intervals, n_res, its = run_fdident(subset, start, true, settings)
            sse = sse_fdident(result)
            fd[k] = (result, sse)
            per_it = result.wall_time / max(result.iterations, 1)
            print(
                f"  status {result.status} (success {result.success}), {result.iterations} "
                f"iterations, wall {result.wall_time:.1f} s ({per_it:.2f} s/iteration)"
            )
            print(
                f"  final_cost {result.final_cost:.6g} (force_scale {result.force_scale:.3g} N),"
                f" SSE {sse:.6g} N^2 over {n_res} residuals "
                f"(RMS {math.sqrt(sse / n_res):.3g} N)"
            )
            floor = sum(
                len(df) * (0.01 * np.max(np.abs(r.force))) ** 2
                for r, df in zip(subset, result.fitted_traces.values(), strict=True)
            )
            print(f"  expected noise floor SSE ~{floor:.6g} N^2 (sum of n_res * sigma_run^2)")
            trace = its[:: max(1, len(its) // 8)] + its[-1:]
            print(
                "  iterations (it, 0.5*sum e^2, max constraint violation): "
                + "; ".join(f"{it} {cost:.4g} {viol:.1e}" for _, it, cost, viol in trace)
            )
            near = [(t, it) for t, it, c, _ in its if c <= result.final_cost * (1 + 1e-3)]
            plateau = near[0] if near else (math.nan, -1)
            print(
                f"  reached its final cost (+0.1 %) at iteration {plateau[1]} after "
                f"{plateau[0]:.1f} s"
            )
            fd_plateau[len(subset)] = plateau[0]
            print(f"  recovered: {parameter_errors(result.parameters, true)}")
            print(
                "  std. error: "
                + ", ".join(
                    f"{n} {100 * result.std_error[n] / result.parameters[n]:.2f}%" for n in FREE
                )
            )
            rows.append((len(subset), n_samples, n_intervals, n_res, result, sse))
        print(
            "\n| runs | samples | shooting intervals | residuals | iterations | wall [s] |"
            " s/iteration | final_cost | SSE [N^2] | max |param err| |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for n, ns, ni, nr, result, sse in rows:
            worst = max(abs(result.parameters[k] / true[k] - 1) for k in FREE)
            print(
                f"| {n} | {ns} | {ni} | {nr} | {result.iterations} | {result.wall_time:.1f} |"
                f" {result.wall_time / max(result.iterations, 1):.2f} | "
                f"{result.final_cost:.5g} | {sse:.5g} | {100 * worst:.2f}% |"
            )
        if rows and rows[-1][0] >= 74:
            wall = rows[-1][4].wall_time
            verdict = "met" if wall <= 120 else "NOT met"
            print(f"target (<= 120 s on the full plan): {verdict} ({wall:.1f} s)")  # fmt: skip

    if args.skip_peer:
        return
    k = args.peer_runs
    subset = [all_runs[i] for i in spread(len(all_runs), k)]
    if k not in fd and not args.skip_fdident:
        result, *_ = run_fdident(subset, start, true, settings)
        fd[k] = (result, sse_fdident(result))
    fd_result, fd_sse = fd.get(k, (None, math.nan))
    if fd_result is not None:
        samples = [
            np.rint(fd_result.fitted_traces[r.name]["time [s]"].to_numpy() * 1000).astype(int)
            for r in subset
        ]
    else:
        L = max(1, int(round(args.interval * 1000)))
        samples = [np.arange(L + 1, len(r.time)) for r in subset]
    for variant in [v.strip() for v in args.peer.split(",") if v.strip()]:
        conf = PEERS[variant]
        peer = SingleShootingPeer(subset, start, samples, conf["rtol"], conf["atol"],
                                  settings.input_cutoff)  # fmt: skip
        started = time.perf_counter()
        sse0 = float(peer.residuals(np.zeros(len(FREE))) @ peer.residuals(np.zeros(len(FREE))))
        t_eval = (time.perf_counter() - started) / 2
        print(f"\npeer '{variant}' on {len(subset)} runs: LSODA rtol {conf['rtol']:.0e} / atol "
              f"{conf['atol']:.0e}, least_squares {conf['ls'] or 'defaults'}; one residual "
              f"evaluation {t_eval:.2f} s; start SSE {sse0:.6g} N^2", flush=True)  # fmt: skip
        theta_true = np.log(np.array([true[n] / start[n] for n in FREE]))
        res_true = peer.residuals(theta_true)
        peer_floor = float(res_true @ res_true)
        print(f"  peer SSE at the true parameters (its floor): {peer_floor:.6g} N^2", flush=True)
        peer.evaluations = 0
        sol, finished, wall = peer.run(args.max_peer_seconds, conf["ls"])
        best = min(s for _, s in peer.history) if peer.history else math.nan
        if finished:
            params = start.replace(**{n: start[n] * math.exp(th)
                                      for n, th in zip(FREE, sol.x, strict=True)})  # fmt: skip
            sse = float(sol.fun @ sol.fun)
            print(
                f"  finished: status {sol.status} ({sol.message}), nfev {sol.nfev}, njev "
                f"{sol.njev}, {peer.evaluations} residual evaluations, wall {wall:.1f} s"
            )
            print(f"  final SSE {sse:.6g} N^2; recovered: {parameter_errors(params, true)}")
        else:
            sse = best
            print(
                f"  NOT finished within {args.max_peer_seconds:.0f} s: {peer.evaluations} "
                f"residual evaluations, best SSE seen {best:.6g} N^2"
            )
        own = [t for t, s in peer.history if s <= peer_floor * (1 + 1e-3)]
        if own:
            print(f"  peer reached its own floor (+0.1 %) after {own[0]:.1f} s")
        if math.isfinite(fd_sse):
            reach = [t for t, s in peer.history if s <= fd_sse * (1 + 1e-3)]
            fd_wall = fd_result.wall_time
            print(
                f"  fdident on the same {len(subset)} runs: SSE {fd_sse:.6g} N^2 in {fd_wall:.1f} s"
            )
            if k in fd_plateau:
                print(f"  fdident reached its final cost after {fd_plateau[k]:.1f} s")
            if reach:
                print(
                    f"  peer reached fdident's SSE (+0.1 %) after {reach[0]:.1f} s: time ratio "
                    f"{reach[0] / fd_wall:.1f}x"
                )
            elif finished:
                print(
                    f"  peer ended at SSE {sse / fd_sse:.4f}x fdident's (did not reach equal "
                    f"cost); wall-time ratio {wall / fd_wall:.1f}x"
                )
            else:
                print(
                    f"  peer did not reach fdident's SSE within its budget: time ratio > "
                    f"{wall / fd_wall:.1f}x (lower bound, vs fdident's whole fit)"
                )


if __name__ == "__main__":
    main()
