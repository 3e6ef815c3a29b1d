"""Can a model-form interval be narrow where today's Wald interval already holds the truth?

Run (on the folders of ``bench_coverage.py --save``, no refit; about a minute)::

    .venv/bin/python benchmarks/bench_width.py /tmp/f2026 /tmp/f3026 /tmp/f4026 \\
        /tmp/f5026 /tmp/f6026 --choose 2026 3026

The targets of ``bench_coverage.py`` on its model-form family: ``ci95`` holds >= 93 % of the
truths, and where today's Wald interval (the unweighted fit's, "W" below) holds the truth
the default is at most 3× wider (median). Pooled over the saved fits of every folder, split
into the seeds candidates are chosen on (``--choose``) and the seeds held out:

1. every interval method of the fits (``covariance_methods``) and the candidates of
   ``bench_coverage.width_candidates`` (a weighting contrast, a Gaussian random-field
   discrepancy, the unweighted refit as the centre), and today's ``floor-quadrature``
   squeezed (its half-width × α; its bias factor 1.2 → c; Wald ⊕ c·bound without the
   jackknife): coverage and median width / Wald, overall and on W;
2. the intervals of W one by one: how far the truth lies from each centre (the weighted fit,
   the equal-weight step, the unweighted refit) and the half-widths the data give there, in
   today's Wald half-widths;
3. what the data show of W: per parameter, the medians (10-90 % range) of quantities a fit
   can compute (bias bound / Wald, run jackknife / Wald, the weighting contrast's z, the
   random-field sd), on W and off it;
4. a gate on each such quantity: 2.5 × Wald around the centre where the quantity is at most
   a threshold, floor-quadrature elsewhere; the threshold the lowest that brings W's median
   width to 3× on the seeds chosen on; its coverage there and held out.

Output: printed and ``benchmarks/results/coverage_model_form_width.md``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from bench_coverage import (
    FREE,
    OUT,
    physical_intervals,
    random_field_sd,
    summarise,
    theta_of,
    weighting_contrast,
    width_candidates,
)

from fdident.identify import misfit
from fdident.identify.misfit import FitArrays
from fdident.identify.uncertainty import Covariance, covariance_methods, t_quantile


def squeezed(methods: dict, bound: np.ndarray, saved: dict) -> dict:
    """Today's floor-quadrature narrowed three ways (the coverage each costs)."""
    floor = methods["jackknife-floor"]
    cov, groups = np.nan_to_num(floor.covariance_theta), floor.dof
    t_floor, dof = t_quantile(groups), int(saved["dof"])
    wald = np.nan_to_num(float(saved["s2"]) * saved["inverse"])
    out = {}
    for alpha in (0.8, 0.6, 0.4, 0.2):
        cov_fq = np.nan_to_num(methods["floor-quadrature"].covariance_theta) * alpha**2
        out[f"floor-quadrature x{alpha:g}"] = Covariance("", cov_fq, groups)
    for c in (1.0, 0.6, 0.2, 0.0):
        out[f"floor ⊕ {c:g}·bound"] = Covariance(
            "", misfit.widened(cov, c * bound, t_floor, "quadrature"), groups
        )
    for c in (1.5, 1.0, 0.5, 0.3):
        out[f"wald ⊕ {c:g}·bound"] = Covariance(
            "", misfit.widened(wald, c * bound, t_quantile(dof), "quadrature"), dof
        )
    return out


