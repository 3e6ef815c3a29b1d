"""RADAU5's transformed Newton systems of radau_element.h (3 stages) against numpy: the real
system E1 = L11/h A - B and the complex one E2 = (L22 + i L32)/h A - B, factored in full or
with the rows x_i' = x_(i+m) of a second-order system eliminated (SECOND_ORDER_ROWS = m)."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from fdident.integrate.build import c_compiler, shared_library
from fdident.integrate.radau import RADAU3, transformation, transformation_defines

NX = 8
WRAPPER = """
#include "radau_element.h"

FDIDENT_EXPORT int solve_systems(const double *M3, const double *J3, double h, double *w1,
                                 double *w2r, double *w2i) {
  static Element el;
  memset(&el, 0, sizeof el);
  memcpy(el.M3, M3, sizeof el.M3);
  memcpy(el.J3, J3, sizeof el.J3);
  transformed_factor(&el, h);
  if (!el.e_valid) return 0;
  transformed_real_solve(&el, w1);
  transformed_complex_solve(&el, w2r, w2i);
  filter_estimate(&el, w1, h); /* E1^-1 again, divided by h */
  return 1;
}
"""


def systems(rows: int, tmp_path, monkeypatch):
    if c_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    defines = (f"#define NX {NX}\n#define NSTAGES 3\n#define NS {3 * NX}\n"
               f"#define SECOND_ORDER_ROWS {rows}\n{RADAU3.c_defines()}"
               f"{transformation_defines()}")  # fmt: skip
    library = shared_library(
        f"transformed_{rows}", {"systems.c": defines + WRAPPER}, ("radau_element.h",)
    )
    solve = ctypes.CDLL(str(library)).solve_systems
    pointer = ctypes.POINTER(ctypes.c_double)
    solve.argtypes = [pointer, pointer, ctypes.c_double, pointer, pointer, pointer]

    def run(a, b, h, w1, w2):
        args = [np.asfortranarray(a).ravel(order="F"), np.asfortranarray(b).ravel(order="F")]
        out = [np.array(w1, dtype=float), np.array(w2.real), np.array(w2.imag)]
        ok = solve(*[v.ctypes.data_as(pointer) for v in args], h,
                   *[v.ctypes.data_as(pointer) for v in out])  # fmt: skip
        assert ok == 1
        return out[0], out[1] + 1j * out[2]

    return run


def second_order_matrices(rng, m=2):
    """A, B with rows i < m those of z' = v (A: identity rows, B: identity rows shifted by m)."""
    a = np.eye(NX) + 0.3 * rng.standard_normal((NX, NX))
    b = 40.0 * rng.standard_normal((NX, NX))
    a[:m], b[:m] = np.eye(NX)[:m], np.eye(NX)[m : 2 * m]
    return a, b


def expected(a, b, h, w1, w2):
    _, _, lam = transformation(RADAU3)
    e1 = lam[0, 0] / h * a - b
    e2 = (lam[1, 1] + 1j * lam[2, 1]) / h * a - b
    x1 = np.linalg.solve(e1, w1)
    return np.linalg.solve(e1, x1) / h, np.linalg.solve(e2, w2)


@pytest.mark.parametrize("rows", [0, 2])
def test_the_transformed_systems_solve_as_the_full_ones(rows, tmp_path, monkeypatch):
    """The solves of E1 and E2 (and the estimate's filter, E1⁻¹·e/h) equal numpy's of the
    full 8 × 8 systems, whether the two position rows are eliminated or not."""
    run = systems(rows, tmp_path, monkeypatch)
    rng = np.random.default_rng(7)
    for h in (1e-3, 3e-5):
        a, b = second_order_matrices(rng)
        w1 = rng.standard_normal(NX)
        w2 = rng.standard_normal(NX) + 1j * rng.standard_normal(NX)
        x1, x2 = run(a, b, h, w1, w2)
        y1, y2 = expected(a, b, h, w1, w2)
        np.testing.assert_allclose(x1, y1, rtol=1e-9, atol=1e-12 * np.abs(y1).max())
        np.testing.assert_allclose(x2, y2, rtol=1e-9, atol=1e-12 * np.abs(y2).max())


def test_the_elimination_assumes_the_second_order_rows(tmp_path, monkeypatch):
    """With the rows eliminated, a B whose first row is not that of z1' = v1 is solved
    wrongly (the reduction trusts SECOND_ORDER_ROWS): the full systems still solve it, so the
    test above would fail if the elimination used rows it does not check."""
    rng = np.random.default_rng(8)
    a, b = second_order_matrices(rng)
    b[0, 5] = 30.0  # z1' = v1 + 30 p: not a second-order row
    w1 = rng.standard_normal(NX)
    w2 = rng.standard_normal(NX) + 1j * rng.standard_normal(NX)
    y1, y2 = expected(a, b, 1e-3, w1, w2)
    x1, x2 = systems(0, tmp_path, monkeypatch)(a, b, 1e-3, w1, w2)
    np.testing.assert_allclose(x2, y2, rtol=1e-9, atol=1e-12 * np.abs(y2).max())
    x1, x2 = systems(2, tmp_path, monkeypatch)(a, b, 1e-3, w1, w2)
    assert np.abs(x2 - y2).max() > 1e-3 * np.abs(y2).max()
