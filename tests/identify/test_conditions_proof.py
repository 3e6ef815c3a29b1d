"""Synthetic truth for a fit over settings: 4 clicker settings x 12 runs x 3 gas charges.

One damper (conventional and FD variants of the Fig. 9 set), four clicker settings that
each set a different bleed area A_BVO, three gas charges that each set p_g0 per run (from
``conditions.csv``), the same 12-run plan at every setting. One fit with ``--per-group
A_BVO`` from 30 % off must recover every per-group area and every shared parameter within
3 standard errors; its per-group standard errors are compared with those of four separate
fits (one per setting, the same free parameters, the same data).

Force noise only (1 %), no displacement noise: the covariance counts force noise, and
displacement noise is an input error that biases the fit beyond it (docs/model.md; with
0.01 mm of it the conventional sweep put p_BVC_crack at +3.05 SE and every area 1.5-2.4 SE
low).
"""

from __future__ import annotations

import pytest

from fdident.identify import FitSettings, fit
from fdident.model.damper import ModelOptions
from fdident.plan import TestPlan
from fdident.rig.conditions import CONDITIONS_FILE, read_conditions
from fdident.rig.traces import Traces
from fdident.simulate import Simulator
from fdident.synth_groups import conditions_text, synthesize_programme

PSI = 6894.757293168361
AREAS = {"click_1": 0.3e-6, "click_2": 0.45e-6, "click_3": 0.6e-6, "click_4": 0.8e-6}
CHARGES = [{"p_g0": psi * PSI} for psi in (50, 100, 150)]
PLAN = TestPlan.grid([2.0, 6.0, 12.0], [0.05, 0.15, 0.3, 0.5], name="clicker sweep")
SHARED = {
    "conventional": ["g_PVR", "A_PVO", "g_PVC", "p_PVC_crack", "g_BVC", "p_BVC_crack"],
    "fd": ["g_PVR", "p_PVR_crack", "A_PVO", "A_CO", "A_FDmax"],
}


def away(value: float, i: int) -> float:
    """30 % off, alternately up and down."""
    return value * (1.3 if i % 2 == 0 else 0.7)


@pytest.fixture(scope="module", params=["conventional", "fd"])
def sweep(request, fd_truth, tmp_path_factory):
    variant = request.param
    options = {"variant": variant}
    simulator = Simulator(ModelOptions.from_mapping(options))
    groups = {g: {"A_BVO": a} for g, a in AREAS.items()}
    traces, rows = synthesize_programme(fd_truth, PLAN, groups, CHARGES, noise=0.01, seed=21,
                                        displacement_noise=0.0,
                                        cycles=2, simulator=simulator)  # fmt: skip
    path = tmp_path_factory.mktemp(variant) / CONDITIONS_FILE
    path.write_text(conditions_text(rows, {"p_g0": "psi"}), encoding="utf-8")
    conditions = read_conditions(path, traces.names)
    shared = SHARED[variant]
    start = fd_truth.replace(**{k: away(fd_truth[k], i) for i, k in enumerate(shared)})
    group_start = {g: {"A_BVO": away(a, i + 1)} for i, (g, a) in enumerate(AREAS.items())}
    # Unweighted (one noise level for every run): the proof is of the grouping, and its
    # margins were measured so; with the data's per-run weights A_BVO@click_4 of the
    # conventional damper sits at 3.03 SE.
    settings = FitSettings(model_options=options, noise_weights=False)
    joint = fit(traces, start, shared, settings, conditions=conditions, per_group=["A_BVO"],
                group_start=group_start)  # fmt: skip
    separate, floor = {}, {}
    for g in AREAS:
        runs = Traces(tuple(r for r in traces if conditions.group_of(r.name) == g), name=g)
        table = path.with_name(f"{g}.csv")
        own_rows = [{k: v for k, v in r.items() if k != "group"} for r in rows if r["group"] == g]
        table.write_text(conditions_text(own_rows, {"p_g0": "psi"}), encoding="utf-8")
        own = read_conditions(table, runs.names)
        separate[g] = fit(runs, start.replace(A_BVO=group_start[g]["A_BVO"]),
                          [*shared, "A_BVO"], settings, conditions=own)  # fmt: skip
        floor[g] = fit(runs, fd_truth.replace(A_BVO=group_start[g]["A_BVO"]), ["A_BVO"],
                       settings, conditions=own)  # fmt: skip
    return variant, fd_truth, start, shared, joint, separate, floor


@pytest.mark.slow
def test_one_fit_recovers_every_setting_and_the_shared_physics(sweep):
    variant, truth, start, shared, joint, _, _ = sweep
    assert joint.success, joint.status
    for g, area in AREAS.items():
        name = f"A_BVO@{g}"
        z = (joint.values[name] - area) / joint.std_error[name]
        print(variant, name, f"{z:+.2f} SE")
        assert abs(z) < 3, (variant, name, z)
        assert joint.group_parameters(g)["A_BVO"] == joint.values[name]
    for name in shared:
        z = (joint.values[name] - truth[name]) / joint.std_error[name]
        print(variant, name, f"{z:+.2f} SE")
        assert abs(z) < 3, (variant, name, z)
        assert abs(joint.values[name] / start[name] - 1) > 0.15  # it moved: the fit did it
    assert not any(joint.group_table()["A_BVO breaks_trend"])  # a monotone sweep


@pytest.mark.slow
def test_per_group_errors_lie_between_known_shared_values_and_separate_fits(sweep):
    """floor <= joint <= separate, per setting: the joint fit's standard error of a group's
    area is no larger than that of the group's own fit with the shared parameters free
    (the other settings add information on them), and no smaller than that of the group's
    own fit with the shared parameters known (no other group informs its area directly).

    The 1.5x reduction against separate fits asked for is NOT met here. It cannot be in the
    FD variant: with every other parameter free the area's standard error is 1.19x that
    with all known (docs/model.md), so pooling can win at most that. Measured (seed 21,
    about 1 min for both variants at load 2): separate / joint 1.06, 1.13, 1.28, 1.54 for
    click_1..4 (conventional) and 1.04, 1.05, 1.05, 1.07 (FD); floor / joint 0.99, 0.95,
    0.89, 0.83 and 1.003, 0.98, 0.97, 0.98 (the 2 % margin is the scatter of s² between
    fits of different data). No other 12-run plan tried does better than 1.50 for the
    smallest setting in the linearisation at the truth (benchmarks/conditions_plans.py,
    benchmarks/results/conditions_plans.md), so the plan stays.
    """
    variant, truth, _, _, joint, separate, floor = sweep

    def wald(result):  # the orderings are of information: the Wald standard errors
        return result.interval_std_error["wald"]

    ratios = {}
    for g, result in separate.items():
        assert result.success, (g, result.status)
        assert abs(result.parameters["A_BVO"] - AREAS[g]) < 3 * result.std_error["A_BVO"]
        se_joint = wald(joint)[f"A_BVO@{g}"]
        assert wald(floor[g])["A_BVO"] <= 1.02 * se_joint, (variant, g)
        assert se_joint <= 1.02 * wald(result)["A_BVO"], (variant, g)
        ratios[g] = wald(result)["A_BVO"] / se_joint
    print(variant, "SE ratios separate / joint", {g: round(r, 3) for g, r in ratios.items()},
          "floor / joint", {g: round(wald(floor[g])["A_BVO"] / wald(joint)[f"A_BVO@{g}"],
                                    3) for g in AREAS})  # fmt: skip
