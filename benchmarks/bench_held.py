"""Coverage of the fit's 95 % intervals when held parameters are at wrong values.

Run (quick check, then the benchmark)::

    .venv/bin/python benchmarks/bench_held.py --n 2
    .venv/bin/python benchmarks/bench_held.py --n 6 --seed 2026
    .venv/bin/python benchmarks/bench_held.py --n 6 --seed 3026 --md held_3026.md

Family: ``--n`` dampers around ``configs/paper_fig9_fit.yaml`` (the catalogue here); damper
i has each of FREE = [g_PVR, p_PVR_crack, A_PVO, A_CO, A_FDmax] times exp(U(−ln 1.3,
ln 1.3)) (``fdident.synth.perturbed``, seed ``--seed`` + i) and each of HELD = [k_a, p_max]
(``--held``) at the catalogue value times exp(σ·ε), ε standard normal (``--spread normal``,
the tolerance's own reading: σ the standard deviation of ln p) or exp(U(−√3σ, √3σ))
(``--spread uniform``: log-uniform with the same standard deviation; σ = 0.4 is a factor 2
either way), σ = ``--tolerance`` (default 0.3).

Data per damper (synthetic, not measured): the plan [2, 6, 12] Hz × [0.05, 0.15, 0.5] m/s
(9 runs), 2 cycles at 1 kHz, the fit's own model, 1 % force noise, ``--xnoise`` m
displacement noise (default 0), force offsets within ±5 N (``fdident.synth.synthesize``,
seed ``--seed`` + i).

Fit: from each free parameter 30 % off the truth (alternately up and down), HELD at the
catalogue value (not the truth's), default settings with ``held_tolerance`` = σ for each
held parameter. Per free parameter: whether the truth lies in

- ``ci95 without held``: the interval ci95 holds without tolerances (the method the fit
  chose, e.g. jackknife-floor, or floor-bias when it calls itself not adequate);
- ``ci95 (with held)``: ``ci95`` of the fit with tolerances (that method + held);
- ``held alone`` and ``wald``;

and the median width of each relative to ``ci95 without held``. Linearisation: the fit again
from its own optimum with HELD at the truth's values; the free parameters' actual move
Δθ (ln p) against the predicted S·Δθ_h, as the ratio of their norms and the largest
difference in statistical standard errors (``--no-refit`` skips it).

Output: printed, ``benchmarks/results/held.md`` (``--md``) and ``held.csv`` (``--csv``).
Target: ``ci95`` with the held term holds >= 93 % where today's misses.

``--blind K``: instead, the first K dampers of ``benchmarks/bench_blind.py``'s family (seed
2026, its data: the 74 runs of the Tab. 3 plan, 1 % force noise, 0.01 mm displacement noise)
fitted as its FREE12 fits are, from Tab. 1 with k_a and p_max held at Tab. 1 while the
truths' are Tab. 1 × exp(U(−ln 2, ln 2)), now with ``held_tolerance`` 0.4 for both (the
standard deviation of that draw, ln 2/√3) and ``held_sensitivity: all``. Per fit: the free
values beyond 3 standard errors of their truth with the statistical standard error and with
the one that counts the held term, ci95's coverage without and with it, and the time of the
held term beside the fit's (``held_blind.md``).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from fdident.identify import FitSettings, fit
from fdident.parallel import run_tasks
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.synth import perturbed, synthesize

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = ROOT / "configs" / "paper_fig9_fit.yaml"
OUT = ROOT / "benchmarks" / "results"
FREE = ["g_PVR", "p_PVR_crack", "A_PVO", "A_CO", "A_FDmax"]
HELD = ["k_a", "p_max"]
PLAN = TestPlan.grid([2.0, 6.0, 12.0], [0.05, 0.15, 0.5], name="example")


def draw(base, index: int, seed: int, held, sigma: float, spread: str):
    """The truth of damper ``index``: FREE perturbed ×1.3, HELD drawn around the catalogue."""
    truth = perturbed(base, FREE, seed=seed + index, factor=1.3)
    rng = np.random.default_rng(50_000 + seed + index)
    if spread == "normal":
        moves = rng.normal(0.0, sigma, len(held))
    else:
        moves = rng.uniform(-math.sqrt(3) * sigma, math.sqrt(3) * sigma, len(held))
    return truth.replace(**{h: base[h] * math.exp(m) for h, m in zip(held, moves, strict=True)})


def held_task(task: dict) -> dict:
    """One damper: data, the fit holding the catalogue values, the refit at the true ones."""
    t0 = time.perf_counter()
    base, truth, held, sigma = task["base"], task["truth"], task["held"], task["sigma"]
    traces, skipped = synthesize(truth, PLAN, noise=0.01, displacement_noise=task["xnoise"],
                                 force_offset=5.0, cycles=2, seed=task["seed"])  # fmt: skip
    start = truth.replace(**{k: truth[k] * (1.3 if i % 2 else 0.7) for i, k in enumerate(FREE)})
    start = start.replace(**{h: base[h] for h in held})
    settings = FitSettings(held_tolerance={h: sigma for h in held})
    result = fit(traces, start, FREE, settings)
    row = {"damper": task["index"], "success": bool(result.success), "skipped": len(skipped),
           "adequate": bool(result.adequacy.adequate), "ratio": float(result.adequacy.ratio),
           "method": result.interval_method, "intervals": {}, "notes": []}  # fmt: skip
    base_method = result.interval_method.removesuffix("+held")
    row["intervals"]["ci95 without held"] = dict(result.intervals[base_method])
    row["intervals"]["ci95 (with held)"] = dict(result.ci95)
    row["intervals"]["held alone"] = dict(result.intervals["held"])
    row["intervals"]["wald"] = dict(result.intervals["wald"])
    row["values"] = {k: result.parameters[k] for k in FREE}
    row["truth"] = {k: truth[k] for k in FREE}
    row["held_truth"] = {h: truth[h] / base[h] for h in held}
    row["fit_wall"] = time.perf_counter() - t0
    row["held_wall"] = result.held.wall_time
    term = result.held
    se = term.std_error_theta
    row["z_without"] = {k: math.log(result.parameters[k] / truth[k]) / se[i]
                        for i, k in enumerate(FREE)}  # fmt: skip
    if task["refit"]:
        t1 = time.perf_counter()
        moved = result.parameters.replace(**{h: truth[h] for h in held})
        again = fit(traces, moved, FREE, FitSettings())
        actual = np.array([math.log(again.parameters[k] / result.parameters[k]) for k in FREE])
        delta_h = np.array([math.log(truth[h] / base[h]) for h in held])
        predicted = np.nan_to_num(term.sensitivity) @ delta_h
        row["refit_success"] = bool(again.success)
        row["actual"] = actual.tolist()
        row["predicted"] = predicted.tolist()
        row["norm_ratio"] = float(np.linalg.norm(actual) / max(np.linalg.norm(predicted), 1e-300))
        row["worst_se"] = float(np.max(np.abs(actual - predicted) / se))
        row["largest_move_se"] = float(np.max(np.abs(actual) / se))
        row["refit_wall"] = time.perf_counter() - t1
    row["wall"] = time.perf_counter() - t0
    row["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return row


def summarise(rows):
    methods = []
    for r in rows:
        methods += [m for m in r["intervals"] if m not in methods]
    out = []
    for method in methods:
        held, n, ratio, held_miss, n_miss = 0, 0, [], 0, 0
        for r in rows:
            ref = r["intervals"]["ci95 without held"]
            for k in FREE:
                low, high = r["intervals"][method][k]
                inside = low <= r["truth"][k] <= high
                n += 1
                held += inside
                ratio.append(math.log(high / low) / math.log(ref[k][1] / ref[k][0]))
                if not ref[k][0] <= r["truth"][k] <= ref[k][1]:
                    n_miss += 1
                    held_miss += inside
        out.append({"method": method, "held": held, "n": n, "median_width": float(np.median(ratio)),
                    "miss_n": n_miss, "miss_held": held_miss})  # fmt: skip
    return out


def write_outputs(rows, args, started) -> str:
    OUT.mkdir(parents=True, exist_ok=True)
    loads = [r["load"] for r in rows]
    lines = [
        "# Coverage with held parameters at wrong values (benchmarks/bench_held.py)",
        "",
        f"Synthetic data (not measured): {len(rows)} dampers around paper_fig9_fit.yaml, seed "
        f"{args.seed}; free {', '.join(FREE)} (×1.3 log-uniform, fit from 30 % off); held "
        f"{', '.join(args.held)} at the catalogue value while the truth's is the catalogue × "
        f"exp({'σ·N(0, 1)' if args.spread == 'normal' else 'U(−√3σ, √3σ)'}), σ = "
        f"{args.tolerance:g}, the fit given held_tolerance σ for each. Plan 3 × 3 (9 runs), 2 "
        f"cycles at 1 kHz, 1 % force noise, displacement noise {1e6 * args.xnoise:g} µm, "
        f"offsets ±5 N. Date {dt.datetime.now():%Y-%m-%d %H:%M}; machine "
        f"{platform.node() or '?'} ({os.cpu_count()} cores, load {np.mean(loads):.1f} on "
        f"average as the dampers finished); wall {time.perf_counter() - started:.0f} s.",
        "",
        "| interval | held / intervals | coverage | median width / ci95 without held "
        "| where ci95 without held misses: held |",
        "|---|---|---|---|---|",
    ]
    for s in summarise(rows):
        lines.append(f"| {s['method']} | {s['held']}/{s['n']} | {100 * s['held'] / s['n']:.0f} % "
                     f"| {s['median_width']:.2f} | {s['miss_held']}/{s['miss_n']} |")  # fmt: skip
    for adequate in (True, False):
        part = [r for r in rows if r["adequate"] is adequate]
        if not part:
            continue
        cells = []
        for s in summarise(part):
            if s["method"] in ("ci95 without held", "ci95 (with held)"):
                cells.append(f"{s['method']} {s['held']}/{s['n']}")
        lines += ["", f"{'Adequate' if adequate else 'Not adequate'} fits ({len(part)}): "
                  f"{', '.join(cells)}."]  # fmt: skip
    lines += ["", "Per damper (z: (ln fitted − ln truth) / statistical se; linearisation: the "
              "refit with the held values at the truth's, actual move of ln p_free against "
              "S·Δ ln p_held):", "",
              "| # | held truth / catalogue | adequate (ratio) | ci95 method | max \\|z\\| "
              "without held | ‖actual‖/‖S·Δ‖ | largest move [se] | max \\|actual − S·Δ\\| [se] "
              "| fit s (held term s) |",
              "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        held = ", ".join(f"{h} {v:.2f}" for h, v in r["held_truth"].items())
        z = max(abs(v) for v in r["z_without"].values())
        lin = (f"{r['norm_ratio']:.2f} | {r['largest_move_se']:.1f} | {r['worst_se']:.2f}"
               if "norm_ratio" in r else "- | - | -")  # fmt: skip
        lines.append(f"| {r['damper']} | {held} | {r['adequate']} ({r['ratio']:.2f}) | "
                     f"{r['method']} | {z:.1f} | {lin} | {r['fit_wall']:.0f} "
                     f"({r['held_wall']:.1f}) |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    (OUT / args.md).write_text(text)
    with open(OUT / args.csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["damper", "adequate", "interval", "parameter", "truth", "fitted", "low",
                    "high", "held"])  # fmt: skip
        for r in rows:
            for method, intervals in r["intervals"].items():
                for k in FREE:
                    low, high = intervals[k]
                    w.writerow([r["damper"], int(r["adequate"]), method, k, f"{r['truth'][k]:.6g}",
                                f"{r['values'][k]:.6g}", f"{low:.6g}", f"{high:.6g}",
                                int(low <= r["truth"][k] <= high)])  # fmt: skip
    return text


def blind_task(task: dict) -> dict:
    """One damper of bench_blind's family, fitted as its FREE12 fits with the tolerances."""
    import bench_blind

    d = task["damper"]
    settings = FitSettings(model_options={"accumulator_reference": d["reading"]},
                           held_tolerance={"k_a": 0.4, "p_max": 0.4},
                           held_sensitivity="all")  # fmt: skip
    t0 = time.perf_counter()
    result = fit(task["runs"], task["start"], bench_blind.FREE12, settings)
    row = {"damper": d["index"], "success": bool(result.success), "wall": 0.0,
           "held_wall": result.held.wall_time, "method": result.interval_method,
           "adequate": bool(result.adequacy.adequate), "ratio": float(result.adequacy.ratio),
           "factors": {h: d["factors"][h] for h in ("k_a", "p_max")}, "z": {}}  # fmt: skip
    row["wall"] = time.perf_counter() - t0
    term = result.held
    total = np.sqrt(term.std_error_theta**2 + term.std_error() ** 2)
    base = result.intervals[result.interval_method.removesuffix("+held")]
    for i, k in enumerate(bench_blind.FREE12):
        error = abs(math.log(result.parameters[k] / d["truth"][k]))
        truth = d["truth"][k]
        row["z"][k] = {
            "statistical": error / term.std_error_theta[i],
            "with held": error / total[i],
            "ci95 without held": bool(base[k][0] <= truth <= base[k][1]),
            "ci95 (with held)": bool(result.ci95[k][0] <= truth <= result.ci95[k][1]),
        }
    table = term.in_standard_errors()
    top = np.argsort(-np.abs(np.nan_to_num(table)), axis=None)[:5]
    pairs = zip(*np.unravel_index(top, table.shape), strict=True)
    row["largest"] = [(term.free[i], term.held[j], float(table[i, j])) for i, j in pairs]
    row["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return row


def blind_outputs(rows, args, started) -> str:
    import bench_blind

    loads = [r["load"] for r in rows]
    lines = ["# Blind fits with held parameters' tolerances (benchmarks/bench_held.py --blind)",
             "",
             f"Synthetic data (not measured): the first {len(rows)} dampers of "
             "benchmarks/bench_blind.py's family (seed 2026; 74 runs of the Tab. 3 plan, 2 cycles "
             "at 1 kHz, 1 % force noise, 0.01 mm displacement noise, offsets ±5 N), fitted from "
             "Tab. 1 with its FREE12 (k_a and p_max held at Tab. 1, the truths' × exp(U(−ln 2, "
             "ln 2))), now with held_tolerance {k_a: 0.4, p_max: 0.4} and held_sensitivity: all. "
             f"Date {dt.datetime.now():%Y-%m-%d %H:%M}; machine {platform.node() or '?'} "
             f"({os.cpu_count()} cores, load {np.mean(loads):.1f} on average as the fits "
             f"finished); wall {time.perf_counter() - started:.0f} s.", "",
             "|z| = |ln fitted − ln truth| / se, se the statistical one (ci95's method) or the one "
             "with the held term √(se² + se_held²).", "",
             "| # | k_a, p_max truth / Tab. 1 | adequate (ratio) | ci95 method | beyond 3 se: "
             "statistical | beyond 3 se: with held | ci95 held without / with | fit s | held "
             "term s | largest sensitivities (se per 1 %) |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    total = {"s": 0, "h": 0, "without": 0, "with": 0, "n": 0}
    for r in rows:
        z = r["z"]
        stat = [f"{k} ({v['statistical']:.3g})" for k, v in z.items() if v["statistical"] > 3]
        held = [f"{k} ({v['with held']:.3g})" for k, v in z.items() if v["with held"] > 3]
        without = sum(v["ci95 without held"] for v in z.values())
        within = sum(v["ci95 (with held)"] for v in z.values())
        total["s"] += len(stat)
        total["h"] += len(held)
        total["without"] += without
        total["with"] += within
        total["n"] += len(z)
        largest = ", ".join(f"{f}/{h} {v:+.3g}" for f, h, v in r["largest"][:3])
        factors = ", ".join(f"{v:.2f}" for v in r["factors"].values())
        lines.append(f"| {r['damper']} | {factors} | {r['adequate']} ({r['ratio']:.2f}) | "
                     f"{r['method']} | {', '.join(stat) or '-'} | {', '.join(held) or '-'} | "
                     f"{without}/{len(z)} / {within}/{len(z)} | {r['wall']:.0f} | "
                     f"{r['held_wall']:.1f} | {largest} |")  # fmt: skip
    lines += ["", f"Overall ({len(rows)} fits, {total['n']} values, {len(bench_blind.FREE12)} free "
              f"each): beyond 3 se {total['s']} with the statistical se, {total['h']} with the "
              f"held term; ci95 holds the truth {total['without']}/{total['n']} without the held "
              f"term, {total['with']}/{total['n']} with it."]  # fmt: skip
    text = "\n".join(lines) + "\n"
    (OUT / args.md).write_text(text)
    return text


def run_blind(args) -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_blind

    base = load_parameters(bench_blind.TAB1)
    plan = bench_blind.load_plan(bench_blind.PLAN)
    family = bench_blind.draw_family(base, args.blind, 2026)
    started = time.perf_counter()
    tasks = []
    for d in family:
        traces, _ = synthesize(d["truth"], plan, noise=0.01, displacement_noise=1e-5,
                               force_offset=5.0, cycles=2, sample_rate=1000.0,
                               seed=1000 * 2026 + d["index"],
                               simulator=bench_blind.Simulator(
                                   {"accumulator_reference": d["reading"]}))  # fmt: skip
        tasks.append({"damper": d, "runs": list(traces), "start": base})
    rows = []
    for task in tasks:
        rows.append(blind_task(task))
        print(f"damper {rows[-1]['damper']}: {rows[-1]['wall']:.0f} s", flush=True)
        blind_outputs(rows, args, started)
    print(blind_outputs(rows, args, started))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=6, help="dampers (default 6)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--held", default=",".join(HELD), help="held parameters drawn wrong")
    ap.add_argument("--tolerance", type=float, default=0.3, help="σ of ln p_held (default 0.3)")
    ap.add_argument("--spread", choices=("normal", "uniform"), default="normal")
    ap.add_argument("--xnoise", type=float, default=0.0, help="displacement noise [m]")
    ap.add_argument("--no-refit", action="store_true", help="skip the linearisation refit")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--blind", type=int, default=0, help="bench_blind's first K dampers")
    ap.add_argument("--md", default="held.md")
    ap.add_argument("--csv", default="held.csv")
    args = ap.parse_args()
    args.held = [h.strip() for h in args.held.split(",") if h.strip()]
    if args.blind:
        run_blind(args)
        return
    base = load_parameters(CATALOGUE)
    started = time.perf_counter()
    tasks = [{"index": i, "base": base, "held": args.held, "sigma": args.tolerance,
              "truth": draw(base, i, args.seed, args.held, args.tolerance, args.spread),
              "xnoise": args.xnoise, "seed": args.seed + i, "refit": not args.no_refit}
             for i in range(args.n)]  # fmt: skip
    finished: dict[int, dict] = {}

    def report(done, total, index, row):
        finished[index] = row
        print(f"[{done}/{total}] damper {row['damper']}: {row['wall']:.0f} s "
              f"[{time.perf_counter() - started:.0f} s]", flush=True)  # fmt: skip
        write_outputs([finished[i] for i in sorted(finished)], args, started)

    run_tasks(held_task, tasks, workers=args.workers, progress=report)
    print(write_outputs([finished[i] for i in sorted(finished)], args, started))


if __name__ == "__main__":
    main()
