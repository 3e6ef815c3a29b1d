"""Prediction bands: a fit's parameter uncertainty carried to what engineers plot.

A fitted.yaml written by ``fdident fit`` carries, for every interval method it reports, the
covariance of the free parameters (``fit.intervals.covariance``: method -> ``dof``,
``coordinates`` and ``matrix``). A parameter with coordinate ``log`` has its covariance in
ln p (a log-scaled fit variable; the interval is a factor either way), one with ``linear``
in p itself [SI]. The band of a derived quantity q(p) (peak forces, a loop, ride metrics)
comes from the covariance of the method in ``ci95`` (the one the fit's intervals use), by
one of three propagations:

- ``delta`` (default): the linearised (delta) method, q ± t·√(g·C·gᵀ), the sensitivity g
  by central differences of one standard error either way in each coordinate (a secant
  over the interval rather than a tangent at the estimate), t the Student quantile of the
  method's degrees of freedom, as in the parameter intervals: 2·n + 1 evaluations of q;
- ``sampled``: parameter sets drawn from the multivariate t of that covariance and degrees
  of freedom, the 2.5 % and 97.5 % quantiles of q over them (``samples`` evaluations);
  nonlinear in the parameters, no linearisation;
- ``replicates``: q at the bootstrap replicates of ``fdident fit --bootstrap`` (the
  ``bootstrap/bootstrap.csv`` beside the fitted.yaml), their 2.5 % and 97.5 % quantiles.

On the example fit the delta and sampled bands of the falloff agree (benchmarks/results/
bands.md), so the cheaper delta band is the default. A parameter file without a covariance
(catalogue values, a fit written before the covariance was recorded) has no band:
:func:`read_uncertainty` returns ``None`` with the reason, and the plots draw the line only
and say so.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fdident.errors import ConfigError
from fdident.parameters import SPECS, ParameterSet, read_yaml_mapping

PROPAGATIONS = ("delta", "sampled", "replicates")
LEVEL = 0.95


@dataclass(frozen=True)
class ParameterUncertainty:
    """The covariance of a fit's free parameters, as a fitted.yaml records it.

    Attributes
    ----------
    names
        The free parameters.
    values
        Their fitted values [SI].
    coordinates
        Per parameter ``log`` (covariance in ln p [1]) or ``linear`` (in p [SI]).
    covariance
        The covariance in those coordinates (NaN rows: undetermined parameters).
    dof
        Degrees of freedom of the method's t quantile.
    method
        The interval method the covariance belongs to (``fit.intervals.ci95``).
    replicates
        Bootstrap replicates of the free parameters [SI], one row each, or ``None``.
    replicate_method
        ``bootstrap-runs`` or ``bootstrap-cycles`` when there are replicates.
    centre
        The method's interval centre less the fitted values, in the coordinates, for a
        method not centred on the fit's estimate (``equal-weight-bias``), else ``None``.
    """

    names: tuple[str, ...]
    values: np.ndarray
    coordinates: tuple[str, ...]
    covariance: np.ndarray
    dof: int
    method: str
    replicates: np.ndarray | None = None
    replicate_method: str | None = None
    centre: np.ndarray | None = None

    @property
    def quantile(self) -> float:
        """The Student t quantile of the 95 % interval with ``dof`` degrees of freedom."""
        from scipy import stats

        return float(stats.t.ppf(0.5 + LEVEL / 2, max(self.dof, 1)))

    @property
    def standard_errors(self) -> np.ndarray:
        """Standard errors in the coordinates (ln p or p [SI])."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def determined(self) -> bool:
        return bool(np.all(np.isfinite(self.covariance)))

    def parameters(self, base: ParameterSet, shift: np.ndarray) -> ParameterSet:
        """``base`` with the free parameters moved by ``shift`` in the coordinates, kept
        within their declared bounds."""
        values = {}
        for name, kind, value, step in zip(self.names, self.coordinates, self.values, shift,
                                           strict=True):  # fmt: skip
            moved = value * math.exp(step) if kind == "log" else value + step
            spec = SPECS[name]
            values[name] = min(max(moved, spec.lower), spec.upper)
        return base.replace(**values)

    def describe(self, propagation: str) -> str:
        """One line for a plot or report: which interval the band comes from."""
        if propagation == "replicates":
            return (f"95 % band from {self.replicates.shape[0]} {self.replicate_method} "
                    "replicates (percentiles)")  # fmt: skip
        how = {"delta": "delta method", "sampled": "sampled parameter sets"}[propagation]
        return f"95 % band: {self.method} covariance, {how}, t({self.dof})"


