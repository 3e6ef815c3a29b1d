"""The outcome of a fit over a damper's settings: shared values once, per-group values each.

:class:`GroupFitResult` is a :class:`fdident.identify.result.FitResult` whose fitted values
include per-group ones (``A_BVO@click_12``; :mod:`fdident.identify.conditions`). Its
``parameters`` are the shared set (start values where a parameter is per group or set per
run); :meth:`GroupFitResult.group_parameters` and :meth:`GroupFitResult.run_parameters`
give the set of a group and of a run (its own conditions applied).

``fitted.yaml`` stays a valid ``--params`` file: ``parameters`` holds the shared values (a
per-group parameter at its start value, with a note), ``groups`` one entry per group with
its fitted values, their standard errors and intervals, its runs and the recorded
quantities the group holds one value of; ``conditions`` the per-run values of the table.
``--group NAME`` (:func:`fdident.parameter_groups.load_group_parameters`) selects a group.

The trend over the settings (:func:`trend_breaks`): the groups in the order of their
setting (the first recorded quantity of ``conditions.csv`` that each group holds one
number of, e.g. ``I [A]``; else the order of the table), the direction that of a weighted
straight line through the values, and a group *breaks the trend* when it lies outside the
range of its neighbours (an end group: on the wrong side of its one neighbour) by more
than TREND_Z combined standard errors. A clicker sweep should give a monotone orifice area;
a flagged group is a setting the fit or the rig got wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from fdident.identify.conditions import label, parameter_of
from fdident.identify.result import FitResult
from fdident.parameters import SPECS, ParameterSet
from fdident.units import from_si

#: Combined standard errors beyond its neighbours' range that make a group break the trend
#: (two-sided, about 5 % for one comparison of normal estimates).
TREND_Z = 1.96


def fitted_values(result) -> dict[str, float]:
    """Every fitted value of ``result`` by the name the fit gives it [SI]: the free
    parameters, and after a per-group fit ``NAME@GROUP`` for each group's value."""
    values = getattr(result, "values", None) or {}
    return {name: float(values[name] if name in values else result.parameters[name])
            for name in result.free}  # fmt: skip


def start_values(result) -> dict[str, float]:
    """The start of every fitted value of ``result`` [SI] (each group's its own)."""
    mapping = getattr(result, "mapping", None)
    if mapping is not None:
        return dict(zip(mapping.labels, map(float, mapping.start_values), strict=True))
    return {name: float(result.start[name]) for name in result.free}


def group_starts(result) -> dict[str, dict[str, float]] | None:
    """{group: {parameter: start [SI]}} of a per-group fit (None for any other)."""
    mapping = getattr(result, "mapping", None)
    if mapping is None or not mapping.per_group:
        return None
    return mapping.by_group(mapping.start_values)


