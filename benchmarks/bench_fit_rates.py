"""fdident's fit at several sampling rates: wall and CPU time and peak memory, one subprocess
per case.

Run::

    .venv/bin/python benchmarks/bench_fit_rates.py --rates 1000,2000,10000 --rate-runs 5

(also ``bench_fit.py --runs "" --skip-peer --skip-cvodes --rates ...``, as before.) The
synthetic Tab. 3 data of :mod:`fit_peers` synthesized at each rate, ``--rate-runs`` runs spread
over the plan, the 8 free parameters 30 % off, ``FitSettings()``; peak RSS is ``ru_maxrss`` of
the case's process before and after its fit.

Timings are noisy (other fits share the 2 cores): compare the ratios within one run.
"""

from __future__ import annotations

import argparse
import math
import time

from fit_peers import FREE, PLAN, spread, start_parameters

from fdident.identify import FitSettings, fit
from fdident.parameters import ParameterSet
from fdident.plan import load_plan
from fdident.synth import synthesize


def rate_case(args) -> None:
    """One fit at one sampling rate in this process; prints a RATECASE json line."""
    import json
    import resource

    true = ParameterSet.default()
    plan = load_plan(PLAN)
    traces, _ = synthesize(true, plan, noise=0.01, seed=args.seed, cycles=2,
                           sample_rate=args.rate_case)  # fmt: skip
    runs = list(traces)
    subset = [runs[i] for i in spread(len(runs), args.rate_runs)]
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = fit(subset, start_parameters(true), list(FREE), FitSettings())
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    worst = max(abs(result.parameters[k] / true[k] - 1) for k in FREE) * 100
    print("RATECASE " + json.dumps({
        "rate": args.rate_case, "runs": len(subset), "samples": sum(len(r.time) for r in subset),
        "wall": wall, "cpu": cpu, "iterations": result.iterations, "success": result.success,
        "rss_before_mb": rss0 / 1024, "rss_peak_mb": rss / 1024, "worst_error": worst,
        "final_cost": result.final_cost}))  # fmt: skip


def run_rates(args) -> None:
    import json
    import subprocess
    import sys

    print(
        f"\nscaling with the sampling rate: {args.rate_runs} runs, FitSettings() defaults, one "
        "subprocess per case (peak RSS: ru_maxrss of that process, before and after the fit)"
    )
    rows = []
    for rate in [float(r) for r in args.rates.split(",") if r.strip()]:
        out = subprocess.run([sys.executable, __file__, "--rate-case", str(rate), "--rate-runs",
                              str(args.rate_runs), "--seed", str(args.seed)],
                             capture_output=True, text=True, check=False)  # fmt: skip
        line = [x for x in out.stdout.splitlines() if x.startswith("RATECASE ")]
        if not line:
            print(f"  {rate:g} Hz failed: {out.stderr.strip()[-300:]}")
            continue
        c = json.loads(line[0][len("RATECASE ") :])
        rows.append(c)
        print(f"  {rate:g} Hz: {c}", flush=True)
    print("\n| rate [Hz] | runs | samples | wall [s] | CPU [s] | iterations | converged | peak RSS "
          "before / after fit [MB] | wall / 1 kHz wall | max param error |\n"
          "|---|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    base = next((c["wall"] for c in rows if c["rate"] == 1000.0), math.nan)
    for c in rows:
        print(
            f"| {c['rate']:g} | {c['runs']} | {c['samples']} | {c['wall']:.1f} | "
            f"{c['cpu']:.1f} | {c['iterations']} | {c['success']} | "
            f"{c['rss_before_mb']:.0f} / {c['rss_peak_mb']:.0f} | {c['wall'] / base:.2f} | "
            f"{c['worst_error']:.2f} % |"
        )


def add_rate_arguments(parser) -> None:
    """The rate study's flags (here and in ``bench_fit.py``)."""
    sc = parser.add_argument_group("scaling with the sampling rate")
    sc.add_argument("--rates", default="", help="sampling rates [Hz], e.g. 1000,2000,10000")
    sc.add_argument("--rate-runs", type=int, default=5, help="runs per rate case")
    sc.add_argument("--rate-case", type=float, default=0.0, help=argparse.SUPPRESS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_rate_arguments(parser)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.rate_case:
        rate_case(args)
    elif args.rates:
        run_rates(args)
    else:
        parser.error("--rates: at least one sampling rate")


if __name__ == "__main__":
    main()
