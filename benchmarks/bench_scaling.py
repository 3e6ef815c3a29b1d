"""How a fit's wall time and memory grow with the data: more runs, faster sampling.

Run: ``.venv/bin/python benchmarks/bench_scaling.py`` (about 5 minutes on 2 cores).

Each case is one fit in a fresh subprocess (so that its peak resident memory is its own), on
synthetic data (``fdident.synth``, not measured) from Tab. 1: 2 cycles per run, 1 % force
noise, 0.01 mm displacement noise, seed 0; 8 free parameters 30 % off (as ``bench_fit.py``),
``FitSettings()`` defaults.

- runs: the Tab. 3 frequencies (1-15 Hz) at 5, 10 and 20 peak velocities evenly between
  0.05 and 0.5 m/s (74, 149 and 298 runs within stroke), sampled at 1 kHz;
- sampling: the Tab. 3 plan (74 runs) at 1, 2 and 10 kHz (records above the fit's
  ``model_rate``, 2 kHz, are low-passed and decimated before the fit).

Reported: samples, residuals, wall and CPU time, peak resident memory, and time and memory
per sample. Timings on a shared machine are noisy; the ratios between cases are the point.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

CASES = {
    "5 velocities, 1 kHz": (5, 1000.0),
    "10 velocities, 1 kHz": (10, 1000.0),
    "20 velocities, 1 kHz": (20, 1000.0),
    "5 velocities, 2 kHz": (5, 2000.0),
    "5 velocities, 10 kHz": (5, 10000.0),
}
FREE = ("g_PVR", "p_PVR_crack", "A_PVO", "g_BVC", "p_BVC_crack", "A_BVO", "A_CO", "p_FD_crack")


def one_case(velocities: int, rate: float) -> dict:
    """The fit of one case, in this process (called in a subprocess by :func:`main`)."""
    from fdident.identify import fit
    from fdident.parameters import ParameterSet
    from fdident.plan import TestPlan
    from fdident.synth import synthesize

    true = ParameterSet.default()
    plan = TestPlan.grid(range(1, 16), np.linspace(0.05, 0.5, velocities), name="scaling")
    traces, _ = synthesize(true, plan, noise=0.01, seed=0, cycles=2, sample_rate=rate)
    runs = list(traces)
    start = true.replace(**{k: true[k] * (1.3 if i % 2 == 0 else 0.7) for i, k in enumerate(FREE)})
    wall, cpu = time.perf_counter(), time.process_time()
    result = fit(runs, start, list(FREE))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    worst = max(abs(result.parameters[k] / true[k] - 1) for k in FREE)
    return {
        "runs": len(runs),
        "samples": sum(len(r.time) for r in runs),
        "residuals": sum(len(df) for df in result.fitted_traces.values()),
        "converged": bool(result.success),
        "jacobians": result.iterations,
        "wall": wall,
        "cpu": cpu,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "worst_error": worst,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=";".join(CASES), help="case names, ';'-separated")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # one case, in the subprocess
    args = parser.parse_args()
    if args.case:
        print(json.dumps(one_case(*CASES[args.case])))
        return
    print("timings on a shared 2-core machine: noisy; compare the cases")
    print("| case | runs | samples | residuals | converged | Jacobians | wall [s] | CPU [s] |"
          " µs CPU per sample | peak memory [MB] | largest parameter error |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in [c.strip() for c in args.cases.split(";") if c.strip()]:
        out = subprocess.run([sys.executable, __file__, "--case", name], check=True,
                             capture_output=True, text=True).stdout  # fmt: skip
        r = json.loads(out.strip().splitlines()[-1])
        print(f"| {name} | {r['runs']} | {r['samples']} | {r['residuals']} | "
              f"{'yes' if r['converged'] else 'no'} | {r['jacobians']} | {r['wall']:.1f} | "
              f"{r['cpu']:.1f} | {1e6 * r['cpu'] / r['samples']:.0f} | {r['peak_mb']:.0f} | "
              f"{100 * r['worst_error']:.2f} % |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
