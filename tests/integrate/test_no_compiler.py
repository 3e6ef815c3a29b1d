"""Without any C compiler: the fit runs on its CasADi-evaluated sample map, the rig-test
simulation and the quarter car fall back to CVODES, and each says so."""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fdident.design.information import SineTask, _tools, sine_information
from fdident.identify.radau import NoCompilerWarning
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES, load_parameters
from fdident.ride.config import QuarterCarConfig, SolverSettings
from fdident.ride.quarter_car import QuarterCar
from fdident.ride.roads import synthesize_profile
from fdident.simulate import SimulationSettings, Simulator

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "measurements" / "example-fd-damper"
FREE = "g_PVR,p_PVR_crack,A_PVO,A_CO,A_FDmax,p_max"  # the README's example fit
#: The example set's faster runs: the fit without a compiler costs 12-20x the CPU time of
#: the compiled one, and the 2 Hz runs hold two thirds of the samples.
RUNS = ("f6Hz_v0.15mps", "f6Hz_v0.5mps", "f12Hz_v0.15mps", "f12Hz_v0.5mps")


def example_subset(folder: Path) -> Path:
    """The example data set with only :data:`RUNS`, as a data folder of its own."""
    folder.mkdir()
    for name in ("dataset.yaml", "README.md", *(f"{run}.csv" for run in RUNS)):
        shutil.copy(EXAMPLE / name, folder / name)
    lines = (EXAMPLE / "plan.csv").read_text(encoding="utf-8").splitlines()
    kept = [lines[0]] + [line for line in lines[1:] if line.split(",")[0][:-4] in RUNS]
    assert len(kept) == len(RUNS) + 1
    (folder / "plan.csv").write_text("\n".join(kept) + "\n", encoding="utf-8")
    return folder


@pytest.fixture
def no_compiler(tmp_path, monkeypatch):
    """$CC names nothing and the PATH holds no cc, gcc or clang; an empty cache."""
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_the_simulator_falls_back_to_cvodes_and_says_so(no_compiler, tab1):
    with pytest.warns(RuntimeWarning, match="no C compiler found.*simulating with CVODES"):
        fallback = Simulator(settings=SimulationSettings()).run_sine(tab1, 6.0, 0.25)
    cvodes = Simulator(settings=SimulationSettings(integrator="cvodes")).run_sine(tab1, 6.0, 0.25)
    np.testing.assert_array_equal(fallback.force, cvodes.force)  # the CVODES path itself
    assert not (no_compiler / "cache").exists()


def test_the_quarter_car_falls_back_to_cvodes_and_says_so(no_compiler, tab1):
    profile = synthesize_profile("B", 20.0, 1)
    model = DamperModel({"variant": "fd"})
    car = QuarterCar(model, QuarterCarConfig())
    with pytest.warns(UserWarning, match="no-such-compiler.*falls back to CVODES"):
        fallback = car.drive(profile, 20.0, 2.0, 500.0, tab1)
    cvodes = QuarterCar(model, QuarterCarConfig(solver=SolverSettings(method="cvodes")))
    reference = cvodes.drive(profile, 20.0, 2.0, 500.0, tab1)
    np.testing.assert_array_equal(fallback.damper_force, reference.damper_force)
    assert car.stepper() is None


def fit_example(data: Path, out: Path, env: dict, config: Path) -> subprocess.CompletedProcess:
    """The README's example fit of ``data`` with ``config`` in a fresh interpreter; prints
    its wall and CPU time."""
    before, started = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    command = ["fit", str(data), "--params", str(ROOT / "configs/example_fit_start.yaml"),
               "--free", FREE, "--config", str(config), "--out", str(out)]  # fmt: skip
    code = f"import sys; from fdident.cli import main; sys.exit(main({command!r}))"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=3600)  # fmt: skip
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    print(f"{out.name}: wall {time.perf_counter() - started:.1f} s, CPU {cpu:.1f} s")
    return done


@pytest.mark.slow
def test_the_example_fit_runs_end_to_end_without_a_compiler(tmp_path):
    """The README's example fit (on the example set's 6 and 12 Hz runs) with every C compiler
    hidden ($CC names nothing, no cc, gcc or clang on the PATH, an empty library cache)
    reaches the compiled fit's optimum within 0.1 % per parameter, and says once that it
    runs without a compiler.

    With configs/fit.yaml but one solve (``noise_weights: false``): the per-run weights'
    second solve runs the same sample map again from the first one's optimum, so it would
    only repeat what is compared here, at 12-20x the compiled CPU time."""
    data = example_subset(tmp_path / "data")
    config = tmp_path / "fit.yaml"
    text = (ROOT / "configs/fit.yaml").read_text(encoding="utf-8")
    assert "\nnoise_weights: true" in text
    config.write_text(text.replace("\nnoise_weights: true", "\nnoise_weights: false"), "utf-8")
    compiled = fit_example(data, tmp_path / "compiled", dict(os.environ), config)  # cached
    assert compiled.returncode == 0, compiled.stderr
    empty = tmp_path / "bin"
    empty.mkdir()
    hidden = {**os.environ, "CC": str(tmp_path / "no-such-compiler"), "PATH": str(empty),
              "FDIDENT_CACHE": str(tmp_path / "cache")}  # fmt: skip
    fallback = fit_example(data, tmp_path / "fallback", hidden, config)
    assert fallback.returncode == 0, fallback.stderr
    said = (fallback.stdout + fallback.stderr).count("runs through CasADi")
    assert said == 1, fallback.stdout + fallback.stderr
    cache = tmp_path / "cache"
    assert not cache.exists() or not any(cache.iterdir())  # nothing was compiled
    ours = load_parameters(tmp_path / "fallback" / "fitted.yaml")
    theirs = load_parameters(tmp_path / "compiled" / "fitted.yaml")
    start = load_parameters(ROOT / "configs/example_fit_start.yaml")
    for key in FREE.split(","):
        assert key in NAMES
        assert abs(theirs[key] / start[key] - 1) > 0.01  # the fit moved it
        assert ours[key] == pytest.approx(theirs[key], rel=1e-3), key


def test_the_design_information_is_the_same_without_a_compiler(tmp_path, monkeypatch, tab1):
    """`fdident design` rests on sine_information: with every compiler hidden its sample map
    runs through CasADi and gives the compiled information matrix (the same roots)."""
    free = ("A_CO", "p_max")
    a = 0.25 / (2 * np.pi * 12.0)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path / "cache"))  # no library compiled before
    _tools.cache_clear()  # nor a map built earlier in this process
    with pytest.warns(NoCompilerWarning):
        hidden = sine_information(SineTask(12.0, a, 100, tuple(tab1.vector()), free, ()))
    monkeypatch.undo()  # the compiler back
    options = (("variant", "fd"),)  # the same model, another cache entry of the design's tools
    compiled = sine_information(SineTask(12.0, a, 100, tuple(tab1.vector()), free, options))
    np.testing.assert_allclose(hidden.per_sample, compiled.per_sample, rtol=1e-7)
    assert hidden.rebound_force == pytest.approx(compiled.rebound_force, rel=1e-9)
