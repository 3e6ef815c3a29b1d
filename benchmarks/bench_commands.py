"""Whole commands, before and after, in one run: ``fdident --help``, ``fdident heatmap`` and
the work of ``fdident fit`` outside its solve, on the 74 Tab. 3 runs at 1 kHz.

Run: ``.venv/bin/python benchmarks/bench_commands.py`` (about 10 minutes on a quiet machine;
``--quick`` uses the 9-run example set for a dry run, ``--no-fit`` leaves the fit out).

- order: interleaved, each repeat running every tree in turn (help, heatmap), then one fit
  of each tree, then the profiled runs, tree after tree for each command.
- environment: as the ``fdident`` command runs, each tree with its own thread setting
  (``cli.main`` sets ``OPENBLAS_NUM_THREADS=1`` unless the caller set it; older trees leave
  OpenBLAS one thread per core), so run this script without ``OPENBLAS_NUM_THREADS``.
- trees: each commit of ``--before`` (default ``f156c85,fd98109``: before any of this work,
  and before the last round) exported with ``git archive`` into a temporary folder and put
  first on ``PYTHONPATH``; after: this working tree (or ``--after COMMIT``, exported the
  same way, so that the tree can change while it runs). All run in fresh interpreters of this
  virtual environment, one after the other, with the same data (and the same shared library
  cache: the C sources are the same).
- data: ``fdident synth`` of ``configs/tab3_plan.yaml`` with ``configs/paper_fig9_fit.yaml``
  (1 % force noise, seed 3; 74 runs within the stroke, 2 cycles at 1 kHz).
- ``--help``: wall time of the whole process, best of ``--repeats``; f156c85's top-level
  help crashed (``TypeError: %i format``), so ``heatmap --help`` is timed too.
- heatmap: ``fdident heatmap DATA --params configs/paper_fig9_fit.yaml`` (the README's
  command on these data), best of ``--repeats``.
- fit: the README's example fit (``configs/example_fit_start.yaml``, g_PVR, p_PVR_crack,
  A_PVO, A_CO, A_FDmax, p_max free, ``configs/fit.yaml``). The solve is the shooting
  problem's set-up (which conditions every record) and every trust-region solve
  (``ShootingProblem(...)`` and ``_trust_region`` in :mod:`fdident.identify.solve`, timed by
  wrappers), and the per-run noise weights (``weights.force_noise`` before the first solve,
  ``weights.effective_noise`` between it and the second, which re-solves with the effective
  weights: both belong to the solve; shown on a line of their own). The rest of the
  process's wall time (start-up, reading, covariance, Newton check, fitted traces, adequacy,
  report, heatmap, writing) is the work outside the solve. Once each (a fit is long).
- wall and CPU time (user + system of the process and all its threads, from ``getrusage``
  of the child) and the 1-minute load average when each run ended.
- profile: each command once more under cProfile with a CPU-time clock, cumulative CPU
  seconds of its parts (parts overlap: imports count inside the part that triggers them).
  Only the command's own process is profiled: where the heatmap report's noise floor and
  figures run in forked side workers (``fdident.analysis.workers``), the profile shows the
  fork and the waiting for their results instead; the CPU time of the timed runs counts
  the workers too (they are the command's children, reaped before it ends).
- outputs: every file the heatmap and the fit write is compared, each before tree against
  after (byte for byte; fitted.yaml's numbers and the CSV tables within 1e-9 relative).

Times on a shared 2-core machine are inflated by other jobs: read the ratios, measured in
one run, and the load average printed with them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
FREE = "g_PVR,p_PVR_crack,A_PVO,A_CO,A_FDmax,p_max"

#: Runs ``fdident.cli.main`` in a fresh interpreter with the fit's solve timed (by wrapping
#: the names that ``fdident.identify.solve.fit`` looks up when it runs), and optionally
#: profiled; prints one JSON line with the solve's seconds.
RUNNER = r"""
import json, os, sys, time
import fdident.cli as cli
if getattr(cli, "BLAS_THREADS", None):  # what cli.main sets before numpy loads (this runner
    os.environ.setdefault("OPENBLAS_NUM_THREADS", cli.BLAS_THREADS)  # imports numpy first)
