"""Which fitted value sets which parameter of which run: shared, per-group and fixed per run.

A fit over a damper's settings (``fdident fit --free SHARED --per-group NAMES``, with the
runs' conditions from ``conditions.csv``, :mod:`fdident.rig.conditions`) has one vector of
fitted values θ:

- each SHARED parameter once, for every run;
- each of NAMES once per group (``A_BVO@click_12``, ``A_BVO@click_18``, ...);

and each run's model parameter vector is assembled from them, from the values its row of
the conditions table sets (``p_g0`` of the gas charge, fixed) and from the start values for
everything else. The sample map is compiled once, with sensitivities for the union of the
SHARED and NAMES parameters (``model_free``); for run r the Jacobian column of a fitted
value is, by the chain rule, the sensitivity to its parameter if the value belongs to r
(every shared one; the per-group ones of r's group) and zero otherwise, so

    ∂r_r/∂θ_j = ∂r_r/∂p_{name(j)}   if j is shared or j's group is r's group,   else 0.

Runs with equal parameter vectors (one group, one gas charge) are integrated together, in
one call of the sample map; the cost stays linear in the runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdident.errors import FitError
from fdident.identify.scaling import ParameterScaling
from fdident.parameters import NAMES, SPECS, ParameterSet

#: Separates a parameter from its group in the name of a per-group fitted value.
GROUP_SEPARATOR = "@"


def label(name: str, group: str | None) -> str:
    """The name of a fitted value: ``A_BVO@click_12`` per group, ``A_BVO`` shared."""
    return name if group is None else f"{name}{GROUP_SEPARATOR}{group}"


def fitted_count(free, per_group=(), groups=()) -> str:
    """How many values a fit takes, for its progress line: ``2 parameters (A_PVO, A_BVO)``,
    with per-group ones ``5 values: 1 shared (g_PVR) + 1 per group (A_BVO) x 4 groups``."""
    free, per_group = list(free), list(per_group)
    if not per_group:
        return f"{len(free)} parameters ({', '.join(free)})"
    total = len(free) + len(per_group) * len(groups)
    return (
        f"{total} values: {len(free)} shared ({', '.join(free) or 'none'}) + "
        f"{len(per_group)} per group ({', '.join(per_group)}) x {len(groups)} groups"
    )


def parameter_of(fitted: str) -> str:
    """The parameter key of a fitted value's name (``A_BVO@click_12`` -> ``A_BVO``)."""
    return fitted.split(GROUP_SEPARATOR, 1)[0]


