"""The generated element functions with their common subexpressions merged, and the prefix and
inline helpers of their generated C."""

from __future__ import annotations

import ctypes
import ctypes.util

import casadi as ca
import numpy as np
import pytest

from fdident.integrate.build import c_compiler, shared_library
from fdident.integrate.elements import FAST_POW, generated_c, merged, sine_element, sine_input
from fdident.model.damper import DamperModel
from fdident.parameters import ParameterSet


def test_merged_functions_compute_the_same_values_in_fewer_operations():
    model = DamperModel({"variant": "fd"})
    params = ParameterSet.default()
    x = model.initial_state(params)
    rng = np.random.default_rng(3)
    for original, fewer in zip(sine_element(model, 2), merged(sine_element(model, 2)), strict=True):
        assert fewer.name() == original.name()
        assert fewer.n_instructions() < original.n_instructions()
        for _ in range(5):
            stages = np.concatenate([x, x]) * (1.0 + 0.01 * rng.standard_normal(2 * x.size))
            u = sine_input(0.02, 6.0, rng.uniform(), 0.5 / 400)
            args = [stages, x, u, params.vector(), 0.5 / 400]
            for a, b in zip(original.call(args), fewer.call(args), strict=True):
                assert np.array_equal(np.asarray(a), np.asarray(b))  # to the last bit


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
