"""The Radau IIA tableaux satisfy their order conditions; the tolerance reaches C."""

from __future__ import annotations

import numpy as np
import pytest

from fdident.integrate.radau import (
    RADAU2,
    RADAU3,
    RADAU3_ESTIMATE,
    RADAU3_GAMMA0,
    TOLERANCE,
    c_defines,
    transformation,
)


@pytest.mark.parametrize("tableau", [RADAU2, RADAU3], ids=["2 stages", "3 stages"])
def test_the_tableau_has_order_2s_minus_1_and_stage_order_s(tableau):
    a, c, s = tableau.matrix(), np.array(tableau.c), tableau.stages
    b = a[-1]  # stiffly accurate: the weights are the last row
    assert c[-1] == 1.0 and tableau.order == 2 * s - 1
    for k in range(1, 2 * s):  # B(2s-1): the quadrature is exact for degree 2s - 2
        assert b @ c ** (k - 1) == pytest.approx(1.0 / k, rel=1e-14), k
    for k in range(1, s + 1):  # C(s): every stage is exact for degree s - 1
        np.testing.assert_allclose(a @ c ** (k - 1), c**k / k, rtol=1e-14, atol=1e-16)
    # Not order 2s: the next quadrature condition fails.
    assert b @ c ** (2 * s - 1) != pytest.approx(1.0 / (2 * s), rel=1e-6)


def test_the_c_defines_carry_the_nodes_and_tolerance_exactly():
    defines = dict(line.split()[1:] for line in c_defines(RADAU3).splitlines())
    assert float(defines["TOLERANCE"]) == TOLERANCE == 1e-10
    assert defines["NSTAGES"] == "3" and "NSTAGES" not in c_defines(RADAU2)
    assert [float(defines[f"STAGE_C{i + 1}"]) for i in range(3)] == list(RADAU3.c)


def test_the_radau5_estimate_is_an_embedded_order_3_difference():
    """γ₀ is 1/(the real eigenvalue of A⁻¹); h·f(t₀) + Σ d_i·Z_i vanishes where the stage
    increments Z = A·h·F are exact, for f of degree ≤ 2, and not for degree 3 (so the
    estimate is O(h⁴), the error of an embedded order-3 solution)."""
    a, c = RADAU3.matrix(), np.array(RADAU3.c)
    eigenvalues = np.linalg.eigvals(np.linalg.inv(a))
    real = eigenvalues[np.abs(eigenvalues.imag) < 1e-12].real
    assert real.size == 1 and RADAU3_GAMMA0 == pytest.approx(1.0 / real[0], rel=1e-14)
    d = np.array(RADAU3_ESTIMATE)
    for k in range(4):  # f(t) = t^k on [0, 1]: Z_i = c_i^(k+1) / (k+1), f(0) = [k == 0]
        combination = float(k == 0) + d @ (c ** (k + 1) / (k + 1))
        if k < 3:
            assert combination == pytest.approx(0.0, abs=1e-14), k
        else:
            assert abs(combination) > 1e-3


def test_the_transformation_splits_the_stage_system_into_a_real_and_a_complex_one():
    t, t_inverse, block = transformation()
    inverse = np.linalg.inv(RADAU3.matrix())
    np.testing.assert_allclose(t @ t_inverse, np.eye(3), atol=1e-13)
    np.testing.assert_allclose(t @ block @ t_inverse, inverse, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(block[0, 1:])) < 1e-12 and np.max(np.abs(block[1:, 0])) < 1e-12
    values = np.linalg.eigvals(block[1:, 1:])
    assert block[0, 0] == pytest.approx(1.0 / RADAU3_GAMMA0, rel=1e-13)
    assert np.all(np.abs(values.imag) > 1.0)  # the complex pair of A⁻¹
