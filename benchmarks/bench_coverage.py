"""Coverage of the fit's 95 % intervals on a family of seeded synthetic dampers.

Run (quick check, then the full benchmark)::

    .venv/bin/python benchmarks/bench_coverage.py --n 6
    .venv/bin/python benchmarks/bench_coverage.py --n 20 --bootstrap 30

Family: ``--n`` dampers (default 20) around ``configs/paper_fig9_fit.yaml``; damper i has
each of FREE = [g_PVR, p_PVR_crack, A_PVO, A_CO, A_FDmax, p_max] times exp(U(−ln 1.3,
ln 1.3)) (``fdident.synth.perturbed``, seed ``--seed`` + i).

Data per damper (synthetic, not measured): the plan [2, 6, 12] Hz × [0.05, 0.15, 0.5] m/s
(9 runs, ``--plan small``: [2, 12] Hz × [0.15, 0.5] m/s), 2 cycles sampled at 1 kHz, the
motion simulated at 10 kHz (``fdident.synth``), generated with the model option
``smoothing`` = ``--smoothing`` MPa (default 0.05; the fit uses its default 0.001): a
stand-in for a model-form difference between the damper and the model. On the noise-free
force: per run a force noise σ_F = f × the run's peak |force| with f log-uniform in
[0.3 %, 3 %] (10× between runs), a displacement noise of ``--xnoise`` m (default 5 µm; the
velocity is the central difference of the noisy displacement, as the rig computes it) and a
force offset uniform in ±5 N. ``--smoothing 0.001`` gives data without the model-form
stand-in.

Fits: from each free parameter 30 % off the truth (alternately up and down):

- ``before``: the fit as it was (``FitSettings(noise_weights=False)``: unweighted, one noise
  level for all runs) and its Wald interval ``s²(J_PᵀJ_P)⁻¹`` — today's interval;
- ``after``: the default fit (per-run noise weights) with every interval it reports
  (``FitResult.intervals``: method -> parameter -> (low, high));
- ``--bootstrap B``: B run-resampled refits of the default fit (``fdident.identify.bootstrap``),
  percentile intervals;
- ``--profile``: profile-likelihood intervals of the default fit (``fdident profile``, every
  free parameter; about 4 minutes a damper).

Diagnostics (the fits' settings): ``--elements N`` Radau elements per sample, ``--cutoff``
the input conditioning (``auto``, a cutoff in Hz, 0 for none).

Per method: coverage (share of the 95 % intervals holding the truth, over dampers ×
parameters) and the median width relative to the ``before`` Wald interval of the same
parameter; also on the subset where that Wald interval holds the truth ("where Wald
covers"). Output: printed, ``benchmarks/results/coverage.md`` and ``coverage.csv`` (one row
per damper, method and parameter).

Targets: the default (``ci95`` of the default fit) holds >= 93 % (goal 95 %); where the
Wald interval already holds the truth, the default is at most 3× wider (median).

The fits are the expensive part: ``--save DIR`` keeps, per damper, what the interval
methods need of the default fit (``fdident.identify.misfit.FitArrays`` with its run weights,
(J_PᵀWJ_P)⁺, s²,
the scaled-to-physical conversion, the truth: ``damper_NN.npz``) and its row
(``damper_NN.json``); ``--evaluate DIR`` computes every interval of the default fits again
from those by today's code, without refitting (seconds), and says to what precision it
reproduces the fits' own intervals; ``--candidates`` adds variants of the model-form
intervals (:func:`candidates`). The unweighted fit's intervals are not saved: the
"unweighted" rows of a method defined differently since the fit are left out. A fit saved
without its run weights (before they were saved) has no ``equal-weight-bias`` (``ci95`` is
then ``floor-bias``). ``--first I`` starts the family at damper I (the same dampers as the
first run's I, I+1, …: the damper's seed is ``--seed`` + its index), to add dampers to a
saved family.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import math
import os
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fdident.identify import FitSettings, fit
from fdident.identify.uncertainty import covariance_methods, t_quantile
from fdident.parallel import parse_scheduler, run_tasks
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.rig import Traces
from fdident.simulate import Simulator
from fdident.synth import perturbed, synthesize

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "configs" / "paper_fig9_fit.yaml"
OUT = ROOT / "benchmarks" / "results"
FREE = ["g_PVR", "p_PVR_crack", "A_PVO", "A_CO", "A_FDmax", "p_max"]
PLANS = {
    "example": ([2.0, 6.0, 12.0], [0.05, 0.15, 0.5]),
    "small": ([2.0, 12.0], [0.15, 0.5]),
}
NOISE_RANGE = (0.003, 0.03)  # per-run force noise / peak force, log-uniform (10x)


def off_start(truth, free, factor=0.3):
    """Each free parameter 30 % off the truth, alternately up and down."""
    return truth.replace(
        **{k: truth[k] * (1 + factor if i % 2 else 1 - factor) for i, k in enumerate(free)}
    )


def make_data(truth, plan: TestPlan, smoothing: float, xnoise: float, seed: int) -> Traces:
    """Noise-free runs of the generating model, then per-run force noise, displacement noise
    and force offsets (module text)."""
    clean, skipped = synthesize(truth, plan, noise=0.0, displacement_noise=0.0, cycles=2,
                                sample_rate=1000.0, seed=seed,
                                simulator=Simulator({"smoothing": smoothing}))  # fmt: skip
    if skipped:
        raise RuntimeError(f"runs beyond the stroke: {skipped}")
    rng = np.random.default_rng(10_000 + seed)
    runs, levels = [], {}
    for run in clean:
        share = math.exp(rng.uniform(*np.log(NOISE_RANGE)))
        sigma = share * float(np.max(np.abs(run.force)))
        force = run.force + rng.normal(0.0, sigma, run.force.size) + rng.uniform(-5.0, 5.0)
        x = run.displacement + rng.normal(0.0, xnoise, run.force.size)
        runs.append(replace(run, force=force, displacement=x, velocity=np.gradient(x, run.time)))
        levels[run.name] = sigma
    return Traces(tuple(runs), name=plan.name, metadata={"synthetic": True, "noise_N": levels})


def coverage_task(task: dict) -> dict:
    """One damper: data, the fits and every interval (picklable in and out)."""
    t0 = time.perf_counter()
    truth = task["truth"]
    traces = make_data(truth, task["plan"], task["smoothing"], task["xnoise"], task["seed"])
    start = off_start(truth, FREE)
    row = {"damper": task["index"], "intervals": {}, "values": {}, "walls": {}, "notes": []}
    t1 = time.perf_counter()
    before = fit(traces, start, FREE, FitSettings(noise_weights=False, **task["settings"]))
    row["walls"]["before"] = time.perf_counter() - t1
    row["success_before"] = bool(before.success)
    row["intervals"]["wald (before)"] = dict(before.intervals["wald"])  # today's interval
    row["values"]["wald (before)"] = {k: before.parameters[k] for k in FREE}
    for method, intervals in before.intervals.items():  # the robust covariances, unweighted
        if method != "wald":
            row["intervals"][f"unweighted {method}"] = dict(intervals)
            row["values"][f"unweighted {method}"] = row["values"]["wald (before)"]
    row["adequate_before"] = bool(before.adequacy.adequate)
    row["ratio_before"] = float(before.adequacy.ratio)
    if task["after"]:
        t1 = time.perf_counter()
        after = fit(traces, start, FREE, FitSettings(**task["settings"]))
        row["walls"]["after"] = time.perf_counter() - t1
        row["success_after"] = bool(after.success)
        row["adequate_after"] = bool(after.adequacy.adequate)
        row["ratio_after"] = float(after.adequacy.ratio)
        values = {k: after.parameters[k] for k in FREE}
        for method, intervals in after.intervals.items():
            row["intervals"][method] = dict(intervals)
            row["values"][method] = values
        row["intervals"]["default (ci95)"] = dict(after.ci95)
        row["values"]["default (ci95)"] = values
        row["default_method"] = after.interval_method
        if task.get("save"):
            save_fit(Path(task["save"]), task["index"], after, truth)
        if task["bootstrap"]:
            from fdident.identify.bootstrap import bootstrap

            t1 = time.perf_counter()
            boot = bootstrap(after, traces, task["bootstrap"], seed=task["seed"], workers=1)
            row["walls"]["bootstrap"] = time.perf_counter() - t1
            row["intervals"]["bootstrap (runs)"] = boot.percentile_intervals()
            row["values"]["bootstrap (runs)"] = values
            row["notes"].append(f"bootstrap {boot.converged}/{boot.replicates} converged")
        if task["profile"]:
            from fdident.identify.profile import profile_likelihood

            t1 = time.perf_counter()
            ends = {}
            for profile in profile_likelihood(traces, after, FREE):
                low, high = profile.interval()
                ends[profile.name] = (-math.inf if low is None else low,
                                      math.inf if high is None else high)  # fmt: skip
            row["walls"]["profile"] = time.perf_counter() - t1
            row["intervals"]["profile"] = ends
            row["values"]["profile"] = values
    row["truth"] = {k: truth[k] for k in FREE}
    row["wall"] = time.perf_counter() - t0
    row["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return row


def save_fit(folder: Path, index: int, result, truth) -> None:
    """What the interval methods need of the default fit (``--save``): the arrays
    (:class:`fdident.identify.misfit.FitArrays`), (J_PᵀWJ_P)⁺, s², the undetermined
    parameters and the scaled-to-physical conversion."""
    folder.mkdir(parents=True, exist_ok=True)
    u = result.uncertainty
    inverse = u.methods["wald"].covariance_theta / u.residual_variance
    undetermined = np.array([k in u.undetermined for k in result.free])
    values = np.array([result.parameters[k] for k in result.free])
    coordinates = result.covariances["wald"]["coordinates"]
    logs = np.array([coordinates[k] == "log" for k in result.free])
    se = u.methods["wald"].std_error_theta
    # dp/dθ: the value for a log-scaled θ, else the affine scale (SE [SI] / SE [θ])
    errors = result.interval_std_error["wald"]
    parts = enumerate(zip(result.free, values, logs, strict=True))
    slope = np.array([v if lg else errors[k] / se[i] for i, (k, v, lg) in parts])
    u.arrays.save(folder / f"damper_{index:02d}.npz", inverse=np.nan_to_num(inverse),
                  s2=u.residual_variance, dof=u.dof, undetermined=undetermined, values=values,
                  slope=slope, logs=logs, free=np.array(result.free),
                  truth=np.array([truth[k] for k in result.free]))  # fmt: skip


def physical_intervals(cov, saved: dict) -> dict[str, tuple[float, float]]:
    """95 % intervals [SI] of one covariance, as FitResult gives them (symmetric in θ)."""
    t = t_quantile(cov.dof)
    out = {}
    for i, k in enumerate(saved["free"]):
        se = float(cov.std_error_theta[i]) if np.isfinite(cov.covariance_theta[i, i]) else math.nan
        value = float(saved["values"][i])
        shift = 0.0 if cov.shift is None else float(cov.shift[i])
        if saved["logs"][i]:
            value *= math.exp(shift) if math.isfinite(shift) else 1.0
            spread = math.exp(min(t * se, 700.0)) if math.isfinite(se) else math.inf
            out[str(k)] = (value / spread, value * spread)
        else:
            value += float(saved["slope"][i]) * shift if math.isfinite(shift) else 0.0
            half = t * float(saved["slope"][i]) * se
            out[str(k)] = (value - half, value + half)
    return out


def candidates(arrays, saved: dict, row: dict | None = None) -> dict:
    """Variants of the model-form intervals (``--candidates``): the envelope's bins per
    cycle K and significance z, the factor c on the bound, a sign per sample, the
    combination with the standard error, and the statistical part (Wald or the run
    jackknife floored by Wald); the floor and the bound in quadrature with factors 1-1.5; a
    smooth discrepancy (H cycle harmonics per run, :func:`smooth_bound`); and, where the
    saved fit has its run weights, the bias-bound interval centred on a reweighted estimate
    (one Gauss-Newton step): every run alike ("equal") or each run by 1/(σ² + c·ē²), its
    noise and c times its systematic envelope's mean square ("misfit-weighted c")."""
    from fdident.identify import misfit
    from fdident.identify.uncertainty import Covariance

    inverse, s2, dof = saved["inverse"], float(saved["s2"]), int(saved["dof"])
    wald = s2 * inverse
    t = t_quantile(dof)
    out = {}
    methods, _ = covariance_methods(arrays, s2, dof, inverse, saved["undetermined"])
    floor = methods.get("jackknife-floor")
    for per_cycle in (8, 16, 32, 64):
        for significance in (0.0, 2.0):
            envelope = misfit.systematic_envelope(arrays, per_cycle, significance)
            bound = misfit.bias_bound(arrays, inverse, envelope)
            for c in (1.0, 1.25, 1.5, 2.0):
                label = f"bias K={per_cycle} z={significance:g} wald+{c:g}x"
                out[label] = Covariance(label, misfit.widened(wald, c * bound, t), dof)
            if floor is not None:
                cov = np.nan_to_num(floor.covariance_theta)
                label = f"bias K={per_cycle} z={significance:g} floor+1x"
                out[label] = Covariance(label, misfit.widened(cov, bound, t), dof)
                label = f"bias K={per_cycle} z={significance:g} floor quadrature"
                out[label] = Covariance(label, misfit.widened(cov, bound, t, "quadrature"),
                                        dof)  # fmt: skip
            bound = misfit.bias_bound(arrays, inverse, envelope, per_sample=True)
            for c in (1.0, 1.5):
                label = f"bias K={per_cycle} z={significance:g} per sample wald+{c:g}x"
                out[label] = Covariance(label, misfit.widened(wald, c * bound, t), dof)
    bound = misfit.bias_bound(arrays, inverse, misfit.systematic_envelope(arrays))
    if floor is not None:
        cov, t_floor = np.nan_to_num(floor.covariance_theta), t_quantile(floor.dof)
        for c in (1.0, 1.1, 1.2, 1.3, 1.4, 1.5):
            label = f"floor quadrature {c:g}x"
            out[label] = Covariance(label, misfit.quadrature_interval(cov, bound, t_floor, c),
                                    floor.dof)  # fmt: skip
    for harmonics in (2, 4, 8, 16):
        smooth = smooth_bound(arrays, inverse, harmonics)
        for c in (1.0, 1.5):
            label = f"smooth H={harmonics} wald+{c:g}x"
            out[label] = Covariance(label, misfit.widened(wald, c * smooth, t), dof)
    if arrays.weights is not None:
        noise, misfit2 = run_noise_and_misfit(arrays)
        per_row = {"equal": 1.0 / np.asarray(arrays.weights)[arrays.runs]}
        for c in (1.0, 4.0):
            per_row[f"misfit-weighted {c:g}"] = 1.0 / np.sqrt(noise + c * misfit2)
        for name, factor in per_row.items():
            step = reweighted(arrays, factor, dof)
            bound = misfit.bias_bound(step.arrays, step.inverse,
                                      misfit.systematic_envelope(step.arrays))  # fmt: skip
            for c in (1.25, 1.5, 1.75):
                label = f"{name} centre wald+{c:g}x"
                cov = misfit.widened(np.nan_to_num(step.s2 * step.inverse), c * bound, t)
                out[label] = Covariance(label, cov, dof, shift=step.shift)
    if floor is not None:
        out.update(width_candidates(arrays, saved, floor, bound, row))
    return out


