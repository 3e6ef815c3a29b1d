"""Does a designed 12-run plan determine the parameters as well as the 74-run Tab. 3 plan?

Run::

    .venv/bin/python benchmarks/bench_design.py --seeds 0,1,2

For each parameter set (the FD-active Fig. 9 set ``configs/paper_fig9_fit.yaml`` and Tab. 1
``configs/paper_tab1.yaml``) with its free parameters:

1. ``fdident.design.design_tests`` chooses a D-optimal 12-run plan at the true parameters
   (default rig limits: 0.5-25 Hz, 0.02-1.2 m/s, stroke ±70 mm, 8 kN; 1 % + 1 N noise;
   2 cycles at 1 kHz per test, as ``fdident synth``).
2. Three plans are simulated with noise (``fdident.synth.synthesize``: 1 % of each run's peak
   force, 0.01 mm displacement noise, offsets within ±5 N; one data set per seed): the
   designed 12 runs, the full Tab. 3 plan (74 runs within the damper's stroke) and 12 Tab. 3
   runs spread evenly over it (as ``bench_fit.py`` picks subsets).
3. Each is fitted (``fdident.identify.fit``, default settings) from a start with the free
   parameters alternately ×1.1 and ×0.9 off the truth.

Figures: per plan, the geometric mean over the free parameters of the standard error the fit
reports (relative, SE / value), averaged over the seeds, and its ratio to Tab. 3; beside it the
same ratio predicted by the design (Fisher information) before any data existed. Timings are
not the point; wall times are printed for orientation (shared 2-core machine, ±30 %).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from fdident.commands.common import stroke_amplitude
from fdident.design import Criterion, NoiseModel, RigLimits, design_tests
from fdident.identify import fit
from fdident.parameters import load_parameters
from fdident.plan import SineRun, TestPlan, load_plan
from fdident.synth import synthesize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fit import FREE as TAB1_FREE  # noqa: E402
from bench_fit import spread  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "Fig. 9 set (FD active)": (
        ROOT / "configs" / "paper_fig9_fit.yaml",
        ("g_PVR", "p_PVR_crack", "A_PVO", "g_BVC", "p_BVC_crack", "A_BVO",
         "A_CO", "k_a", "A_FDmax", "p_max"),
    ),
    "Tab. 1": (ROOT / "configs" / "paper_tab1.yaml", TAB1_FREE),
}  # fmt: skip
RUNS = 12
LIMITS = RigLimits.parse("0.5:25", "0.02:1.2", "70mm", "8kN", "1.2m/s")


def start_from(true, free):
    return true.replace(**{k: true[k] * (1.1 if i % 2 == 0 else 0.9) for i, k in enumerate(free)})


def geometric_mean(values) -> float:
    return float(np.exp(np.mean(np.log(np.asarray(values, dtype=float)))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    tab3 = load_plan(ROOT / "configs" / "tab3_plan.yaml")
    rows = []
    for case in args.cases.split(","):
        path, free = CASES[case]
        true = load_parameters(path)
        stroke = stroke_amplitude(true)
        started = time.perf_counter()
        design = design_tests(true, list(free), RUNS, LIMITS, Criterion("D", (1.0,) * len(free)),
                              damper_stroke=stroke, noise=NoiseModel(0.01, 1.0),
                              compare=tab3)  # fmt: skip
        print(f"{case}: designed in {time.perf_counter() - started:.1f} s: "
              + ", ".join(f"{t.frequency:g} Hz/{t.peak_velocity:g} m/s" for t in design.chosen),
              flush=True)  # fmt: skip
        full = TestPlan("Tab. 3", tuple(r for r in tab3.runs if r.amplitude < stroke))
        plans = {
            "designed (D-optimal)": TestPlan(
                "designed", tuple(SineRun(t.frequency, t.peak_velocity) for t in design.chosen)
            ),
            "Tab. 3 (74 runs)": full,
            "12 Tab. 3 runs spread evenly": TestPlan(
                "spread", tuple(full.runs[i] for i in spread(len(full.runs), RUNS))
            ),
        }
        predicted = {
            "designed (D-optimal)": design.summary("designed").se_theta,
            "Tab. 3 (74 runs)": design.summary(tab3.name).se_theta,
            "12 Tab. 3 runs spread evenly": design.summaries[-1].se_theta,
        }
        for seed in seeds:
            for label, plan in plans.items():
                traces, skipped = synthesize(true, plan, noise=0.01, force_offset=5.0, seed=seed)
                started = time.perf_counter()
                result = fit(traces, start_from(true, free), list(free))
                relative = [result.std_error[k] / abs(result.parameters[k]) for k in free]
                errors = [abs(result.parameters[k] / true[k] - 1) / (result.std_error[k]
                          / abs(result.parameters[k])) for k in free]  # fmt: skip
                rows.append({
                    "case": case, "plan": label, "seed": seed, "runs": len(traces),
                    "converged": result.success, "wall [s]": time.perf_counter() - started,
                    "gm SE fitted [%]": 100 * geometric_mean(relative),
                    "gm SE predicted [%]": 100 * geometric_mean(predicted[label]),
                    "max |error|/SE": max(errors),
                })  # fmt: skip
                print(rows[-1], flush=True)
    frame = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out / "design.csv", index=False, float_format="%.6g")
    (args.out / "design.md").write_text(markdown(frame, seeds), encoding="utf-8")
    print(markdown(frame, seeds))
    return 0


def markdown(frame: pd.DataFrame, seeds) -> str:
    lines = [
        "# Designed plan vs Tab. 3 (`benchmarks/bench_design.py`)",
        "",
        f"Seeds {', '.join(map(str, seeds))}; geometric mean over the free parameters of the "
        "relative standard error the fit reports, mean over the seeds; ratio to Tab. 3 (74 "
        "runs) fitted and as predicted by the design before any data existed.",
        "",
        "| parameter set | plan | runs | converged | gm SE fitted [%] | ratio to Tab. 3 | "
        "predicted ratio | max \\|error\\|/SE | fit wall [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for case, group in frame.groupby("case", sort=False):
        ref = group[group["plan"] == "Tab. 3 (74 runs)"]
        ref_fit, ref_pred = ref["gm SE fitted [%]"].mean(), ref["gm SE predicted [%]"].mean()
        for plan, rows in group.groupby("plan", sort=False):
            fitted = rows["gm SE fitted [%]"].mean()
            lines.append(
                f"| {case} | {plan} | {rows['runs'].iloc[0]} | "
                f"{int(rows['converged'].sum())}/{len(rows)} | {fitted:.3g} | "
                f"{fitted / ref_fit:.2f}× | {rows['gm SE predicted [%]'].mean() / ref_pred:.2f}× | "
                f"{rows['max |error|/SE'].max():.2g} | {rows['wall [s]'].mean():.0f} |"
            )
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
