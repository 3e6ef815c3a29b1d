"""Optimal choice of N tests from candidates: D-, A- and E-criteria, Fedorov exchange.

With M₀ the information already held (existing data, plus a negligible prior so that the
matrix is invertible before enough tests are chosen) and M_j that of candidate j, a plan S
gives the predicted covariance of the scaled parameters C(S) = (M₀ + Σ_{j∈S} M_j)⁻¹.
Criteria (smaller is better), on the parameters with weight w_i > 0 (weight 0: a nuisance
parameter, estimated but not targeted), C_w the covariance of those:

- D: ln det C_w (the volume of the confidence ellipsoid; the magnitudes of the weights do
  not change a D-optimal plan, only which parameters are targeted);
- A: Σ w_i C_ii (weighted sum of the variances);
- E: the largest eigenvalue of W^½ C_w W^½ (the worst-determined weighted direction).

Exchange (Fedorov 1972, without repeats: each candidate at most once, so every plan row is a
different test): a greedy start adds the best candidate N times, then the best single swap
of a chosen against an unchosen candidate is made while it lowers the criterion by more than
:data:`IMPROVEMENT` (relative); ties go to the lower candidate index, so the result is
deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdident.errors import ConfigError

CRITERIA = ("D", "A", "E")
#: Prior standard error of each scaled parameter: negligible information, invertible M₀.
PRIOR_SE = 100.0
#: A swap is made only if it lowers the criterion by more than this (relative, or absolute
#: for D, which is a logarithm).
IMPROVEMENT = 1e-9
#: Exchange passes at most (each makes one swap).
MAX_SWAPS = 500


@dataclass(frozen=True)
class Criterion:
    """An optimality criterion with parameter weights.

    Attributes
    ----------
    kind
        ``"D"``, ``"A"`` or ``"E"``.
    weights
        One weight per free parameter (≥ 0, at least one > 0).
    """

    kind: str
    weights: tuple[float, ...]

    def __post_init__(self):
        if self.kind not in CRITERIA:
            raise ConfigError(f"criterion {self.kind!r} is not one of {', '.join(CRITERIA)}",
                              location="--criterion")  # fmt: skip
        w = np.asarray(self.weights, dtype=float)
        if w.size == 0 or np.any(~np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ConfigError("weights must be >= 0 with at least one > 0", location="--weights")

    def values(self, information: np.ndarray) -> np.ndarray:
        """Criterion of each information matrix of a stack (..., n, n) [θ⁻²]."""
        w = np.asarray(self.weights, dtype=float)
        keep = np.flatnonzero(w > 0)
        covariance = np.linalg.inv(information)[..., keep[:, None], keep]
        root = np.sqrt(w[keep])
        if self.kind == "D":
            sign, logdet = np.linalg.slogdet(covariance)
            return np.where(sign > 0, logdet, np.inf)
        if self.kind == "A":
            return np.einsum("...ii,i->...", covariance, w[keep])
        weighted = covariance * root[:, None] * root[None, :]
        return np.linalg.eigvalsh(weighted)[..., -1]

    def value(self, information: np.ndarray) -> float:
        return float(self.values(information[None])[0])


def parse_weights(text: str | None, free: list[str]) -> tuple[float, ...]:
    """``"A_CO=2,p_max=0"`` -> one weight per free parameter (default 1)."""
    weights = dict.fromkeys(free, 1.0)
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in weights:
            raise ConfigError(
                f"{item.strip()!r}: expected NAME=WEIGHT with NAME one of the free parameters "
                f"({', '.join(free)})",
                location="--weights",
            )
        try:
            weights[name] = float(value)
        except ValueError:
            raise ConfigError(f"weight {value!r} of {name} is not a number",
                              location="--weights") from None  # fmt: skip
    return tuple(weights[name] for name in free)


def prior_information(n: int) -> np.ndarray:
    """The negligible prior: (1 / PRIOR_SE²) I [θ⁻²]."""
    return np.eye(n) / PRIOR_SE**2


@dataclass(frozen=True)
class ExchangeResult:
    """The chosen candidates (sorted indices), the criterion value and the work done."""

    chosen: tuple[int, ...]
    value: float
    greedy_value: float
    swaps: int


def exchange(candidates: np.ndarray, n_runs: int, base: np.ndarray,
             criterion: Criterion) -> ExchangeResult:  # fmt: skip
    """Choose ``n_runs`` of the candidates (K, n, n) to add to ``base`` (n, n).

    Raises
    ------
    ConfigError
        If fewer than ``n_runs`` candidates are given.
    """
    candidates = np.asarray(candidates, dtype=float)
    k = candidates.shape[0]
    if n_runs > k:
        raise ConfigError(f"{n_runs} runs asked for, but only {k} candidate tests are within "
                          "the limits", location="--runs")  # fmt: skip
    # One common scale: the criteria shift or scale by constants, the choice does not change.
    scale = float(np.mean(np.trace(candidates, axis1=1, axis2=2))) / candidates.shape[1] or 1.0
    cand, held = candidates / scale, np.asarray(base, dtype=float) / scale
    # Exchange is a local search (the E-criterion, not smooth, has local optima): it starts
    # from the greedy plans of this criterion and of D, and keeps the better end.
    starts = [_greedy(cand, held, n_runs, criterion)]
    if criterion.kind != "D":
        starts.append(_greedy(cand, held, n_runs, Criterion("D", criterion.weights)))
    ends = [_improve(cand, held, list(start), criterion) for start in starts]
    chosen, swaps = min(ends, key=lambda end: criterion.value(held + cand[end[0]].sum(axis=0)))
    base = np.asarray(base, dtype=float)
    final = criterion.value(base + candidates[chosen].sum(axis=0))
    greedy = criterion.value(base + candidates[starts[0]].sum(axis=0))
    return ExchangeResult(tuple(sorted(chosen)), final, greedy, swaps)


def _greedy(cand: np.ndarray, held: np.ndarray, n_runs: int, criterion: Criterion) -> list[int]:
    """Add the best candidate n_runs times."""
    chosen: list[int] = []
    total = held
    for _ in range(n_runs):
        values = criterion.values(total[None] + cand)
        values[chosen] = np.inf
        best = int(np.argmin(values))
        chosen.append(best)
        total = total + cand[best]
    return chosen


def _improve(cand: np.ndarray, held: np.ndarray, chosen: list[int],
             criterion: Criterion) -> tuple[list[int], int]:  # fmt: skip
    """Make the best single swap while it lowers the criterion; return the plan and swaps."""
    total = held + cand[chosen].sum(axis=0)
    current = criterion.value(total)
    for swaps in range(MAX_SWAPS + 1):
        rest = np.setdiff1d(np.arange(cand.shape[0]), chosen)
        if rest.size == 0:
            return chosen, swaps
        # trial[i, j]: candidate chosen[i] out, rest[j] in
        trial = (total - cand[chosen])[:, None] + cand[rest][None, :]
        values = criterion.values(trial)
        i, j = np.unravel_index(int(np.argmin(values)), values.shape)
        gain = current - values[i, j]
        if not gain > IMPROVEMENT * (1.0 if criterion.kind == "D" else abs(current)):
            return chosen, swaps
        total = total - cand[chosen[i]] + cand[rest[j]]
        chosen[i] = int(rest[j])
        current = float(values[i, j])
    raise RuntimeError(f"the exchange did not settle within {MAX_SWAPS} swaps")
