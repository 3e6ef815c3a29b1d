"""The compiled sine tests' Newton work (fdident.compiled): held LU factors and the previous
cycle's memory of the first guess's error. Their results against tight CVODES are checked in
tests/test_simulate.py (the same runs, the same tolerances as before)."""

from __future__ import annotations

import pytest

from fdident.plan import SineRun
from fdident.simulate import SimulationSettings, Simulator

WORK = ("newton_iterations", "simplified_iterations")


def newton_work(sine_map, run: SineRun, x0, p, cycles: int) -> dict:
    """Newton steps (with a new dG/dX, with held factors) of ``cycles`` cycles from x0 (the
    peaks never count as settled: steady tolerance 0)."""
    before = dict(sine_map.stats)
    out = sine_map.run([run.amplitude], [run.frequency], x0, p, 400, cycles, 0.0)
    assert out.cycles[0] == cycles and out.residual[0] <= 1e-10
    return {key: sine_map.stats[key] - before[key] for key in WORK}


@pytest.mark.parametrize("run", [SineRun(12.0, 0.5), SineRun(1.0, 0.15)], ids=str)
def test_sine_elements_take_few_new_jacobians_and_less_work_once_periodic(tab1, run):
    """Before, every element took a new dG/dX and 1.2 Newton steps (about 960 steps with a new
    dG/dX per cycle of 800 elements, the same in every cycle). Now most elements are solved with
    held factors, and from the third cycle the guess corrected by the last cycle's error needs
    at most 0.7 of the first cycle's steps (measured: 0.3 to 0.6)."""
    sim = Simulator(settings=SimulationSettings(threads=1))
    x0 = sim.model.initial_state(tab1)[:, None]
    p = tab1.vector()
    one = newton_work(sim._sine_map, run, x0, p, 1)
    two = newton_work(sim._sine_map, run, x0, p, 2)
    four = newton_work(sim._sine_map, run, x0, p, 4)
    elements = 4 * 400 * sim.settings.elements_per_point
    assert four["newton_iterations"] < 0.5 * elements  # measured 0.34 at 12 Hz / 0.5 m/s
    assert four["simplified_iterations"] > four["newton_iterations"]
    first = sum(one.values())
    later = (sum(four.values()) - sum(two.values())) / 2  # cycles 3 and 4, each
    assert later < 0.7 * first
