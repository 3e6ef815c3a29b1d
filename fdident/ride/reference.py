"""Closed-form references for a linear damper: the 2-DOF frequency response and Fig. 1.

They check :class:`fdident.ride.quarter_car.QuarterCar` (tests) and explain the
invariant point of the paper's Sec. 1; nothing in the study depends on them.
"""

from __future__ import annotations

import numpy as np

from fdident.ride.config import QuarterCarParameters


def linear_frequency_response(
    frequency, vehicle: QuarterCarParameters, damping: float
) -> dict[str, np.ndarray]:
    """Closed-form steady-state response of the linear quarter car to a sine road.

    From the corrected Eqs. 22–23 with F_d = c_s (ż1 − ż2), in the Laplace domain:
    (M_b s² + c s + k_s) Z1 = (c s + k_s) Z2 and
    (M_w s² + c s + k_s + k_t) Z2 = (c s + k_s) Z1 + k_t X0.

    Parameters
    ----------
    frequency
        Road excitation frequencies [Hz].
    vehicle
        Masses and stiffnesses.
    damping
        c_s [N·s/m].

    Returns
    -------
    dict
        Complex ratios to the road amplitude X0: ``body_displacement`` Z1/X0 [-],
        ``wheel_displacement`` Z2/X0 [-], ``body_acceleration`` [1/s²] and
        ``dynamic_tyre_force`` k_t (X0 − Z2)/X0 [N/m].
    """
    s = 2j * np.pi * np.asarray(frequency, dtype=float)
    mb, mw = vehicle.body_mass, vehicle.wheel_mass
    ks, kt = vehicle.spring_stiffness, vehicle.tyre_stiffness
    coupling = damping * s + ks
    body_impedance = mb * s**2 + coupling
    wheel_impedance = mw * s**2 + coupling + kt
    body = kt * coupling / (wheel_impedance * body_impedance - coupling**2)
    wheel = body * body_impedance / coupling
    return {
        "body_displacement": body,
        "wheel_displacement": wheel,
        "body_acceleration": s**2 * body,
        "dynamic_tyre_force": kt * (1.0 - wheel),
    }


def single_dof_transmissibility(frequency_ratio, damping_ratio) -> np.ndarray:
    """Displacement transmissibility |H(jω)| of a base-excited 1-DOF oscillator (Fig. 1).

    |H| = √[(1 + (2ζr)²) / ((1 − r²)² + (2ζr)²)] with r = ω/ω0; at r = √2 every ζ gives
    |H| = 1 (the invariant point of Sec. 1).

    Parameters
    ----------
    frequency_ratio
        r = ω/ω0 [-].
    damping_ratio
        ζ [-].
    """
    r = np.asarray(frequency_ratio, dtype=float)
    two_zeta_r = 2.0 * np.asarray(damping_ratio, dtype=float) * r
    return np.sqrt((1.0 + two_zeta_r**2) / ((1.0 - r**2) ** 2 + two_zeta_r**2))
