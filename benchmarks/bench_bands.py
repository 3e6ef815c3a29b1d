"""Prediction bands on the example fit: delta method against sampled parameter sets.

Run::

    nice .venv/bin/python benchmarks/bench_bands.py [--samples 200] [--fitted out/fit/fitted.yaml]

Fits the bundled example set (synthetic, generated from ``configs/paper_fig9_fit.yaml``)
as ``make demo`` does (six free, from 30 % off, ``configs/fit.yaml``) unless ``--fitted``
names a fitted.yaml of it, then propagates the fit's uncertainty to the steady-state falloff
(peak rebound and compression force on [1, 2, 4, 6, 8, 12] Hz × [0.05, 0.15, 0.5] m/s,
within the stroke) for the ``ci95`` method and for Wald, by the delta method (2n + 1
plans) and by ``--samples`` parameter sets drawn from the covariance (multivariate t). For
each: the band's median and largest half-width [% of the peak], the ratio of the sampled to
the delta half-width (median, 5-95 % of the peaks), and how many of the truth's peaks lie
inside. Output: ``benchmarks/results/bands.md``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from fdident.bands import propagate, read_uncertainty
from fdident.parameters import load_parameters
from fdident.plan import TestPlan
from fdident.simulate import Simulator

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
FALLOFF = TestPlan.grid([1.0, 2.0, 4.0, 6.0, 8.0, 12.0], [0.05, 0.15, 0.5], name="falloff")


def example_fit(folder: Path) -> Path:
    from fdident.cli import main
    from fdident.demo import EXAMPLE, FREE, START

    code = main(["fit", str(EXAMPLE), "--params", str(START), "--free", ",".join(FREE),
                 "--config", str(ROOT / "configs" / "fit.yaml"), "--out", str(folder),
                 "--quiet"])  # fmt: skip
    if code != 0:
        raise SystemExit(f"the example fit failed ({code})")
    return folder / "fitted.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--fitted", type=Path, help="a fitted.yaml of the example set")
    args = ap.parse_args()
    started = time.perf_counter()
    path = args.fitted or example_fit(Path(tempfile.mkdtemp()) / "fit")
    fitted = load_parameters(path)
    truth = load_parameters(ROOT / "configs" / "paper_fig9_fit.yaml")
    simulator = Simulator()
    kept = [run for run in FALLOFF.runs if run.amplitude <= 0.045]
    plan = TestPlan("falloff", tuple(kept))

    def falloff(parameters):
        runs = simulator.run_plan(parameters, plan)
        return np.array([[e.result.peak_rebound_force, e.result.peak_compression_force]
                         for e in runs]).ravel()  # fmt: skip

    expected = falloff(truth)
    ci95, _ = read_uncertainty(path)
    lines = [
        "# Prediction bands: delta method vs sampled parameter sets (benchmarks/bench_bands.py)",
        "",
        f"Example fit ({path.name}; synthetic example set, six free from 30 % off), falloff of "
        f"{len(kept)} steady-state sines (rebound and compression peaks, {2 * len(kept)} "
        f"values). Sampled: {args.samples} parameter sets (multivariate t). Date "
        f"{dt.datetime.now():%Y-%m-%d %H:%M}; machine {platform.node() or '?'} "
        f"({os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}).",
        "",
        "| method | propagation | evaluations | wall [s] | median half-width [%] | largest "
        "[%] | sampled / delta half-width: median (5-95 %) | truth's peaks inside |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method in dict.fromkeys([ci95.method, "wald"]):
        u, _ = read_uncertainty(path, method)
        bands = {}
        for propagation in ("delta", "sampled"):
            t0 = time.perf_counter()
            band = propagate(falloff, fitted, u, propagation, samples=args.samples, seed=3)
            wall = time.perf_counter() - t0
            bands[propagation] = band
            relative = 100 * band.half_width / np.abs(band.centre)
            inside = int(np.sum((band.low <= expected) & (expected <= band.high)))
            ratio = ""
            if propagation == "sampled":
                use = bands["delta"].half_width > 1e-6 * np.abs(band.centre)
                r = band.half_width[use] / bands["delta"].half_width[use]
                ratio = (f"{np.median(r):.3f} ({np.quantile(r, 0.05):.3f}-"
                         f"{np.quantile(r, 0.95):.3f})")  # fmt: skip
            lines.append(f"| {method}{' (ci95)' if method == ci95.method else ''} | "
                         f"{propagation} | {band.evaluations} | {wall:.1f} | "
                         f"{np.median(relative):.3f} | {np.max(relative):.3f} | {ratio} | "
                         f"{inside}/{expected.size} |")  # fmt: skip
            print(lines[-1], flush=True)
    # The sampling error alone: ln p is exactly linear in the coordinates, so there the two
    # propagations differ only by the Monte Carlo error of the sampled quantiles.
    names = ci95.names

    def logs(parameters):
        return np.log([parameters[n] for n in names])

    delta = propagate(logs, fitted, ci95).half_width
    lines += ["", f"Sampling error alone ({ci95.method}, ln p of the {len(names)} free "
              "parameters, exactly linear in the coordinates): sampled / delta half-width, "
              "median (range), same seed:", ""]  # fmt: skip
    for samples in (args.samples, 10 * args.samples):
        r = propagate(logs, fitted, ci95, "sampled", samples=samples, seed=3).half_width / delta
        lines.append(f"- {samples} samples: {np.median(r):.3f} ({r.min():.3f}-{r.max():.3f})")
    lines += ["", f"Wall {time.perf_counter() - started:.0f} s in all.", ""]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "bands.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
