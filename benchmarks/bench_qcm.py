"""Wall time of the paper's quarter-car study: 3 roads x 3 speeds x 1 seed x 2 dampers, 300 m.

Run: ``.venv/bin/python benchmarks/bench_qcm.py`` (serial, then 2 local workers).
Uses configs/paper_tab1.yaml when present, else ParameterSet.default().
"""

from __future__ import annotations

import time
from pathlib import Path

from fdident.parameters import ParameterSet, load_parameters
from fdident.ride.config import load_quarter_car
from fdident.ride.study import StudySettings, run_study

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def main() -> None:
    tab1 = CONFIGS / "paper_tab1.yaml"
    params = load_parameters(tab1) if tab1.exists() else ParameterSet.default()
    quarter_car = load_quarter_car(CONFIGS / "qcm_tab2.yaml")
    settings = StudySettings(seeds=(0,), distance=300.0)
    results = {}
    for workers in (1, 2):
        started = time.perf_counter()
        results[workers] = run_study(params, settings, quarter_car, workers=workers)
        elapsed = time.perf_counter() - started
        cases = len(results[workers].rows)
        print(f"workers={workers}: {cases} cases in {elapsed:.1f} s ({elapsed / cases:.2f} s/case)")
    same = results[1].table.iloc[:, 3:].equals(results[2].table.iloc[:, 3:])
    print(f"serial and 2-worker tables identical: {same}")
    columns = ["road", "speed [m/s]", "delta_body_acceleration_rms [%]",
               "delta_dynamic_tyre_force_rms [%]"]  # fmt: skip
    print(results[1].table[columns].to_string(index=False))


if __name__ == "__main__":
    main()