def trend_breaks(values, std_errors, z: float = TREND_Z) -> list[bool]:
    """Which of ``values`` (in setting order, with ``std_errors``) break a monotone trend.

    The direction is the sign of the slope of the inverse-variance weighted straight line
    through (index, value). A value is out of order when it lies below the smaller or above
    the larger of its two neighbours by more than ``z``·√(SE² + SE_neighbour²) (an end value:
    when it steps from its one neighbour against the direction by more than that). Of the
    values out of order, the one farthest from its neighbours (from their mean, an end one
    from its neighbour, in combined standard errors) is flagged and set aside, and the test
    is repeated on the others until none is out of order: a dip flags the group that dips,
    not its neighbours. Fewer than three values have no trend to break.
    """
    v, s = np.asarray(values, dtype=float), np.asarray(std_errors, dtype=float)
    n = len(v)
    flagged = [False] * n
    if n < 3 or not np.all(np.isfinite(v)):
        return flagged
    se = np.where(np.isfinite(s), s, np.inf)
    w = np.where(np.isfinite(se) & (se > 0), 1.0 / np.where(se > 0, se, 1.0) ** 2, 0.0)
    if w.sum() == 0:
        w = np.ones(n)
    x = np.arange(n, dtype=float)
    direction = np.sign(np.sum(w * (x - np.sum(w * x) / w.sum()) * v))
    kept = list(range(n))
    while len(kept) >= 3:
        scores = []
        for position, k in enumerate(kept):
            if position in (0, len(kept) - 1):
                j = kept[1] if position == 0 else kept[-2]
                step = (v[j] - v[k]) if position == 0 else (v[k] - v[j])
                combined = math.hypot(se[k], se[j])
                out = direction * step < -z * combined
                scores.append(abs(step) / combined if out else 0.0)
                continue
            a, b = kept[position - 1], kept[position + 1]
            low, high = (a, b) if v[a] <= v[b] else (b, a)
            out = (v[low] - v[k] > z * math.hypot(se[k], se[low])
                   or v[k] - v[high] > z * math.hypot(se[k], se[high]))  # fmt: skip
            middle = 0.5 * (v[a] + v[b])
            scores.append(abs(v[k] - middle) / math.hypot(se[k], 0.5 * math.hypot(se[a], se[b]))
                          if out else 0.0)  # fmt: skip
        worst = int(np.argmax(scores))
        if scores[worst] == 0.0:
            break
        flagged[kept.pop(worst)] = True
    return flagged


