"""Radau IIA tableaux and the convergence test every Radau element of the damper meets.

Radau IIA with s stages has order 2s − 1 and is L-stable; its last node is c_s = 1, so an
element's end state is its last stage (stiffly accurate). The stage equations of an element
of length h from x_in are

    Q(X_i) − Q(x_in) = h·Σ_j a_ij·b(X_j, t_in + c_j·h),   i = 1..s,

in the conservation form dQ/dt = b of the model's balances (``fdident.integrate.elements``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tableau:
    """A Radau IIA Butcher tableau: nodes c and coefficients A (weights b = last row of A)."""

    stages: int
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]

    @property
    def order(self) -> int:
        return 2 * self.stages - 1

    def matrix(self) -> np.ndarray:
        return np.array(self.a)

    def c_defines(self) -> str:
        """The nodes as C #defines (``STAGE_C1`` ..), written exactly (repr round-trips)."""
        return "".join(f"#define STAGE_C{i + 1} {c!r}\n" for i, c in enumerate(self.c))


#: Radau IIA, 2 stages, order 3: c = (1/3, 1).
RADAU2 = Tableau(2, (1.0 / 3.0, 1.0), ((5.0 / 12.0, -1.0 / 12.0), (3.0 / 4.0, 1.0 / 4.0)))

_S6 = math.sqrt(6.0)
#: Radau IIA, 3 stages, order 5: c = ((4 − √6)/10, (4 + √6)/10, 1) (Hairer & Wanner IV.5).
RADAU3 = Tableau(
    3,
    ((4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0),
    (
        ((88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0, (-2.0 + 3.0 * _S6) / 225.0),
        ((296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0, (-2.0 - 3.0 * _S6) / 225.0),
        ((16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0),
    ),
)

_U1 = 30.0 / (6.0 + 81.0 ** (1.0 / 3.0) - 9.0 ** (1.0 / 3.0))
#: RADAU5's embedded estimate for RADAU3 (Hairer & Wanner IV.8, Eqs. 8.19–8.20, and their
#: radau5.f): with Z_i = X_i − x_in the stage increments and J = ∂f/∂x at x_in,
#:
#:     err = (I − γ₀hJ)⁻¹·γ₀·(h·f(x_in) + Σ_i d_i·Z_i),
#:
#: γ₀ = 1/λ, λ the real eigenvalue of A⁻¹, d = (−(13 + 7√6)/3, (−13 + 7√6)/3, −1/3). It is the
#: difference of an embedded order-3 solution (weights γ₀ at the node 0 and b̂ at the stages)
#: from the order-5 one, O(h⁴); the factor (I − γ₀hJ)⁻¹ keeps it bounded on stiff components.
RADAU3_GAMMA0 = 1.0 / _U1
RADAU3_ESTIMATE = (-(13.0 + 7.0 * _S6) / 3.0, (-13.0 + 7.0 * _S6) / 3.0, -1.0 / 3.0)


def transformation(table: Tableau = RADAU3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, T⁻¹, Λ) with Λ = T⁻¹·A⁻¹·T block diagonal: for 3 stages its real eigenvalue and a
    2 × 2 block of the complex pair (Hairer & Wanner IV.8), so that the simplified Newton
    system I − hA⊗J of the stages splits into one real and one (real 2n × 2n) complex system."""
    inverse = np.linalg.inv(table.matrix())
    values, vectors = np.linalg.eig(inverse)
    real = int(np.argmin(np.abs(values.imag)))
    pair = int(np.argmax(values.imag))
    t = np.column_stack([vectors[:, real].real, vectors[:, pair].real, vectors[:, pair].imag])
    t_inverse = np.linalg.inv(t)
    return t, t_inverse, t_inverse @ inverse @ t


def transformation_defines(table: Tableau = RADAU3) -> str:
    """T (``RADAU_T<i><j>``), T⁻¹ (``RADAU_TI<i><j>``) and Λ (``RADAU_L<i><j>``) as C #defines."""
    names = ("RADAU_T", "RADAU_TI", "RADAU_L")
    return "".join(f"#define {name}{i + 1}{j + 1} {float(m[i, j])!r}\n"
                   for name, m in zip(names, transformation(table), strict=True)
                   for i in range(3) for j in range(3))  # fmt: skip


#: Radau IIA tableaux by their number of stages.
TABLEAUX = {2: RADAU2, 3: RADAU3}

#: A damper element is converged when its largest stage residual max|G| is at most this, in
#: the scaled state units [MPa, cm³]: the fit's sample map, the compiled simulation and the
#: test design all use it (passed to C as ``TOLERANCE``).
TOLERANCE = 1e-10


def c_defines(tableau: Tableau = RADAU2) -> str:
    """#defines of the damper's element solver: its tolerance, stages and the tableau's nodes."""
    stages = "" if tableau is RADAU2 else f"#define NSTAGES {tableau.stages}\n"
    extra = transformation_defines(tableau) if tableau.stages == 3 else ""
    return f"#define TOLERANCE {TOLERANCE!r}\n{stages}" + tableau.c_defines() + extra


def tableau(stages: int) -> Tableau:
    """The Radau IIA tableau of ``stages`` (2 or 3) stages."""
    if stages not in TABLEAUX:
        raise ValueError(f"Radau IIA with {stages} stages: only 2 and 3 are provided")
    return TABLEAUX[stages]
