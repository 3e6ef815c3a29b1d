"""Valve and orifice flow laws (pure functions, SI units, CasADi-friendly).

Flows are volumetric [m³/s], pressures [Pa], areas [m²], relief slopes
[m³/s/Pa]. Every law passes zero flow at zero pressure difference.
"""

from __future__ import annotations

import casadi as ca

from fdident.model.smooth import clamp01, ramp, signed_sqrt, smoothstep

#: Reference pressure of the printed (quadratic) relief law: Q = g·Δp·|Δp| / P_REF, so that the
#: paper's g [m³/s/MPa] keeps its number when Δp is in MPa.
P_REF = 1e6


def orifice(delta_p, area, discharge, density, width):
    """Eq. 7, signed: Q = c·A·sqrt(2|Δp|/ρ)·sign(Δp) [m³/s] in the direction of Δp."""
    return discharge * area * ca.sqrt(2.0 / density) * signed_sqrt(delta_p, width)


def relief(delta_p, slope, crack, width, law="linear"):
    """Eqs. 8–11: one-way pressure-relief valve, open above its cracking pressure.

    ``law="linear"`` (default): Q = g·(Δp − p_crack)⁺, g a slope as Tab. 1's unit says.
    ``law="printed"``: Q = g·Δp·|Δp|/P_REF above cracking, as Eqs. 8–11 are printed.
    """
    if law == "linear":
        return slope * ramp(delta_p - crack, width)
    if law == "printed":
        return slope * delta_p * ca.fabs(delta_p) / P_REF * smoothstep(delta_p - crack, width)
    raise ValueError(f"unknown relief law {law!r}")


def fd_opening(rebound_p, pilot_p, crack, p_max, width, reading="corrected"):
    """Eq. 13: fractional opening x_FD of the pilot-operated FD relief valve [-].

    ``corrected``: x = clamp((p_r − p_ctrl − p_crack)/p_max) — opens when the rebound
    pressure leads the pilot pressure (fast pressure rise), closes at low frequency.
    ``printed``: x = clamp((p_ctrl + p_crack − p_r)/p_max), the sign as printed.
    """
    if reading == "corrected":
        argument = (rebound_p - pilot_p - crack) / p_max
    elif reading == "printed":
        argument = (pilot_p + crack - rebound_p) / p_max
    else:
        raise ValueError(f"unknown FD opening reading {reading!r}")
    return clamp01(argument, width / p_max)


def fd_flow(delta_p, opening, area_max, discharge, density, width, area_law="linear"):
    """Eq. 12: one-way FD-valve flow, rebound to compression only [m³/s].

    ``linear``: A = x_FD·A_FDmax. ``quadratic``: A_FD·x_FD with A_FD = x_FD·A_FDmax as printed
    (the opening counted twice).
    """
    effective = opening if area_law == "linear" else opening * opening
    # sqrt of the one-way ramp, written as a smoothed root so its derivative stays finite at 0.
    root = signed_sqrt(ramp(delta_p, width), width)
    return discharge * area_max * effective * ca.sqrt(2.0 / density) * root