@dataclass
class GroupFitResult(FitResult):
    """A fit with per-run conditions and per-group values (module docstring)."""

    mapping: object = None
    conditions: object = None
    values: dict[str, float] = field(default_factory=dict)  # every fitted value [SI]

    def attach(self, mapping, conditions, values) -> None:
        """Record the mapping, the conditions and the fitted values (by name) [SI]."""
        self.mapping, self.conditions = mapping, conditions
        self.values = dict(zip(mapping.labels, map(float, values), strict=True))

    # Parameter sets --------------------------------------------------------------------------

    @property
    def groups(self) -> list[str]:
        return list(self.mapping.groups)

    @property
    def per_group(self) -> list[str]:
        return list(self.mapping.per_group)

    @property
    def shared(self) -> list[str]:
        return [n for n, g in zip(self.free, self.mapping.label_groups, strict=True) if g is None]

    def group_parameters(self, group: str | None) -> ParameterSet:
        """The shared set with ``group``'s fitted values (None: the shared set)."""
        if group is None or not self.per_group:
            return self.parameters
        if group not in self.mapping.groups:
            self.conditions.runs_of(group)  # raises: a group with no run
        changes = {name: self.values[label(name, group)] for name in self.per_group}
        return ParameterSet({**self.parameters, **changes},
                            source=f"{self.parameters.source}, group {group}")  # fmt: skip

    def run_parameters(self, run: str) -> ParameterSet:
        """The parameter set run ``run`` was fitted with: its group's, its conditions'."""
        group = None if self.conditions is None else self.conditions.group_of(run)
        params = self.group_parameters(group if self.per_group else None)
        fixed = {} if self.conditions is None else self.conditions.values_for(run)
        return params.replace(**fixed) if fixed else params

    # Tables ---------------------------------------------------------------------------------

    def setting(self) -> tuple[str | None, list[str]]:
        """The quantity the groups are ordered by (None: table order) and the groups in order."""
        groups = self.groups
        if self.conditions is not None:
            for name, unit in self.conditions.recorded_units.items():
                per = [self.conditions.recorded_for(g).get(name) for g in groups]
                if all(isinstance(v, float) for v in per) and len(set(per)) == len(per):
                    order = sorted(range(len(groups)), key=lambda i: per[i])
                    return f"{name} [{unit}]", [groups[i] for i in order]
        return None, groups

    def group_table(self) -> pd.DataFrame:
        """One row per group (setting order): runs, setting, each per-group value with its
        standard error and 95 % CI in the file unit, and whether it breaks the trend."""
        setting, groups = self.setting()
        rows = [{"group": g, "runs": len(self.conditions.runs_of(g))} for g in groups]
        if setting is not None:
            name = setting.rsplit(" [", 1)[0]
            for row in rows:
                row[setting] = self.conditions.recorded_for(row["group"])[name]
        for name in self.per_group:
            unit = SPECS[name].file_unit
            labels = [label(name, g) for g in groups]
            values = [self.values[lab] for lab in labels]
            ses = [self.std_error[lab] for lab in labels]
            breaks = trend_breaks(values, ses)
            for row, lab, v, se, flag in zip(rows, labels, values, ses, breaks, strict=True):
                low, high = self.ci95[lab]
                row[f"{name} [{unit}]"] = from_si(v, unit)
                row[f"{name} std_error [{unit}]"] = from_si(se, unit)
                row[f"{name} ci95_low [{unit}]"] = from_si(low, unit)
                row[f"{name} ci95_high [{unit}]"] = from_si(high, unit)
                row[f"{name} breaks_trend"] = flag
        return pd.DataFrame(rows)

    def trend_warnings(self) -> list[str]:
        table = self.group_table()
        out = []
        for name in self.per_group:
            flagged = table.loc[table[f"{name} breaks_trend"], "group"].tolist()
            if flagged:
                out.append(f"{name}: group(s) {', '.join(flagged)} break the monotone trend "
                           f"over the settings (beyond {TREND_Z} combined SE of their "
                           "neighbours)")  # fmt: skip
        return out

    # Output ---------------------------------------------------------------------------------

    def _shared_view(self) -> FitResult:
        """This result restricted to the shared values (for the plain document and report)."""
        keep = [i for i, g in enumerate(self.mapping.label_groups) if g is None]
        names = [self.free[i] for i in keep]
        return replace(
            self, free=names,
            std_error={n: self.std_error[n] for n in names},
            ci95={n: self.ci95[n] for n in names},
            correlation=self.correlation[np.ix_(keep, keep)],
        )  # fmt: skip

    def document(self, data_hash: str = "", force: bool = False) -> dict:
        """``fitted.yaml``: the shared values, one entry per group, the per-run conditions."""
        doc = FitResult.document(self._shared_view(), data_hash, force)
        doc["fit"]["free"] = list(self.free)
        doc["fit"]["per_group"] = self.per_group
        doc["fit"]["correlation"] = {
            "names": list(self.free),
            "matrix": [[round(float(c), 6) for c in row] for row in self.correlation],
        }
        doc["fit"]["trend_warnings"] = self.trend_warnings()
        for name in self.per_group:
            doc["parameters"][name]["note"] = (
                "fitted per group (see 'groups'); this is its start value: select a group "
                "with --group NAME"
            )
        groups = {}
        for group in self.groups:
            entries = {}
            for name in self.per_group:
                unit = SPECS[name].file_unit
                lab = label(name, group)
                entries[name] = {
                    "value": from_si(self.values[lab], unit), "unit": unit,
                    "std_error": from_si(self.std_error[lab], unit),
                    "ci95": [from_si(v, unit) for v in self.ci95[lab]],
                    "method": self.interval_method,
                    "intervals": {m: [from_si(v, unit) for v in ci[lab]]
                                  for m, ci in self.intervals.items() if lab in ci},
                    "start": from_si(self.mapping.start_values[self.free.index(lab)], unit),
                }  # fmt: skip
            groups[group] = {
                "runs": self.conditions.runs_of(group),
                "recorded": {f"{n} [{self.conditions.recorded_units[n]}]": v
                             for n, v in self.conditions.recorded_for(group).items()},
                "parameters": entries,
            }  # fmt: skip
        if groups:
            doc["groups"] = groups
        if self.conditions is not None:
            c = self.conditions
            doc["conditions"] = {
                "file": str(c.path),
                "per_run": {
                    f"{name} [{c.parameter_units[name]}]": {
                        run: from_si(value, c.parameter_units[name])
                        for run, value in column.items()
                    }
                    for name, column in c.parameters.items()
                },
                "recorded": {f"{n} [{c.recorded_units[n]}]": dict(column)
                             for n, column in c.recorded.items()},
            }  # fmt: skip
        return doc

    def report(self, measurements=None, fit_dir=None) -> str:
        """``fit_report.md``: the shared values as in a plain fit, then the per-group table,
        the trend, the conditions of each run and the full correlation matrix."""
        text = FitResult.report(self._shared_view(), measurements, fit_dir)
        lines = ["", "## Conditions", ""]
        if self.conditions is not None:
            lines += [f"- {self.conditions.describe()}"]
            fixed = ", ".join(self.conditions.parameters) or "none"
            lines += [f"- parameters set per run by the table (fixed): {fixed}"]
        if self.per_group:
            lines += [f"- fitted once per group: {', '.join(self.per_group)}; "
                      f"shared by every run: {', '.join(self.shared) or 'none'}"]  # fmt: skip
            setting, _ = self.setting()
            table = self.group_table()
            lines += ["", "## Per-group parameters", "",
                      f"Groups in the order of {setting or 'the conditions table'}; "
                      f"95 % intervals: **{self.interval_method}** ({self.method_reason()}), "
                      "as for the shared values; 'breaks trend': outside its neighbours' range by "
                      f"more than {TREND_Z} combined standard errors "
                      "(fdident.identify.groups.trend_breaks).", ""]  # fmt: skip
            head = ["group", "runs", *([setting] if setting else [])]
            cols = []
            for name in self.per_group:
                unit = SPECS[name].file_unit
                cols.append(name)
                head += [f"{name} [{unit}]", "std. error", "95 % CI", "breaks trend"]
            lines += ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
            for _, row in table.iterrows():
                cells = [str(row["group"]), str(row["runs"])]
                if setting:
                    cells.append(f"{row[setting]:g}")
                for name in cols:
                    unit = SPECS[name].file_unit
                    cells += [f"{row[f'{name} [{unit}]']:.5g}",
                              f"{row[f'{name} std_error [{unit}]']:.3g}",
                              f"[{row[f'{name} ci95_low [{unit}]']:.5g}, "
                              f"{row[f'{name} ci95_high [{unit}]']:.5g}]",
                              "**yes**" if row[f"{name} breaks_trend"] else "no"]  # fmt: skip
                lines.append("| " + " | ".join(cells) + " |")
            flagged = [f"- {w}" for w in self.trend_warnings()]
            lines += ["", *(flagged or ["- no group breaks the trend"])]
            lines += ["", "Plot: [groups.png](groups.png); table: groups.csv."]
        if len(self.free) > 1:
            lines += [
                "",
                "## Correlation of every fitted value",
                "",
                "| | " + " | ".join(self.free) + " |",
                "|---" * (len(self.free) + 1) + "|",
            ]
            for name, row in zip(self.free, self.correlation, strict=True):
                lines.append(f"| {name} | " + " | ".join(f"{c:+.2f}" for c in row) + " |")
        return text + "\n".join(lines) + "\n"

    def intervals_section(self) -> list[str]:
        """The plain report's intervals by method, with a row for each group's value of each
        per-group parameter after the shared ones."""
        lines = FitResult.intervals_section(self)
        if not lines or not self.per_group:
            return lines
        methods = list(self.intervals)
        rows = []
        for group in self.groups:
            for name in self.per_group:
                unit, lab = SPECS[name].file_unit, label(name, group)
                cells = [
                    "[{:.5g}, {:.5g}]".format(*(from_si(v, unit) for v in ci[lab]))
                    if lab in ci
                    else "-"
                    for ci in (self.intervals[m] for m in methods)
                ]
                rows.append(f"| {lab} [{unit}] | " + " | ".join(cells) + " |")
        end = next(i for i, line in enumerate(lines) if line.startswith("| parameter |"))
        while end + 1 < len(lines) and lines[end + 1].startswith("|"):
            end += 1  # the last row of the shared values' table
        return lines[: end + 1] + rows + lines[end + 1 :]

    def profile_section(self, measurements=None, fit_dir=None) -> list[str]:
        """The plain report's ``fdident profile`` command, with ``--per-group`` and every
        group's value of each per-group parameter to profile."""
        lines = FitResult.profile_section(self, measurements, fit_dir)
        if not self.per_group:
            return lines
        names = ",".join(self.per_group)
        out = []
        for line in lines:
            if line.lstrip().startswith("fdident profile "):
                head, _, tail = line.partition(" --profile ")
                profiled, _, rest = tail.partition(" ")
                line = f"{head} --per-group {names} --profile {profiled},{names} {rest}"
            out.append(line)
        return out

    def write_outputs(self, folder: str | Path) -> list[Path]:
        """``groups.csv`` and ``groups.png`` (each per-group value against the setting)."""
        if not self.per_group:
            return []
        folder = Path(folder)
        table = self.group_table()
        csv = folder / "groups.csv"
        table.to_csv(csv, index=False, float_format="%.8g")
        return [csv, plot_groups(table, self.per_group, self.setting()[0], folder / "groups.png")]