def damper(path: Path, seed: int) -> tuple[dict, list[dict]]:
    """One saved fit: its row with the physical intervals of every method, and per free
    parameter a record of the quantities in θ (relative to the weighted fit)."""
    row = json.loads(path.read_text())
    arrays, saved = FitArrays.load(path.with_suffix(".npz"))
    s2, dof, inverse = float(saved["s2"]), int(saved["dof"]), saved["inverse"]
    methods, _ = covariance_methods(arrays, s2, dof, inverse, saved["undetermined"])
    bound = misfit.bias_bound(arrays, np.nan_to_num(inverse), misfit.systematic_envelope(arrays))
    floor = methods["jackknife-floor"]
    methods.update(width_candidates(arrays, saved, floor, bound, row))
    methods.update(squeezed(methods, bound, saved))
    values = {str(k): float(v) for k, v in zip(saved["free"], saved["values"], strict=True)}
    unweighted = row["values"].get("wald (before)", {})
    unweighted_jackknife = row["intervals"].get("unweighted jackknife-runs", {})
    kept = {"wald (before)": row["intervals"]["wald (before)"]}
    for method, cov in methods.items():
        kept[method] = physical_intervals(cov, saved)
    row["intervals"] = kept
    row["values"] = {m: values for m in kept}
    row["seed"] = seed
    equal = misfit.equal_weight(arrays, dof)
    d, sd = weighting_contrast(arrays, inverse, dof)
    field, length = random_field_sd(arrays, inverse)
    t, t_floor = t_quantile(dof), t_quantile(floor.dof)
    records = []
    for i, k in enumerate(FREE):
        low, high = row["intervals"]["wald (before)"][k]
        records.append({
            "seed": seed, "damper": row["damper"], "parameter": k, "i": i,
            "truth": theta_of(row["truth"][k], saved, i),
            "before": (theta_of(low, saved, i), theta_of(high, saved, i)),
            "before_phys": (low, high),
            "unweighted": theta_of(unweighted[k], saved, i) if k in unweighted else math.nan,
            "equal": float(equal.shift[i]),
            "wald": t * float(methods["wald"].std_error_theta[i]),
            "jackknife": t_floor * float(methods["jackknife-runs"].std_error_theta[i]),
            "floor": t_floor * float(floor.std_error_theta[i]),
            "bound": float(bound[i]), "contrast": float(d[i]), "contrast_sd": float(sd[i]),
            "field": float(field[i]), "length": length,
            "unweighted_jackknife": (unweighted_jackknife[k][1] - unweighted_jackknife[k][0])
            / (high - low) if k in unweighted_jackknife else math.nan,
            "fq": t_floor * float(methods["floor-quadrature"].std_error_theta[i]),
            "saved": {key: saved[key] for key in ("values", "logs", "slope")},
        })  # fmt: skip
    return row, records


def physical(record: dict, centre: float, half: float) -> tuple[float, float]:
    value = float(record["saved"]["values"][record["i"]])
    if record["saved"]["logs"][record["i"]]:
        return value * math.exp(centre - half), value * math.exp(centre + half)
    slope = float(record["saved"]["slope"][record["i"]])
    return value + slope * (centre - half), value + slope * (centre + half)


def covers_before(record: dict) -> bool:
    low, high = record["before"]
    return low <= record["truth"] <= high


def half_before(record: dict) -> float:
    return (record["before"][1] - record["before"][0]) / 2


def rule(records: list[dict], interval) -> tuple[int, int, float, int, int, float]:
    """held, n, median width / Wald, and the same on W, of ``interval(record) -> (c, h)``."""
    held, ratios, held_w, ratios_w = 0, [], 0, []
    for r in records:
        centre, half = interval(r)
        inside = centre - half <= r["truth"] <= centre + half
        low, high = physical(r, centre, half)
        ratio = (high - low) / (r["before_phys"][1] - r["before_phys"][0])
        held += inside
        ratios.append(ratio)
        if covers_before(r):
            held_w += inside
            ratios_w.append(ratio)
    return (held, len(records), float(np.median(ratios)), held_w, len(ratios_w),
            float(np.median(ratios_w)) if ratios_w else math.nan)  # fmt: skip


FEATURES = {
    "bias bound / (t·se)": lambda r: r["bound"] / r["wald"],
    "run jackknife / (t·se)": lambda r: r["jackknife"] / r["wald"],
    "weighting contrast z = abs(d) / sd_d": lambda r: abs(r["contrast"]) / r["contrast_sd"],
    "weighting contrast abs(d) / (t·se)": lambda r: abs(r["contrast"]) / r["wald"],
    "unweighted-refit contrast / (t·se)": lambda r: abs(r["unweighted"]) / r["wald"],
    "random-field 1.96·sd / (t·se)": lambda r: 1.96 * r["field"] / r["wald"],
}
CENTRES = {
    "weighted fit": lambda r: 0.0,
    "equal-weight step": lambda r: r["equal"],
    "unweighted refit": lambda r: r["unweighted"],
}


