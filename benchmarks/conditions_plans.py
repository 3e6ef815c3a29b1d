"""Which 12-run plan per setting lets one fit over four settings beat four separate fits?

Run: ``.venv/bin/python benchmarks/conditions_plans.py [--plans NAME,...]`` (a few minutes).

The linearisation at the truth, no fits: the case of ``tests/identify/test_conditions_proof.py``
(the Fig. 9 damper, conventional and FD variants, 4 clicker settings with A_BVO 0.3, 0.45,
0.6, 0.8 mm², 3 gas charges 50/100/150 psi set per run, 2 cycles per run, 1 % force noise,
unweighted least squares, the proof's shared parameters), for each candidate plan. Per
setting g the single-shooting Jacobian J_g of its 12 runs with respect to the shared
parameters and A_BVO (each run's force offset projected out, as in the fit) gives the
information I_g = J_gᵀJ_g. Then, with s_g² the setting's mean force-noise variance over its
residual samples (1 % of each run's peak force) and s² that of all four settings:

- separate fit of setting g: SE² = s_g² [I_g⁻¹]_AA;
- joint fit: the shared block Σ_g I_g[ss], each A_g coupled to it by I_g[sA]; SE² =
  s² [I⁻¹]_{A_g A_g} (the Wald errors the proof compares);
- floor: every other parameter known, SE² = s_g² / I_g[AA] (no joint fit can beat it).

Reported per plan and variant: separate / joint per setting (the proof asks ≥ 1.5 for every
setting), separate / floor (the most pooling could give), and the largest relative standard
error of any parameter in a separate fit (to see that the plan still determines them all).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

PSI = 6894.757293168361
AREAS = {"click_1": 0.3e-6, "click_2": 0.45e-6, "click_3": 0.6e-6, "click_4": 0.8e-6}
SHARED = {
    "conventional": ["g_PVR", "A_PVO", "g_PVC", "p_PVC_crack", "g_BVC", "p_BVC_crack"],
    "fd": ["g_PVR", "p_PVR_crack", "A_PVO", "A_CO", "A_FDmax"],
}
#: Candidate plans, 12 runs each: (frequencies [Hz], peak velocities [m/s]).
PLANS = {
    "today": ([2.0, 6.0, 12.0], [0.05, 0.15, 0.3, 0.5]),
    "low-velocity": ([2.0, 6.0, 12.0], [0.02, 0.05, 0.1, 0.15]),
    "very-low-velocity": ([2.0, 6.0, 12.0], [0.01, 0.02, 0.04, 0.08]),
    "frequency-spread": ([1.0, 2.0, 4.0, 6.0, 9.0, 12.0], [0.05, 0.3]),
    "low-v-frequency-spread": ([1.0, 2.0, 4.0, 6.0, 9.0, 12.0], [0.03, 0.1]),
    "velocity-sweep-6Hz": ([6.0], list(np.geomspace(0.02, 0.6, 12))),
    "high-frequency": ([6.0, 12.0, 18.0, 24.0], [0.05, 0.15, 0.3]),
    "wide": ([1.0, 4.0, 16.0], [0.02, 0.08, 0.25, 0.6]),
    "low-and-high-velocity": ([2.0, 6.0, 12.0], [0.03, 0.1, 0.3, 0.6]),
    "high-frequency-wide": ([6.0, 12.0, 24.0], [0.05, 0.1, 0.3, 0.6]),
    "very-high-frequency": ([12.0, 18.0, 24.0, 30.0], [0.05, 0.15, 0.3]),
    "frequency-spread-high": ([3.0, 6.0, 12.0, 18.0, 24.0, 30.0], [0.1, 0.4]),
}
FORCE_SCALE = 10.0  # one residual scale [N] for every setting, so informations add


def setting_information(truth, variant, plan, group, area, simulator):
    """(I_g, mean noise variance s_g² and samples, relative SEs of a separate fit)."""
    import tempfile

    from fdident.identify import FitSettings
    from fdident.identify.conditions import ParameterMapping
    from fdident.identify.problem import ShootingProblem
    from fdident.rig.conditions import read_conditions
    from fdident.synth_groups import conditions_text, synthesize_programme

    charges = [{"p_g0": psi * PSI} for psi in (50, 100, 150)]
    traces, rows = synthesize_programme(truth, plan, {group: {"A_BVO": area}}, charges,
                                        noise=0.01, seed=21, displacement_noise=0.0, cycles=2,
                                        simulator=simulator)  # fmt: skip
    free = [*SHARED[variant], "A_BVO"]
    params = truth.replace(A_BVO=area)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "conditions.csv"
        path.write_text(conditions_text([{k: v for k, v in r.items() if k != "group"}
                                         for r in rows], {"p_g0": "psi"}))  # fmt: skip
        conditions = read_conditions(path, traces.names)
    settings = FitSettings(model_options={"variant": variant}, noise_weights=False,
                           force_scale=FORCE_SCALE)  # fmt: skip
    mapping = ParameterMapping.build(traces.names, params, free, (), conditions)
    problem = ShootingProblem(list(traces), params, free, settings, mapping=mapping)
    theta = np.zeros(problem.n_free)
    w0 = problem.initial_guess(theta)
    _, jac = problem.offsets_eliminated(theta, problem.pinned_starts(w0))
    sigma = np.concatenate([np.full(len(lay.residual_samples), 0.01 * np.max(np.abs(run.force)))
                            for lay, run in zip(problem.layouts, traces, strict=True)])  # fmt: skip
    variance = float(np.mean((sigma / FORCE_SCALE) ** 2))
    information = jac.T @ jac
    covariance = variance * np.linalg.inv(information)
    relative = np.sqrt(np.diag(covariance))  # θ is ln p: SE(ln p) = relative SE
    return information, variance, len(sigma), relative


def study(variant: str, name: str) -> dict:
    from fdident.model.damper import ModelOptions
    from fdident.parameters import load_parameters
    from fdident.plan import TestPlan
    from fdident.simulate import Simulator

    truth = load_parameters(Path(__file__).resolve().parents[1] / "configs/paper_fig9_fit.yaml")
    frequencies, velocities = PLANS[name]
    plan = TestPlan.grid(frequencies, velocities, name=name)
    simulator = Simulator(ModelOptions.from_mapping({"variant": variant}))
    parts = {g: setting_information(truth, variant, plan, g, a, simulator)
             for g, a in AREAS.items()}  # fmt: skip
    n_s = len(SHARED[variant])
    n = n_s + len(AREAS)
    joint = np.zeros((n, n))
    samples = sum(p[2] for p in parts.values())
    variance = sum(p[1] * p[2] for p in parts.values()) / samples
    out = {"plan": name, "variant": variant, "separate/joint": {}, "separate/floor": {},
           "largest relative SE (separate)": 0.0}  # fmt: skip
    for k, (information, _, _, _) in enumerate(parts.values()):
        a = n_s + k
        joint[:n_s, :n_s] += information[:n_s, :n_s]
        joint[:n_s, a] = joint[a, :n_s] = information[:n_s, n_s]
        joint[a, a] = information[n_s, n_s]
    joint_cov = variance * np.linalg.inv(joint)
    for k, (g, (information, var_g, _, relative)) in enumerate(parts.items()):
        separate = math.sqrt(var_g * np.linalg.inv(information)[n_s, n_s])
        floor = math.sqrt(var_g / information[n_s, n_s])
        together = math.sqrt(joint_cov[n_s + k, n_s + k])
        out["separate/joint"][g] = round(separate / together, 3)
        out["separate/floor"][g] = round(separate / floor, 3)
        out["largest relative SE (separate)"] = max(out["largest relative SE (separate)"],
                                                    round(float(relative.max()), 4))  # fmt: skip
    out["largest relative SE (joint)"] = round(float(np.sqrt(np.diag(joint_cov)).max()), 4)
    return out


# A local search over plans ------------------------------------------------------------------

#: Candidate runs of the search: every (frequency, peak velocity) within the stroke, at each
#: of the three gas charges.
SEARCH_FREQUENCIES = [1.0, 2.0, 4.0, 6.0, 9.0, 12.0, 18.0, 24.0]
SEARCH_VELOCITIES = [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5]


def candidate_information(variant: str):
    """Per setting, per candidate run (frequency, velocity, charge index): its information
    JᵀJ (offset projected), its residual samples and its noise variance (scaled units)."""
    import tempfile
    from dataclasses import replace

    from fdident.identify import FitSettings
    from fdident.identify.conditions import ParameterMapping
    from fdident.identify.problem import ShootingProblem
    from fdident.model.damper import ModelOptions
    from fdident.parameters import load_parameters
    from fdident.plan import TestPlan
    from fdident.rig.conditions import read_conditions
    from fdident.simulate import Simulator
    from fdident.synth import synthesize
    from fdident.synth_groups import conditions_text

    truth = load_parameters(Path(__file__).resolve().parents[1] / "configs/paper_fig9_fit.yaml")
    simulator = Simulator(ModelOptions.from_mapping({"variant": variant}))
    plan = TestPlan.grid(SEARCH_FREQUENCIES, SEARCH_VELOCITIES, name="candidates")
    free = [*SHARED[variant], "A_BVO"]
    settings = FitSettings(model_options={"variant": variant}, noise_weights=False,
                           force_scale=FORCE_SCALE)  # fmt: skip
    out = {}
    for g, (group, area) in enumerate(AREAS.items()):
        params = truth.replace(A_BVO=area)
        runs, rows, keys = [], [], []
        for c, psi in enumerate((50, 100, 150)):
            traces, _ = synthesize(params.replace(p_g0=psi * PSI), plan, noise=0.01,
                                   displacement_noise=0.0, cycles=2, seed=21 + 100 * g + c,
                                   simulator=simulator)  # fmt: skip
            for run in traces:
                name = f"c{c}_{run.name}"
                runs.append(replace(run, name=name))
                rows.append({"run": name, "p_g0": psi * PSI})
                keys.append(c)
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "conditions.csv"
            path.write_text(conditions_text(rows, {"p_g0": "psi"}))
            conditions = read_conditions(path, [r.name for r in runs])
        mapping = ParameterMapping.build([r.name for r in runs], params, free, (), conditions)
        problem = ShootingProblem(runs, params, free, settings, mapping=mapping)
        theta = np.zeros(problem.n_free)
        _, jac = problem.offsets_eliminated(theta, problem.pinned_starts(
            problem.initial_guess(theta)))  # fmt: skip
        per_run = {}
        for k, (run, lay) in enumerate(zip(runs, problem.layouts, strict=True)):
            rows_k = jac[problem._residual_runs == k]
            sigma = 0.01 * float(np.max(np.abs(run.force))) / FORCE_SCALE
            per_run[(run.name.split("_", 1)[1], keys[k])] = (
                rows_k.T @ rows_k, len(lay.residual_samples), sigma**2)  # fmt: skip
        out[group] = per_run
    return out


def ratios(info, chosen, n_s, max_relative=0.5):
    """min over settings of separate / joint SE, each setting's, and the largest relative SE
    of any parameter in a separate fit, for the runs ``chosen`` (None if a matrix has no
    inverse or a separate fit leaves a parameter's relative SE above ``max_relative``)."""
    parts = {}
    for group, per_run in info.items():
        information = sum(per_run[key][0] for key in chosen)
        samples = sum(per_run[key][1] for key in chosen)
        variance = sum(per_run[key][1] * per_run[key][2] for key in chosen) / samples
        parts[group] = (information, variance, samples)
    n = n_s + len(parts)
    joint = np.zeros((n, n))
    for k, (information, _, _) in enumerate(parts.values()):
        joint[:n_s, :n_s] += information[:n_s, :n_s]
        joint[:n_s, n_s + k] = joint[n_s + k, :n_s] = information[:n_s, n_s]
        joint[n_s + k, n_s + k] = information[n_s, n_s]
    variance = sum(v * m for _, v, m in parts.values()) / sum(m for _, _, m in parts.values())
    try:
        joint_cov = variance * np.linalg.inv(joint)
        out, largest = {}, 0.0
        for k, (group, (information, var_g, _)) in enumerate(parts.items()):
            cov = var_g * np.linalg.inv(information)
            if not np.all(np.diag(cov) > 0) or np.sqrt(np.diag(cov)).max() > max_relative:
                return None
            largest = max(largest, float(np.sqrt(np.diag(cov)).max()))
            out[group] = math.sqrt(cov[n_s, n_s] / joint_cov[n_s + k, n_s + k])
    except np.linalg.LinAlgError:
        return None
    return min(out.values()), out, largest


#: Sharpness of the search's soft minimum over the settings' ratios [1/ratio].
SOFTNESS = 20.0


def search(variant: str, start: str = "today", max_relative: float = 0.5,
           cache: Path | None = None, free_charges: bool = False) -> dict:  # fmt: skip
    """Swap runs of ``start`` for candidates (the same gas charge, so each charge keeps four
    runs; ``free_charges``: any charge, each keeping two runs at least) while the smallest
    separate / joint ratio over the settings grows, every separate fit keeping each
    parameter's relative SE at most ``max_relative``."""
    import pickle

    path = None if cache is None else Path(f"{cache}-{variant}.pickle")
    if path is not None and path.exists():
        info = pickle.loads(path.read_bytes())
    else:
        info = candidate_information(variant)
        if path is not None:
            path.write_bytes(pickle.dumps(info))
    n_s = len(SHARED[variant])
    candidates = list(next(iter(info.values())))
    if start.startswith("random"):  # random4: four runs per charge drawn with seed 4
        rng = np.random.default_rng(int(start[len("random") :]))
        plan = []
        for charge in range(3):
            pool = [key for key in candidates if key[1] == charge]
            plan += [pool[i] for i in rng.choice(len(pool), 4, replace=False)]
        if ratios(info, plan, n_s, max_relative) is None:
            return {"variant": variant, "start": start, "error": "start not determined"}
    else:
        frequencies, velocities = PLANS[start]
        plan = [(f"f{f:g}Hz_v{v:g}mps", i % 3) for i, (v, f) in
                enumerate((v, f) for v in velocities for f in frequencies)]  # fmt: skip
    missing = [key for key in plan if key not in candidates]
    if missing:
        raise ValueError(f"start plan runs {missing} are not among the candidates")

    def objective(score):  # a soft minimum: ties between settings do not stall the search
        values = np.array(list(score[1].values()))
        return -math.log(float(np.sum(np.exp(-SOFTNESS * values)))) / SOFTNESS

    best = objective(ratios(info, plan, n_s, max_relative))
    improved = True
    while improved:
        improved = False
        for position in range(len(plan)):
            for key in candidates:
                if key in plan or (key[1] != plan[position][1] and not free_charges):
                    continue
                trial = plan.copy()
                trial[position] = key
                if min(sum(k[1] == c for k in trial) for c in range(3)) < 2:
                    continue  # every charge keeps two runs at least
                score = ratios(info, trial, n_s, max_relative)
                if score is not None and objective(score) > best + 1e-9:
                    plan, best, improved = trial, objective(score), True
    score = ratios(info, plan, n_s, max_relative)
    return {"variant": variant, "start": start, "max relative SE": max_relative,
            "free charges": free_charges,
            "plan": sorted(plan), "separate/joint": {g: round(r, 3) for g, r in score[1].items()},
            "smallest": round(score[0], 3),
            "largest relative SE (separate)": round(score[2], 4)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", default=",".join(PLANS))
    parser.add_argument("--variants", default="conventional,fd")
    parser.add_argument(
        "--search",
        action="store_true",
        help="a local search over plans from today's (each variant)",
    )
    parser.add_argument(
        "--max-relative-se",
        type=float,
        default=0.5,
        help="the search's bound on a separate fit's relative SE",
    )
    parser.add_argument("--cache", type=Path, help="keep the candidates' information here")
    parser.add_argument(
        "--free-charges",
        action="store_true",
        help="the search may change a run's gas charge (two runs each at least)",
    )
    parser.add_argument(
        "--starts",
        default="today",
        help="the search's start plans: names of PLANS or randomN (seed N)",
    )
    args = parser.parse_args()
    if args.search:
        for variant in args.variants.split(","):
            for start in args.starts.split(","):
                print(search(variant, start, args.max_relative_se, args.cache,
                             args.free_charges), flush=True)  # fmt: skip
        return
    for name in args.plans.split(","):
        for variant in args.variants.split(","):
            try:
                print(study(variant, name), flush=True)
            except np.linalg.LinAlgError:  # an information matrix without an inverse
                print({"plan": name, "variant": variant,
                       "error": "not every parameter determined (singular information)"},
                      flush=True)  # fmt: skip
            except ValueError as exc:  # a plan beyond the stroke: say so, go on
                print({"plan": name, "variant": variant, "error": str(exc)}, flush=True)


if __name__ == "__main__":
    main()
