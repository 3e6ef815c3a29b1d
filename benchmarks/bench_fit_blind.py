"""fdident's fit against the CVODES-sensitivity peer from blind starts, side by side in one run.

Run::

    .venv/bin/python benchmarks/bench_fit_blind.py --blind 5 --blind-runs 12

(also ``bench_fit.py --runs "" --skip-peer --skip-cvodes --blind 5``, as before.) N dampers
drawn with ``fdident.synth.perturbed(Tab. 1, the 14 valve and FD parameters of
bench_blind.py, seed, factor=2)``, readings alternating, ``--blind-runs`` runs each (1 % force
noise, 0.01 mm displacement noise, offsets within ±5 N), fitted from Tab. 1 with those 14 free
by fdident and by the CVODES peer (:mod:`fit_peers`). Success (the same rule for both):
converged, and every steady-state peak force of the Tab. 3 runs at >= 0.15 m/s within 2 % of
the truth's; the parameters beyond 3 standard errors are counted alongside.

Timings are noisy (other fits share the 2 cores): compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from fit_peers import (
    PLAN,
    add_cvodes_arguments,
    residual_samples,
    run_cvodes_peer,
    spread,
    sse_fdident,
)

from fdident.identify import FitSettings, fit
from fdident.parameters import ParameterSet
from fdident.plan import load_plan
from fdident.synth import synthesize

BLIND_VALVE = ["A_PVO", "g_PVR", "g_PVC", "p_PVR_crack", "p_PVC_crack", "A_BVO", "g_BVC",
               "p_BVC_crack"]  # fmt: skip
BLIND_FD = ["A_FDmax", "p_FD_crack", "p_max", "A_CO", "k_a", "F_0a"]
BLIND_FREE = ["g_PVR", "p_PVR_crack", "A_PVO", "g_PVC", "p_PVC_crack", "A_BVO", "g_BVC",
              "p_BVC_crack", "A_FDmax", "p_FD_crack", "A_CO", "F_0a", "k_a", "p_max"]  # fmt: skip
BLIND_PEAK_ERROR = 2.0  # [%], success: every plan peak (>= 0.15 m/s) within this of the truth


def plan_peaks(sim, params, plan):
    """(rebound, compression) steady-state peaks [N] of the plan's runs >= 0.15 m/s within
    stroke (NaN where a run fails)."""
    out = []
    for entry in sim.run_plan(params, plan):
        if entry.run.peak_velocity < 0.15 - 1e-12 or entry.status != "ok":
            continue
        r = entry.result
        out.append((r.peak_rebound_force, r.peak_compression_force))
    return np.array(out)


def blind_outcome(sim, truth, params, plan, se, converged, true_peaks):
    """(success, worst peak error [%], parameters beyond 3 SE)."""
    try:
        peaks = plan_peaks(sim, params, plan)
        worst = float(np.max(np.abs(peaks - true_peaks) / np.abs(true_peaks)) * 100)
    except Exception:  # noqa: BLE001 (a fitted damper that does not simulate fails)
        worst = math.inf
    beyond = [k for k in BLIND_FREE if not abs(params[k] - truth[k]) <= 3 * se.get(k, math.nan)]
    return converged and worst <= BLIND_PEAK_ERROR, worst, beyond


def run_blind(args, plan, cutoff) -> None:
    from fdident.simulate import Simulator
    from fdident.synth import perturbed

    base = ParameterSet.default()
    print(f"\nblind starts: {args.blind} dampers = perturbed(Tab. 1, valve + FD parameters, seed "
          f"{args.blind_seed}+i, factor 2), readings alternating absolute / compression; "
          f"{args.blind_runs} runs of each (2 cycles, 1 kHz, 1 % force noise, 0.01 mm "
          f"displacement noise, offsets within +-5 N); start Tab. 1, {len(BLIND_FREE)} free; "
          f"success = converged and every steady-state peak of the Tab. 3 runs >= 0.15 m/s "
          f"within {BLIND_PEAK_ERROR:g} % of the truth's")  # fmt: skip
    rows, tally = [], {"fdident": 0, "CVODES peer": 0}
    for i in range(args.blind):
        reading = "absolute" if i % 2 == 0 else "compression"
        options = {"accumulator_reference": reading}
        truth = perturbed(base, BLIND_VALVE + BLIND_FD, seed=args.blind_seed + i, factor=2)
        sim = Simulator(options)
        traces, _ = synthesize(truth, plan, noise=0.01, displacement_noise=1e-5,
                               force_offset=5.0, cycles=2, seed=1000 * args.blind_seed + i,
                               simulator=sim)  # fmt: skip
        runs = list(traces)
        subset = [runs[j] for j in spread(len(runs), args.blind_runs)]
        true_peaks = plan_peaks(sim, truth, plan)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        try:
            result = fit(subset, base, BLIND_FREE, FitSettings(model_options=options))
            fd_ok, fd_params, fd_se = result.success, result.parameters, result.std_error
            fd_sse = sse_fdident(result)
        except Exception as exc:  # noqa: BLE001 (a failed fit is a result)
            print(f"  damper {i}: fdident failed: {exc}")
            fd_ok, fd_params, fd_se, fd_sse = False, base, {}, math.nan
        fd_wall, fd_cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        ok, worst, beyond = blind_outcome(sim, truth, fd_params, plan, fd_se, fd_ok, true_peaks)
        tally["fdident"] += ok
        rows.append(
            f"| {i} | {reading} | fdident | {fd_ok} | {fd_sse:.6g} | {fd_wall:.1f} | "
            f"{fd_cpu:.1f} | {worst:.2f} | {len(beyond)} | {'yes' if ok else 'no'} |"
        )
        samples = [residual_samples(r, FitSettings().interval) for r in subset]
        try:
            peer, theta, pk_ok, message, wall, cpu = run_cvodes_peer(
                subset, base, None, samples, args, cutoff, free=BLIND_FREE, options=options,
                budget=args.max_blind_seconds)  # fmt: skip
        except RuntimeError as exc:
            theta, pk_ok, message, wall, cpu = None, False, f"failed: {exc}"[:120], math.nan, 0
        if theta is None:
            sse = min((s for *_, s in peer.history), default=math.nan) if wall == wall else math.nan
            ok, worst, beyond = False, math.nan, BLIND_FREE
        else:
            sse = peer.sse(theta)
            params = peer.parameters(theta, base)
            se = peer.standard_errors(theta)
            ok, worst, beyond = blind_outcome(sim, truth, params, plan, se, pk_ok, true_peaks)
        tally["CVODES peer"] += ok
        rows.append(f"| {i} | {reading} | CVODES peer | {pk_ok} ({message}) | {sse:.6g} | "
                    f"{wall:.1f} | {cpu:.1f} | {worst:.2f} | {len(beyond)} | "
                    f"{'yes' if ok else 'no'} |")  # fmt: skip
        print("\n".join(rows[-2:]), flush=True)
    print(
        "\n| damper | reading | method | converged | SSE [N^2] | wall [s] | CPU [s] | worst "
        "peak error [%] | params beyond 3 SE | success |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"success from the blind starts: fdident {tally['fdident']} of {args.blind}, CVODES "
          f"peer {tally['CVODES peer']} of {args.blind}")  # fmt: skip


def add_blind_arguments(parser) -> None:
    """The blind study's flags (here and in ``bench_fit.py``)."""
    bl = parser.add_argument_group("blind starts")
    bl.add_argument("--blind", type=int, default=0, help="dampers (0 = none)")
    bl.add_argument("--blind-runs", type=int, default=5, help="runs per damper")
    bl.add_argument("--blind-seed", type=int, default=0)
    bl.add_argument("--max-blind-seconds", type=float, default=600.0,
                    help="budget of each peer fit [s]")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_blind_arguments(parser)
    add_cvodes_arguments(parser)
    args = parser.parse_args()
    if args.blind < 1:
        parser.error("--blind N: at least one damper")
    run_blind(args, load_plan(PLAN), FitSettings().input_cutoff)


if __name__ == "__main__":
    main()
