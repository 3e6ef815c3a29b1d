"""Smoothed switching primitives with explicit widths.

The valve laws switch (orifice sign and square root, relief cracking, opening
clamp, accumulator preload stop, one-way valve). Each switch is replaced by a
smooth primitive of explicit width ``w`` in the unit of its argument; ``w = 0``
gives the sharp law. They work on CasADi SX/MX/DM and on floats.

The ramp used everywhere is the integral of the cubic smoothstep, so it is
exactly zero for ``u <= 0`` (a relief valve passes no flow below cracking,
however smooth), exactly ``u - w/2`` for ``u >= w``, and twice continuously
differentiable: the integrator's Jacobian stays continuous.
"""

from __future__ import annotations

import casadi as ca


def smoothstep(u, w):
    """Smooth unit step: 0 for ``u <= 0``, 1 for ``u >= w``, ``3s² − 2s³`` between (s = u/w)."""
    if _is_zero(w):
        return ca.if_else(u > 0, 1.0, 0.0)
    s = ca.fmin(ca.fmax(u / w, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def ramp(u, w):
    """Smooth ``max(0, u)``: exactly 0 for ``u <= 0`` and ``u − w/2`` for ``u >= w`` (C²).

    Between, ``w (s³ − s⁴/2)`` with ``s = u/w``; its derivative is :func:`smoothstep`.
    The largest departure from the sharp law is ``w/2``.
    """
    if _is_zero(w):
        return ca.fmax(u, 0.0)
    s = ca.fmin(ca.fmax(u / w, 0.0), 1.0)
    return ca.if_else(u >= w, u - 0.5 * w, w * s * s * s * (1.0 - 0.5 * s))  # no pow(): finite at 0


def clamp01(u, w):
    """Smooth clamp of ``u`` to [0, 1]: exact for ``u`` in [w/2, 1 − w/2] and outside
    [−w/2, 1 + w/2], smoothed (width ``w``) around each end."""
    return ramp(u + 0.5 * w, w) - ramp(u - 1.0 + 0.5 * w, w)


def signed_sqrt(u, w):
    """Smooth ``sign(u)·sqrt(|u|)`` (orifice law): ``u / (u² + w²)^(1/4)``, zero at zero."""
    if _is_zero(w):
        return ca.sign(u) * ca.sqrt(ca.fabs(u))
    return u / (u * u + w * w) ** 0.25


def _is_zero(w) -> bool:
    return isinstance(w, int | float) and w == 0
