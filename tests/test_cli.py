"""The command line itself: ``--help`` of every command in a fresh interpreter, ``python -m
fdident``, and that parsing imports only the chosen command (no CasADi, SciPy, matplotlib)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fdident.cli import COMMANDS, build_parser, main


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action


def _commands_in_full() -> dict[str, str]:
    """Command name -> its one-line help, from the parser built with every command module."""
    return {a.dest: a.help for a in _subparsers(build_parser(every=True))._choices_actions}


def _run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fdident", *argv], capture_output=True,
                          text=True, timeout=120)  # fmt: skip


def test_top_level_help_lists_every_command():
    done = _run("--help")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: fdident")
    for name in _commands_in_full():
        assert f"    {name}" in done.stdout
    assert "95 % intervals" in done.stdout  # the profile command's help, '%' escaped


@pytest.mark.parametrize("command", list(_commands_in_full()))
def test_help_of_every_command(command):
    done = _run(command, "--help")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: fdident {command}")
    assert "options:" in done.stdout and "--" in done.stdout


def test_the_help_table_agrees_with_the_command_modules():
    assert _commands_in_full() == {name: text for name, _, text in COMMANDS}


def test_integrator_choices_are_the_simulators():
    from fdident.commands.common import INTEGRATORS
    from fdident.simulate import INTEGRATORS as simulator_integrators

    assert INTEGRATORS == simulator_integrators


HEAVY = ("casadi", "scipy", "matplotlib", "pandas", "h5py", "distributed")
#: What the top-level help needs none of either: numpy, PyYAML and the package metadata
#: (``import fdident`` loads the parameter table and ``__version__`` on first use).
LIGHT = (*HEAVY, "numpy", "yaml", "importlib.metadata")


@pytest.mark.parametrize("argv", [["--help"], ["fit", "--help"], ["heatmap", "--help"]])
def test_parsing_imports_no_numerics(argv):
    modules = LIGHT if argv == ["--help"] else HEAVY
    code = (
        "import sys\nfrom fdident.cli import main\ntry:\n    main(sys.argv[1:])\n"
        "except SystemExit:\n    pass\n"
        f"print('IMPORTED', __import__('json').dumps([m for m in {modules!r} if m in sys.modules]))"
    )
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    imported = json.loads(done.stdout.rsplit("IMPORTED", 1)[1])
    assert imported == []


def test_version_and_an_unknown_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("fdident ")
    with pytest.raises(SystemExit) as stop:
        main(["no-such-command"])
    assert stop.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_python_m_fdident_runs_a_command(tmp_path):
    """``python -m fdident`` runs the chosen command and passes its exit code on."""
    done = _run("heatmap", str(tmp_path / "missing"), "--params", str(tmp_path / "p.yaml"),
                "--out", str(tmp_path / "out"))  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.startswith("fdident heatmap: error:")
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads in /proc")
def test_a_command_runs_openblas_with_one_thread_unless_told_otherwise():
    """In a fresh command process OpenBLAS starts no worker threads (OPENBLAS_NUM_THREADS=1
    set before numpy loads); a value the user set is kept, and then its threads start."""
    code = (
        "import os, sys\nfrom fdident.cli import main\ntry:\n    main(['simulate', '--help'])\n"
        "except SystemExit:\n    pass\nimport numpy\na = numpy.ones((600, 600))\n"
        "for _ in range(3):\n    a @ a\nprint('BLAS', os.environ.get('OPENBLAS_NUM_THREADS'),"
        " len(os.listdir('/proc/self/task')))"
    )

    def threads(**env):
        base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120, env={**base, **env})  # fmt: skip
        assert done.returncode == 0, done.stderr
        setting, count = done.stdout.rsplit("BLAS", 1)[1].split()
        return setting, int(count)

    setting, default = threads()
    chosen, two = threads(OPENBLAS_NUM_THREADS="2")
    assert (setting, chosen) == ("1", "2")
    assert two > default
