"""The sample inputs of a measured record: what the sample maps integrate over one interval;
and the output grid of a sine test's cycle (:func:`unit_cycle`).

A leaf module (numpy only): the fit's sample map (:mod:`fdident.identify.radau`), the
compiled simulation of measured records (:mod:`fdident.compiled`), the CVODES reference
(:mod:`fdident.simulate`) and the test design (:mod:`fdident.design.information`) take the
same rows, and ``sample_input.h`` turns them into the velocity at a Radau element's stage
times in C.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Rows of the sample inputs: x at the interval's midpoint [m], mean velocity Δx/Δt, velocity
#: at the interval's start and end [m/s], Δt [s] (see :func:`sample_inputs`).
INPUTS = ("x_mid", "v_mean", "v_start", "v_end", "dt")


def sample_inputs(time: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The map's inputs (rows :data:`INPUTS`) for the intervals of a record x(t) [s, m].

    Within an interval the displacement is the cubic Hermite interpolant of its end values
    and end velocities (central differences), so the velocity at a stage time is

        v(τ) = v̄·6τ(1 − τ) + v₀·(1 − 4τ + 3τ²) + v₁·(3τ² − 2τ),   v̄ = Δx/Δt,

    and integrates to Δx exactly (:func:`hermite_velocity`, ``sample_input.h``). Holding v̄
    over the interval instead delays the velocity by half a sample: measured on records
    sampled at 10 kHz and fitted at 1 kHz that bias was 3.6 % in g_PVR (docs/model.md).
    """
    time, x = np.asarray(time, dtype=float), np.asarray(x, dtype=float)
    dt = np.diff(time)
    v = np.gradient(x, time)
    return np.vstack([0.5 * (x[1:] + x[:-1]), np.diff(x) / dt, v[:-1], v[1:], dt])


def hermite_velocity(inputs: np.ndarray, tau: float) -> np.ndarray:
    """Velocity of each interval's cubic Hermite interpolant at τ ∈ [0, 1] [m/s].

    ``inputs`` holds rows :data:`INPUTS` (one column per interval); the same expression as
    ``element_input`` in ``sample_input.h``, term for term.
    """
    v_mean, v_start, v_end = inputs[1], inputs[2], inputs[3]
    return (v_mean * 6.0 * tau * (1.0 - tau) + v_start * (1.0 - 4.0 * tau + 3.0 * tau * tau)
            + v_end * (3.0 * tau * tau - 2.0 * tau))  # fmt: skip


@lru_cache(maxsize=8)
def unit_cycle(points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """τ = i / points (i = 0 .. points) and sin 2πτ, cos 2πτ: the output grid of one cycle of
    every sine test x = a·sin 2πτ of a plan, computed once (read-only)."""
    tau = np.arange(0, points + 1) / points
    arrays = (tau, np.sin(2 * np.pi * tau), np.cos(2 * np.pi * tau))
    for array in arrays:
        array.flags.writeable = False
    return arrays
