"""Wall time and accuracy of the paper's quarter-car study: 3 roads x 3 speeds x 2 dampers, 300 m.

Run: ``.venv/bin/python benchmarks/bench_qcm.py [--no-reference]``.

Side by side in one process, on the same 18 cases: the compiled Radau IIA integrator
(``solver.method: radau``, the default; serial and on 2 threads) and CVODES at the
configured 1e-6/1e-8 (``solver.method: cvodes``, the integrator before it). Accuracy is
measured against CVODES at 1e-10/1e-12 (independent of the Radau code): the largest relative
error of the ride metrics per case, and the largest error of the FD-vs-conventional
reductions (Eqs. 26/28) in %-points. Cases whose reference itself is not converged (E-F at
10 m/s, where the car rides on its end stops and nearby trajectories part) are reported
separately. Uses configs/paper_tab1.yaml when present, else ParameterSet.default().
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fdident.parameters import ParameterSet, load_parameters
from fdident.ride.config import load_quarter_car
from fdident.ride.study import StudySettings, run_study

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
METRICS = (
    "body_acceleration_rms [m/s^2]",
    "body_acceleration_wk_rms [m/s^2]",
    "body_acceleration_peak [m/s^2]",
    "dynamic_tyre_force_rms [N]",
    "dynamic_tyre_force_peak [N]",
    "suspension_travel_rms [m]",
    "suspension_travel_peak [m]",
)


def solver(config, **changes):
    return replace(config, solver=replace(config.solver, **changes))


def errors(table, reference, rows):
    """Largest relative metric error and largest reduction error [%-points] over ``rows``."""
    metric = max(
        float(np.max(np.abs(table[f"{d}_{m}"][rows] / reference[f"{d}_{m}"][rows] - 1)))
        for d in ("fd", "conventional")
        for m in METRICS
    )
    deltas = [c for c in table.columns if c.startswith("delta_")]
    delta = float(np.max(np.abs(table[deltas][rows].to_numpy() - reference[deltas][rows])))
    return metric, delta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-reference", action="store_true", help="skip the 1e-10 CVODES run")
    args = parser.parse_args()
    tab1 = CONFIGS / "paper_tab1.yaml"
    params = load_parameters(tab1) if tab1.exists() else ParameterSet.default()
    quarter_car = load_quarter_car(CONFIGS / "qcm_tab2.yaml")
    settings = StudySettings(seeds=(0,), distance=300.0)
    cvodes = solver(quarter_car, method="cvodes")
    runs = {  # label: (config, workers)
        "radau, serial": (quarter_car, 1),
        "radau, 2 threads": (quarter_car, 2),
        "cvodes 1e-6/1e-8, serial": (cvodes, 1),
    }
    run_study(params, replace(settings, distance=1.0), quarter_car, workers=1)  # compile, import
    results, walls = {}, {}
    for label, (config, workers) in runs.items():
        started = time.perf_counter()
        results[label] = run_study(params, settings, config, workers=workers)
        walls[label] = time.perf_counter() - started
    reference = None
    if not args.no_reference:
        tight = solver(cvodes, relative_tolerance=1e-10, absolute_tolerance=1e-12, max_steps=10**6)
        started = time.perf_counter()
        reference = run_study(params, settings, tight, workers=1).table
        walls["reference: cvodes 1e-10/1e-12"] = time.perf_counter() - started
    base = walls["cvodes 1e-6/1e-8, serial"]
    print("| method | wall [s] | per case [s] | speed-up vs CVODES | max metric error | "
          "max reduction error [%-pt] | same, E-F 10 m/s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for label, wall in walls.items():
        cells = [label, f"{wall:.2f}", f"{wall / 18:.3f}", f"{base / wall:.1f}x"]
        if reference is not None and label in results:
            table = results[label].table
            calm = ~((table["road"] == "E-F") & (table["speed [m/s]"] == 10.0)).to_numpy()
            metric, delta = errors(table, reference, calm)
            _, delta_chaotic = errors(table, reference, ~calm)
            cells += [f"{metric:.1e}", f"{delta:.4f}", f"{delta_chaotic:.1f}"]
        else:
            cells += ["", "", ""]
        print("| " + " | ".join(cells) + " |")
    same = results["radau, serial"].table.equals(results["radau, 2 threads"].table)
    print(f"serial and 2-thread tables identical: {same}")
    columns = ["road", "speed [m/s]", "delta_body_acceleration_rms [%]",
               "delta_dynamic_tyre_force_rms [%]"]  # fmt: skip
    print(results["radau, serial"].table[columns].to_string(index=False))


if __name__ == "__main__":
    main()