def gate(records, choose, feature, centre) -> tuple[float, tuple, tuple]:
    """The lowest threshold on ``feature`` whose gate (2.5·t·se at ``centre`` below it,
    floor-quadrature above) brings W's median width to <= 3× on the chosen seeds."""
    chosen = [r for r in records if r["seed"] in choose]
    held_out = [r for r in records if r["seed"] not in choose]
    values = np.array([feature(r) for r in records])
    for q in np.linspace(0.0, 1.0, 101):
        tau = float(np.quantile(values, q))

        def interval(r, tau=tau):
            return (centre(r), 2.5 * r["wald"]) if feature(r) <= tau else (0.0, r["fq"])

        first = rule(chosen, interval)
        if first[5] <= 3.0:
            return q, first, rule(held_out, interval)
    return math.nan, (), ()


def fmt(cells: tuple) -> str:
    held, n, median, held_w, n_w, median_w = cells
    return f"{held}/{n} ({100 * held / n:.1f} %) | {median:.1f} | {held_w}/{n_w} | {median_w:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", help="folders of bench_coverage.py --save")
    ap.add_argument("--choose", type=int, nargs="+", required=True, help="seeds chosen on")
    ap.add_argument("--md", default="coverage_model_form_width.md")
    args = ap.parse_args()
    started = time.perf_counter()
    rows, records, counts = [], [], {}
    for folder in map(Path, args.folders):
        seed = int(json.loads((folder / "settings.json").read_text())["seed"])
        paths = [p for p in sorted(folder.glob("damper_*.json")) if p.with_suffix(".npz").exists()]
        counts[seed] = len(paths)
        for path in paths:
            row, rec = damper(path, seed)
            rows.append(row)
            records += rec
    choose = set(args.choose)
    parts = {
        "all": rows,
        "chosen on": [r for r in rows if r["seed"] in choose],
        "held out": [r for r in rows if r["seed"] not in choose],
    }
    summaries = {name: {s["method"]: s for s in summarise(part)} for name, part in parts.items()}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    held_seeds = sorted(set(counts) - choose)
    lines = [
        "# Narrow where Wald covers? (benchmarks/bench_width.py)",
        "",
        "The saved fits of benchmarks/bench_coverage.py's model-form family (synthetic: "
        "generating smoothing 0.05 MPa, the fit's 0.001 MPa; per-run noise 0.3-3 %; 5 µm "
        "displacement noise; 10 kHz), seeds "
        + ", ".join(f"{s} ({n} dampers)" for s, n in sorted(counts.items()))
        + f": {len(rows)} dampers, {len(records)} intervals, "
        f"{sum(covers_before(r) for r in records)} of them where today's Wald (the unweighted "
        f"fit's) holds the truth (W). Chosen on seeds {', '.join(map(str, sorted(choose)))}, "
        f"held out {', '.join(map(str, held_seeds))}. Date {dt.datetime.now():%Y-%m-%d %H:%M}; "
        f"machine {platform.node() or '?'} ({os.cpu_count()} cores, load {load:.1f}); "
        f"{time.perf_counter() - started:.0f} s, no refit.",
        "",
        "## 1. Coverage and width",
        "",
        "Columns per part: held / intervals | median width / Wald | on W: held | on W: median "
        "width / Wald.",
        "",
        "| interval method | all | | | | chosen on | | | | held out | | | |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in summaries["all"]:
        cells = []
        for name in parts:
            s = summaries[name][method]
            keys = ("held", "n", "median_width", "wald_covers_held", "wald_covers_n",
                    "median_width_where_wald_covers")  # fmt: skip
            cells.append(fmt(tuple(s[key] for key in keys)))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    w = [r for r in records if covers_before(r)]
    lines += [
        "",
        "## 2. The intervals where Wald covers, in today's Wald half-widths h",
        "",
        "|truth − centre| for the weighted fit θ_w (every fitted interval's centre), the "
        "equal-weight step and the unweighted refit; then half-widths: the weighted fit's "
        "t·se, the run jackknife's (the runs' own disagreement; the unweighted fit's beside "
        "it), the bias bound, floor-quadrature's.",
        "",
        "| seed | damper | parameter | θ_w | equal-weight step | unweighted refit | t·se "
        "| jackknife | unweighted jackknife | bias bound | floor-quadrature |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in w:
        h = half_before(r)
        lines.append(
            f"| {r['seed']} | {r['damper']} | {r['parameter']} | {abs(r['truth']) / h:.2f} | "
            f"{abs(r['truth'] - r['equal']) / h:.2f} | "
            f"{abs(r['truth'] - r['unweighted']) / h:.2f} | {r['wald'] / h:.2f} | "
            f"{r['jackknife'] / h:.2f} | {r['unweighted_jackknife']:.2f} | "
            f"{r['bound'] / h:.2f} | {r['fq'] / h:.2f} |"
        )
    lines.append(
        "| **median** | | | "
        + " | ".join(
            f"**{np.median([f(r) / half_before(r) for r in w]):.2f}**"
            for f in (
                lambda r: abs(r["truth"]),
                lambda r: abs(r["truth"] - r["equal"]),
                lambda r: abs(r["truth"] - r["unweighted"]),
                lambda r: r["wald"],
                lambda r: r["jackknife"],
                lambda r: r["unweighted_jackknife"] * half_before(r),
                lambda r: r["bound"],
                lambda r: r["fq"],
            )
        )
        + " |"
    )
    for name, centre in CENTRES.items():
        need = sorted(abs(r["truth"] - centre(r)) / half_before(r) for r in w)
        lines.append(
            f"\nCentred on the {name}: {sum(v <= 3 for v in need)} of {len(w)} W intervals "
            f"can hold the truth at <= 3× Wald's half-width (an oracle's least half-widths: "
            f"median {np.median(need):.2f} h)."
        )
    lines += [
        "",
        "## 3. What a fit can see on W and off it",
        "",
        "Per parameter: W count / dampers; then median [10 %, 90 %] on W | off W.",
        "",
        "| parameter | W | " + " | ".join(FEATURES) + " |",
        "|---|---|" + "---|" * len(FEATURES),
    ]

    def spread(values):
        if not values:
            return "-"
        return (f"{np.median(values):.1f} [{np.percentile(values, 10):.1f}, "
                f"{np.percentile(values, 90):.1f}]")  # fmt: skip

    for k in [*FREE, None]:
        mine = [r for r in records if k is None or r["parameter"] == k]
        on = [r for r in mine if covers_before(r)]
        off = [r for r in mine if not covers_before(r)]
        cells = [f"{spread([f(r) for r in on])} \\| {spread([f(r) for r in off])}"
                 for f in FEATURES.values()]  # fmt: skip
        lines.append(f"| {k or 'all'} | {len(on)}/{len(mine)} | " + " | ".join(cells) + " |")
    significant = [abs(r["contrast"]) > 2 * r["contrast_sd"] for r in records]
    significant_w = [abs(r["contrast"]) > 2 * r["contrast_sd"] for r in w]
    lines += [
        "",
        f"The weighting contrast is significant (abs(d) > 2 sd_d) for {sum(significant)} of "
        f"{len(records)} intervals ({100 * np.mean(significant):.0f} %) and {sum(significant_w)}"
        f" of the {len(w)} on W ({100 * np.mean(significant_w):.0f} %). The random field's "
        f"correlation length: median over the fits "
        f"{np.median([r['length'] for r in records[:: len(FREE)]]):.3f} cycle.",
        "",
        "## 4. A gate on what the fit can see",
        "",
        "2.5·t·se around the centre where the quantity is at most the threshold, "
        "floor-quadrature elsewhere; the lowest threshold (a quantile of the pooled values) "
        "that brings W's median width to <= 3× on the chosen seeds. Columns: held | median "
        "width / Wald | on W: held | on W: median width.",
        "",
        "| quantity | centre | share narrowed | chosen on | | | | held out | | | |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for fname, feature in FEATURES.items():
        for cname, centre in CENTRES.items():
            q, first, second = gate(records, choose, feature, centre)
            if not first:
                lines.append(f"| {fname} | {cname} | none | | | | | | | | |")
                continue
            lines.append(f"| {fname} | {cname} | {100 * q:.0f} % | {fmt(first)} | "
                         f"{fmt(second)} |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / args.md).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
