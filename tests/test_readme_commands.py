"""Every ``fdident`` command of the README's CLI tour runs (so the README cannot rot).

Outputs are redirected into a temporary folder; the two optimisations are capped (the
fit at 3 evaluations, the peak fit at 20) to keep the test short. Capped,
neither converges (the fit starts 30 % off, the peak fit needs more than 20 evaluations), and
an optimisation that stops unconverged exits with code 1 by design (it still writes its
report): so ``fit`` and ``fit-peaks`` must exit 1 here, every other command 0, except the
multi-start fit (see the test). ``profile`` (which re-fits from a parameter set already at
the optimum) and ``design`` run uncapped.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pandas as pd
import pytest

from fdident.cli import main

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    tour = text.split("## CLI tour", 1)[1].split("\n## ", 1)[0]
    return [line for line in re.findall(r"^fdident .+$", tour, flags=re.M)]


def test_readme_lists_every_command():
    names = {shlex.split(c)[1] for c in readme_commands()}
    assert names == {"simulate", "synth", "fit", "fit-peaks", "profile", "design", "heatmap", "qcm"}


@pytest.mark.slow
@pytest.mark.parametrize(
    "command",
    readme_commands(),
    ids=lambda c: (
        shlex.split(c)[1]
        + ("-multistart" if "--multistart" in c else "")
        + ("-readings" if "--compare-options" in c else "")
        + ("-existing" if "--existing" in c else "")
    ),
)
def test_readme_command_runs(command, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = shlex.split(command)[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "out")
    if argv[0] == "fit":
        config = tmp_path / "fit.yaml"
        config.write_text("max_iter: 3\n", encoding="utf-8")
        if "--config" in argv:
            argv[argv.index("--config") + 1] = str(config)
        else:
            argv += ["--config", str(config)]
    if argv[0] == "fit-peaks":
        argv += ["--max-evaluations", "20"]
    code = main([*argv, "--quiet"] if argv[0] not in ("heatmap",) else argv)
    if "--multistart" in argv:
        # The cap holds for the trust region only: a start that ends where a combination is
        # undetermined is solved again by IPOPT (its own iteration limit) and may converge.
        # The exit code must say whether any start converged, and every start is listed.
        table = pd.read_csv(tmp_path / "out" / "multistart.csv")
        assert len(table) == 1 + int(argv[argv.index("--multistart") + 1])
        assert code == (0 if table["converged"].any() else 1)
    else:
        assert code == (1 if argv[0] in ("fit", "fit-peaks") else 0)
    assert (tmp_path / "out").is_dir()