WIDE_INTERVAL = 10.0  # an interval spanning more than this factor is drawn on a log axis


def value_scale(low: np.ndarray, high: np.ndarray) -> str:
    """``"log"`` when every interval is positive and one spans more than WIDE_INTERVAL (on a
    linear axis it would flatten every other group's value and trend), else ``"linear"``."""
    finite = np.isfinite(low) & np.isfinite(high)
    if not finite.any() or np.any(low[finite] <= 0):
        return "linear"
    return "log" if np.max(high[finite] / low[finite]) > WIDE_INTERVAL else "linear"


def plot_groups(table: pd.DataFrame, names, setting: str | None, path: Path) -> Path:
    """Each per-group parameter against the setting, with its 95 % interval; groups that
    break the trend in red."""
    from fdident.analysis.plots import new_figure, save_figure

    figure = new_figure((5.0 * len(names), 4.0), 100)
    x = table[setting].to_numpy(float) if setting else np.arange(len(table), dtype=float)
    for i, name in enumerate(names):
        axes = figure.add_subplot(1, len(names), i + 1)
        unit = SPECS[name].file_unit
        y = table[f"{name} [{unit}]"].to_numpy(float)
        low = y - table[f"{name} ci95_low [{unit}]"].to_numpy(float)
        high = table[f"{name} ci95_high [{unit}]"].to_numpy(float) - y
        bad = table[f"{name} breaks_trend"].to_numpy(bool)
        axes.errorbar(x[~bad], y[~bad], yerr=[low[~bad], high[~bad]], fmt="o-", capsize=4,
                      color="tab:blue", label="fitted, 95 % CI")  # fmt: skip
        if bad.any():
            axes.errorbar(x[bad], y[bad], yerr=[low[bad], high[bad]], fmt="s", capsize=4,
                          color="tab:red", label="breaks the trend")  # fmt: skip
        if setting is None:
            axes.set_xticks(x, table["group"].tolist())
        else:
            for xi, yi, g in zip(x, y, table["group"], strict=True):
                axes.annotate(str(g), (xi, yi), textcoords="offset points", xytext=(4, 4),
                              fontsize=8)  # fmt: skip
        axes.set_yscale(value_scale(y - low, y + high))
        axes.set_xlabel(setting or "group")
        axes.set_ylabel(f"{name} [{unit}]")
        axes.set_title(f"{name} per group ({SPECS[name].meaning})", fontsize=9)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8)
    return save_figure(figure, path)


__all__ = [
    "GroupFitResult",
    "TREND_Z",
    "fitted_values",
    "group_starts",
    "parameter_of",
    "plot_groups",
    "start_values",
    "trend_breaks",
    "value_scale",
]
