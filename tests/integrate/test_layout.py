"""The numerics package sits below everything that uses it: no circles, ride/ apart from the fit."""

from __future__ import annotations

import subprocess
import sys

import pytest


def loaded_after(module: str) -> set[str]:
    """fdident modules in sys.modules after importing ``module`` in a fresh interpreter."""
    code = f"import sys, {module}; print(' '.join(m for m in sys.modules if 'fdident' in m))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize(
    ("module", "never"),
    [
        ("fdident.integrate.inputs", {"fdident.simulate", "fdident.model.damper"}),
        ("fdident.integrate.build", {"fdident.simulate", "fdident.identify", "fdident.model"}),
        ("fdident.integrate.casadi_map", {"fdident.simulate", "fdident.identify"}),
        ("fdident.compiled", {"fdident.identify", "fdident.simulate"}),
        ("fdident.ride.radau_car", {"fdident.identify", "fdident.simulate"}),
        ("fdident.ride.quarter_car", {"fdident.identify"}),
    ],
)
def test_imports_run_downward(module, never):
    loaded = loaded_after(module)
    assert module in loaded
    assert not {m for m in loaded for n in never if m == n or m.startswith(n + ".")}


def test_the_step_size_controller_is_written_once():
    """The quarter car, the sine tests and the FMU include integrate/step_control.h and hold
    no controller of their own (its growth law, cbrt / pow(err, ...), appears only there)."""
    from importlib.resources import files

    drivers = {
        "ride/radau_car.c": files("fdident.ride").joinpath("radau_car.c").read_text(),
        "compiled.c": files("fdident").joinpath("compiled.c").read_text(),
        "export/c/fmu_core.h": files("fdident.export").joinpath("c", "fmu_core.h").read_text(),
    }
    for name, text in drivers.items():
        assert '#include "step_control.h"' in text, name
        assert "cbrt(" not in text and "pow(err" not in text, name
    shared = files("fdident.integrate").joinpath("step_control.h").read_text()
    assert "cbrt(" in shared and "step_accepted" in shared