argv, profile_to = json.loads(sys.argv[1]), sys.argv[2]
seconds = {"solve": 0.0, "weights": 0.0, "solve_cpu": 0.0, "weights_cpu": 0.0}
if argv[0] == "fit":
    import fdident.identify.solve as solve

    def timed(function, part):
        def wrapper(*args, **kwargs):
            started, cpu = time.perf_counter(), time.process_time()  # all threads
            try:
                return function(*args, **kwargs)
            finally:
                seconds[part] += time.perf_counter() - started
                seconds[part + "_cpu"] += time.process_time() - cpu
        return wrapper

    solve.ShootingProblem = timed(solve.ShootingProblem, "solve")
    solve._trust_region = timed(solve._trust_region, "solve")
    weights = getattr(solve, "weights", None)  # per-run noise weights (not in every tree)
    if weights is not None:
        weights.force_noise = timed(weights.force_noise, "weights")
        weights.effective_noise = timed(weights.effective_noise, "weights")
from fdident.cli import main
if profile_to:
    import cProfile
    profiler = cProfile.Profile(time.process_time)  # CPU seconds: the machine is shared
    code = profiler.runcall(main, argv)
    profiler.dump_stats(profile_to)
else:
    code = main(argv)
print("BENCH " + json.dumps({"code": code, **seconds}))
sys.exit(code)
"""


def export_tree(commit: str, into: Path) -> Path:
    """The package tree of ``commit`` (``git archive``; the repository is only read)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True,
                             capture_output=True).stdout  # fmt: skip
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def run(tree: Path, argv: list[str], profile_to: str = "", allow_fail=False) -> dict:
    """One fresh interpreter running ``fdident argv`` from ``tree``: wall and CPU time (user +
    system of the process and its threads), exit code, the fit's solve and weights seconds."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", RUNNER, json.dumps(argv), profile_to],
                          capture_output=True, text=True, env=env, cwd=tree)  # fmt: skip
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    lines = [line for line in done.stdout.splitlines() if line.startswith("BENCH ")]
    info = json.loads(lines[-1][6:]) if lines else {}
    if done.returncode != 0 and not allow_fail:
        raise RuntimeError(f"{argv[0]} failed in {tree}:\n{done.stderr[-2000:]}")
    error = done.stderr.strip().splitlines()[-1] if done.returncode else ""
    parts = {k: info.get(k, 0.0) for k in ("solve", "weights", "solve_cpu", "weights_cpu")}
    return {"wall": wall, "cpu": cpu, "code": done.returncode, **parts, "error": error,
            "load": os.getloadavg()[0]}  # fmt: skip


#: Parts of each command in the cProfile summary: label -> function-name pattern (cumulative
#: seconds of the outermost call; the parts overlap where one calls another: the imports
#: count inside the part that triggers them).
PARTS = {
    "heatmap": [
        ("imports (all)", "<frozen importlib._bootstrap>:1165(_find_and_load)"),
        ("heatmap report", "analysis/report.py:*(heatmap_report)"),
        ("  simulation of the runs", "commands/common.py:*(simulate_run)"),
        ("    conditioning of the inputs", "rig/conditioning.py:*(condition_run)"),
        (
            "  noise floor",
            ("analysis/report.py:*(floor_frame)", "analysis/report.py:*(_floor_row)"),
        ),
        ("  peaks and errors", "analysis/metrics.py:*(compare_run)"),
        ("  plots (4 figures)", "analysis/plots.py:*(plot_*)"),
        ("  forking the side workers", "analysis/workers.py:*(__init__)"),
        ("  waiting for the side workers (floor, figures)", "analysis/workers.py:*(result)"),
        ("reading the data", "rig/canonical.py:*(read_measurements)"),
    ],
    "fit": [
        ("imports (all)", "<frozen importlib._bootstrap>:1165(_find_and_load)"),
        ("problem set-up (conditioning, layout, NLP)", "identify/problem.py:*(__init__)"),
        ("trust-region solves", "identify/solve.py:*(_trust_region)"),
        ("per-run noise weights", "identify/weights.py:*(*_noise)"),
        ("covariance (analyse)", "identify/uncertainty.py:*(analyse)"),
        ("fitted traces and adequacy (from_solution)", "identify/result.py:*(from_solution)"),
        ("Newton check and fitted forces (evaluate)", "identify/problem.py:*(evaluate)"),
        ("output folder", "commands/fit.py:*(_write_fit_folder)"),
        (
            "  fitted traces and tables (CSV)",
            ("pandas/core/generic.py:*(to_csv)", "commands/fit.py:*(write_float_csv)"),
        ),
        ("  heatmap report", "analysis/report.py:*(heatmap_report)"),
        (
            "    simulation of the runs (conditioning included)",
            "commands/common.py:*(simulate_run)",
        ),
        (
            "    noise floor",
            ("analysis/report.py:*(floor_frame)", "analysis/report.py:*(_floor_row)"),
        ),
        ("    plots (4 figures)", "analysis/plots.py:*(plot_*)"),
        ("    waiting for the side workers (figures)", "analysis/workers.py:*(result)"),
        ("forking the side workers (before the solve)", "analysis/workers.py:*(__init__)"),
        ("reading the data", "rig/canonical.py:*(read_measurements)"),
    ],
}


def profile_parts(path: str, command: str) -> dict[str, float]:
    import fnmatch
    import pstats

    stats = pstats.Stats(path).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
    total = max(value[3] for value in stats.values())
    parts = {"total (profiled)": total}
    for label, patterns in PARTS[command]:
        seconds = 0.0
        patterns = (patterns,) if isinstance(patterns, str) else patterns
        for (file, line, name), value in stats.items():
            key = f"{file}:{line}({name})"
            if any(fnmatch.fnmatch(key, "*" + pattern) for pattern in patterns):
                seconds += value[3]
        parts[label] = seconds
    return parts


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


def compare_outputs(before: Path, after: Path) -> list[str]:
    """Files that differ; tables and YAML numbers compared within 1e-9 relative."""
    import numpy as np
    import pandas as pd
    import yaml

    a, b = digest(before), digest(after)
    notes = [
        f"{name}: only {'before' if name in a else 'after'}" for name in sorted(set(a) ^ set(b))
    ]
    for name in sorted(set(a) & set(b)):
        if a[name] == b[name]:
            continue
        path_a, path_b = before / name, after / name
        if name.endswith(".csv"):
            fa, fb = pd.read_csv(path_a), pd.read_csv(path_b)
            numeric = fa.select_dtypes("number").columns
            same = list(fa.columns) == list(fb.columns) and np.allclose(
                fa[numeric], fb[numeric], rtol=1e-9, atol=0, equal_nan=True)  # fmt: skip
            notes.append(f"{name}: {'numbers within 1e-9' if same else 'DIFFERENT numbers'}")
        elif name.endswith(".yaml"):
            ya, yb = (yaml.safe_load(p.read_text()) for p in (path_a, path_b))
            notes.append(f"{name}: {'numbers within 1e-9' if _close(ya, yb) else 'DIFFERENT'}")
        elif name.endswith((".log", "fit_report.md")):
            notes.append(f"{name}: differs (it states the wall time)")
        else:
            notes.append(f"{name}: bytes differ")
    return notes


#: Keys of fitted.yaml that differ between any two runs (when and how long).
VARYING = ("date", "wall_time_s")


def _close(x, y) -> bool:
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(k in VARYING or _close(x[k], y[k]) for k in x)
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(_close(u, v) for u, v in zip(x, y, strict=True))
    if isinstance(x, float) or isinstance(y, float):
        return math.isclose(float(x), float(y), rel_tol=1e-9, abs_tol=1e-300)
    return x == y


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", default="f156c85,fd98109",
                        help="commits of the 'before' trees, comma-separated")  # fmt: skip
    parser.add_argument("--after", default="",
                        help="commit of the 'after' tree (default: this working tree)")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=3, help="help and heatmap repeats")
    parser.add_argument("--quick", action="store_true", help="the 9-run example set")
    parser.add_argument("--no-fit", action="store_true", help="skip the fit")
    parser.add_argument("--no-profile", action="store_true", help="skip the cProfile runs")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "commands.md")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_commands."))
    befores = [c.strip() for c in args.before.split(",") if c.strip()]
    trees = {c: export_tree(c, work / "trees" / c) for c in befores}
    trees["after"] = export_tree(args.after, work / "trees" / "after") if args.after else ROOT
    if args.quick:
        data = ROOT / "measurements" / "example-fd-damper"
    else:
        data = work / "tab3"
        run(ROOT, ["synth", "--params", str(CONFIGS / "paper_fig9_fit.yaml"),
                   "--plan", str(CONFIGS / "tab3_plan.yaml"), "--noise", "0.01", "--seed", "3",
                   "--out", str(data), "--quiet"])  # fmt: skip
    runs = sum(1 for p in data.glob("*.csv") if p.name != "plan.csv")
    load = os.getloadavg()
    print(f"{runs} runs; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}", flush=True)

    def heatmap(out):
        return ["heatmap", str(data), "--params", str(CONFIGS / "paper_fig9_fit.yaml"),
                "--out", str(out)]  # fmt: skip

    def fit(out, tree):
        # each tree's own fit.yaml: an older tree refuses settings it does not know
        return ["fit", str(data), "--params", str(CONFIGS / "example_fit_start.yaml"),
                "--free", FREE, "--config", str(tree / "configs" / "fit.yaml"), "--out",
                str(out), "--quiet"]  # fmt: skip

    # Interleaved: every repeat runs each tree in turn (the load of a shared machine drifts
    # over minutes; the best of the repeats, and the one fit of each tree, then meet it alike).
    results, profiles = {label: {} for label in trees}, {}
    timed = [("help", ["--help"], True), ("heatmap --help", ["heatmap", "--help"], False)]
    for _repeat in range(args.repeats):
        for name, argv, allow_fail in timed:
            for label, tree in trees.items():
                r = run(tree, argv, allow_fail=allow_fail)
                if name not in results[label] or r["wall"] < results[label][name]["wall"]:
                    results[label][name] = r
        for label, tree in trees.items():
            r = run(tree, heatmap(work / "out" / label / "heatmap"))
            if "heatmap" not in results[label] or r["wall"] < results[label]["heatmap"]["wall"]:
                results[label]["heatmap"] = r
    if not args.no_fit:
        for label, tree in trees.items():
            results[label]["fit"] = run(tree, fit(work / "out" / label / "fit", tree))
    for label in trees:
        print(label, json.dumps(results[label]), flush=True)
    for command in ("heatmap", "fit"):
        if args.no_profile or (command == "fit" and args.no_fit):
            continue
        for label, tree in trees.items():
            out = work / "out" / label
            argv = heatmap(out / "heatmap_profiled") if command == "heatmap" else fit(
                out / "fit_profiled", tree)  # fmt: skip
            path = str(work / f"{label}_{command}.prof")
            run(tree, argv, profile_to=path)
            profiles[(label, command)] = profile_parts(path, command)
    notes = []
    for label in befores:
        for command in ("heatmap", *(() if args.no_fit else ("fit",))):
            compared = compare_outputs(work / "out" / label / command,
                                       work / "out" / "after" / command)  # fmt: skip
            notes += [f"{label} vs after, {command}/{n}" for n in compared] or [
                f"{label} vs after, {command}: every file byte-identical"]  # fmt: skip

    def cell(r, key="wall"):
        text = f"{r[key]:.2f} s"
        if key == "wall":
            text += f" (CPU {r['cpu']:.2f} s, load {r['load']:.1f})"
        return text if r["code"] == 0 else f"crashes ({r['error'][:40]}) after {text}"

    def outside(r):
        return {**r, "wall": r["wall"] - r["solve"] - r["weights"],
                "cpu": r["cpu"] - r["solve_cpu"] - r["weights_cpu"]}  # fmt: skip

    def part(r, name):
        return {**r, "wall": r[name], "cpu": r[name + "_cpu"]}

    labels = list(trees)
    header = "| command | " + " | ".join(labels) + " | ratio, first / after | target |"
    rows = []

    def add(name, pick, target, key="wall"):
        picked = [pick(results[label]) for label in labels]
        ratio = picked[0][key] / picked[-1][key] if picked[-1][key] > 0 else math.nan
        cpu = picked[0]["cpu"] / picked[-1]["cpu"] if picked[-1]["cpu"] > 0 else math.nan
        rows.append(f"| {name} | " + " | ".join(cell(r, key) for r in picked)
                    + f" | {ratio:.1f}× (CPU {cpu:.1f}×) | {target} |")  # fmt: skip

    add("`fdident --help`", lambda r: r["help"], "≤ 0.3 s, works")
    add("`fdident heatmap --help`", lambda r: r["heatmap --help"], "–")
    add(f"`fdident heatmap`, {runs} runs", lambda r: r["heatmap"], "≤ 2 s")
    if not args.no_fit:
        add(f"`fdident fit`, {runs} runs, whole", lambda r: r["fit"], "–")
        add("  of which the solve (set-up and trust-region solves)",
            lambda r: part(r["fit"], "solve"), "–")  # fmt: skip
        add("  of which the per-run noise weights (part of the solve)",
            lambda r: part(r["fit"], "weights"), "–")  # fmt: skip
        add("  of which outside the solve", lambda r: outside(r["fit"]), "≤ 2 s")
    end_load = os.getloadavg()
    lines = [
        f"# Whole commands: {', '.join(befores)} and after, one run",
        "",
        f"{runs} runs at 1 kHz; load average at the start {load[0]:.1f} / {load[1]:.1f} / "
        f"{load[2]:.1f}, at the end {end_load[0]:.1f} / {end_load[1]:.1f} / {end_load[2]:.1f} "
        f"(1 / 5 / 15 min) on {os.cpu_count()} cores; best of {args.repeats} for help and "
        "heatmap (wall time), one fit each. CPU: user + system time of the process and its "
        "threads; load: the 1-minute load average when the run ended. OPENBLAS_NUM_THREADS "
        "of this script: "
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'not set')} (each tree as its command runs: "
        "1 where cli.main sets it, else OpenBLAS's one thread per core).",
        "",
        header,
        "|---" * (len(labels) + 3) + "|",
        *rows,
        "",
    ]
    if profiles:
        lines += ["## Where the time goes (cProfile, cumulative CPU seconds, one profiled "
                  "run each; imports count inside the part that triggers them)", ""]  # fmt: skip
    for command in ("heatmap", "fit"):
        have = [label for label in labels if (label, command) in profiles]
        if not have:
            continue
        lines += [f"### {command}", "", "| part | " + " | ".join(have) + " |",
                  "|---" * (len(have) + 1) + "|"]  # fmt: skip
        for part in profiles[(have[-1], command)]:
            values = [profiles[(label, command)][part] for label in have]
            lines.append(f"| {part} | " + " | ".join(f"{v:.2f}" for v in values) + " |")
        lines.append("")
    lines += ["## Outputs, before against after", ""]
    lines += [f"- {n}" for n in notes]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        args.out.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
