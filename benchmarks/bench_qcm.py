"""Wall time and accuracy of the paper's quarter-car study: 3 roads x 3 speeds x 2 dampers, 300 m.

Run: ``.venv/bin/python benchmarks/bench_qcm.py [--no-reference]``.

Side by side in one process, on the same 18 cases: the compiled Radau IIA integrator
(``solver.method: radau``, the default: 3 stages, order 5, at its default tolerance; serial
and on 2 threads), its 2-stage elements (``solver.radau_stages: 2``, order 3, at theirs) and
CVODES at the configured 1e-6/1e-8 (``solver.method: cvodes``, the integrator before it).
Each row gives its wall and CPU time; the load average is printed before and after (the
machine may be shared). ``--ladder 1e-4,1.5e-4`` adds 3-stage rows at those
``radau_tolerance`` values: the accuracy ladder the default tolerance is chosen by. Each
Radau row also gives the integrator's counts (elements, rejected, transformed-Newton
fallbacks, Jacobians, LU factorisations). Accuracy is
measured against CVODES at 1e-10/1e-12 (independent of the Radau code): the largest relative
error of the ride metrics per case, and the largest error of the FD-vs-conventional
reductions (Eqs. 26/28) in %-points. Cases whose reference itself is not converged (E-F at
10 m/s, where the car rides on its end stops and nearby trajectories part) are reported
separately. Uses configs/paper_tab1.yaml when present, else ParameterSet.default().
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fdident.parameters import ParameterSet, load_parameters
from fdident.ride.config import load_quarter_car
from fdident.ride.study import DAMPER_VARIANTS, StudySettings, quarter_car_for, run_study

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
    parser.add_argument(
        "--ladder", default="", help="comma-separated radau_tolerance values of 3-stage rows"
    )
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    tab1 = CONFIGS / "paper_tab1.yaml"
    params = load_parameters(tab1) if tab1.exists() else ParameterSet.default()
    quarter_car = load_quarter_car(CONFIGS / "qcm_tab2.yaml")
    settings = StudySettings(seeds=(0,), distance=300.0)
    cvodes = solver(quarter_car, method="cvodes")
    default = quarter_car.solver
    two_stage = solver(quarter_car, radau_stages=2)
    serial = f"radau {default.radau_stages} stages {default.element_tolerance:g}, serial"
    threads = f"radau {default.radau_stages} stages {default.element_tolerance:g}, 2 threads"
    runs = {  # label: (config, workers)
        serial: (quarter_car, 1),
        threads: (quarter_car, 2),
        f"radau 2 stages {two_stage.solver.element_tolerance:g}, serial": (two_stage, 1),
        "cvodes 1e-6/1e-8, serial": (cvodes, 1),
    }
    for value in filter(None, args.ladder.split(",")):
        runs[f"radau 3 stages {float(value):g}, serial"] = (
            solver(quarter_car, radau_stages=3, radau_tolerance=float(value)),
            1,
        )
    for config, _ in runs.values():  # compile (once per library), import
        if config.solver.method == "radau":
            run_study(params, replace(settings, distance=1.0), config, workers=1)
    results, walls, cpus, counts = {}, {}, {}, {}
    for label, (config, workers) in runs.items():
        radau = config.solver.method == "radau"
        steppers = [quarter_car_for(d, config).stepper() for d in DAMPER_VARIANTS if radau]
        steppers = [s for s in steppers if s is not None]
        before = [dict(s.stats) for s in steppers]
        started, cpu = time.perf_counter(), time.process_time()
        results[label] = run_study(params, settings, config, workers=workers)
        walls[label] = time.perf_counter() - started
        cpus[label] = time.process_time() - cpu
        if steppers:
            counts[label] = {
                key: sum(s.stats[key] - b[key] for s, b in zip(steppers, before, strict=True))
                for key in before[0]
            }
    reference = None
    if not args.no_reference:
        tight = solver(cvodes, relative_tolerance=1e-10, absolute_tolerance=1e-12, max_steps=10**6)
        started, cpu = time.perf_counter(), time.process_time()
        reference = run_study(params, settings, tight, workers=1).table
        walls["reference: cvodes 1e-10/1e-12"] = time.perf_counter() - started
        cpus["reference: cvodes 1e-10/1e-12"] = time.process_time() - cpu
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    base, base_cpu = walls["cvodes 1e-6/1e-8, serial"], cpus["cvodes 1e-6/1e-8, serial"]
    print("| method | wall [s] | CPU [s] | per case [s] | speed-up vs CVODES (wall, CPU) | "
          "max metric error | max reduction error [%-pt] | same, E-F 10 m/s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for label, wall in walls.items():
        cells = [label, f"{wall:.2f}", f"{cpus[label]:.2f}", f"{wall / 18:.3f}",
                 f"{base / wall:.1f}x, {base_cpu / cpus[label]:.1f}x"]  # fmt: skip
        if reference is not None and label in results:
            table = results[label].table
            calm = ~((table["road"] == "E-F") & (table["speed [m/s]"] == 10.0)).to_numpy()
            metric, delta = errors(table, reference, calm)
            _, delta_chaotic = errors(table, reference, ~calm)
            cells += [f"{metric:.1e}", f"{delta:.4f}", f"{delta_chaotic:.1f}"]
        else:
            cells += ["", "", ""]
        print("| " + " | ".join(cells) + " |")
    print("| method | elements | rejected | transformed fallbacks | Jacobians | "
          "LU factorisations | Newton iterations (full, simplified, transformed) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for label, c in counts.items():
        print(f"| {label} | {c['elements']} | {c['rejected_elements']} | "
              f"{c['transformed_fallbacks']} | {c['jacobians']} | {c['factorisations']} | "
              f"{c['newton_iterations']}, {c['simplified_iterations']}, "
              f"{c['transformed_iterations']} |")  # fmt: skip
    same = results[serial].table.equals(results[threads].table)
    print(f"serial and 2-thread tables identical: {same}")
    columns = ["road", "speed [m/s]", "delta_body_acceleration_rms [%]",
               "delta_dynamic_tyre_force_rms [%]"]  # fmt: skip
    print(results[serial].table[columns].to_string(index=False))


if __name__ == "__main__":
    main()
