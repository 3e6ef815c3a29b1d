"""Output folders appear whole or not at all, also when a command is interrupted."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fdident.outputs import Interrupted, check_interrupted, interruptible, staged_output

ROOT = Path(__file__).resolve().parents[1]
FIT = [
    "fit",
    "measurements/example-fd-damper",
    "--params",
    "configs/example_fit_start.yaml",
    "--free",
    "g_PVR,p_PVR_crack,A_PVO,A_CO,A_FDmax,p_max",
]


def test_staged_output_moves_files_only_on_success(tmp_path):
    with staged_output(tmp_path / "out") as staging:
        (staging / "a.txt").write_text("a", encoding="utf-8")
    assert (tmp_path / "out" / "a.txt").read_text(encoding="utf-8") == "a"
    with pytest.raises(RuntimeError), staged_output(tmp_path / "failed") as staging:
        (staging / "a.txt").write_text("a", encoding="utf-8")
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_signal_caught_by_compiled_code_still_stops_the_output(tmp_path):
    """A signal whose exception was swallowed is raised again before files move."""
    with pytest.raises(Interrupted) as caught, interruptible():
        with staged_output(tmp_path / "out") as staging:
            (staging / "a.txt").write_text("a", encoding="utf-8")
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1.0)  # the handler raises here
            except Interrupted:
                pass  # what IPOPT does: catch it and return a failed result
    assert caught.value.exit_code == 143
    assert list(tmp_path.iterdir()) == []
    check_interrupted()  # outside interruptible() nothing is remembered


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_fit_leaves_no_staging_folder_and_no_output(signum, tmp_path):
    out = tmp_path / "out"
    command = [sys.executable, "-m", "fdident.cli", *FIT, "--out", str(out)]
    process = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    try:
        while not any(log.stat().st_size for log in tmp_path.glob(".out-*/fit.log")):
            assert process.poll() is None, process.communicate()[1]
            assert time.monotonic() < deadline, "IPOPT did not start within 120 s"
            time.sleep(0.1)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 128 + signum, stderr
    name = signal.Signals(signum).name
    assert f"fdident fit: interrupted by {name}; no output written" in stderr
    assert list(tmp_path.iterdir()) == []
