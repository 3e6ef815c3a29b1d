"""Scaling of the free parameters so that IPOPT sees O(1) variables.

``log``: θ = ln(p / p_start), so θ = 0 at the start and a step of 1 is a factor e;
the parameter stays positive. ``affine``: θ = (p − p_start) / s with s = |p_start|
(or 1e-3 of the bound range when p_start = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from fdident.errors import FitError
from fdident.parameters import SPECS, ParameterSet

#: A log-scaled parameter whose lower bound is 0 is kept above this fraction of its start.
LOG_FLOOR = 1e-3


@dataclass(frozen=True)
class ParameterScaling:
    """Map between physical values of the free parameters and the NLP variables θ."""

    names: tuple[str, ...]
    start: tuple[float, ...]
    kinds: tuple[str, ...]
    scales: tuple[float, ...]

    @classmethod
    def build(cls, free: list[str], start: ParameterSet, kind: str = "log") -> ParameterScaling:
        if kind not in ("log", "affine"):
            raise FitError(f"scaling {kind!r} is not log or affine")
        kinds, scales = [], []
        for name in free:
            value, spec = start[name], SPECS[name]
            use_log = kind == "log" and value > 0
            kinds.append("log" if use_log else "affine")
            scales.append(1.0 if use_log else (abs(value) or 1e-3 * (spec.upper - spec.lower)))
        return cls(tuple(free), tuple(start[n] for n in free), tuple(kinds), tuple(scales))

    def to_physical(self, theta):
        """Physical values [SI] from θ (numpy or CasADi)."""
        out = []
        for i, (kind, p0, s) in enumerate(zip(self.kinds, self.start, self.scales, strict=True)):
            t = theta[i]
            if isinstance(t, ca.MX | ca.SX):
                out.append(p0 * ca.exp(t) if kind == "log" else p0 + s * t)
            else:  # numbers: clip the rounding of exp(ln(bound / p0)) back onto the bound
                spec = SPECS[self.names[i]]
                value = p0 * math.exp(t) if kind == "log" else p0 + s * t
                out.append(min(max(value, spec.lower), spec.upper))
        return out

    def to_theta(self, values) -> np.ndarray:
        out = []
        for v, kind, p0, s in zip(values, self.kinds, self.start, self.scales, strict=True):
            out.append(math.log(v / p0) if kind == "log" else (v - p0) / s)
        return np.array(out)

    def derivative(self, theta) -> np.ndarray:
        """dp/dθ at θ (for standard errors in physical units)."""
        values = self.to_physical(theta)
        return np.array(
            [
                v if k == "log" else s
                for v, k, s in zip(values, self.kinds, self.scales, strict=True)
            ]
        )

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """θ bounds from the declared physical bounds."""
        low, high = [], []
        for name, kind, p0, s in zip(self.names, self.kinds, self.start, self.scales, strict=True):
            spec = SPECS[name]
            if kind == "log":
                low.append(math.log(max(spec.lower, LOG_FLOOR * p0) / p0))
                high.append(math.log(spec.upper / p0))
            else:
                low.append((spec.lower - p0) / s)
                high.append((spec.upper - p0) / s)
        return np.array(low), np.array(high)
