"""Compiler discovery, the toolchains' flags, the library cache, and every C source built
strictly with each compiler on this machine (gcc or cc; clang and MinGW-w64 when present)."""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from fdident.compiled import SampleMap, SineMap
from fdident.errors import BuildError, CompilerNotFoundError
from fdident.identify.radau import HEADERS, library_sources
from fdident.integrate import build
from fdident.integrate.build import Toolchain, find_compiler, shared_library, toolchain
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES
from fdident.ride import radau_car
from fdident.ride.quarter_car import QuarterCar

ANSWER = {"answer.c": "int answer(void) { return 42; }\n"}


def counting_compiler(tmp_path: Path, banner: str = "", name: str = "counting-cc"):
    """A compiler that logs every compilation (not its --version) and then runs cc."""
    real = shutil.which("cc") or shutil.which("gcc")
    if real is None:
        pytest.skip("no C compiler on this machine (cc or gcc)")
    log = tmp_path / f"{name}.log"
    script = tmp_path / name
    version = f'echo "{banner}"; exit 0' if banner else f'exec "{real}" --version'
    script.write_text(
        "#!/bin/sh\n"
        f'if [ "$1" = "--version" ]; then {version}; fi\n'
        f'echo "$@" >> "{log}"\n'
        f'exec "{real}" "$@"\n'
    )
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script, log


def compilations(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


def test_a_library_is_compiled_once_and_then_loaded_from_the_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("FDIDENT_CACHE", str(cache))
    script, log = counting_compiler(tmp_path)
    monkeypatch.setenv("CC", str(script))
    first = shared_library("answer", ANSWER)
    assert first.parent == cache and compilations(log) == 1
    stamp = first.stat()
    assert shared_library("answer", ANSWER) == first
    assert compilations(log) == 1  # a recompilation would log a second line
    assert (first.stat().st_ino, first.stat().st_mtime_ns) == (stamp.st_ino, stamp.st_mtime_ns)
    assert ctypes.CDLL(str(first)).answer() == 42
    # Another source, other flags: each a library of its own.
    shared_library("answer", {"answer.c": ANSWER["answer.c"] + "\n"})
    shared_library("answer", ANSWER, extra_flags=("-O0",))
    assert compilations(log) == 3 and len(list(cache.glob("answer_*"))) == 3


def test_the_cache_key_holds_the_compiler_identity(tmp_path, monkeypatch):
    """The same source built by a compiler with another version banner is another library."""
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path / "cache"))
    script, log = counting_compiler(tmp_path)
    monkeypatch.setenv("CC", str(script))
    first = shared_library("answer", ANSWER)
    other, other_log = counting_compiler(tmp_path, banner="cc (other) 99.1", name="other-cc")
    monkeypatch.setenv("CC", str(other))
    second = shared_library("answer", ANSWER)
    assert second != first and compilations(other_log) == 1


def test_a_missing_cc_is_named_and_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    with pytest.raises(CompilerNotFoundError, match="no-such-compiler"):
        shared_library("never_built", ANSWER)
    assert list(tmp_path.iterdir()) == []


def test_no_compiler_on_the_path_is_named(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompilerNotFoundError, match="no C compiler found"):
        find_compiler()
    assert build.c_compiler() is None


def test_a_failed_compilation_is_a_build_error_with_the_compiler_output(tmp_path, monkeypatch):
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    with pytest.raises(BuildError, match="(?s)compiling broken with .* failed: .*error"):
        shared_library("broken", {"broken.c": "int broken(void) { return }\n"})
    assert not list(tmp_path.glob("broken_*"))


def test_each_platform_gets_its_own_library_and_linker_flags():
    """Written for macOS, MinGW and MSVC; what this machine can run is built below."""
    mac = Toolchain("/usr/bin/clang", "clang", "darwin", "Apple clang version 15")
    assert mac.suffix == ".dylib" and "-dynamiclib" in mac.flags
    assert not any("Bsymbolic" in f for f in mac.flags)
    mingw = Toolchain("x86_64-w64-mingw32-gcc", "mingw", "windows", "x86_64-w64-mingw32-gcc 12")
    assert mingw.suffix == ".dll" and "-shared" in mingw.flags
    assert not any("Bsymbolic" in f or "fPIC" in f for f in mingw.flags)
    msvc = Toolchain("cl", "msvc", "windows", "Microsoft (R) C/C++ Optimizing Compiler")
    line = msvc.command_line([Path("a.c"), Path("b.c")], Path("x.dll"), extra=msvc.strict_flags())
    assert line[:4] == ["cl", "/nologo", "/O2", "/LD"] and line[-1] == "/Fex.dll"
    assert "-lm" not in line and "/WX" in line
    elf = Toolchain("/usr/bin/gcc", "gcc", "linux", "gcc 12")
    assert elf.suffix == ".so" and "-Wl,-Bsymbolic" in elf.flags


