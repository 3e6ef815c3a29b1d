"""Fits on the realistic synthetic rig: every artefact a dyno adds, fitted from Tab. 1.

Run (quick check, then the full benchmark)::

    .venv/bin/python benchmarks/bench_realistic.py --n 2
    nohup nice .venv/bin/python benchmarks/bench_realistic.py --n 10 > realistic.log &

Family: ``--n`` dampers (default 10) drawn as in ``bench_blind.py`` (``draw_family``, seed
``--seed``, default 2026): the 14 valve and FD parameters of Tab. 1 each times
exp(U(−ln 2, ln 2)); the accumulator reading alternates.

Data per damper: ``fdident.synth.synthesize(truth, PLAN, noise=0.01, displacement_noise=2e-6,
force_offset=5.0, cycles=3, sample_rate=300, seed=1000*seed+index, rig=RIG)``, the runs of
PLAN (frequencies 1, 3, 6, 10, 15 Hz × peak velocities 0.05, 0.15, 0.3, 0.5 m/s) within
stroke, with every artefact of the realistic rig on (:data:`RIG`): slider crank λ = 0.25,
the real frequency 1 % above the plan's, a drift of 0.3 mm/s, a 50 Hz line of 20 µm and
5 µm RMS vibration about 85 Hz on the displacement channel, 1.5 µm quantisation, 2 %
timing jitter, a zero-phase 2nd-order 100 Hz low-pass on the force channel (the rig
software's filtered export; a causal filter's lag is not in any fitted model), and seal
friction in the generating damper (F_c = 8 N, v_s = 0.01 m/s, c_v = 20 N s/m), which the
fitted model does not hold.

Fits, per damper (the three columns, :data:`COLUMNS`):

- **default**: ``compare_readings(fit, traces, Tab. 1, FREE14, FitSettings(model_options={
  "accumulator_reference": reading}), {"friction": ["none", "coulomb"]})``, i.e. ``fdident
  fit --free FREE14 --compare-options friction=none,coulomb`` with default settings
  (``input_cutoff: auto``): the reading of lowest BIC is kept (coulomb frees F_c and c_v
  from their declared defaults, v_s stays at 5 mm/s where the generator has 10 mm/s);
- **friction off**: the comparison's friction=none candidate (no extra fit);
- **conditioning off**: the kept reading fitted again with ``input_cutoff: 100`` (the former
  fixed default).

Per fit: converged; mean rebound δ (Eq. 24) of the fitted model against the noise-free
truth, both from ``Simulator.run_sine`` over the plan's runs with v >= 0.15 m/s, the truth's
force with its friction F_c·tanh(v/v_s) + c_v·v added; the high-frequency ratio (content
above 8× the test frequency of the fitted force over that of the measured force,
``fdident.analysis.metrics.high_frequency_ratio`` on each run's fitted traces, mean over
runs) with the fitted force **through the force channel's declared filter**
(``metrics.through_lowpass``, RIG.force_lowpass: what the channel would have recorded of
the model's force) and as it comes; beside each the same ratio of the noise-free
generating force (what a perfect model would show); the adequacy's RMS residual / noise as
the fit reports it and with the fitted force through the filter (``adequacy.assess`` over
the whole periods at the end of each run). ``--truth`` fits nothing and prints what the
noise-free generating force scores (docs/model.md, "The force channel's filter").

Targets (default column): >= 9 of 10 converge, mean rebound δ <= 2 %, high-frequency ratio
<= 1.2, residual / noise <= 1.2; the two ratios are judged through the channel's filter,
since a perfect model scores 1.29 and 1.42 without it. Output printed and written to
``benchmarks/results/realistic.md`` (rewritten after every damper; ``--no-write`` prints
only, e.g. for a second process over ``--first 5 --n 5``).
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from bench_blind import DELTA_VELOCITY, FREE14, draw_family

from fdident.analysis.metrics import high_frequency_ratio, through_lowpass
from fdident.identify import FitSettings, fit
from fdident.identify.adequacy import assess
from fdident.identify.select import compare_readings, reading_free
from fdident.model.damper import ModelOptions
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.simulate import Simulator
from fdident.synth import RigArtefacts, synthesize

ROOT = Path(__file__).resolve().parents[1]
TAB1 = ROOT / "configs" / "paper_tab1.yaml"
OUT = ROOT / "benchmarks" / "results"
PLAN = TestPlan.grid([1.0, 3.0, 6.0, 10.0, 15.0], [0.05, 0.15, 0.3, 0.5], name="realistic")
RIG = RigArtefacts(
    crank_ratio=0.25, frequency_error=0.01, drift=3e-4, line_amplitude=20e-6,
    line_frequency=50.0, vibration=5e-6, vibration_frequency=85.0, quantisation=1.5e-6,
    jitter=0.02, force_lowpass=100.0, friction_coulomb=8.0, friction_velocity=0.01,
    friction_viscous=20.0,
)  # fmt: skip
SAMPLE_RATE = 300.0
#: The three columns: the default fit (auto conditioning, friction chosen by BIC as
#: ``--compare-options friction=none,coulomb``), the same with the former fixed 100 Hz
#: cutoff (the reading the default kept), and the default's friction=none candidate.
COLUMNS = ("default", "conditioning off", "friction off")
CANDIDATES = {"friction": ["none", "coulomb"]}


def true_peaks(sim: Simulator, truth, runs) -> np.ndarray:
    """(rebound, compression) peaks [N] of the noise-free generating damper, friction in."""
    out = np.full((len(runs), 2), np.nan)
    for j, r in enumerate(runs):
        res = sim.run_sine(truth, r.frequency, r.peak_velocity)
        force = res.force + RIG.friction(res.velocity)
        out[j] = force.max(), -force.min()
    return out


def model_peaks(params, runs, options) -> np.ndarray:
    sim = Simulator(options)
    out = np.full((len(runs), 2), np.nan)
    for j, r in enumerate(runs):
        try:
            res = sim.run_sine(params, r.frequency, r.peak_velocity)
        except Exception:  # noqa: BLE001 (a failed run counts as missing)
            continue
        out[j] = res.peak_rebound_force, res.peak_compression_force
    return out


def hf_ratios(result, traces, clean) -> dict:
    """High-frequency ratios over runs (content above 8 f of fitted over measured force).

    ``hf``: the fitted force as it comes; ``hf_filtered``: the fitted force through the
    force channel's declared low-pass (RIG.force_lowpass, 2nd order, zero phase), i.e. what
    the channel would have recorded of the model damper's force. ``*_truth``: the same two
    for the noise-free generating force (friction in, before the channel's filter): a
    perfect model."""
    out = {"hf": [], "hf_filtered": [], "hf_truth": [], "hf_truth_filtered": []}
    for run in traces:
        frame = result.fitted_traces[run.name]
        t = frame["time [s]"].to_numpy()
        frequency = run.frequency * (1 + RIG.frequency_error)  # what the motion did
        fitted = frame["fitted_force [N]"].to_numpy()
        measured = frame["measured_force [N]"].to_numpy()
        t_clean, _, f_clean = clean[run.name]
        truth = np.interp(t, t_clean, f_clean)
        for key, force in (("hf", fitted), ("hf_truth", truth)):
            seen = through_lowpass(t, force, frequency, RIG.force_lowpass)
            out[key].append(high_frequency_ratio(t, force, measured, frequency))
            out[f"{key}_filtered"].append(high_frequency_ratio(t, seen, measured, frequency))
    row = {key: float(np.mean(v)) for key, v in out.items()}
    row["hf_max"] = float(np.max(out["hf"]))
    row["hf_filtered_max"] = float(np.max(out["hf_filtered"]))
    return row


def filtered_adequacy(result, traces):
    """The adequacy's verdict with the fitted force through the force channel's declared
    filter (``through_lowpass``), over the whole periods at the end of each run."""
    frames = {}
    for run in traces:
        frame = result.fitted_traces[run.name].copy()
        frequency = run.frequency * (1 + RIG.frequency_error)
        seen = through_lowpass(
            frame["time [s]"].to_numpy(),
            frame["fitted_force [N]"].to_numpy(),
            frequency,
            RIG.force_lowpass,
        )
        frame["fitted_force [N]"] = seen
        frames[run.name] = frame[np.isfinite(seen)].reset_index(drop=True)
    return assess(traces, frames)


def score(d, traces, clean, result, column, reading, wall) -> dict:
    row = {"damper": d["index"], "column": column, "runs": len(traces), "reading": reading,
           "wall": wall, "success": bool(result.success), "status": str(result.status),
           "iterations": int(result.iterations)}  # fmt: skip
    options = {"accumulator_reference": d["reading"], "friction": reading}
    fitted = model_peaks(result.parameters, d["delta_runs"], options)
    delta = np.abs(d["true_peaks"] - fitted) / np.abs(d["true_peaks"]) * 100
    row.update(reb=float(np.nanmean(delta[:, 0])), comp=float(np.nanmean(delta[:, 1])),
               noise_ratio=float(result.adequacy.ratio),
               adequate=bool(result.adequacy.adequate))  # fmt: skip
    row.update(hf_ratios(result, traces, clean))
    seen = filtered_adequacy(result, traces)
    row.update(noise_ratio_filtered=float(seen.ratio), adequate_filtered=bool(seen.adequate))
    if reading == "coulomb":
        row["F_c"] = float(result.parameters["F_c"])
        row["c_v"] = float(result.parameters["c_v"])
    return row


def failed(d, traces, column, exc, wall) -> dict:
    return {"damper": d["index"], "column": column, "runs": len(traces), "success": False,
            "status": f"error: {type(exc).__name__}: {exc}"[:160], "wall": wall}  # fmt: skip


def fit_damper(d, traces, clean, start, columns) -> list[dict]:
    """The default fit (friction chosen by BIC), its friction=none candidate, and the kept
    reading refitted with the former fixed 100 Hz cutoff."""
    base = {"accumulator_reference": d["reading"]}
    settings = FitSettings(model_options=base)  # default: input_cutoff auto
    rows = []
    t0 = time.perf_counter()
    try:
        selection = compare_readings(fit, traces, start, FREE14, settings, CANDIDATES)
    except Exception as exc:  # noqa: BLE001 (a failed fit is a result of the benchmark)
        return [failed(d, traces, c, exc, time.perf_counter() - t0) for c in columns]
    wall = time.perf_counter() - t0
    kept = str(selection.table.iloc[0]["reading"]).split("=", 1)[1]
    none_index = CANDIDATES["friction"].index("none")  # results in the candidates' order
    if "default" in columns:
        row = score(d, traces, clean, selection.best, "default", kept, wall)
        row["delta_bic"] = float(selection.table.iloc[1]["delta_bic"])
        row["candidates"] = "; ".join(
            f"{r['reading']}: {'converged' if r['converged'] else 'not converged'}, BIC "
            f"{r['bic']:.6g}" for _, r in selection.table.iterrows())  # fmt: skip
        rows.append(row)
    if "friction off" in columns:  # the candidate friction=none (the first of CANDIDATES)
        rows.append(score(d, traces, clean, selection.results[none_index], "friction off",
                          "none", wall / 2))  # fmt: skip
    if "conditioning off" in columns:
        options = ModelOptions.from_mapping({**base, "friction": kept})
        off = FitSettings(input_cutoff=100.0, model_options=options.as_dict())
        t0 = time.perf_counter()
        try:
            result = fit(traces, start, reading_free(FREE14, options), off)
            rows.append(score(d, traces, clean, result, "conditioning off", kept,
                              time.perf_counter() - t0))  # fmt: skip
        except Exception as exc:  # noqa: BLE001
            rows.append(failed(d, traces, "conditioning off", exc, time.perf_counter() - t0))
    return rows


def fmt(value, spec=".2f") -> str:
    return "–" if value is None or not math.isfinite(value) else format(value, spec)


def summary(rows, key) -> str:
    done = [r for r in rows if r["column"] == key]
    ok = [r for r in done if r["success"]]
    if not done:
        return f"{key}: no fits"

    def mean(name):
        values = [r[name] for r in ok if name in r and math.isfinite(r[name])]
        return float(np.mean(values)) if values else math.nan

    def adequate(name):
        known = [r[name] for r in ok if r.get(name) is not None]
        return f"{sum(known)}/{len(known)}"

    kept = sum(r.get("reading") == "coulomb" for r in ok)
    return (f"**{key}**: converged {len(ok)}/{len(done)} (friction=coulomb in {kept}); mean "
            f"rebound δ {fmt(mean('reb'))} %, compression δ {fmt(mean('comp'))} %; "
            f"high-frequency ratio through the force channel's filter {fmt(mean('hf_filtered'))}"
            f" (the truth's {fmt(mean('hf_truth_filtered'))}), unfiltered {fmt(mean('hf'))} "
            f"(the truth's {fmt(mean('hf_truth'))}); residual / noise through the filter "
            f"{fmt(mean('noise_ratio_filtered'))}, as fitted {fmt(mean('noise_ratio'))}; "
            f"adequate through the filter {adequate('adequate_filtered')}, "
            f"as fitted {adequate('adequate')}; "
            f"wall median {fmt(float(np.median([r['wall'] for r in done])), '.0f')} s")  # fmt: skip


def verdict(adequate) -> str:
    return "–" if adequate is None else "adequate" if adequate else "NOT adequate"


def write(rows, args, started) -> str:
    lines = [
        "# Fits on the realistic synthetic rig (benchmarks/bench_realistic.py)",
        "",
        f"Synthetic data (fdident.synth with every rig artefact on, not measured): {args.n} "
        f"dampers drawn with seed {args.seed} around Tab. 1, plan {len(PLAN.runs)} runs at "
        f"{SAMPLE_RATE:g} Hz, FREE14 from Tab. 1, default settings, seal friction chosen by "
        "BIC (`--compare-options friction=none,coulomb`). Artefacts: "
        + ", ".join(f"{k} {v:g}" for k, v in RIG.active.items())
        + f". Date {dt.datetime.now():%Y-%m-%d %H:%M}; machine {platform.node() or '?'} "
        f"({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}); wall so far "
        f"{time.perf_counter() - started:.0f} s.",
        "",
        "Columns: **default** = `input_cutoff: auto`, the reading of lowest BIC of friction=none"
        " and friction=coulomb (wall: both fits); **conditioning off** = the kept reading with "
        "the former fixed `input_cutoff: 100`; **friction off** = the default's friction=none "
        "candidate (wall: half the comparison). HF ratio: content above 8 f of the fitted "
        "force over that of the measured force, the fitted force through the force channel's "
        f"declared filter ({RIG.force_lowpass:g} Hz, 2nd order, zero phase) and as it comes; "
        "'truth': the same for the noise-free generating force.",
        "",
        "| # | column | reading | converged | iter | wall [s] | δ reb [%] | δ comp [%] | "
        "HF filtered mean / max | HF filtered, truth | HF unfiltered | HF unfiltered, truth | "
        "residual / noise filtered | residual / noise | F_c [N] | c_v [N s/m] | adequacy "
        "filtered / as fitted |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        g = r.get
        lines.append(
            f"| {r['damper']} | {r['column']} | {g('reading', '–')} | "
            f"{'yes' if r['success'] else 'no: ' + r['status']} | {g('iterations', '–')} | "
            f"{r['wall']:.0f} | {fmt(g('reb', math.nan))} | {fmt(g('comp', math.nan))} | "
            f"{fmt(g('hf_filtered', math.nan))} / {fmt(g('hf_filtered_max', math.nan))} | "
            f"{fmt(g('hf_truth_filtered', math.nan))} | {fmt(g('hf', math.nan))} | "
            f"{fmt(g('hf_truth', math.nan))} | {fmt(g('noise_ratio_filtered', math.nan))} | "
            f"{fmt(g('noise_ratio', math.nan))} | "
            f"{fmt(g('F_c', math.nan), '.1f')} | {fmt(g('c_v', math.nan), '.1f')} | "
            f"{verdict(g('adequate_filtered'))} / {verdict(g('adequate'))} |"
        )
    lines += ["", "## Side by side", ""]
    lines += [f"- {summary(rows, key)}" for key in args.columns]
    lines += ["", "Targets (default column): >= 9/10 converge, mean rebound δ <= 2 %, "
              "high-frequency ratio <= 1.2, residual / noise <= 1.2.", ""]  # fmt: skip
    text = "\n".join(lines)
    if args.write:
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "realistic.md").write_text(text, encoding="utf-8")
    return text


def truth_scores(traces, clean) -> dict:
    """What a perfect model would score: the noise-free generating force against the measured
    force, as it comes and through the force channel's declared filter (the high-frequency
    ratio, and the RMS residual over the noise σ estimated from each record, each run's mean
    removed, over the whole periods at the end; root mean square over the runs)."""
    from fdident.analysis.noise import estimate_noise

    out = {"hf": [], "hf_filtered": [], "residual": [], "residual_filtered": []}
    for run in traces:
        t, measured = run.time, run.force
        frequency = run.frequency * (1 + RIG.frequency_error)
        t_clean, _, f_clean = clean[run.name]
        truth = np.interp(t, t_clean, f_clean)
        seen = through_lowpass(t, truth, frequency, RIG.force_lowpass)
        window = np.isfinite(seen)
        sigma = estimate_noise(run, frequency).sigma
        for key, force in (("", truth), ("_filtered", seen)):
            out[f"hf{key}"].append(high_frequency_ratio(t, force, measured, frequency))
            r = measured[window] - force[window]
            out[f"residual{key}"].append(float(np.std(r)) / sigma)
    return {
        "hf": float(np.mean(out["hf"])),
        "hf_filtered": float(np.mean(out["hf_filtered"])),
        "residual": float(np.sqrt(np.mean(np.square(out["residual"])))),
        "residual_filtered": float(np.sqrt(np.mean(np.square(out["residual_filtered"])))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=10, help="dampers in the family")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--first", type=int, default=0, help="first damper index")
    parser.add_argument("--columns", nargs="+", default=list(COLUMNS), choices=COLUMNS,
                        help="which fits (default all three)")  # fmt: skip
    parser.add_argument("--truth", action="store_true",
                        help="no fits: what the noise-free generating force scores")  # fmt: skip
    parser.add_argument("--no-write", dest="write", action="store_false",
                        help="print only, leave benchmarks/results alone")  # fmt: skip
    args = parser.parse_args()
    started = time.perf_counter()
    base = load_parameters(TAB1)
    family = draw_family(base, args.first + args.n, args.seed)[args.first :]
    rows = []
    for d in family:
        sim = Simulator({"accumulator_reference": d["reading"]})
        clean = {}
        traces, skipped = synthesize(d["truth"], PLAN, noise=0.01, displacement_noise=2e-6,
                                     force_offset=5.0, cycles=3, sample_rate=SAMPLE_RATE,
                                     seed=1000 * args.seed + d["index"], simulator=sim,
                                     rig=RIG, clean=clean)  # fmt: skip
        within = {r.name for r in traces}
        d["delta_runs"] = [
            r for r in PLAN.runs if r.peak_velocity >= DELTA_VELOCITY - 1e-12 and r.name in within
        ]
        d["true_peaks"] = true_peaks(sim, d["truth"], d["delta_runs"])
        if args.truth:
            score_ = truth_scores(traces, clean)
            print(f"damper {d['index']} truth: HF ratio {score_['hf']:.3f}, through the filter "
                  f"{score_['hf_filtered']:.3f}; residual / noise {score_['residual']:.3f}, "
                  f"through the filter {score_['residual_filtered']:.3f}", flush=True)  # fmt: skip
            continue
        for row in fit_damper(d, traces, clean, base, args.columns):
            rows.append(row)
            print(f"damper {d['index']} {row['column']}: {row.get('reading', '?')}, success "
                  f"{row['success']}, {row['wall']:.0f} s, δ reb {fmt(row.get('reb', math.nan))}"
                  f" %, HF filtered {fmt(row.get('hf_filtered', math.nan))} (truth "
                  f"{fmt(row.get('hf_truth_filtered', math.nan))}), unfiltered "
                  f"{fmt(row.get('hf', math.nan))}, residual/noise filtered "
                  f"{fmt(row.get('noise_ratio_filtered', math.nan))}, as fitted "
                  f"{fmt(row.get('noise_ratio', math.nan))} ({len(skipped)} runs skipped)"
                  f"{'; ' + row['candidates'] if 'candidates' in row else ''}",
                  flush=True)  # fmt: skip
        write(rows, args, started)
    if not args.truth:
        print(write(rows, args, started))


if __name__ == "__main__":
    main()
