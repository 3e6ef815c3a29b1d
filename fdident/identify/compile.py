"""Compile C source to a shared library once and cache it.

The library is cached under ``$FDIDENT_CACHE`` (default ``~/.cache/fdident``), named by a
hash of the source, the flags and the CasADi version, so a second fit with the same model
options and free parameters loads it without compiling.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from importlib.resources import files
from pathlib import Path

import casadi as ca

from fdident.errors import FitError

# -Bsymbolic: each library calls its own element functions, whatever else is loaded (every
# library of a model exports the same names: radau_g, radau_gj, ...).
FLAGS = ("-O2", "-fPIC", "-shared", "-Wl,-Bsymbolic")


def dense_lu_source() -> str:
    """C of the dense LU (``dense_lu.c``) that every compiled driver puts after its #defines."""
    return files("fdident.identify").joinpath("dense_lu.c").read_text()


def cache_dir() -> Path:
    return Path(os.environ.get("FDIDENT_CACHE") or Path.home() / ".cache" / "fdident")


def c_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc`` or ``gcc`` on the PATH (None if none)."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def shared_library(name: str, source: str, progress=None) -> Path:
    """Path of the compiled (cached) library of ``source``.

    ``progress(message)`` is told when a compilation starts (about 1 s). Raises
    :class:`fdident.errors.FitError` without a working C compiler.
    """
    compiler = c_compiler()
    if compiler is None:
        raise FitError("no C compiler found (set $CC or install cc/gcc): the fit's sample map "
                       "is compiled C")  # fmt: skip
    key = hashlib.sha256("\n".join([source, *FLAGS, ca.__version__]).encode()).hexdigest()[:16]
    directory = cache_dir()
    library = directory / f"{name}_{key}.so"
    if library.exists():
        return library
    if progress is not None:
        progress(f"compiling the model step to C ({len(source) // 1000} kB, once per model)")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=directory) as tmp:
            c_file, so_file = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
            c_file.write_text(source)
            subprocess.run([compiler, *FLAGS, str(c_file), "-o", str(so_file), "-lm"],
                           check=True, capture_output=True, text=True)  # fmt: skip
            os.replace(so_file, library)  # atomic: no half-written library in the cache
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or str(exc)
        raise FitError(f"compiling {name} with {compiler} failed: {detail[:300]}") from None
    return library
