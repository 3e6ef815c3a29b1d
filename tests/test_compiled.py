"""The compiled sine tests' Newton work (fdident.compiled): held LU factors and the previous
cycle's memory of the first guess's error. Their results against tight CVODES are checked in
tests/test_simulate.py (the same runs, the same tolerances as before)."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from fdident.compiled import _pointer, unrolled_lu
from fdident.integrate.build import c_compiler, shared_library
from fdident.integrate.elements import sine_input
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


def test_tabulated_phases_are_the_sine_at_each_elements_start_and_stage_times(tab1):
    """The C driver's table (sine_phases) holds sin and cos of 2π·τ at each element's start
    τ₀ = e·h and stage times τ₀ + c_i·h, formed in the order of operations of
    fdident.integrate.elements.sine_input: the element input is then the sine the element
    evaluated itself before, to the last bit."""
    sim = Simulator(settings=SimulationSettings(threads=1))
    sine_map, points = sim._sine_map, 400
    table = sine_map.phases(points)
    elements = points * sim.settings.elements_per_point
    assert table.shape == (elements, 6)
    h = 1.0 / elements
    for e in (0, 1, 2, 399, 400, 555, elements - 1):
        tau0 = float(e) * h
        amplitude, frequency = 0.013, 7.0
        u = sine_input(amplitude, frequency, tau0, h)
        speed = 2 * np.pi * frequency * amplitude
        expected = []
        for tau in (tau0, tau0 + (1.0 / 3.0) * h, tau0 + h):
            expected += [math.sin(2 * np.pi * tau), math.cos(2 * np.pi * tau)]
        assert np.array_equal(table[e], expected)
        assert u[0] == frequency
        assert np.array_equal(u[1::2], amplitude * table[e, 0::2])
        assert np.array_equal(u[2::2], speed * table[e, 1::2])


def test_sine_tests_from_tabulated_or_computed_phases_are_the_same_to_the_last_bit(tab1):
    """sine_runs with the table of phases and with none (each element's phases computed as it
    is taken, as refined elements are): the same states, cycles and residuals."""
    sim = Simulator(settings=SimulationSettings(threads=1))
    sine_map, points = sim._sine_map, 400
    lib, x0 = sine_map._lib, sim.model.initial_state(tab1)
    p = np.ascontiguousarray(tab1.vector(), dtype=float)
    runs = []
    for phases in (sine_map.phases(points), None):
        out = np.empty((points + 1, sim.model.n_states))
        cycles, change, residual = np.zeros(1, dtype=np.intc), np.empty(1), np.empty(1)
        stats = np.zeros(5, dtype=np.int64)
        status = lib.sine_runs(
            ctypes.c_int(1), _pointer(np.array([0.02])), _pointer(np.array([6.0])),
            _pointer(np.ascontiguousarray(x0)), _pointer(p), ctypes.c_int(points),
            ctypes.c_int(3), ctypes.c_double(0.0), ctypes.c_double(1e-6), ctypes.c_double(1e-8),
            ctypes.c_double(1.0), None if phases is None else _pointer(phases), _pointer(out),
            cycles.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), _pointer(change),
            _pointer(residual), stats.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)),
        )  # fmt: skip
        assert status == 0 and cycles[0] == 3 and residual[0] <= 1e-10
        runs.append((out, stats))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("n", [8, 12])
def test_unrolled_lu_is_the_loops_lu_to_the_last_bit(n, tmp_path, monkeypatch):
    """unrolled_lu(n) (the stage LU of the compiled simulations) against radau_element.h's
    lu_factor_pivots / lu_solve_pivots, whose loops it writes out: the same factors, pivots
    and solutions bit for bit, pivots stored as they are or inverted, with row swaps, zero
    entries, and a singular and a non-finite matrix refused alike."""
    if c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    wrapper = f"""#define NX {n // 2}
