"""Measured-input simulation of the Tab. 3 plan at 1 kHz: fdident compiled vs CVODES vs scipy.

Run: ``.venv/bin/python benchmarks/bench_heatmap.py`` (about 5–10 minutes, most of it the
reference and the scipy peer).

What a heatmap and ``fdident synth`` simulate: every run within stroke (74) recorded as
``fdident synth`` records it (2 cycles at 1 kHz, the clean displacement), each simulated
through its record with the periodic pre-roll (the first cycle repeated until both peaks
change by less than 0.5 N), x at each sample interval's midpoint and the velocity of its
cubic Hermite interpolant.

- fdident: ``Simulator().run_measured`` (default: the fit's Radau IIA sample map in C, 3
  elements per 1 ms sample, each converged to 1e-10, pre-roll in C).
- fdident CVODES: ``SimulationSettings(integrator="cvodes")``, the former default (BDF order
  <= 2, rtol 1e-6 / atol 1e-8, 500-sample chunks).
- peer: the same equations (``DamperModel.rhs`` with x_mid of the sample holding t and the
  velocity of its cubic Hermite interpolant, :func:`fdident.simulate.sample_inputs`) through
  ``scipy.integrate.solve_ivp`` LSODA, one call per pre-roll cycle and one per record, output
  at the samples, the same pre-roll; its tolerance is the loosest of a ladder
  whose peak error on three representative runs is <= fdident's there.
- reference: CVODES rtol 1e-10 / atol 1e-12 through the same records (independent of the
  Radau code); errors are max |peak − reference peak| over both peaks and all runs [N].

Timings on a shared 2-core machine are noisy (other jobs run): ratios are measured in one run.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from fdident.model.damper import stroke_limits
from fdident.parameters import ParameterSet
from fdident.plan import load_plan
from fdident.simulate import SimulationSettings, Simulator, cycle_samples, sample_inputs
from fdident.synth import synthesize

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "configs" / "tab3_plan.yaml"
RATE = 1000.0  # [Hz]
CYCLES = 2  # recorded cycles per run, as fdident synth
REPRESENTATIVE = ("f14Hz_v0.5mps", "f4Hz_v0.25mps", "f1Hz_v0.15mps")
RTOL_LADDER = (1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
TIGHT = SimulationSettings(integrator="cvodes", rtol=1e-10, atol=1e-12, max_num_steps=10**6)


def records(params: ParameterSet) -> dict:
    """name -> (time [s], displacement [m], frequency [Hz]) of every run within stroke."""
    out = {}
    low, high = stroke_limits(params)
    for run in load_plan(PLAN).runs:
        if not (low < -run.amplitude and run.amplitude < high):
            continue  # beyond the stroke: skipped, as synth does
        t = np.arange(0.0, CYCLES / run.frequency + 0.5 / RATE, 1.0 / RATE)
        out[run.name] = (t, run.amplitude * np.sin(2 * math.pi * run.frequency * t),
                         run.frequency)  # fmt: skip
    return out


def simulate_all(sim: Simulator, params: ParameterSet, data: dict) -> dict:
    return {name: sim.run_measured(params, t, x, frequency=f).force
            for name, (t, x, f) in data.items()}  # fmt: skip


def peak_errors(forces: dict, reference: dict) -> dict:
    return {name: max(abs(f.max() - reference[name].max()), abs(f.min() - reference[name].min()))
            for name, f in forces.items()}  # fmt: skip


class LsodaPeer:
    """What a user would write: the sample-input rhs in Python, fed to solve_ivp (LSODA)."""

    def __init__(self, sim: Simulator, params: ParameterSet):
        self.model, self.params = sim.model, params
        self.p = ca.DM(params.vector())
        self.force = sim.model.force

    def run(self, t: np.ndarray, x: np.ndarray, frequency: float, rtol: float) -> np.ndarray:
        rhs, p = self.model.rhs, self.p
        x_mid, v_mean, v_start, v_end, dt = sample_inputs(t, x)

        def solve(state, times):
            def fun(tt, y):
                k = min(max(int(np.searchsorted(times, tt, side="right")) - 1, 0), times.size - 2)
                tau = (tt - times[k]) / dt[k]  # the sample's cubic Hermite velocity, as fdident
                v = (v_mean[k] * 6 * tau * (1 - tau) + v_start[k] * (1 - 4 * tau + 3 * tau**2)
                     + v_end[k] * (3 * tau**2 - 2 * tau))  # fmt: skip
                return np.asarray(rhs(y, x_mid[k], v, p)).ravel()

            sol = solve_ivp(fun, (times[0], times[-1]), state, method="LSODA", t_eval=times,
                            rtol=rtol, atol=rtol * 1e-2)  # fmt: skip
            if sol.status != 0:
                raise RuntimeError(sol.message)
            return sol.y

        state = self.model.initial_state(self.params)
        n_cycle = cycle_samples(t, frequency)
        cycle_t = t[: n_cycle + 1]
        force_map = self.force.map(n_cycle)
        previous = None
        for _ in range(SimulationSettings().max_cycles):
            states = solve(state, cycle_t)[:, 1:]
            force = np.asarray(force_map(states, x_mid[None, :n_cycle], v_end[None, :n_cycle],
                                         p)).ravel()  # fmt: skip
            peaks = np.array([force.max(), force.min()])
            state = states[:, -1]
            if previous is not None and np.all(np.abs(peaks - previous) < 0.5):
                break
            previous = peaks
        states = solve(state, t)
        velocity = np.gradient(x, t)
        return np.asarray(self.force.map(t.size)(states, x[None, :], velocity[None, :],
                                                 p)).ravel()  # fmt: skip


def timed(function, repeats: int = 1):
    best, out = math.inf, None
    for _ in range(repeats):
        started = time.perf_counter()
        out = function()
        best = min(best, time.perf_counter() - started)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats of fdident")
    parser.add_argument("--peer-stride", type=int, default=5,
                        help="time the peer on every n-th run, extrapolate by samples")  # fmt: skip
    args = parser.parse_args()
    print("timings on a shared 2-core machine (other jobs running): noisy, take as indicative")

    params = ParameterSet.default()
    data = records(params)
    samples = sum(t.size for t, _, _ in data.values())
    print(f"{len(data)} runs within stroke, {samples} samples at {RATE:.0f} Hz")

    sim = Simulator()
    started = time.perf_counter()
    simulate_all(sim, params, dict(list(data.items())[:1]))
    print(
        f"first run (incl. loading or compiling the library): {time.perf_counter() - started:.2f} s"
    )
    t_fd, fd = timed(lambda: simulate_all(sim, params, data), args.repeats)
    cpu = time.process_time()
    simulate_all(sim, params, data)
    cpu = time.process_time() - cpu
    t_synth, _ = timed(lambda: synthesize(params, load_plan(PLAN), simulator=sim), args.repeats)
    print(f"fdident compiled: {t_fd:.3f} s (min of {args.repeats}; {cpu:.3f} s CPU); "
          f"synthesize() of the plan: {t_synth:.3f} s")  # fmt: skip

    old = Simulator(settings=SimulationSettings(integrator="cvodes"))
    t_old, old_forces = timed(lambda: simulate_all(old, params, data))
    print(f"fdident CVODES: {t_old:.2f} s")

    started = time.perf_counter()
    reference = simulate_all(Simulator(settings=TIGHT), params, data)
    print(f"reference (CVODES 1e-10 / 1e-12): {time.perf_counter() - started:.1f} s")
    fd_err, old_err = peak_errors(fd, reference), peak_errors(old_forces, reference)
    worst = max(fd_err, key=fd_err.get)
    trace = max(np.max(np.abs(fd[n] - reference[n])) for n in data)
    print(f"fdident compiled: max peak error {fd_err[worst]:.3f} N ({worst}), max trace error "
          f"{trace:.2f} N; fdident CVODES: {max(old_err.values()):.3f} N")  # fmt: skip

    peer = LsodaPeer(sim, params)
    target = max(fd_err[n] for n in REPRESENTATIVE)
    chosen = None
    for rtol in RTOL_LADDER:
        try:
            errs = [
                peak_errors({n: peer.run(*data[n], rtol)}, reference)[n] for n in REPRESENTATIVE
            ]
        except RuntimeError as exc:
            print(f"  LSODA rtol {rtol:.0e}: failed ({exc})")
            continue
        print(f"  LSODA rtol {rtol:.0e}: peak error on the representative runs {max(errs):.3f} N "
              f"(fdident {target:.3f} N)")  # fmt: skip
        if max(errs) <= target:
            chosen = rtol
            break
    rows = [("fdident compiled Radau", "3 el./sample, 1e-10", t_fd, fd_err[worst]),
            ("fdident CVODES", "1e-6/1e-8", t_old, max(old_err.values()))]  # fmt: skip
    if chosen is not None:
        subset = list(data)[:: args.peer_stride]
        started = time.perf_counter()
        peer_forces = {n: peer.run(*data[n], chosen) for n in subset}
        t_sub = time.perf_counter() - started
        t_peer = t_sub * samples / sum(data[n][0].size for n in subset)
        peer_err = max(peak_errors(peer_forces, reference).values())
        print(f"  LSODA rtol {chosen:.0e}: {t_sub:.1f} s on {len(subset)} runs, extrapolated "
              f"{t_peer:.1f} s for the plan")  # fmt: skip
        rows.append((f"scipy LSODA (extrapolated from {len(subset)} runs)", f"{chosen:.0e}",
                     t_peer, peer_err))  # fmt: skip

    print("\n| method | tolerance | 74 runs wall time [s] | max peak error [N] | ratio |")
    print("|---|---|---|---|---|")
    for label, tol, seconds, err in rows:
        print(f"| {label} | {tol} | {seconds:.3f} | {err:.3f} | {seconds / t_fd:.1f}x |")
    verdict = "met" if t_fd <= 2.0 and fd_err[worst] <= 0.5 else "NOT met"
    print(f"\ntarget (74 runs at 1 kHz <= 2 s, peaks within 0.5 N of the reference): {verdict}")


if __name__ == "__main__":
    main()