# Every C source of fdident, strictly, with each compiler present ------------------------------


def all_sources():
    """(name, sources, headers) of every library the integrators build."""
    model = DamperModel()
    free = [NAMES.index(k) for k in ("g_PVR", "A_CO", "k_a")]
    car = QuarterCar(DamperModel({"variant": "fd"}))
    return [
        ("radau_map", library_sources(model, free, 2), HEADERS),
        ("radau_map_nofree", library_sources(model, [], 3), HEADERS),
        ("sine_runs", SineMap.library_sources(model, 2), SineMap.headers),
        ("sine_runs_3", SineMap.library_sources(model, 1, 3), SineMap.headers),
        ("sample_run", SampleMap.library_sources(model, 3), SampleMap.headers),
        ("radau_car", radau_car.library_sources(car), ("radau_element.h", "step_control.h")),
        ("radau_car_3", radau_car.library_sources(car, 3), ("radau_element.h", "step_control.h")),
    ]


@pytest.fixture(scope="module")
def sources():
    return all_sources()


def build_all(compiler: Toolchain, sources, cache: Path) -> list[Path]:
    """Every library built (two compilers at a time: each a process of its own)."""
    from concurrent.futures import ThreadPoolExecutor

    os.environ["FDIDENT_CACHE"] = str(cache)

    def one(source):
        name, files, headers = source
        return shared_library(f"strict_{name}", files, headers, compiler=compiler,
                              extra_flags=compiler.strict_flags())  # fmt: skip

    with ThreadPoolExecutor(2) as pool:
        return list(pool.map(one, sources))


@pytest.mark.slow
def test_every_source_builds_strictly_with_the_host_compiler(sources, tmp_path, monkeypatch):
    """C99 without extensions, every warning an error (-std=c99 -pedantic-errors -Wall
    -Werror): a zero-length array or an unused variable fails here."""
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    host = build.c_compiler()
    if host is None:
        pytest.skip("no C compiler on this machine")
    for library in build_all(host, sources, tmp_path):
        ctypes.CDLL(str(library))  # loads: every symbol the driver needs is defined


@pytest.mark.slow
def test_every_source_builds_strictly_with_clang(sources, tmp_path, monkeypatch):
    clang = shutil.which("clang")
    if clang is None:
        pytest.skip("clang is not installed (Debian: apt-get install clang)")
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    compiler = toolchain(clang)
    assert compiler.kind == "clang"
    for library in build_all(compiler, sources, tmp_path):
        ctypes.CDLL(str(library))


@pytest.mark.slow
def test_every_source_cross_compiles_to_a_windows_dll_with_mingw(sources, tmp_path, monkeypatch):
    mingw = shutil.which("x86_64-w64-mingw32-gcc")
    if mingw is None:
        pytest.skip("MinGW-w64 is not installed (Debian: apt-get install mingw-w64)")
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    compiler = toolchain(mingw)
    assert (compiler.kind, compiler.target, compiler.suffix) == ("mingw", "windows", ".dll")
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    entry_points = [
        "radau_map",
        "radau_map",
        "sine_runs",
        "sine_runs",
        "measured_run",
        "car_radau",
        "car_radau",
    ]
    for library, entry in zip(build_all(compiler, sources, tmp_path), entry_points, strict=True):
        assert library.suffix == ".dll" and library.read_bytes()[:2] == b"MZ"  # a PE image
        if objdump is not None:  # the entry point is exported (FDIDENT_EXPORT)
            table = subprocess.run([objdump, "-p", str(library)], capture_output=True,
                                   text=True, check=True).stdout  # fmt: skip
            assert f"] {entry}\n" in table.split("[Ordinal/Name Pointer] Table")[-1]