#define NS {n}
{unrolled_lu(n)}
#include "radau_element.h"
int loops_factor(double *A, int *piv, int inverse) {{
  return lu_factor_pivots(A, piv, NS, inverse);
}}
void loops_solve(const double *A, const int *piv, double *b, int inverse) {{
  lu_solve_pivots(A, piv, b, NS, inverse);
}}
int unrolled_factor(double *A, int *piv, int inverse) {{ return STAGE_LU_FACTOR(A, piv, inverse); }}
void unrolled_solve(const double *A, const int *piv, double *b, int inverse) {{
  STAGE_LU_SOLVE(A, piv, b, inverse);
}}
"""
    lib = ctypes.CDLL(str(shared_library(f"lu_{n}", {"lu.c": wrapper}, ("radau_element.h",),
                                         extra_flags=c_compiler().strict_flags())))  # fmt: skip
    rng = np.random.default_rng(n)
    matrices = [rng.standard_normal((n, n)) for _ in range(20)]
    sparse = rng.standard_normal((n, n))
    sparse[rng.random((n, n)) < 0.4] = 0.0  # zero entries: the update skips their columns
    np.fill_diagonal(sparse, 1e-3)  # small pivots: rows are swapped
    singular, infinite = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    singular[:, 3] = 0.0
    infinite[2, 0] = np.inf
    int_p = ctypes.POINTER(ctypes.c_int)
    swapped = 0
    for matrix in [*matrices, sparse, singular, infinite]:
        for inverse in (0, 1):
            factors, pivots, solutions = [], [], []
            for factor, solve in ((lib.loops_factor, lib.loops_solve),
                                  (lib.unrolled_factor, lib.unrolled_solve)):  # fmt: skip
                a = np.asfortranarray(matrix.copy())  # column-major, as the element's dG/dX
                piv = np.zeros(n, dtype=np.intc)
                ok = factor(_pointer(a), piv.ctypes.data_as(int_p), ctypes.c_int(inverse))
                b, pointers = np.arange(1.0, n + 1.0), piv.ctypes.data_as(int_p)
                if ok:
                    solve(_pointer(a), pointers, _pointer(b), ctypes.c_int(inverse))
                factors.append((ok, a))
                pivots.append(piv)
                solutions.append(b)
            assert factors[0][0] == factors[1][0]
            if matrix is singular or matrix is infinite:
                assert factors[0][0] == 0
                continue
            assert factors[0][0] == 1
            assert np.array_equal(factors[0][1], factors[1][1])
            assert np.array_equal(pivots[0], pivots[1])
            assert np.array_equal(solutions[0], solutions[1])
            assert np.allclose(matrix @ solutions[0], np.arange(1.0, n + 1.0), atol=1e-6)
            swapped += int(np.any(pivots[0] != np.arange(n)))
    assert swapped > 0


def test_a_records_elements_hold_their_factors_and_remember_the_pre_roll(tab1):
    """A measured record (12 Hz / 0.5 m/s at 1 kHz, one cycle, repeated as its pre-roll)
    by held_newton: each repetition after the first two, its guesses corrected by the cycle
    before, takes fewer than 0.6 Newton steps with a new dG/dX per element (measured 0.5;
    before, every element took new ones, 2.9 steps on average), more steps with held factors
    than with new ones, and less than 0.7 of the work of each of the first two (measured 0.44);
    every sample converged (against CVODES in tests/test_simulate.py)."""
    from fdident.compiled import SampleMap
    from fdident.simulate import cycle_samples, sample_inputs

    f, a = 12.0, 0.5 / (2 * math.pi * 12.0)
    t = np.arange(0.0, 2 / f + 0.5e-3, 1e-3)
    x = a * np.sin(2 * math.pi * f * t)
    model = Simulator().model
    sample_map = SampleMap(model, elements=3)
    inputs, n_cycle = sample_inputs(t, x), cycle_samples(t, f)
    x0, p = model.initial_state(tab1), np.asarray(tab1.vector(), dtype=float)
    work = []
    for cycles in (1, 2, 3):  # pre-roll repetitions (steady tolerance 0: never settled)
        before = dict(sample_map.stats)
        out = sample_map.run(x0, inputs[:, :n_cycle], p, n_cycle, cycles, 0.0)
        assert out.cycles == cycles and np.all(out.residual <= 1e-10)
        assert out.preroll_residual <= 1e-10
        work.append({key: sample_map.stats[key] - before[key] for key in WORK})
    third = {key: work[2][key] - work[1][key] for key in WORK}  # one repetition more
    elements = 3 * n_cycle
    assert third["newton_iterations"] < 0.6 * elements
    assert third["simplified_iterations"] > third["newton_iterations"]
    first = sum(work[0].values()) / 2  # the first repetition and the record, each
    assert sum(third.values()) < 0.7 * first