def width_candidates(arrays, saved: dict, floor, bound: np.ndarray, row: dict | None) -> dict:
    """Intervals meant to be wide only for the parameters the misfit moves (``--candidates``;
    pooled over seeds by ``benchmarks/bench_width.py``), each beside ``floor`` (the run
    jackknife floored at Wald) and ``bound`` (the bias bound):

    - ``contrast``: the weighting contrast d = θ_w − θ_u (the weighted fit against the
      equal-weight estimate one Gauss-Newton step away, :func:`weighting_contrast`) as the
      bias term, √((t·se)² + (k·d)²) with the jackknife floor's or Wald's se; ``fq where
      contrast z>z``: floor-quadrature where |d| exceeds z noise standard errors of the
      difference, the floor alone elsewhere; ``contrast (misfit-weighted)`` and ``contrast
      (run-normalised)``: d against the step to each run weighted by 1/√(σ² + ē²) (its noise
      and its systematic envelope's mean square) or by 1/(its residual's RMS);
    - ``random field``: δ a zero-mean Gaussian field over the phase per run, its variance
      per bin the systematic envelope and its correlation length the cycle-averaged
      residual's (:func:`random_field_sd`): √((t·se_floor)² + (k·1.96·sd_i)²);
    - ``unweighted-refit centre`` (with the fit's row: the unweighted fit, a second solve):
      centred on that estimate, Wald's t·se ⊕ c·bound."""
    from fdident.identify import misfit
    from fdident.identify.uncertainty import Covariance

    inverse, s2, dof = saved["inverse"], float(saved["s2"]), int(saved["dof"])
    wald = np.nan_to_num(s2 * inverse)
    cov, t, t_floor = np.nan_to_num(floor.covariance_theta), t_quantile(dof), t_quantile(floor.dof)
    out = {}

    def add(label, covariance, groups, shift=None):
        out[label] = Covariance(label, covariance, groups, shift=shift)

    contrast = weighting_contrast(arrays, inverse, dof)
    if contrast is not None:
        d, sd = contrast
        for k in (1.0, 2.0, 3.0):
            add(f"contrast floor+{k:g}·abs(d) quadrature",
                misfit.widened(cov, k * np.abs(d), t_floor, "quadrature"), floor.dof)  # fmt: skip
            add(f"contrast wald+{k:g}·abs(d) quadrature",
                misfit.widened(wald, k * np.abs(d), t, "quadrature"), dof)  # fmt: skip
        for z in (2.0, 3.0):
            extra = np.where(np.abs(d) > z * sd, misfit.QUADRATURE * bound, 0.0)
            add(f"fq where contrast z>{z:g}", misfit.widened(cov, extra, t_floor, "quadrature"),
                floor.dof)  # fmt: skip
    if arrays.weights is not None:  # contrasts against two more weightings (no noise test)
        noise, misfit2 = run_noise_and_misfit(arrays)
        w = np.asarray(arrays.weights, dtype=float)[arrays.runs]
        rms = np.zeros(arrays.runs.size)
        for run in np.unique(arrays.runs):
            rows = arrays.runs == run
            rms[rows] = np.sqrt(np.mean((arrays.residual[rows] / w[rows]) ** 2))
        others = {"misfit-weighted": 1.0 / np.sqrt(noise + misfit2), "run-normalised": 1.0 / rms}
        for name, factor in others.items():
            d = -reweighted(arrays, factor, dof).shift
            for k in (1.0, 3.0):
                half = k * np.abs(d)
                add(f"contrast ({name}) floor+{k:g}·abs(d) quadrature",
                    misfit.widened(cov, half, t_floor, "quadrature"), floor.dof)  # fmt: skip
                add(f"contrast ({name}) wald+{k:g}·abs(d) quadrature",
                    misfit.widened(wald, half, t, "quadrature"), dof)  # fmt: skip
    sd_field, _ = random_field_sd(arrays, inverse)
    for k in (1.0, 2.0, 3.0, 4.0):
        add(f"random field floor+{k:g}x quadrature",
            misfit.widened(cov, k * 1.96 * sd_field, t_floor, "quadrature"), floor.dof)  # fmt: skip
    if row is not None and "wald (before)" in row["values"]:
        shift = np.array([theta_of(row["values"]["wald (before)"][str(k)], saved, i)
                          for i, k in enumerate(saved["free"])])  # fmt: skip
        for c in (0.3, 1.0, 1.2):
            add(f"unweighted-refit centre wald+{c:g}x bound quadrature",
                misfit.widened(wald, c * bound, t, "quadrature"), dof, shift)  # fmt: skip
    return out