@dataclass(frozen=True)
class ParameterMapping:
    """The map from the fitted values θ (physical) to every run's parameter vector.

    Attributes
    ----------
    runs
        Run names, in the fit's order.
    labels
        The fitted values: the shared parameters, then per group each per-group parameter.
    names, label_groups
        Parameter key and group (None: shared) of each fitted value.
    start_values
        Start value of each fitted value [SI].
    model_free
        The model parameters the sample map propagates sensitivities for (the shared ones,
        then the per-group ones).
    base
        (n_runs, n_parameters): each run's vector before the fitted values are set (the
        start values with the run's conditions applied).
    columns
        (n_runs, len(model_free)): the fitted value (index into ``labels``) that sets each
        of ``model_free`` for each run.
    partition
        (n_runs,): runs with equal index have equal parameter vectors whatever θ.
    per_group, groups
        The per-group parameter keys and the group names.
    """

    runs: tuple[str, ...]
    labels: tuple[str, ...]
    names: tuple[str, ...]
    label_groups: tuple[str | None, ...]
    start_values: tuple[float, ...]
    model_free: tuple[str, ...]
    base: np.ndarray
    columns: np.ndarray
    partition: np.ndarray
    per_group: tuple[str, ...] = ()
    groups: tuple[str, ...] = ()

    @classmethod
    def plain(cls, runs, start: ParameterSet, free: list[str]) -> ParameterMapping:
        """Every run with the same parameters: θ are the free parameters themselves."""
        return cls.build(runs, start, free)

    @classmethod
    def build(cls, runs, start: ParameterSet, free: list[str], per_group=(), conditions=None,
              group_start=None) -> ParameterMapping:  # fmt: skip
        """The mapping of a fit.

        Parameters
        ----------
        runs
            Run names.
        start
            Start values (the fixed parameters stay at them).
        free
            Shared free parameters.
        per_group
            Parameters fitted once per group (needs ``conditions`` with a group column).
        conditions
            :class:`fdident.rig.conditions.Conditions` of the runs, or None.
        group_start
            Optional {group: {name: SI value}}: start values of per-group parameters (e.g.
            from a fitted.yaml's groups); missing ones start at ``start``.

        Raises
        ------
        FitError, ConditionsError
            A parameter shared and per group at once, or unknown; the conditions refuse
            the fit (:meth:`fdident.rig.conditions.Conditions.check_fit`).
        """
        runs = tuple(runs)
        free, per_group = list(free), list(per_group)
        both = sorted(set(free) & set(per_group))
        if both:
            raise FitError(f"{', '.join(both)} both in --free and in --per-group")
        unknown = [n for n in per_group if n not in SPECS]
        if unknown:
            raise FitError(f"unknown per-group parameter(s) {unknown}; see fdident.parameters")
        if len(set(per_group)) != len(per_group):
            raise FitError(f"per-group parameters repeated: {per_group}")
        if conditions is not None:
            conditions.check_fit(free, per_group)
            missing = [r for r in runs if r not in conditions.lines]
            if missing:
                raise FitError(f"runs {missing} have no row in {conditions.path}")
        elif per_group:
            raise FitError(f"--per-group {','.join(per_group)} needs a conditions.csv with a "
                           "'group' column beside the runs")  # fmt: skip
        groups = tuple(conditions.group_names) if per_group else ()
        group_start = group_start or {}
        labels, names, label_groups, starts = [], [], [], []
        for name in free:
            labels.append(name), names.append(name), label_groups.append(None)
            starts.append(start[name])
        for group in groups:
            for name in per_group:
                labels.append(label(name, group)), names.append(name), label_groups.append(group)
                starts.append(float(group_start.get(group, {}).get(name, start[name])))
        model_free = tuple(free + per_group)
        index = {lab: i for i, lab in enumerate(labels)}
        base = np.tile(np.array(start.vector()), (len(runs), 1))
        columns = np.zeros((len(runs), len(model_free)), dtype=int)
        keys = []
        for r, run in enumerate(runs):
            fixed = conditions.values_for(run) if conditions is not None else {}
            for key, value in fixed.items():
                base[r, NAMES.index(key)] = value
            group = conditions.group_of(run) if per_group else None
            for k, name in enumerate(model_free):
                columns[r, k] = index[label(name, group if name in per_group else None)]
            keys.append((group, tuple(sorted(fixed.items()))))
        distinct = {key: i for i, key in enumerate(dict.fromkeys(keys))}
        partition = np.array([distinct[key] for key in keys], dtype=int)
        return cls(runs, tuple(labels), tuple(names), tuple(label_groups), tuple(starts),
                   model_free, base, columns, partition, tuple(per_group), groups)  # fmt: skip

    # ----------------------------------------------------------------------------------------

    @property
    def is_plain(self) -> bool:
        """One parameter vector for every run, θ the free parameters (the plain fit)."""
        return not self.per_group and int(self.partition.max(initial=0)) == 0

    @property
    def model_free_index(self) -> list[int]:
        return [NAMES.index(k) for k in self.model_free]

    def scaling(self, kind: str) -> ParameterScaling:
        """The θ scaling of every fitted value (as :meth:`ParameterScaling.build`, each from
        its own start value)."""
        parts = [
            ParameterScaling.build([name], ParameterSet({name: value}), kind)
            for name, value in zip(self.names, self.start_values, strict=True)
        ]
        return ParameterScaling(
            tuple(self.names), tuple(self.start_values),
            tuple(p.kinds[0] for p in parts), tuple(p.scales[0] for p in parts),
        )  # fmt: skip

    def vectors(self, values) -> np.ndarray:
        """(n_runs, n_parameters): every run's parameter vector at the fitted ``values``."""
        values = np.asarray(values, dtype=float)
        out = self.base.copy()
        if len(self.model_free):
            out[:, self.model_free_index] = values[self.columns]
        return out

    def distinct(self, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The distinct parameter vectors (n_distinct, n_parameters) and each run's index."""
        first = np.unique(self.partition, return_index=True)[1]
        return vectors[first], self.partition

    def expand(self, jac: np.ndarray, rows_run: np.ndarray) -> np.ndarray:
        """Jacobian columns over ``model_free`` (rows of runs ``rows_run``) -> over θ.

        Each row's sensitivity to a model parameter goes to the fitted value that sets
        that parameter for the row's run (chain rule; the other columns are zero).
        """
        if self.is_plain and list(self.labels) == list(self.model_free):
            return jac
        out = np.zeros((jac.shape[0], len(self.labels)))
        # Within a run each model parameter has its own fitted value: no two land together.
        out[np.arange(jac.shape[0])[:, None], self.columns[rows_run]] = jac
        return out

    def shared(self, values) -> dict[str, float]:
        """The shared fitted values by parameter key."""
        return {
            name: float(v)
            for name, group, v in zip(self.names, self.label_groups, values, strict=True)
            if group is None
        }

    def by_group(self, values) -> dict[str, dict[str, float]]:
        """{group: {parameter: fitted value}} of the per-group parameters."""
        out: dict[str, dict[str, float]] = {group: {} for group in self.groups}
        for name, group, v in zip(self.names, self.label_groups, values, strict=True):
            if group is not None:
                out[group][name] = float(v)
        return out


def run_chains(radau_map, x0, inputs, vectors, chain_vector, lengths, sensitivities):
    """:meth:`fdident.identify.radau.RadauMap.run` with a parameter vector per chain.

    ``vectors`` (n_distinct, n_parameters), ``chain_vector`` (n_chains,) the index of each
    chain's vector. Chains of one vector run in one call (shared out on the map's threads);
    the results come back in chain order, as from one call.
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    used = np.unique(chain_vector)
    if len(used) == 1:
        return radau_map.run(x0, inputs, vectors[used[0]], sensitivities, lengths)
    first = np.concatenate([[0], np.cumsum(lengths)])
    total = int(first[-1])
    states = np.empty((radau_map.n_x, total))
    sens = np.empty((radau_map.n_x, total, radau_map.n_directions)) if sensitivities else None
    residual = np.empty(total)
    for v in used:
        chains = np.flatnonzero(chain_vector == v)
        cols = np.concatenate([np.arange(first[c], first[c + 1]) for c in chains])
        s, d, r = radau_map.run(x0[:, chains], inputs[:, cols], vectors[v], sensitivities,
                                lengths[chains])  # fmt: skip
        states[:, cols], residual[cols] = s, r
        if sensitivities:
            sens[:, cols, :] = d
    return states, sens, residual
