"""The generated element functions with their common subexpressions merged, and the prefix and
inline helpers of their generated C."""

from __future__ import annotations

import ctypes
import ctypes.util

import casadi as ca
import numpy as np
import pytest

from fdident.integrate.build import c_compiler, shared_library
from fdident.integrate.elements import (
    FAST_POW,
    element_input,
    generated_c,
    merged,
    sine_element,
)
from fdident.integrate.radau import RADAU3_ESTIMATE, RADAU3_GAMMA0, tableau
from fdident.model.damper import DamperModel
from fdident.parameters import ParameterSet


def test_merged_functions_compute_the_same_values_in_fewer_operations():
    model = DamperModel({"variant": "fd"})
    params = ParameterSet.default()
    x = model.initial_state(params)
    rng = np.random.default_rng(3)
    functions = sine_element(model, 2)
    for original, fewer in zip(functions[:2], merged(functions)[:2], strict=True):
        assert fewer.name() == original.name()
        assert fewer.n_instructions() < original.n_instructions()
        for _ in range(5):
            stages = np.concatenate([x, x]) * (1.0 + 0.01 * rng.standard_normal(2 * x.size))
            h = 0.5 / 400
            u = element_input(functions, 0.02, 6.0, rng.uniform(), h, x, params.vector())
            args = [stages, x, u, params.vector(), h]
            for a, b in zip(original.call(args), fewer.call(args), strict=True):
                assert np.array_equal(np.asarray(a), np.asarray(b))  # to the last bit


def _sine_element_evaluating_its_input(model, stages):
    """The sine element as it was before its input was set once per element: G (and the
    estimate) evaluating the sine at the stage times and the storage at the start itself,
    from u = (a, f, τ₀) (the equations of sine_element's docstring)."""
    m, n_x, table = model, model.n_states, tableau(stages)
    stages_, x_in = ca.SX.sym("X", stages * n_x), ca.SX.sym("x_in", n_x)
    u, p, h = ca.SX.sym("u", 3), m.p, ca.SX.sym("h")
    amplitude, frequency, tau0 = u[0], u[1], u[2]

    def displacement(tau):
        omega = 2 * np.pi
        return amplitude * ca.sin(omega * tau), omega * frequency * amplitude * ca.cos(omega * tau)

    dq_dx = ca.jacobian(m.storage(m.state, m.displacement, p), m.displacement)

    def rate(state, xi, vi):
        q_x = ca.substitute(dq_dx, ca.vertcat(m.state, m.displacement), ca.vertcat(state, xi))
        return (m.flux(state, xi, vi, p) + q_x * vi) / frequency

    stage = [stages_[i * n_x : (i + 1) * n_x] for i in range(stages)]
    x0, v0 = displacement(tau0)
    q_in = m.storage(x_in, x0, p)
    scale = ca.jacobian(q_in, x_in)
    stored, rates = [], []
    for i in range(stages):
        xi, vi = displacement(tau0 + table.c[i] * h)
        stored.append(m.storage(stage[i], xi, p))
        rates.append(rate(stage[i], xi, vi))
    a = table.a
    quadrature = [sum(a[i][j] * rates[j] for j in range(stages)) for i in range(stages)]
    g = ca.vertcat(*[ca.solve(scale, stored[i] - q_in - h * quadrature[i]) for i in range(stages)])
    args = [stages_, x_in, u, p, h]
    jacobian = ca.densify(ca.jacobian(g, stages_))
    functions = [ca.Function("radau_g", args, [g]), ca.Function("radau_gj", args, [g, jacobian])]
    if stages == 3:
        d, gamma = RADAU3_ESTIMATE, RADAU3_GAMMA0
        combination = h * rate(x_in, x0, v0) + sum(d[i] * (stored[i] - q_in) for i in range(3))
        filter_ = scale - gamma * h * ca.jacobian(rate(x_in, x0, v0), x_in)
        functions.append(ca.Function("radau_err", args, [ca.solve(filter_, gamma * combination)]))
    return functions


