"""Blind fits: unseen synthetic dampers fitted from the catalogue (Tab. 1) values.

Run (quick check, then the full benchmark)::

    .venv/bin/python benchmarks/bench_blind.py --n 2 --runs 12 --free 14
    .venv/bin/python benchmarks/bench_blind.py --n 10 --free both

Family: ``--n`` dampers (default 10) drawn with ``--seed`` (default 2026). Each of the
valve parameters VALVE = [A_PVO, g_PVR, g_PVC, p_PVR_crack, p_PVC_crack, A_BVO, g_BVC,
p_BVC_crack] and the FD parameters FD = [A_FDmax, p_FD_crack, p_max, A_CO, k_a, F_0a] is the
Tab. 1 value (``configs/paper_tab1.yaml``) times exp(U(-ln 2, ln 2)), i.e. between half and
twice the catalogue value, log-uniformly; the other parameters stay at Tab. 1. The model
option ``accumulator_reference`` alternates: even damper index ``absolute``, odd
``compression``. How frequency-dependent each damper is is recorded as the rebound peak force
ratio F(15 Hz, 0.25 m/s) / F(1 Hz, 0.25 m/s) of ``Simulator(options).run_sine``, together
with the largest FD-valve opening x_FD of its noise-free sine runs (0 = the FD valve never
opens, so A_FDmax and p_max cannot be seen in the data).

Data per damper: ``fdident.synth.synthesize(truth, Tab. 3 plan, noise=0.01,
displacement_noise=1e-5, force_offset=5.0, cycles=2, sample_rate=1000.0,
seed=1000*seed+index, simulator=Simulator(options))``: the 74 runs of
``configs/tab3_plan.yaml`` within stroke, 2 cycles at 1 kHz, 1 % force noise, 0.01 mm
displacement noise and a force offset of up to +-5 N per run. ``--runs K`` fits an evenly
spread subset of K of them (quick checks; the subset is picked as in bench_fit.py).

Fit: ``fit(traces, start=Tab. 1, free=FREE, FitSettings(model_options={
"accumulator_reference": reading}))``, otherwise default settings (trust-region single
shooting least squares, a force offset per run). The model reading is the true one; the
start is the catalogue, not the truth. Two free sets:

- FREE14 = [g_PVR, p_PVR_crack, A_PVO, g_PVC, p_PVC_crack, A_BVO, g_BVC, p_BVC_crack,
  A_FDmax, p_FD_crack, A_CO, F_0a, k_a, p_max]: every drawn parameter is free, so the truth is
  reachable.
- FREE12 = FREE14 without k_a and p_max, which stay at the (wrong) Tab. 1 values: a model
  error that the other parameters have to absorb.

``--free 14|12|both`` (default both: every FREE14 fit first, then the FREE12 fits).
``--budget`` [s] stops starting new fits once that much wall time has passed; fits not run
are listed as such.

Each fit is an independent task (``fdident.parallel.run_tasks``): ``--workers N`` runs N at
a time on local processes (default 1: one after the other, as the wall times below were
measured), ``--scheduler local`` on a Dask LocalCluster of N processes, ``--scheduler
tcp://host:port`` on that cluster. The fitted numbers do not depend on where a fit runs;
its wall time does (fits sharing cores take longer each).

Per fit: converged (``result.success``), ``result.status``, ``result.iterations``, wall time
of the ``fit`` call [s], the Eq. 24 relative error δ = |F_true − F_fit| / F_true · 100 % of
the rebound and the compression peak force (mean and max over the plan's runs within stroke
with peak velocity >= 0.15 m/s; all of them, also with ``--runs``), both peaks from
``run_sine`` of the noise-free truth and of the fitted parameters, so the figure is the
fit's error, not the measurement-noise floor. For reference the same δ of the start (Tab. 1)
against the truth. Parameter errors in standard errors: max over the free parameters of
|fitted − truth| / SE (``result.parameters[k]``, ``result.std_error[k]``) and the
parameters beyond 3 SE. The number of ``result.warnings``.

Output: a Markdown table per fit and an overall line per free set (converged out of N,
median and max wall time, mean δ rebound / compression), printed and written to
``benchmarks/results/blind.md`` (synthetic data, seed, date, machine at its top), and
``benchmarks/results/blind.csv`` (one row per fit). Both are rewritten after every fit.

Targets: >= 9 of 10 fits converge, mean rebound δ <= 2 % on each damper, each fit <= 3 min
on a 2-core machine.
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
from fdident.parallel import parse_scheduler, run_tasks
from fdident.parameters import ParameterSet, load_parameters
from fdident.plan import load_plan
from fdident.simulate import Simulator
from fdident.synth import synthesize

ROOT = Path(__file__).resolve().parents[1]
TAB1 = ROOT / "configs" / "paper_tab1.yaml"
PLAN = ROOT / "configs" / "tab3_plan.yaml"
OUT = ROOT / "benchmarks" / "results"

VALVE = ["A_PVO", "g_PVR", "g_PVC", "p_PVR_crack", "p_PVC_crack", "A_BVO", "g_BVC", "p_BVC_crack"]
FD = ["A_FDmax", "p_FD_crack", "p_max", "A_CO", "k_a", "F_0a"]
FREE14 = ["g_PVR", "p_PVR_crack", "A_PVO", "g_PVC", "p_PVC_crack", "A_BVO", "g_BVC",
          "p_BVC_crack", "A_FDmax", "p_FD_crack", "A_CO", "F_0a", "k_a", "p_max"]  # fmt: skip
FREE12 = [k for k in FREE14 if k not in ("k_a", "p_max")]
FREE_SETS = {"14": FREE14, "12": FREE12}
DELTA_VELOCITY = 0.15  # [m/s], Eq. 24 errors over runs at or above this peak velocity
DEFAULT = "trust-region"


def spread(n_total: int, k: int) -> list[int]:
    """k run indices spread evenly over the plan (all of them if k >= n_total)."""
    if k >= n_total:
        return list(range(n_total))
    return sorted({int(round(i)) for i in np.linspace(0, n_total - 1, k)})


def draw_family(base: ParameterSet, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    family = []
    for i in range(n):
        factors = {k: float(math.exp(rng.uniform(-math.log(2), math.log(2)))) for k in VALVE + FD}
        truth = base.replace(**{k: base[k] * f for k, f in factors.items()})
        reading = "absolute" if i % 2 == 0 else "compression"
        family.append({"index": i, "truth": truth, "factors": factors, "reading": reading})
    return family


def sine_peaks(sim: Simulator, params: ParameterSet, runs) -> np.ndarray:
    """(rebound, compression) peak force [N] per run (NaN where the simulation fails)."""
    out = np.full((len(runs), 2), np.nan)
    for j, r in enumerate(runs):
        try:
            res = sim.run_sine(params, r.frequency, r.peak_velocity)
        except Exception:  # noqa: BLE001 (a failed run counts as missing)
            continue
        out[j] = res.peak_rebound_force, res.peak_compression_force
    return out


def deltas(true_peaks: np.ndarray, model_peaks: np.ndarray) -> dict:
    d = np.abs(true_peaks - model_peaks) / np.abs(true_peaks) * 100
    return {
        "reb_mean": float(np.nanmean(d[:, 0])),
        "reb_max": float(np.nanmax(d[:, 0])),
        "comp_mean": float(np.nanmean(d[:, 1])),
        "comp_max": float(np.nanmax(d[:, 1])),
        "failed": int(np.isnan(d).any(axis=1).sum()),
    }


def characterise(d: dict, plan_runs) -> None:
    """Frequency dependence and FD opening of the noise-free truth; its peaks for Eq. 24."""
    sim = Simulator({"accumulator_reference": d["reading"]})
    d["sim"] = sim
    lo = sim.run_sine(d["truth"], 1.0, 0.25)
    hi = sim.run_sine(d["truth"], 15.0, 0.25)
    d["ratio"] = hi.peak_rebound_force / lo.peak_rebound_force
    d["delta_runs"] = [r for r in plan_runs if r.peak_velocity >= DELTA_VELOCITY - 1e-12]
    fd_max = 0.0
    peaks = np.full((len(d["delta_runs"]), 2), np.nan)
    for j, r in enumerate(d["delta_runs"]):
        res = sim.run_sine(d["truth"], r.frequency, r.peak_velocity)
        peaks[j] = res.peak_rebound_force, res.peak_compression_force
        fd_max = max(fd_max, float(np.max(res.fd_opening)))
    d["true_peaks"] = peaks
    d["fd_open"] = fd_max


def se_errors(result, truth: ParameterSet, free: list[str]) -> tuple[float, list[str]]:
    worst, beyond = 0.0, []
    for k in free:
        se = result.std_error.get(k, math.nan)
        err = abs(result.parameters[k] - truth[k])
        z = err / se if se and math.isfinite(se) and se > 0 else math.inf
        worst = max(worst, z)
        if z > 3:
            beyond.append(f"{k} ({z:.3g})" if math.isfinite(z) else f"{k} (SE n/a)")
    if beyond and all(b.endswith("(SE n/a)") for b in beyond) and len(beyond) == len(free):
        beyond = ["no SE (singular covariance)"]
    return worst, beyond


_SIMULATORS: dict[str, Simulator] = {}  # per worker process: CasADi functions do not pickle


def fit_task(task: dict) -> dict | None:
    """One blind fit as a task of ``run_tasks``: picklable in and out; None when the time
    budget had run out before it started."""
    if time.time() > task["deadline"]:
        return None
    d = dict(task["damper"])
    reading = d["reading"]
    if reading not in _SIMULATORS:
        _SIMULATORS[reading] = Simulator({"accumulator_reference": reading})
    d["sim"] = _SIMULATORS[reading]
    return run_one(d, task["free"], task["runs"], task["start"], task.get("solver", DEFAULT),
                   task.get("logs"), task.get("noise_weights", True))  # fmt: skip


def run_one(d: dict, free_key: str, traces_runs, start: ParameterSet,
            solver: str = "trust-region", logs: str | None = None,
            noise_weights: bool = True) -> dict:  # fmt: skip
    free = FREE_SETS[free_key]
    settings = FitSettings(solver=solver, model_options={"accumulator_reference": d["reading"]},
                           noise_weights=noise_weights)  # fmt: skip
    row = {"damper": d["index"], "reading": d["reading"], "free": free_key, "solver": solver,
           "runs": len(traces_runs), "ratio": d["ratio"], "fd_open": d["fd_open"]}  # fmt: skip
    t0 = time.perf_counter()
    try:
        log_file = None
        if logs:
            Path(logs).mkdir(parents=True, exist_ok=True)
            log_file = Path(logs) / f"damper{d['index']}_free{free_key}_{solver}.log"
        result = fit(traces_runs, start=start, free=free, settings=settings, progress=None,
                     message=None, log_file=log_file)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 (a failed fit is a result of the benchmark)
        row.update(success=False, status=f"error: {type(exc).__name__}: {exc}"[:160],
                   iterations=0, wall=time.perf_counter() - t0)  # fmt: skip
        return row
    row["wall"] = time.perf_counter() - t0
    row.update(success=bool(result.success), status=str(result.status),
               iterations=int(result.iterations), cost=float(result.final_cost))  # fmt: skip
    fitted = deltas(d["true_peaks"], sine_peaks(d["sim"], result.parameters, d["delta_runs"]))
    row.update({f"d_{k}": v for k, v in fitted.items()})
    worst, beyond = se_errors(result, d["truth"], free)
    row.update(max_se=worst, beyond3=beyond, n_warnings=len(result.warnings),
               warnings=list(result.warnings), adequate=result.adequacy.adequate,
               noise_ratio=result.adequacy.ratio)  # fmt: skip
    row["param_err"] = {k: result.parameters[k] / d["truth"][k] - 1 for k in free}
    return row


# Output -----------------------------------------------------------------------------------------


def fmt(x, spec=".2f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–" if x is None else ("inf" if x == math.inf else "nan")
    return format(x, spec)


def summary(rows: list[dict], free_key: str, n: int, solver: str | None = None) -> str:
    done = [r for r in rows if r["free"] == free_key and solver in (None, r.get("solver"))]
    label = f"FREE{free_key}" + (f", {solver}" if solver else "")
    if not done:
        return f"{label}: no fits run"
    ok = sum(r["success"] for r in done)
    walls = [r["wall"] for r in done]
    reb = [r["d_reb_mean"] for r in done if "d_reb_mean" in r]
    comp = [r["d_comp_mean"] for r in done if "d_comp_mean" in r]
    within = sum(1 for r in done if r.get("d_reb_mean", math.inf) <= 2.0)
    fast = sum(1 for w in walls if w <= 180)
    return (
        f"{label}: {len(done)} of {n} fitted; converged {ok}/{len(done)}; wall median "
        f"{np.median(walls):.0f} s, max {max(walls):.0f} s ({fast}/{len(done)} <= 180 s); "
        f"mean δ rebound {fmt(float(np.mean(reb)) if reb else None)} %, compression "
        f"{fmt(float(np.mean(comp)) if comp else None)} % "
        f"({within}/{len(done)} with mean rebound δ <= 2 %)"
    )


def comparison(rows: list[dict], args) -> list[str]:
    """Solvers side by side per damper: converged, wall time, final cost (relative to the
    first solver's), and a figure of the same (``blind_solvers.png``)."""
    first = args.solvers[0]
    lines = ["", f"## Solvers side by side (cost relative to {first})", ""]
    head = " | ".join(f"{s} conv / wall [s] / iter / cost" for s in args.solvers)
    lines += [f"| # | free | {head} |", "|---|---|" + "---|" * len(args.solvers)]
    for key in args.free_keys:
        for i in sorted({r["damper"] for r in rows if r["free"] == key}):
            found = {r.get("solver", DEFAULT): r for r in rows
                     if r["damper"] == i and r["free"] == key}  # fmt: skip
            ref = found.get(first, {}).get("cost")
            cells = []
            for solver in args.solvers:
                r = found.get(solver)
                if r is None:
                    cells.append("not run")
                    continue
                cost = r.get("cost")
                rel = (f" ({(cost / ref - 1) * 100:+.3f} %)" if cost is not None and ref
                       and solver != first else "")  # fmt: skip
                cells.append(f"{'yes' if r['success'] else '**no**'} / {r['wall']:.0f} / "
                             f"{r['iterations']} / {fmt(cost, '.2f')}{rel}")  # fmt: skip
            lines.append(f"| {i} | {key} | " + " | ".join(cells) + " |")
    lines.append("")
    for key in args.free_keys:
        for solver in args.solvers[1:]:
            pairs = [(a, b) for a in rows for b in rows if a["free"] == b["free"] == key
                     and a["damper"] == b["damper"] and a.get("solver") == first
                     and b.get("solver") == solver]  # fmt: skip
            if not pairs:
                continue
            ratio = np.median([b["wall"] / a["wall"] for a, b in pairs])
            same = sum(1 for a, b in pairs if b["success"] and a.get("cost") and b.get("cost")
                       and b["cost"] <= a["cost"] * (1 + 1e-4))  # fmt: skip
            lines.append(f"- FREE{key}: {solver} converged {sum(b['success'] for _, b in pairs)}"
                         f"/{len(pairs)}, at or below the {first} cost (+0.01 %) {same}/"
                         f"{len(pairs)}; wall time {ratio:.2f}x {first}'s (median of the "
                         "per-damper ratios, measured in this run)")  # fmt: skip
    picture = plot_comparison(rows, args)
    if picture:
        lines += ["", f"![solvers side by side]({picture})"]
    return lines


def plot_comparison(rows: list[dict], args) -> str:
    """Success, wall time and final cost per damper and solver -> file name (in OUT)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return ""
    name = Path(args.md).stem + ".png"
    keys = args.free_keys
    fig, axes = plt.subplots(len(keys), 3, figsize=(13, 3.6 * len(keys)), squeeze=False)
    width = 0.8 / len(args.solvers)
    for row_axes, key in zip(axes, keys, strict=True):
        dampers = sorted({r["damper"] for r in rows if r["free"] == key})
        ref = {r["damper"]: r.get("cost") for r in rows
               if r["free"] == key and r.get("solver") == args.solvers[0]}  # fmt: skip
        for j, solver in enumerate(args.solvers):
            mine = {r["damper"]: r for r in rows
                    if r["free"] == key and r.get("solver", DEFAULT) == solver}  # fmt: skip
            x = np.arange(len(dampers)) + (j - (len(args.solvers) - 1) / 2) * width
            ok = [mine[i]["success"] if i in mine else False for i in dampers]
            wall = [mine[i]["wall"] if i in mine else np.nan for i in dampers]
            rel = [(mine[i]["cost"] / ref[i] - 1) * 100
                   if i in mine and mine[i].get("cost") and ref.get(i) else np.nan
                   for i in dampers]  # fmt: skip
            done = sum(i in mine for i in dampers)
            row_axes[0].bar(j, sum(ok), label=solver)
            row_axes[0].text(j, sum(ok), f"{sum(ok)}/{done}", ha="center", va="bottom")
            bars = row_axes[1].bar(x, wall, width, label=solver)
            for b, good in zip(bars, ok, strict=True):
                if not good:
                    b.set_hatch("//")
            row_axes[2].bar(x, rel, width, label=solver)
        row_axes[0].set_xticks(range(len(args.solvers)), args.solvers)
        row_axes[0].set_ylabel("converged fits")
        row_axes[0].set_title(f"FREE{key}: converged")
        row_axes[1].set_xticks(range(len(dampers)), [str(i) for i in dampers])
        row_axes[1].set_xlabel("damper (hatched: not converged)")
        row_axes[1].set_ylabel("wall time [s]")
        row_axes[1].set_title("time per fit")
        row_axes[2].set_xticks(range(len(dampers)), [str(i) for i in dampers])
        row_axes[2].set_xlabel("damper")
        row_axes[2].set_ylabel(f"final cost vs {args.solvers[0]} [%]")
        row_axes[2].set_title("final cost")
        row_axes[2].axhline(0.0, color="k", lw=0.6)
        row_axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / name, dpi=110)
    plt.close(fig)
    return name


def write_outputs(rows, family, args, header_extra: str, started: float) -> str:
    OUT.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Blind fits of unseen synthetic dampers (benchmarks/bench_blind.py)",
        "",
        f"Synthetic data (fdident.synth, not measured): {args.n} dampers drawn with seed "
        f"{args.seed} around Tab. 1"
        f"{f' (fitted: dampers {args.dampers})' if args.dampers else ''}; {header_extra}. "
        f"Date {dt.datetime.now():%Y-%m-%d %H:%M}; "
        f"machine {platform.node() or '?'} ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}); total wall time so far "
        f"{time.perf_counter() - started:.0f} s.",
        "",
        "δ: Eq. 24 error of the fitted model's peak force against the noise-free truth's, "
        f"sine runs of the plan within stroke with v >= {DELTA_VELOCITY} m/s (mean / max, %); "
        "'start δ' is the same for the Tab. 1 start. |Δ|/SE: max over the free parameters of "
        "|fitted − truth| / standard error. FD open: largest FD-valve opening x_FD of the "
        "truth over those runs. F15/F1: rebound peak at 15 Hz over 1 Hz, 0.25 m/s.",
        "",
        "## Dampers",
        "",
        "| # | reading | F15/F1 | FD open | start δ reb mean/max | start δ comp mean/max | "
        "factors vs Tab. 1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in family:
        f = ", ".join(f"{k} {v:.2f}" for k, v in d["factors"].items())
        s = d["start_delta"]
        lines.append(
            f"| {d['index']} | {d['reading']} | {d['ratio']:.3f} | {d['fd_open']:.3f} | "
            f"{s['reb_mean']:.1f} / {s['reb_max']:.1f} | {s['comp_mean']:.1f} / "
            f"{s['comp_max']:.1f} | {f} |"
        )
    lines += [
        "",
        "## Fits",
        "",
        "| # | reading | free | solver | runs | converged | status | iter | wall [s] | cost "
        "| δ reb mean/max | δ comp mean/max | max \\|Δ\\|/SE | beyond 3 SE | adequacy "
        "| warnings |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['damper']} | {r['reading']} | {r['free']} | {r.get('solver', DEFAULT)} | "
            f"{r['runs']} | {'yes' if r['success'] else 'no'} | {r['status']} | "
            f"{r['iterations']} | {r['wall']:.0f} | {fmt(r.get('cost'), '.2f')} | "
            f"{fmt(r.get('d_reb_mean'))} / {fmt(r.get('d_reb_max'))} | "
            f"{fmt(r.get('d_comp_mean'))} / {fmt(r.get('d_comp_max'))} | "
            f"{fmt(r.get('max_se'), '.3g')} | {', '.join(r.get('beyond3', [])) or '–'} | "
            f"{'adequate' if r.get('adequate') else 'NOT adequate'} "
            f"({fmt(r.get('noise_ratio'), '.2f')}) | {r.get('n_warnings', '–')} |"
        )
    lines += ["", "## Overall", ""]
    for key in args.free_keys:
        for solver in args.solvers:
            lines.append(f"- {summary(rows, key, len(family), solver)}")
    skipped = [(d["index"], k, solver) for k in args.free_keys for d in family
               for solver in args.solvers
               if not any(r["damper"] == d["index"] and r["free"] == k
                          and r.get("solver", DEFAULT) == solver for r in rows)]  # fmt: skip
    if skipped:
        names = ", ".join(f"#{i}/FREE{k}/{solver}" for i, k, solver in skipped)
        lines.append(f"- not fitted (time budget): {names}")
    if len(args.solvers) > 1:
        lines += comparison(rows, args)
    warned = [r for r in rows if r.get("warnings")]
    if warned:
        lines += ["", "## Warnings", ""]
        for r in warned:
            for w in r["warnings"]:
                lines.append(f"- #{r['damper']} FREE{r['free']} {r.get('solver', DEFAULT)}: {w}")
    errs = [r for r in rows if r.get("param_err")]
    if errs:
        lines += ["", "## Relative parameter errors (fitted / truth − 1, %)", ""]
        lines.append("| # | free | solver | " + " | ".join(FREE14) + " |")
        lines.append("|---|---|---|" + "---|" * len(FREE14))
        for r in errs:
            cells = [fmt(100 * r["param_err"][k], "+.1f") if k in r["param_err"] else "fixed"
                     for k in FREE14]  # fmt: skip
            lines.append(f"| {r['damper']} | {r['free']} | {r.get('solver', DEFAULT)} | "
                         + " | ".join(cells) + " |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    (OUT / args.md).write_text(text)
    columns = ["damper", "reading", "free", "solver", "runs", "ratio", "fd_open", "success",
               "status", "iterations", "wall", "cost", "d_reb_mean", "d_reb_max", "d_comp_mean",
               "d_comp_max",
               "d_failed", "max_se", "beyond3", "adequate", "noise_ratio", "n_warnings",
               "warnings"]  # fmt: skip
    with open(OUT / args.csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            values = []
            for c in columns:
                v = r.get(c, "")
                if isinstance(v, list):
                    v = "; ".join(v)
                elif isinstance(v, float):
                    v = f"{v:.6g}"
                values.append(v)
            w.writerow(values)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10, help="dampers (default 10)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--runs", type=int, default=0, help="fit an evenly spread subset (0 = all)")
    ap.add_argument("--dampers", help="fit only these dampers of the family (e.g. 1,5,7)")
    ap.add_argument("--free", choices=["14", "12", "both"], default="both")
    ap.add_argument("--budget", type=float, default=math.inf,
                    help="start no new fit after this many seconds")  # fmt: skip
    ap.add_argument("--workers", type=int, default=1, help="fits at a time (default 1)")
    ap.add_argument("--scheduler", help="local (Dask LocalCluster) or tcp://host:port")
    ap.add_argument(
        "--solver",
        default=DEFAULT,
        help="fit solver, or several separated by commas to compare them side by "
        "side (e.g. trust-region,ipopt,gauss-newton; the first is the reference)",
    )
    ap.add_argument(
        "--solver-major",
        action="store_true",
        help="fit every damper with one solver before the next (default: each "
        "damper with every solver in turn); with --budget the last solver gets "
        "what time is left",
    )
    ap.add_argument("--logs", help="folder for each fit's solver log (default: none)")
    ap.add_argument(
        "--unweighted",
        action="store_true",
        help="one noise level for all runs (noise_weights: false): every solver then solves "
        "the same least squares (with the default per-run weights each solver's second solve "
        "takes weights from its own first optimum)",
    )
    ap.add_argument("--md", default="blind.md")
    ap.add_argument("--csv", default="blind.csv")
    args = ap.parse_args()
    args.free_keys = ["14", "12"] if args.free == "both" else [args.free]
    args.solvers = [name.strip() for name in args.solver.split(",") if name.strip()]
    for name in args.solvers:
        FitSettings(solver=name).validate()
    scheduler = parse_scheduler(args.scheduler)
    started = time.perf_counter()

    base = load_parameters(TAB1)
    plan = load_plan(PLAN)
    family = draw_family(base, args.n, args.seed)
    if args.dampers:
        chosen_dampers = {int(i) for i in args.dampers.split(",")}
        family = [d for d in family if d["index"] in chosen_dampers]
    data = []
    for d in family:
        t0 = time.perf_counter()
        traces, skipped = synthesize(
            d["truth"], plan, noise=0.01, displacement_noise=1e-5, force_offset=5.0, cycles=2,
            sample_rate=1000.0, seed=1000 * args.seed + d["index"],
            simulator=Simulator({"accumulator_reference": d["reading"]}),
        )  # fmt: skip
        runs = list(traces)
        chosen = [runs[i] for i in spread(len(runs), args.runs)] if args.runs else runs
        within = [r for r in plan.runs if r.name not in set(skipped)]
        characterise(d, within)
        d["start_delta"] = deltas(d["true_peaks"], sine_peaks(d["sim"], base, d["delta_runs"]))
        data.append(chosen)
        print(f"damper {d['index']} ({d['reading']}): {len(runs)} runs within stroke "
              f"({len(skipped)} skipped), fitting {len(chosen)}; F15/F1 {d['ratio']:.3f}, "
              f"FD open {d['fd_open']:.3f}, start δ reb {d['start_delta']['reb_mean']:.1f} %, "
              f"comp {d['start_delta']['comp_mean']:.1f} % "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)  # fmt: skip
    header = (
        f"{len(data[0])} runs per fit (Tab. 3 plan within stroke"
        f"{f', spread subset of {args.runs}' if args.runs else ''}), 2 cycles at 1 kHz, "
        "1 % force noise, 0.01 mm displacement noise, offsets up to ±5 N; start Tab. 1"
        f"{'; unweighted (noise_weights: false)' if args.unweighted else ''}"
    )
    deadline = time.time() + (args.budget - (time.perf_counter() - started))
    tasks = [
        {"damper": {k: v for k, v in d.items() if k != "sim"}, "free": key, "runs": chosen,
         "start": base, "deadline": deadline, "solver": solver, "logs": args.logs,
         "noise_weights": not args.unweighted}
        for key in args.free_keys for d, chosen in zip(family, data, strict=True)
        for solver in args.solvers
    ]  # fmt: skip
    if args.solver_major:  # every damper with the first solver, then with the next, ...
        tasks.sort(key=lambda task: args.solvers.index(task["solver"]))
    finished: dict[int, dict] = {}

    def report(done, total, index, row):
        task = tasks[index]
        if row is None:
            print(
                f"budget: skipped damper {task['damper']['index']} FREE{task['free']} "
                f"{task['solver']}"
            )
            return
        finished[index] = row
        print(f"[{done}/{total}] damper {row['damper']} FREE{row['free']} {row['solver']}: success "
              f"{row['success']} ({row['status']}), {row['iterations']} it, {row['wall']:.0f} s, "
              f"δ reb {fmt(row.get('d_reb_mean'))}/{fmt(row.get('d_reb_max'))} %, comp "
              f"{fmt(row.get('d_comp_mean'))}/{fmt(row.get('d_comp_max'))} %, "
              f"max |Δ|/SE {fmt(row.get('max_se'), '.3g')}, beyond 3 SE "
              f"{', '.join(row.get('beyond3', [])) or '-'}, "
              f"{row.get('n_warnings', 0)} warnings [{time.perf_counter() - started:.0f} s]",
              flush=True)  # fmt: skip
        write_outputs([finished[i] for i in sorted(finished)], family, args, header, started)

    results = run_tasks(fit_task, tasks, workers=args.workers, scheduler=scheduler,
                        progress=report)  # fmt: skip
    rows = [row for row in results if row is not None]
    text = write_outputs(rows, family, args, header, started)
    print()
    print(text)


if __name__ == "__main__":
    main()