def theta_of(value: float, saved: dict, i: int) -> float:
    """A physical value of parameter i in the fit's scaled θ, relative to the fitted value."""
    fitted = float(saved["values"][i])
    if saved["logs"][i]:
        return math.log(value / fitted) if value > 0 and fitted > 0 else math.nan
    return (value - fitted) / float(saved["slope"][i])


def weighting_contrast(arrays, inverse, dof: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The Hausman-style contrast of two weightings: d = θ_w − θ_u, θ_u the equal-weight
    estimate one Gauss-Newton step from the weighted optimum
    (:func:`fdident.identify.misfit.equal_weight`; ``inverse`` the fit's (J_PᵀWJ_P)⁺), and
    its standard error under no discrepancy, √(Σ_t (G_w − G_u)_it² σ_t²) with σ_t² each
    run's noise (pooled within fine phase bins, weighted units) and G_u = (J_uᵀJ_u)⁺J_uᵀ/w
    acting on the weighted residual (None without the run weights)."""
    from fdident.identify import misfit

    step = misfit.equal_weight(arrays, dof)
    if step is None:
        return None
    w = np.asarray(arrays.weights, dtype=float)[arrays.runs]
    difference = (
        np.nan_to_num(inverse) @ arrays.jac.T - step.inverse @ (arrays.jac / w[:, None] ** 2).T
    )
    noise, _ = run_noise_and_misfit(arrays)
    return -step.shift, np.sqrt((difference**2) @ noise)


def random_field_sd(arrays, inverse) -> tuple[np.ndarray, float]:
    """The standard deviation of each parameter's shift G·δ when δ is a zero-mean Gaussian
    field over the phase, independent between runs, with Var δ_t = e_t² (the systematic
    envelope) and correlation exp(−Δφ²/2ℓ²) within a run: √diag(G K Gᵀ); ℓ per run the lag
    (cycles) at which the autocorrelation of the cycle-averaged residual falls below 1/e,
    the lag-1 value standing for the variance (lag 0 holds the noise too). Also the median
    ℓ over the runs."""
    from fdident.identify import misfit

    g = misfit.gain(arrays, np.nan_to_num(inverse))
    e = misfit.systematic_envelope(arrays).row_values()
    variance, lengths = np.zeros(g.shape[0]), []
    for run in np.unique(arrays.runs):
        rows = np.flatnonzero(arrays.runs == run)
        phase, r = arrays.phase[rows], arrays.residual[rows]
        n_fine = max(8, int(phase.size / max(float(np.ptp(phase)), 1e-9)))
        fine = np.minimum((np.mod(phase, 1.0) * n_fine).astype(int), n_fine - 1)
        count = np.bincount(fine, minlength=n_fine).astype(float)
        mean = np.bincount(fine, r, minlength=n_fine) / np.maximum(count, 1)
        mean -= mean.mean()
        acf = np.real(np.fft.ifft(np.abs(np.fft.fft(mean)) ** 2)) / n_fine
        rho = acf / (acf[1] if acf[1] > 0 else max(acf[0], 1e-300))
        below = np.flatnonzero(rho[1 : n_fine // 2] < math.exp(-1))
        length = max(((below[0] + 1) if below.size else n_fine // 2) / n_fine, 1e-3)
        lengths.append(length)
        lag = phase[:, None] - phase[None, :]
        kernel = np.exp(-0.5 * (lag / length) ** 2) * np.outer(e[rows], e[rows])
        variance += np.einsum("it,ts,is->i", g[:, rows], kernel, g[:, rows])
    return np.sqrt(variance), float(np.median(lengths))


def reweighted(arrays, factor: np.ndarray, dof: int):
    """:func:`fdident.identify.misfit.equal_weight` with each row's weight multiplied by
    ``factor`` instead of divided by its run's weight (a weight per run)."""
    from fdident.identify import misfit

    runs = np.unique(arrays.runs)
    per_run = np.array([factor[arrays.runs == r][0] for r in runs])
    scaled = misfit.FitArrays(arrays.jac, arrays.residual, arrays.runs, arrays.phase,
                              1.0 / per_run)  # fmt: skip
    return misfit.equal_weight(scaled, dof)


def run_noise_and_misfit(arrays) -> tuple[np.ndarray, np.ndarray]:
    """Per row, its run's noise variance σ² (the pooled spread within fine phase bins) and
    the mean square of its run's systematic envelope (weighted units)."""
    from fdident.identify import misfit

    e2 = misfit.systematic_envelope(arrays).row_values() ** 2
    noise, mean_e2 = np.zeros(arrays.runs.size), np.zeros(arrays.runs.size)
    for run in np.unique(arrays.runs):
        rows = arrays.runs == run
        phase, r = arrays.phase[rows], arrays.residual[rows]
        n_fine = max(8, int(phase.size / max(float(np.ptp(phase)), 1e-9)))
        fine = np.minimum((np.mod(phase, 1.0) * n_fine).astype(int), n_fine - 1)
        count = np.bincount(fine, minlength=n_fine).astype(float)
        mean = np.bincount(fine, r, minlength=n_fine) / np.maximum(count, 1)
        squares = np.bincount(fine, (r - mean[fine]) ** 2, minlength=n_fine)
        used = count >= 2
        noise[rows] = float(np.sum(squares[used])) / max(float(np.sum(count[used] - 1)), 1.0)
        mean_e2[rows] = float(np.mean(e2[rows]))
    return noise, mean_e2


def smooth_bound(arrays, inverse, harmonics: int) -> np.ndarray:
    """The smooth-discrepancy bound: δ per run a sum of ``harmonics`` cycle harmonics whose
    energy is the run's systematic envelope's (Σ_t e_t²); the worst |g_iᵀδ| is then, by
    Cauchy-Schwarz, Σ_run √E_run·‖Q_runᵀ g_i‖ (Q an orthonormal basis of the harmonics)."""
    from fdident.identify import misfit

    g = misfit.gain(arrays, inverse)
    e2 = misfit.systematic_envelope(arrays).row_values() ** 2
    out = np.zeros(g.shape[0])
    for run in np.unique(arrays.runs):
        rows = np.flatnonzero(arrays.runs == run)
        k = np.arange(1, harmonics + 1)
        angle = 2 * np.pi * np.outer(arrays.phase[rows], k)
        basis = np.column_stack([np.cos(angle), np.sin(angle)])
        q, _ = np.linalg.qr(basis - basis.mean(axis=0))
        out += np.sqrt(float(np.sum(e2[rows]))) * np.linalg.norm(g[:, rows] @ q, axis=1)
    return out


def evaluate_saved(folder: Path, with_candidates: bool) -> list[dict]:
    """The rows of a ``--save`` run with every interval method of the default fit computed
    again from its saved arrays by today's code (no refit); ``reproduced``: the largest
    relative difference to the intervals the fit itself reported, over the methods both
    have."""
    from types import SimpleNamespace

    from fdident.identify.misfit import FitArrays
    from fdident.identify.result import choose_method

    rows = []
    for path in sorted(folder.glob("damper_*.json")):
        row = json.loads(path.read_text())
        if not path.with_suffix(".npz").exists():
            continue
        arrays, saved = FitArrays.load(path.with_suffix(".npz"))
        methods, _ = covariance_methods(arrays, float(saved["s2"]), int(saved["dof"]),
                                        saved["inverse"], saved["undetermined"])  # fmt: skip
        if with_candidates:
            methods.update(candidates(arrays, saved, row))
        values = {str(k): float(v) for k, v in zip(saved["free"], saved["values"], strict=True)}
        differences: dict[str, float] = {}
        row["intervals"].pop("default (ci95)", None)
        for method, cov in methods.items():
            intervals = physical_intervals(cov, saved)
            if method in row["intervals"]:
                old = row["intervals"][method]
                differences[method] = max((abs(a - b) / max(abs(b), 1e-300) for k in FREE
                                           for a, b in zip(intervals[k], old[k], strict=True)
                                           if math.isfinite(b)), default=0.0)  # fmt: skip
            row["intervals"][method] = intervals
            row["values"][method] = values
        chosen = choose_method(SimpleNamespace(adequate=row["adequate_after"]),
                               row["intervals"], methods)  # fmt: skip
        row["intervals"]["default (ci95)"] = row["intervals"][chosen]
        row["values"]["default (ci95)"] = values
        row["default_method"] = chosen
        row["reproduced"] = differences
        for method, difference in differences.items():  # the unweighted fit's: not saved
            if difference > 1e-9:
                row["intervals"].pop(f"unweighted {method}", None)
        rows.append(row)
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Per method: coverage, median width / Wald width, and both where Wald covers."""
    methods = []
    for r in rows:
        methods += [m for m in r["intervals"] if m not in methods]
    out = []
    for method in methods:
        held, ratio, held_w, ratio_w, n = 0, [], 0, [], 0
        for r in rows:
            if method not in r["intervals"]:
                continue
            wald = r["intervals"]["wald (before)"]
            for k in FREE:
                low, high = r["intervals"][method][k]
                truth = r["truth"][k]
                inside = low <= truth <= high
                w_low, w_high = wald[k]
                width = (high - low) / (w_high - w_low) if w_high > w_low else math.nan
                n += 1
                held += inside
                ratio.append(width)
                if w_low <= truth <= w_high:
                    held_w += inside
                    ratio_w.append(width)
        out.append({
            "method": method, "n": n, "held": held, "coverage": held / n if n else math.nan,
            "median_width": float(np.nanmedian(ratio)) if ratio else math.nan,
            "wald_covers_n": len(ratio_w), "wald_covers_held": held_w,
            "median_width_where_wald_covers":
                float(np.nanmedian(ratio_w)) if ratio_w else math.nan,
        })  # fmt: skip
    return out


def per_parameter(rows: list[dict], method: str) -> dict[str, str]:
    out = {}
    for k in FREE:
        cells = [r for r in rows if method in r["intervals"]]
        held = sum(r["intervals"][method][k][0] <= r["truth"][k] <= r["intervals"][method][k][1]
                   for r in cells)  # fmt: skip
        out[k] = f"{held}/{len(cells)}"
    return out


def z_scores(rows: list[dict], method: str) -> list[float]:
    """(fitted − truth) / half-width × 1.96 of each interval (|z| <= 1.96 holds the truth)."""
    out = []
    for r in rows:
        if method not in r["intervals"]:
            continue
        for k in FREE:
            low, high = r["intervals"][method][k]
            value = r["values"][method][k]
            half = (high - low) / 2
            out.append(1.96 * (value - r["truth"][k]) / half if half > 0 else math.inf)
    return out


def write_outputs(rows, args, started) -> str:
    OUT.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    wall = f"wall {time.perf_counter() - started:.0f} s"
    if args.evaluate:  # the fits' run: its load as each damper finished, its fits' walls
        loads = [r["load"] for r in rows if "load" in r]
        load = float(np.mean(loads)) if loads else math.nan
        worst: dict[str, float] = {}
        for r in rows:
            for method, difference in r["reproduced"].items():
                worst[method] = max(worst.get(method, 0.0), difference)
        same = [m for m, d in worst.items() if d <= 1e-9]
        changed = [m for m, d in worst.items() if d > 1e-9]
        wall = (f"fits {sum(r['wall'] for r in rows):.0f} s; intervals re-evaluated from the "
                f"saved fits ({Path(args.evaluate).name}) by today's code: the fits' own "
                f"intervals reproduced to {max((worst[m] for m in same), default=0.0):.0e} "
                f"(relative) for {', '.join(same) or 'none'}"
                + (f"; defined differently since the fits: {', '.join(changed)}"
                   if changed else ""))  # fmt: skip
    lines = [
        "# Coverage of the 95 % intervals (benchmarks/bench_coverage.py)",
        "",
        f"Synthetic data (not measured): {len(rows)} dampers around paper_fig9_fit.yaml, seed "
        f"{args.seed}; plan {args.plan} ({len(PLANS[args.plan][0]) * len(PLANS[args.plan][1])} "
        f"runs), 2 cycles at 1 kHz simulated at 10 kHz, per-run force noise "
        f"{100 * NOISE_RANGE[0]:g}-{100 * NOISE_RANGE[1]:g} % of the peak (log-uniform), "
        f"displacement noise {1e6 * args.xnoise:g} µm, offsets ±5 N, generating smoothing "
        f"{args.smoothing:g} MPa (the fit's: 0.001 MPa). Start 30 % off. Free: "
        f"{', '.join(FREE)}. Date {dt.datetime.now():%Y-%m-%d %H:%M}; machine "
        f"{platform.node() or '?'} ({os.cpu_count()} cores, load {load:.1f}); {wall}.",
        "",
        "| interval method | held / intervals | coverage | median width / Wald (before) "
        "| where Wald covers: held | median width / Wald there |",
        "|---|---|---|---|---|---|",
    ]
    for s in summary:
        lines.append(
            f"| {s['method']} | {s['held']}/{s['n']} | {100 * s['coverage']:.0f} % | "
            f"{s['median_width']:.2f} | {s['wald_covers_held']}/{s['wald_covers_n']} | "
            f"{s['median_width_where_wald_covers']:.2f} |"
        )
    lines += ["", "Per parameter (held / dampers):", "",
              "| method | " + " | ".join(FREE) + " |", "|---|" + "---|" * len(FREE)]  # fmt: skip
    for s in summary:
        cells = per_parameter(rows, s["method"])
        lines.append(f"| {s['method']} | " + " | ".join(cells[k] for k in FREE) + " |")
    lines += ["", "Per damper:", "",
              "| # | converged before / after | adequate before / after | residual / noise "
              "before / after | default method | |z| max (Wald before) | wall [s] |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        z = [abs(v) for v in z_scores([r], "wald (before)")]
        walls = ", ".join(f"{k} {v:.0f}" for k, v in r["walls"].items())
        lines.append(
            f"| {r['damper']} | {r.get('success_before')} / {r.get('success_after', '-')} | "
            f"{r.get('adequate_before')} / {r.get('adequate_after', '-')} | "
            f"{r['ratio_before']:.2f} / {r.get('ratio_after', math.nan):.2f} | "
            f"{r.get('default_method', '-')} | {max(z):.1f} | {walls} |"
        )
    notes = [f"- #{r['damper']}: {n}" for r in rows for n in r["notes"]]
    if notes:
        lines += ["", *notes]
    text = "\n".join(lines) + "\n"
    (OUT / args.md).write_text(text)
    with open(OUT / args.csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["damper", "method", "parameter", "truth", "fitted", "low", "high", "held"])
        for r in rows:
            for method, intervals in r["intervals"].items():
                for k in FREE:
                    low, high = intervals[k]
                    w.writerow([r["damper"], method, k, f"{r['truth'][k]:.6g}",
                                f"{r['values'][method][k]:.6g}", f"{low:.6g}", f"{high:.6g}",
                                int(low <= r["truth"][k] <= high)])  # fmt: skip
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20, help="dampers (default 20)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--first", type=int, default=0, help="first damper's index (default 0)")
    ap.add_argument("--plan", choices=sorted(PLANS), default="example")
    ap.add_argument("--smoothing", type=float, default=0.05, help="generating smoothing [MPa]")
    ap.add_argument("--xnoise", type=float, default=5e-6, help="displacement noise [m]")
    ap.add_argument("--before-only", action="store_true", help="today's Wald interval only")
    ap.add_argument("--bootstrap", type=int, default=0, help="run-resampled refits per damper")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scheduler", help="local (Dask LocalCluster) or tcp://host:port")
    ap.add_argument("--cutoff", help="the fits' input_cutoff (auto, Hz or 0)")
    ap.add_argument("--profile", action="store_true", help="profile-likelihood intervals too")
    ap.add_argument("--elements", type=int, default=2, help="fit's Radau elements per sample")
    ap.add_argument("--save", help="folder: each default fit's arrays (npz) and row (json)")
    ap.add_argument("--evaluate", help="folder of --save: the intervals again, no refit")
    ap.add_argument(
        "--candidates",
        action="store_true",
        help="with --evaluate: variants of the model-form intervals too",
    )
    ap.add_argument("--md", default="coverage.md")
    ap.add_argument("--csv", default="coverage.csv")
    args = ap.parse_args()
    settings = {"elements_per_sample": args.elements}
    if args.cutoff is not None:
        settings["input_cutoff"] = args.cutoff if args.cutoff == "auto" else float(args.cutoff)
    started = time.perf_counter()
    if args.evaluate:
        folder = Path(args.evaluate)
        for key, value in json.loads((folder / "settings.json").read_text()).items():
            if key in ("seed", "plan", "smoothing", "xnoise", "n"):
                setattr(args, key, value)
        print(write_outputs(evaluate_saved(folder, args.candidates), args, started))
        return
    if args.save:
        Path(args.save).mkdir(parents=True, exist_ok=True)
        (Path(args.save) / "settings.json").write_text(json.dumps(vars(args), indent=1))
    base = load_parameters(TRUTH)
    plan = TestPlan.grid(*PLANS[args.plan], name=args.plan)
    tasks = [
        {"index": i, "truth": perturbed(base, FREE, seed=args.seed + i, factor=1.3), "plan": plan,
         "smoothing": args.smoothing, "xnoise": args.xnoise, "seed": args.seed + i,
         "after": not args.before_only, "bootstrap": args.bootstrap, "profile": args.profile,
         "settings": settings, "save": args.save}
        for i in range(args.first, args.first + args.n)
    ]  # fmt: skip
    finished: dict[int, dict] = {}

    def report(done, total, index, row):
        finished[index] = row
        if args.save:
            (Path(args.save) / f"damper_{row['damper']:02d}.json").write_text(json.dumps(row))
        z = z_scores([row], "wald (before)")
        print(f"[{done}/{total}] damper {row['damper']}: {row['wall']:.0f} s, Wald |z| max "
              f"{max(abs(v) for v in z):.1f} [{time.perf_counter() - started:.0f} s]",
              flush=True)  # fmt: skip
        write_outputs([finished[i] for i in sorted(finished)], args, started)

    run_tasks(coverage_task, tasks, workers=args.workers,
              scheduler=parse_scheduler(args.scheduler), progress=report)  # fmt: skip
    print(write_outputs([finished[i] for i in sorted(finished)], args, started))


if __name__ == "__main__":
    main()
