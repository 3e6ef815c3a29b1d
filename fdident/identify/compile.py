"""Compile a CasADi SX function to C once and load the cached shared library.

The library is cached under ``$FDIDENT_CACHE`` (default ``~/.cache/fdident``), named by a
hash of the generated source, the flags and the CasADi version, so a second fit with the
same model options and free parameters loads it without compiling. Without a working C
compiler the function is evaluated by CasADi's virtual machine instead (a warning says so).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

FLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    return Path(os.environ.get("FDIDENT_CACHE") or Path.home() / ".cache" / "fdident")


def compiled(function: ca.Function, progress=None) -> ca.Function:
    """``function`` compiled to C (cached); the function itself if that is not possible.

    ``progress(message)`` is told when a compilation starts (it takes 10-30 s).
    """
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        warnings.warn("no C compiler found: the fit runs uncompiled (about 4x slower)",
                      stacklevel=2)  # fmt: skip
        return function
    name = function.name()
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    generator.add(function)
    source = generator.dump()
    key = hashlib.sha256("\n".join([source, *FLAGS, ca.__version__]).encode()).hexdigest()[:16]
    directory = cache_dir()
    library = directory / f"{name}_{key}.so"
    if not library.exists():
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
            warnings.warn(f"compiling {name} failed, the fit runs uncompiled: {detail[:300]}",
                          stacklevel=2)  # fmt: skip
            return function
    return ca.external(name, str(library))
