"""Wall time of fdident's fit vs the scipy single-shooting peers, side by side in one run.

Run (in parts; each part is minutes on a shared 2-core machine)::

    .venv/bin/python benchmarks/bench_fit.py --runs 5,25 --peer default --max-peer-seconds 240 \
        --cvodes-runs 5,25 --max-cvodes-seconds 600
    .venv/bin/python benchmarks/bench_fit.py --runs 74 --skip-peer --cvodes-runs 74

The data, the start, fdident's fit, the peers and the comparison are described in
:mod:`fit_peers` (the module they live in). The other fit studies are scripts of their own,
also reachable from here with their flags as before: blind starts ``bench_fit_blind.py``
(``--blind N``), sampling rates ``bench_fit_rates.py`` (``--rates``).

Timings are noisy (other fits share the 2 cores): compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np
from bench_fit_blind import add_blind_arguments, run_blind
from bench_fit_rates import add_rate_arguments, rate_case, run_rates
from fit_peers import (  # noqa: F401 (FREE and spread: bench_design.py imports them from here)
    FREE,
    PEERS,
    PLAN,
    SUMMARY_HEADER,
    SingleShootingPeer,
    add_cvodes_arguments,
    cvodes_checks,
    parameter_errors,
    reached,
    residual_samples,
    run_cvodes_peer,
    run_fdident,
    spread,
    sse_fdident,
    start_parameters,
    summary_row,
)

from fdident.identify import FitSettings
from fdident.parameters import ParameterSet
from fdident.plan import load_plan
from fdident.synth import synthesize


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
    parser.add_argument("--max-iter", type=int, default=FitSettings().max_iter,
                        help="FitSettings.max_iter")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    add_cvodes_arguments(parser)
    add_blind_arguments(parser)
    add_rate_arguments(parser)
    args = parser.parse_args()  # fmt: skip
    if args.rate_case:
        rate_case(args)
        return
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
            verdict = "met" if wall <= 20 else "NOT met"
            print(f"target (<= 20 s on the full plan): {verdict} ({wall:.1f} s)")  # fmt: skip

    summary = []
    for k in fd:
        result, sse = fd[k]
        summary.append(summary_row("fdident fit", k, sse, sse, result.wall_time,
                                   result.cpu_time, (fd_plateau.get(k, math.nan), math.nan),
                                   result.wall_time, result.status))  # fmt: skip
    if not args.skip_peer:
        run_lsoda_peers(args, all_runs, start, true, settings, fd, fd_plateau, summary)
    if not args.skip_cvodes:
        checked = args.skip_checks
        for k in [int(c) for c in args.cvodes_runs.split(",") if c.strip()]:
            subset = [all_runs[i] for i in spread(len(all_runs), k)]
            k = len(subset)
            if k not in fd:
                result, *_ = run_fdident(subset, start, true, settings)
                fd[k] = (result, sse_fdident(result))
                summary.append(summary_row("fdident fit", k, fd[k][1], fd[k][1],
                                           result.wall_time, result.cpu_time,
                                           (math.nan, math.nan), result.wall_time,
                                           result.status))  # fmt: skip
            fd_result, fd_sse = fd[k]
            samples = [residual_samples(r, settings.interval) for r in subset]
            for r, s in zip(subset, samples, strict=True):
                t = np.rint(fd_result.fitted_traces[r.name]["time [s]"].to_numpy() * 1000)
                if not np.array_equal(t.astype(int), s):
                    print(f"  warning: {r.name}: the peer's residual samples differ from fdident's")
            if not checked:
                cvodes_checks(subset, start, true, samples, args, settings.input_cutoff)
                checked = True
            print(
                f"\nCVODES-sensitivity peer on {k} runs: rtol {args.cvodes_rtol:g} / atol "
                f"{args.cvodes_atol:g}, Jacobian {args.sensitivities}, start "
                f"{args.cvodes_start}, budget {args.max_cvodes_seconds:.0f} s ...",
                flush=True,
            )
            peer, theta, ok, message, wall, cpu = run_cvodes_peer(
                subset, start, true, samples, args, settings.input_cutoff
            )
            if theta is not None:
                sse = peer.sse(theta)
                params = peer.parameters(theta, start)
                print(
                    f"  {'converged' if ok else 'NOT converged'}: {message}; "
                    f"{peer.evaluations} residual evaluations, {peer.jacobians} Jacobians, "
                    f"wall {wall:.1f} s, CPU {cpu:.1f} s; SSE {sse:.8g} N^2 (fdident "
                    f"{fd_sse:.8g}); recovered: {parameter_errors(params, true)}"
                )
            else:
                sse = min((s for *_, s in peer.history), default=math.nan)
                print(
                    f"  {message}: {peer.evaluations} residual evaluations, {peer.jacobians} "
                    f"Jacobians; best SSE {sse:.8g} N^2 (fdident {fd_sse:.8g})"
                )
            if peer.jacobians:
                print(
                    f"  per Jacobian about {wall / (peer.jacobians + 0.5 * peer.evaluations):.2f}"
                    " s (wall / (Jacobians + residuals / 2), pre-roll included)"
                )
            reach = reached(peer.history, fd_sse * (1 + 1e-3))
            summary.append(
                summary_row(
                    f"CVODES peer ({args.sensitivities})",
                    k,
                    sse,
                    fd_sse,
                    wall,
                    cpu,
                    reach,
                    fd_result.wall_time,
                    message if theta is not None else "stopped by budget",
                )
            )
    print(
        "\nside by side (fdident's row: its time to its own final cost +0.1 %; the ratio "
        "column: the peer's wall time to fdident's final SSE +0.1 % / fdident's whole fit):"
    )
    print(SUMMARY_HEADER)
    print("\n".join(summary))
    if args.blind:
        run_blind(args, load_plan(PLAN), settings.input_cutoff)
    if args.rates:
        run_rates(args)


def run_lsoda_peers(args, all_runs, start, true, settings, fd, fd_plateau, summary) -> None:
    """The LSODA single-shooting peer variants on ``--peer-runs`` runs."""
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
        cpu0 = time.process_time()
        sol, finished, wall = peer.run(args.max_peer_seconds, conf["ls"])
        peer.cpu_time = time.process_time() - cpu0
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
            summary.append(summary_row(
                f"LSODA peer '{variant}'", len(subset), sse, fd_sse, wall, peer.cpu_time,
                (reach[0], math.nan) if reach else (math.nan, math.nan), fd_result.wall_time,
                "finished" if finished else f"stopped by the {args.max_peer_seconds:.0f} s budget",
            ))  # fmt: skip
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
