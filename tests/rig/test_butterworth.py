"""The zero-phase Butterworth low-pass without scipy.signal (fdident.rig.butterworth), against
scipy.signal itself: the filter design, the filter, and the conditioning of real records."""

from __future__ import annotations

import ctypes
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from fdident.integrate import build
from fdident.rig import butterworth, conditioning, read_measurements
from fdident.rig.conditioning import AUTO, condition_run

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
SETS = ("example-fd-damper", "labcontrol-mr-damper", "utfsm-mr-damper")
BUNDLED = [ROOT / "measurements" / name for name in SETS]
# The full real sets live outside the repository, in shared/ beside the checkout.
EXTERNAL = HERE.resolve().parents[1].parent / "shared" / "external-data"
#: Largest difference from SciPy's result, relative to the largest value of SciPy's.
TOLERANCE = 1e-12


def relative_difference(ours: np.ndarray, scipys: np.ndarray) -> float:
    return float(np.max(np.abs(ours - scipys)) / np.max(np.abs(scipys)))


@pytest.mark.parametrize("order", [2, 4, 8])
@pytest.mark.parametrize("rate", [100.0, 999.7, 1000.0, 2.0, 10000.0])
def test_the_design_is_scipys(order, rate):
    rng = np.random.default_rng(order)
    for fraction in [*rng.uniform(1e-4, 0.499, 25), 0.4, 0.004]:
        cutoff = fraction * rate
        ours = butterworth.butter_lowpass(order, cutoff, rate)
        scipys = signal.butter(order, cutoff, btype="low", fs=rate, output="sos")
        assert ours.shape == scipys.shape == (order // 2, 6)
        assert relative_difference(ours, scipys) <= TOLERANCE, (order, rate, cutoff)


def test_the_design_refuses_what_it_does_not_design():
    with pytest.raises(ValueError, match="even"):
        butterworth.butter_lowpass(3, 10.0, 1000.0)
    for cutoff in (0.0, 500.0, 600.0, -1.0):
        with pytest.raises(ValueError, match="cutoff"):
            butterworth.butter_lowpass(4, cutoff, 1000.0)


def test_the_filter_is_scipys_on_random_signals():
    rng = np.random.default_rng(5)
    for trial in range(60):
        order = (4, 8)[trial % 2]
        size = int(rng.integers(30, 5000))
        x = np.cumsum(rng.normal(size=size)) + 3.0
        cutoff = float(rng.uniform(1.0, 400.0))
        sos = signal.butter(order, cutoff, fs=1000.0, output="sos")
        for padtype, padlen in (("odd", None), ("odd", min(size - 1, int(1e4 / cutoff))),
                                (None, None), ("odd", 0)):  # fmt: skip
            ours = butterworth.sosfiltfilt(sos, x, padtype=padtype, padlen=padlen)
            scipys = signal.sosfiltfilt(sos, x, padtype=padtype, padlen=padlen)
            assert ours.shape == x.shape
            assert relative_difference(ours, scipys) <= TOLERANCE, (trial, padtype, padlen)


def test_the_filter_refuses_a_pad_longer_than_the_signal_and_other_pads():
    sos = butterworth.butter_lowpass(4, 10.0, 1000.0)
    with pytest.raises(ValueError, match="longer than padlen"):
        butterworth.sosfiltfilt(sos, np.ones(15))  # the default pad: 15 samples for 2 sections
    with pytest.raises(ValueError, match="padtype"):
        butterworth.sosfiltfilt(sos, np.ones(100), padtype="even")
    assert butterworth.sosfiltfilt(sos, np.ones(16)) == pytest.approx(np.ones(16), rel=1e-12)


@pytest.fixture(scope="module")
def bundled():
    """The runs of the bundled sets (of the rotary-rig set the short ones and one 3 Hz run:
    its long records spend seconds in the search for lines)."""
    runs = [*read_measurements(BUNDLED[0]), *read_measurements(BUNDLED[1])]
    runs += [run for run in read_measurements(BUNDLED[2])
             if run.time.size < 1000 or run.name == "5mm3Hz0A"]  # fmt: skip
    assert len(runs) == 9 + 10 + 6
    return runs


def _with_scipy(monkeypatch):
    monkeypatch.setattr(butterworth, "butter_lowpass", lambda order, cutoff, rate: signal.butter(
        order, cutoff, btype="low", fs=rate, output="sos"))  # fmt: skip
    monkeypatch.setattr(butterworth, "sosfiltfilt", signal.sosfiltfilt)


def check_conditioning_against_scipy(records, setting, monkeypatch):
    """Each record conditioned through this filter and through SciPy's: the displacement
    that drives the model within 1e-12 of its largest value (bit for bit on this machine)."""
    conditioning.clear_cache()
    ours = [condition_run(run, setting) for run in records]
    conditioning.clear_cache()
    with monkeypatch.context() as patch:
        _with_scipy(patch)
        scipys = [condition_run(run, setting) for run in records]
    conditioning.clear_cache()
    for run, a, b in zip(records, ours, scipys, strict=True):
        assert a.cutoff == b.cutoff > 0 and a.lines == b.lines, run.name
        assert relative_difference(a.displacement, b.displacement) <= TOLERANCE, run.name
        assert not np.array_equal(a.displacement, run.displacement), run.name  # filtered


@pytest.mark.parametrize("setting", [AUTO, 3.0])
def test_the_conditioning_of_the_bundled_records_is_scipys(bundled, setting, monkeypatch):
    check_conditioning_against_scipy(bundled, setting, monkeypatch)


@pytest.mark.slow
def test_the_conditioning_of_the_full_real_set_is_scipys(monkeypatch):
    """The 64 runs of the full rig set beside the checkout (about 25 s of CPU)."""
    folder = EXTERNAL / "labcontrol-mr-damper"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not beside the checkout")
    records = list(read_measurements(folder))
    assert len(records) == 64
    check_conditioning_against_scipy(records, AUTO, monkeypatch)


def test_without_a_compiler_it_is_scipy_itself(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    butterworth._library.cache_clear()
    try:
        assert butterworth._library() is None
        x = np.sin(np.linspace(0, 20, 3000)) + np.random.default_rng(1).normal(0, 0.1, 3000)
        sos = butterworth.butter_lowpass(4, 8.0, 1000.0)
        np.testing.assert_array_equal(butterworth.sosfiltfilt(sos, x, padtype=None),
                                      signal.sosfiltfilt(sos, x, padtype=None))  # fmt: skip
    finally:
        butterworth._library.cache_clear()


def test_the_source_builds_strictly(tmp_path, monkeypatch):
    """C99 without extensions, every warning an error, as every library of the package."""
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    host = build.c_compiler()
    if host is None:
        pytest.skip("no C compiler on this machine")
    source = (ROOT / "fdident" / "rig" / "butterworth.c").read_text()
    library = build.shared_library("strict_butterworth", {"butterworth.c": source},
                                   compiler=host, extra_flags=host.strict_flags())  # fmt: skip
    assert ctypes.CDLL(str(library)).sosfiltfilt


def test_the_heatmap_does_not_import_scipy_signal_or_stats(tmp_path):
    """The conditioning and the noise floor on the heatmap's path: neither scipy.signal nor
    scipy.stats (about 1 s of the command's start) is imported."""
    code = (
        "import sys\n"
        "from fdident.rig import read_measurements\n"
        "from fdident.rig.conditioning import condition_run\n"
        "from fdident.analysis.report import floor_frame\n"
        f"traces = read_measurements({str(BUNDLED[0])!r})\n"
        "[condition_run(run) for run in traces]\n"
        "floor_frame(traces)\n"
        "print(sorted(m for m in sys.modules if m.startswith(('scipy.signal', 'scipy.stats'))))\n"
    )  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=tmp_path)  # fmt: skip
    assert done.stdout.strip() == "[]"
