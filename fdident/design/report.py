"""What a design writes: the rig-ready ``plan.csv``, ``design_report.md`` and ``design.png``.

``plan.csv`` is the canonical plan form (``file,frequency [Hz],peak_velocity [m/s],amplitude
[mm]``), written by the canonical writer (:mod:`fdident.rig.writer`) and read back by
:func:`fdident.rig.canonical.plan_entries`; ``file`` names the CSV the rig should record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fdident.analysis.plots import new_figure, save_figure
from fdident.parameters import SPECS
from fdident.rig.writer import _plan_csv
from fdident.units import from_si

#: A scaled standard error above this (a factor e for log-scaled parameters): not determined.
UNDETERMINED_SE = 1.0


@dataclass(frozen=True)
class _PlanRow:
    """A plan row in the shape the canonical writer takes (a run's name and plan entry)."""

    name: str
    frequency: float
    peak_velocity: float
    amplitude: float

    def plan(self) -> dict[str, float]:
        return {"frequency": self.frequency, "peak_velocity": self.peak_velocity,
                "amplitude": self.amplitude}  # fmt: skip


def plan_order(tests):
    """Tests in the order of Tab. 3: velocity-major, then frequency."""
    return sorted(tests, key=lambda t: (t.peak_velocity, t.frequency))


def plan_csv_text(tests) -> str:
    """The canonical ``plan.csv`` text of the designed tests."""
    rows = [_PlanRow(t.name, t.frequency, t.peak_velocity, t.amplitude) for t in plan_order(tests)]
    return _plan_csv(rows)


def write_design(design, out_dir: Path, params_source: str) -> list[Path]:
    """Write ``plan.csv``, ``design_report.md``, ``design.png`` and ``candidates.csv``."""
    out_dir = Path(out_dir)
    paths = [out_dir / "plan.csv", out_dir / "design_report.md", out_dir / "candidates.csv"]
    paths[0].write_text(plan_csv_text(design.chosen), encoding="utf-8")
    paths[1].write_text(report_text(design, params_source), encoding="utf-8")
    candidate_frame(design).to_csv(paths[2], index=False, float_format="%.6g")
    paths.append(plot_design(design, out_dir / "design.png"))
    return paths


def candidate_frame(design):
    """One row per candidate: the test, its peak force, noise, samples, status, chosen."""
    import pandas as pd

    chosen = {t.name for t in design.chosen}
    rows = []
    for test, sensitivity in zip(design.candidates, design.sensitivity, strict=True):
        info = test.info
        rows.append({
            "file": f"{test.name}.csv",
            "frequency [Hz]": test.frequency,
            "peak_velocity [m/s]": test.peak_velocity,
            "amplitude [mm]": test.amplitude * 1e3,
            "amplitude_limited": test.amplitude_limited,
            "peak_force [N]": math.nan if info is None else info.peak_force,
            "noise [N]": test.sigma,
            "residual_samples": test.residual_samples,
            "information tr(C M)": sensitivity,
            "status": test.status,
            "chosen": test.name in chosen,
        })  # fmt: skip
    return pd.DataFrame(rows)


def _se_cell(summary, index: int, design) -> str:
    name = design.free[index]
    se_theta = summary.se_theta[index]
    if se_theta > UNDETERMINED_SE:
        return "not determined"
    if design.scaling.kinds[index] == "log":
        return f"{100 * se_theta:.3g} %"
    spec = SPECS[name]
    return f"{from_si(summary.se[index], spec.file_unit):.3g} {spec.file_unit}"


def _existing_conditions_lines(design) -> list[str]:
    """Where the existing runs' own conditions (``conditions.csv``) set them apart."""
    if not design.existing_conditions:
        return []
    parts = []
    for name, (low, high) in design.existing_conditions.items():
        unit = SPECS[name].file_unit
        parts.append(f"{name} {from_si(low, unit):.4g}–{from_si(high, unit):.4g} {unit}")
    return ["- existing runs: each evaluated at its own conditions (conditions.csv and the "
            "parameter file's groups): " + "; ".join(parts) + "; new tests at the design "
            "point"]  # fmt: skip


def report_text(design, params_source: str) -> str:
    """``design_report.md``: the plan, the predicted standard errors, the criterion."""
    c, lim, s, noise = design.criterion, design.limits, design.sampling, design.noise
    weights = ", ".join(f"{n}={w:g}" for n, w in zip(design.free, c.weights, strict=True))
    limited = sum(t.amplitude_limited for t in design.candidates)
    force_excluded = [t for t in design.candidates if t.status.startswith("above")]
    failed = [t for t in design.candidates if t.info is None]
    n_ok = sum(t.status == "ok" for t in design.candidates)
    lines = [
        f"# Design of the next {len(design.chosen)} rig tests ({c.kind}-optimal)",
        "",
        f"- damper: `{params_source}` (the design point: the information is linearised there)",
        f"- free parameters: {', '.join(design.free)}; weights {weights}",
        f"- criterion: {_criterion_words(c.kind)}; value {design.result.value:.6g} "
        f"(greedy start {design.result.greedy_value:.6g}, {design.result.swaps} exchanges)",
        f"- rig limits: stroke ±{lim.stroke * 1e3:.4g} mm, force {lim.max_force:.4g} N, "
        f"velocity {lim.max_velocity:.4g} m/s",
        f"- candidate grid: {len(lim.frequencies)} frequencies "
        f"{lim.frequencies[0]:g}–{lim.frequencies[-1]:g} Hz × {len(lim.velocities)} peak "
        f"velocities {lim.velocities[0]:g}–{lim.velocities[-1]:g} m/s; "
        f"{len(design.candidates)} candidates, {limited} amplitude-limited by the stroke, "
        f"{len(force_excluded)} above the force limit, {len(failed)} not evaluated; "
        f"{n_ok} eligible",
        f"- recording of a new test: {s.sample_rate:g} Hz, {s.cycles:g} cycles; the fit "
        "skips its first shooting interval",
        f"- force noise of a new test: σ = {100 * noise.fraction:.3g} % of its peak force + "
        f"{noise.floor:.3g} N ({noise.source})",
        "- information: the fit's Radau sample-map sensitivities at the periodic cycle, "
        "scaled parameters, a force offset per test eliminated",
        *_existing_conditions_lines(design),
        "",
        "## Designed plan (`plan.csv`)",
        "",
        "| # | frequency [Hz] | peak velocity [m/s] | amplitude [mm] | peak force [N] | "
        "noise σ [N] | samples | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(plan_order(design.chosen), start=1):
        note = "amplitude-limited (stroke)" if t.amplitude_limited else ""
        lines.append(f"| {i} | {t.frequency:g} | {t.peak_velocity:g} | {t.amplitude * 1e3:.4g} "
                     f"| {t.info.peak_force:.0f} | {t.sigma:.3g} | {t.residual_samples} "
                     f"| {note} |")  # fmt: skip
    lines += ["", "## Predicted standard errors", "",
              "Relative standard error for log-scaled parameters, else in the parameter's "
              f"unit; 'not determined' beyond a factor e (scaled SE > {UNDETERMINED_SE:g}).",
              ""]  # fmt: skip
    summaries = design.summaries
    lines.append("| parameter | value | " + " | ".join(m.label for m in summaries) + " |")
    lines.append("|---|---|" + "---|" * len(summaries))
    for i, name in enumerate(design.free):
        spec = SPECS[name]
        value = f"{from_si(design.params[name], spec.file_unit):.4g} {spec.file_unit}"
        cells = [_se_cell(m, i, design) for m in summaries]
        lines.append(f"| {name} | {value} | " + " | ".join(cells) + " |")
    lines.append("| **runs** | | " + " | ".join(str(m.runs) for m in summaries) + " |")
    lines.append("| **recorded time [s]** | | "
                 + " | ".join(f"{m.recorded_seconds:.3g}" for m in summaries) + " |")  # fmt: skip
    lines.append(f"| **criterion {c.kind}** | | "
                 + " | ".join(f"{m.criterion:.4g}" for m in summaries) + " |")  # fmt: skip
    ratio = _geometric_ratios(design)
    if ratio:
        lines += [
            "",
            "Geometric mean of the standard errors relative to the designed plan: "
            + "; ".join(f"{label} {value:.3g}×" for label, value in ratio)
            + ".",
        ]
    if failed:
        lines += ["", "## Candidates not evaluated", ""]
        lines += [f"- {t.name}: {t.status}" for t in failed]
    lines.append("")
    return "\n".join(lines)


def _geometric_ratios(design) -> list[tuple[str, float]]:
    reference = design.summary("designed").se_theta
    out = []
    for m in design.summaries[1:]:
        out.append((m.label, float(np.exp(np.mean(np.log(m.se_theta / reference))))))
    return out


def _criterion_words(kind: str) -> str:
    return {
        "D": "D (ln det of the predicted covariance of the scaled parameters)",
        "A": "A (weighted sum of the predicted variances of the scaled parameters)",
        "E": "E (largest eigenvalue of the weighted predicted covariance)",
    }[kind]


def plot_design(design, path: Path, size=(8.0, 6.0), dpi: int = 100) -> Path:
    """Chosen tests over the candidate grid, each candidate sized by its information
    tr(C M_j) relative to the designed plan (log frequency × log peak velocity)."""
    figure = new_figure(size, dpi)
    axes = figure.subplots()
    info = np.nan_to_num(design.sensitivity, nan=0.0)
    top = float(info.max()) or 1.0
    groups = {
        "candidate": [t for t in design.candidates if t.status == "ok" and not t.amplitude_limited],
        "amplitude-limited candidate": [t for t in design.candidates
                                        if t.status == "ok" and t.amplitude_limited],
    }  # fmt: skip
    index = {t.name: i for i, t in enumerate(design.candidates)}
    for (label, tests), marker in zip(groups.items(), ("o", "^"), strict=True):
        if tests:
            axes.scatter([t.frequency for t in tests], [t.peak_velocity for t in tests],
                         s=[10 + 400 * info[index[t.name]] / top for t in tests],
                         marker=marker, color="tab:blue", alpha=0.35, label=label)  # fmt: skip
    excluded = [t for t in design.candidates if t.status != "ok"]
    if excluded:
        axes.scatter(
            [t.frequency for t in excluded],
            [t.peak_velocity for t in excluded],
            marker="x",
            color="grey",
            label="beyond the force limit / not evaluated",
        )
    if design.existing:
        axes.scatter([t.frequency for t in design.existing],
                     [t.peak_velocity for t in design.existing], marker="+", s=80,
                     color="black", label="existing runs")  # fmt: skip
    axes.scatter([t.frequency for t in design.chosen], [t.peak_velocity for t in design.chosen],
                 s=160, facecolors="none", edgecolors="tab:red", linewidths=2,
                 label=f"designed ({len(design.chosen)})")  # fmt: skip
    f = np.geomspace(design.limits.frequencies[0], design.limits.frequencies[-1], 50)
    reach = max((t.amplitude for t in design.candidates), default=design.limits.stroke)
    axes.plot(f, 2 * np.pi * f * reach, color="grey", linewidth=0.8, linestyle="--",
              label=f"stroke ±{reach * 1e3:.3g} mm")  # fmt: skip
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_ylim(0.8 * design.limits.velocities[0], 1.25 * design.limits.max_velocity)
    axes.set_xlabel("frequency f [Hz]")
    axes.set_ylabel("peak velocity v [m/s]")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=7, loc="lower right")
    axes.set_title(f"{design.criterion.kind}-optimal {len(design.chosen)} tests; marker area: "
                   "information tr(C·M) of each candidate", fontsize=9)  # fmt: skip
    return save_figure(figure, path)