@pytest.mark.parametrize("stages", [2, 3])
def test_an_element_input_set_once_per_element_gives_the_same_element_to_the_last_bit(stages):
    """sine_element takes the sine at its times (sine_input) and the storage at its start and
    its Jacobian's varying entries (radau_in) as input, set once per element by the C driver:
    G, dG/dX and the estimate are those of the element that evaluates them itself at every
    call, bit for bit, in fewer operations."""
    model = DamperModel({"variant": "fd"})
    params = ParameterSet.default()
    p, x = params.vector(), model.initial_state(params)
    rng = np.random.default_rng(5)
    now = merged(sine_element(model, stages))
    before = merged(_sine_element_evaluating_its_input(model, stages))
    assert now[-1].name() == "radau_in"
    for new, old in zip(now[:-1], before, strict=True):
        assert new.n_instructions() < old.n_instructions()
    for _ in range(20):
        stage_states = np.tile(x, stages) * (1.0 + 0.01 * rng.standard_normal(stages * x.size))
        x_in = x * (1.0 + 0.01 * rng.standard_normal(x.size))
        amplitude, frequency, tau0, h = 0.03, rng.uniform(1.0, 15.0), rng.uniform(), 1 / 800
        u = element_input(now, amplitude, frequency, tau0, h, x_in, p, stages)
        for new, old in zip(now[:-1], before, strict=True):
            got = new.call([stage_states, x_in, u, p, h])
            expected = old.call([stage_states, x_in, [amplitude, frequency, tau0], p, h])
            for a, b in zip(got, expected, strict=True):
                assert np.array_equal(np.asarray(a), np.asarray(b))


def test_inline_helpers_give_the_c_librarys_fmin_fmax_to_the_last_bit(tmp_path, monkeypatch):
    """FAST_POW's fmin/fmax and the inline CasADi helpers against the C library's fmin and fmax
    (what the generated C called before), over equal, signed-zero, infinite and NaN arguments."""
    libm_name = ctypes.util.find_library("m")
    if c_compiler() is None or libm_name is None:
        pytest.skip("no C compiler or no C math library to compare with")
    libm = ctypes.CDLL(libm_name)
    for name in ("fmin", "fmax"):
        getattr(libm, name).restype = ctypes.c_double
        getattr(libm, name).argtypes = [ctypes.c_double, ctypes.c_double]
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    outputs = ca.vertcat(ca.fmin(x, y), ca.fmax(x, y), x * x, ca.fmin(ca.fmax(x / y, 0.0), 1.0))
    function = ca.Function("helpers", [x, y], [outputs])
    code = generated_c("helpers", [function], FAST_POW, inline_helpers=True)
    assert "static inline casadi_real casadi_fmin(" in code
    assert "static inline casadi_real casadi_sq(" in code
    wrapper = """
int helpers(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int call(double x, double y, double *out) {
  const casadi_real *arg[2] = {&x, &y};
  casadi_real *res[1] = {out};
  casadi_int iw[16];
  casadi_real w[64];
  return helpers(arg, res, iw, w, 0);
}
"""
    library = ctypes.CDLL(str(shared_library("helpers", {"helpers.c": code + wrapper})))
    library.call.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.POINTER(ctypes.c_double)]
    values = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, np.inf, -np.inf, np.nan]
    out = (ctypes.c_double * 4)()
    for a in values:
        for b in values:
            assert library.call(a, b, out) == 0
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = float(np.float64(a) / np.float64(b))
            clamp = libm.fmin(libm.fmax(ratio, 0.0), 1.0)
            expected = np.array([libm.fmin(a, b), libm.fmax(a, b), a * a, clamp])
            got = np.array(out[:])
            assert np.array_equal(np.isnan(got), np.isnan(expected)), (a, b)
            finite = ~np.isnan(expected)
            assert np.array_equal(np.signbit(got[finite]), np.signbit(expected[finite])), (a, b)
            assert np.array_equal(got[finite], expected[finite]), (a, b)