def command_uncertainty(args):
    """``read_uncertainty`` for a command's ``--params``, ``--band-method`` and ``--group``:
    a band covers one parameter set, so with ``--group`` there is none (the file is still
    read, so a bad ``--band-method`` is refused either way)."""
    uncertainty, note = read_uncertainty(args.params, args.band_method)
    if getattr(args, "group", None):
        return None, "no band: the band covers one parameter set"
    return uncertainty, note


def read_uncertainty(path: str | Path, method: str | None = None):
    """The :class:`ParameterUncertainty` of a fitted.yaml and ``None``, or ``None`` and the
    reason there is none (a parameter file without a recorded covariance).

    ``method`` picks another interval method than the one in ``ci95``; an unknown one is a
    :class:`~fdident.errors.ConfigError`.
    """
    path = Path(path)
    document = read_yaml_mapping(path, error=ConfigError)
    fit = document.get("fit") if isinstance(document.get("fit"), dict) else {}
    intervals = fit.get("intervals") if isinstance(fit.get("intervals"), dict) else {}
    recorded = intervals.get("covariance")
    if not isinstance(recorded, dict) or not recorded:
        return None, (f"{path.name} records no parameter covariance (not a fitted.yaml of "
                      "this version): no band, the line only")  # fmt: skip
    method = method or intervals.get("ci95")
    if method not in recorded:
        raise ConfigError(f"no covariance of interval method {method!r}; recorded: "
                          f"{', '.join(recorded)}", file=path,
                          location="fit.intervals.covariance")  # fmt: skip
    entry = recorded[method]
    try:
        coordinates = dict(entry["coordinates"])
        names = tuple(coordinates)
        matrix = np.array(entry["matrix"], dtype=float).reshape(len(names), len(names))
        dof = int(entry["dof"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"malformed covariance: {exc}", file=path,
                          location=f"fit.intervals.covariance.{method}") from None  # fmt: skip
    parameters = document.get("parameters") or {}
    if any(name not in SPECS for name in names):
        return None, (f"{path.name} holds per-group values: no band (bands cover one "
                      "parameter set)")  # fmt: skip
    from fdident.units import to_si

    values = []
    for name in names:
        entry = parameters.get(name)
        if not isinstance(entry, dict):
            raise ConfigError(f"covariance names {name!r}, not a parameter of the file",
                              file=path, location=f"fit.intervals.covariance.{method}")  # fmt: skip
        values.append(to_si(float(entry["value"]), entry["unit"]))
        if coordinates[name] not in ("log", "linear"):
            raise ConfigError(f"coordinate {coordinates[name]!r} is not log or linear",
                              file=path, location=f"fit.intervals.covariance.{method}")  # fmt: skip
    replicates, replicate_method = _replicates(path, fit, names)
    centre = recorded[method].get("centre")
    try:
        centre = None if centre is None else np.array(centre, dtype=float).reshape(len(names))
    except (TypeError, ValueError) as exc:
        where = f"fit.intervals.covariance.{method}.centre"
        raise ConfigError(f"malformed centre: {exc}", file=path, location=where) from None
    return ParameterUncertainty(names, np.array(values), tuple(coordinates[n] for n in names),
                                matrix, dof, str(method), replicates,
                                replicate_method, centre), None  # fmt: skip


def _replicates(path: Path, fit: dict, names: tuple[str, ...]):
    """Bootstrap replicates [SI] from ``bootstrap/bootstrap.csv`` beside the fitted.yaml."""
    boot = fit.get("bootstrap")
    table = path.parent / "bootstrap" / "bootstrap.csv"
    if not isinstance(boot, dict) or not table.is_file():
        return None, None
    from fdident.units import to_si

    with table.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = rows[0][1:]
    columns = {}
    for k, text in enumerate(header):
        name, _, unit = text.partition(" [")
        columns[name] = (k + 1, unit.rstrip("]"))
    if set(names) - set(columns):
        return None, None
    samples = []
    for row in rows[1:]:
        cells = [row[columns[n][0]] for n in names]
        if all(cells):
            samples.append(
                [to_si(float(c), columns[n][1]) for c, n in zip(cells, names, strict=True)]
            )
    if len(samples) < 2:
        return None, None
    return np.array(samples), f"bootstrap-{boot.get('scheme', 'runs')}"


@dataclass(frozen=True)
class Band:
    """A quantity and its 95 % band, element by element (same shape as the quantity)."""

    centre: np.ndarray
    low: np.ndarray
    high: np.ndarray
    description: str
    evaluations: int

    @property
    def half_width(self) -> np.ndarray:
        return 0.5 * (self.high - self.low)


def propagate(quantity: Callable[[ParameterSet], np.ndarray], base: ParameterSet,
              uncertainty: ParameterUncertainty, propagation: str = "delta", *,
              samples: int = 64, seed: int = 0) -> Band:  # fmt: skip
    """The 95 % band of ``quantity(parameters)`` (an array, any unit) around ``base``.

    ``base`` holds the fitted values; the free parameters move by the fit's covariance
    (module text). Returns the quantity at ``base`` as ``centre``.
    """
    if propagation not in PROPAGATIONS:
        raise ConfigError(f"propagation {propagation!r} is not one of {', '.join(PROPAGATIONS)}",
                          location="--band")  # fmt: skip
    u = uncertainty
    if u.centre is not None and propagation != "replicates":  # about the interval's centre
        base = u.parameters(base, u.centre)
        u = replace(u, values=np.array([base[n] for n in u.names]), centre=None)
    centre = np.asarray(quantity(base), dtype=float)
    if propagation == "replicates":
        if u.replicates is None:
            raise ConfigError("no bootstrap replicates beside the parameter file (fdident fit "
                              "--bootstrap N writes them)", location="--band")  # fmt: skip
        values = []
        for row in u.replicates[:samples]:
            shift = np.array(
                [
                    math.log(r / v) if k == "log" else r - v
                    for r, v, k in zip(row, u.values, u.coordinates, strict=True)
                ]
            )
            values.append(np.asarray(quantity(u.parameters(base, shift)), dtype=float))
        low, high = np.quantile(np.array(values), [0.5 - LEVEL / 2, 0.5 + LEVEL / 2], axis=0)
        return Band(centre, low, high, u.describe(propagation), len(values) + 1)
    if not u.determined:
        raise ConfigError(f"the fit left some of {', '.join(u.names)} undetermined (no finite "
                          "covariance): no band", location="fit.intervals.covariance")  # fmt: skip
    if propagation == "delta":
        se = u.standard_errors
        gradient = []
        for i in range(len(u.names)):
            if se[i] == 0:
                gradient.append(np.zeros_like(centre))
                continue
            step = np.zeros(len(u.names))
            step[i] = se[i]
            up = np.asarray(quantity(u.parameters(base, step)), dtype=float)
            down = np.asarray(quantity(u.parameters(base, -step)), dtype=float)
            gradient.append((up - down) / (2 * se[i]))
        g = np.array(gradient).reshape(len(u.names), -1)
        variance = np.einsum("ik,ij,jk->k", g, u.covariance, g).reshape(centre.shape)
        half = u.quantile * np.sqrt(np.clip(variance, 0.0, None))
        return Band(centre, centre - half, centre + half, u.describe(propagation),
                    2 * len(u.names) + 1)  # fmt: skip
    rng = np.random.default_rng(seed)
    factor = np.linalg.cholesky(u.covariance + 1e-300 * np.eye(len(u.names)))
    values = []
    for _ in range(samples):
        z = factor @ rng.standard_normal(len(u.names))
        z /= math.sqrt(rng.chisquare(max(u.dof, 1)) / max(u.dof, 1))  # multivariate t
        values.append(np.asarray(quantity(u.parameters(base, z)), dtype=float))
    low, high = np.quantile(np.array(values), [0.5 - LEVEL / 2, 0.5 + LEVEL / 2], axis=0)
    return Band(centre, low, high, u.describe(propagation), samples + 1)


def covariance_entry(names, kinds, scales, covariance_theta, dof, shift=None) -> dict:
    """The fitted.yaml entry of one covariance from the fit's scaled variables θ: a
    log-scaled θ = ln(p / p_start) is ln p up to a constant (coordinate ``log``); an affine
    θ = (p − p_start) / s gives Cov(p) = s_i·s_j·Cov(θ) (coordinate ``linear``, SI). A
    method centred away from the estimate by ``shift`` (θ) records it as ``centre`` in the
    same coordinates."""
    s = np.array([1.0 if k == "log" else sc for k, sc in zip(kinds, scales, strict=True)])
    matrix = np.asarray(covariance_theta, dtype=float) * np.outer(s, s)
    extra = {}
    if shift is not None:
        extra["centre"] = [float(f"{v:.8g}") for v in np.nan_to_num(np.asarray(shift) * s)]
    return {
        "dof": int(dof),
        "coordinates": {
            n: ("log" if k == "log" else "linear") for n, k in zip(names, kinds, strict=True)
        },  # fmt: skip
        "matrix": [[float(f"{v:.8g}") for v in row] for row in matrix],
        **extra,
    }
