"""Smoke test of the PNG plots: files exist, are PNG, non-empty, of the expected pixel size."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np
import pandas as pd

from fdident.analysis.plots import plot_error_heatmap, plot_falloff, plot_loops


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def _loop(scale):
    phase = np.linspace(0, 2 * np.pi, 200)
    return SimpleNamespace(
        displacement=0.01 * np.sin(phase), velocity=0.1 * np.cos(phase), force=scale * np.cos(phase)
    )


def test_plots_write_pngs_of_the_expected_size(tmp_path):
    table = pd.DataFrame(
        [[1.0, 12.0, 6.5], [3.0, np.nan, 3.0], [2.0, 12.0, 5.3]],
        index=pd.Index([0.05, 0.5, "Avg"]),
        columns=pd.Index([1.0, 6.0, "Avg"]),
    )
    falloff = pd.DataFrame(
        {
            "frequency [Hz]": [1, 6, 12, 1, 6, 12],
            "peak_velocity [m/s]": [0.25, 0.25, 0.25, 0.5, 0.5, 0.5],
            "rebound [N]": [1278, 1250, 1200, 1635, 1600, 1550],
            "compression [N]": [465, 460, 455, 627, 620, 610],
        }
    )
    paths = [
        plot_error_heatmap(table, tmp_path / "heatmap.png", size=(6, 4), dpi=50),
        plot_loops(tmp_path / "loops.png", {"1 Hz": _loop(1000)}, {"1 Hz": _loop(1100)}),
        plot_loops(tmp_path / "model_only.png", {"a": _loop(1000), "b": _loop(500)}),
        plot_falloff(tmp_path / "falloff.png", falloff, falloff.assign(**{"rebound [N]": 1300})),
        plot_falloff(tmp_path / "falloff_model.png", falloff, size=(4, 3), dpi=80),
    ]
    sizes = [(300, 200), (1000, 500), (1000, 500), (1000, 500), (320, 240)]
    for path, size in zip(paths, sizes, strict=True):
        assert path.stat().st_size > 5000, path
        assert _png_size(path) == size, path


def test_import_fdident_stays_light():
    import subprocess
    import sys

    code = "import sys, fdident, fdident.rig, fdident.analysis, fdident.analysis.plots, "
    code += "fdident.store, fdident.ride.plots; "
    code += "print('matplotlib' in sys.modules, 'h5py' in sys.modules)"
    output = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert output.stdout.split() == ["False", "False"]


def test_falloff_of_velocities_that_round_differently(tmp_path):
    """0.09425 m/s (2π · 3 Hz · 5 mm, a real plan's) rounds to 0.0943 in Python and to
    0.0942 in pandas: the plot must take one rounding for its colours and its groups."""
    frame = pd.DataFrame(
        {
            "frequency [Hz]": [1.0, 3.0],
            "peak_velocity [m/s]": [0.06283, 0.09425],
            "rebound [N]": [900.0, 950.0],
            "compression [N]": [880.0, 930.0],
        }
    )
    assert plot_falloff(tmp_path / "falloff.png", frame, frame).exists()


def _drawn_figures(monkeypatch):
    """Every figure the plots save while the test runs (drawn as saved)."""
    from fdident.analysis import plots

    figures, save = [], plots.save_figure

    def keep(figure, path):
        figures.append(figure)
        return save(figure, path)

    monkeypatch.setattr(plots, "save_figure", keep)
    return figures


def _inside_and_apart(figure):
    """Every axes' labels, ticks and title inside the canvas, no two axes' boxes (colour bar
    included) overlapping, and the figure title above them all [px]."""
    renderer = figure.canvas.get_renderer()
    width, height = figure.canvas.get_width_height()
    boxes = [axes.get_tightbbox(renderer) for axes in figure.axes]
    for box in boxes:
        assert box.x0 >= -0.5 and box.y0 >= -0.5, box
        assert box.x1 <= width + 0.5 and box.y1 <= height + 0.5, box
    for i, first in enumerate(boxes):
        for second in boxes[i + 1 :]:
            apart = first.x1 <= second.x0 or second.x1 <= first.x0
            assert apart or first.y1 <= second.y0 or second.y1 <= first.y0, (first, second)
    if figure._suptitle is not None:
        title = figure._suptitle.get_window_extent(renderer)
        assert title.y1 <= height + 0.5
        assert all(title.y0 >= box.y1 - 0.5 for box in boxes), (title, boxes)


def test_labels_titles_and_colour_bars_fit_their_figures(tmp_path, monkeypatch):
    """Fixed margins, no layout engine: long tick labels (a peak velocity of 0.09425 m/s,
    forces of −12500 N) and two-line titles stay inside the figure and apart."""
    figures = _drawn_figures(monkeypatch)
    table = pd.DataFrame(
        [[1.0, 12.5, 0.25], [3.0, np.nan, 3.0], [2.0, 12.5, 1.6]],
        index=pd.Index([0.09425, 0.5, "Avg"]),
        columns=pd.Index([1.0, 12.5, "Avg"]),
    )
    falloff = pd.DataFrame(
        {
            "frequency [Hz]": [1, 6, 12, 1, 6, 12],
            "peak_velocity [m/s]": [0.25, 0.25, 0.25, 0.5, 0.5, 0.5],
            "rebound [N]": [12780, 12500, 12000, 16350, 16000, 15500],
            "compression [N]": [4650, 4600, 4550, 6270, 6200, 6100],
        }
    )
    note = "95 % prediction band: wald-t of the fitted parameters"
    plot_error_heatmap(table, tmp_path / "heatmap.png", title="δ rebound (Eq. 24, robust peaks)")
    plot_error_heatmap(table, tmp_path / "small.png", size=(6, 4), dpi=50)
    plot_loops(tmp_path / "loops.png", {"1 Hz": _loop(-12500)}, {"1 Hz": _loop(-11000)},
               title="Model vs measurement", band_note=note)  # fmt: skip
    plot_loops(tmp_path / "untitled.png", {"a": _loop(1000)})
    plot_falloff(tmp_path / "falloff.png", falloff, falloff, band_note=note)
    # (at 4 x 3 in the falloff's axes titles are wider than its axes, with a layout engine
    # too: not checked)
    plot_falloff(tmp_path / "falloff_6in.png", falloff, size=(6, 4), dpi=80)
    assert len(figures) == 6
    for figure in figures:
        _inside_and_apart(figure)
    assert len(figures[0].axes) == 2  # the heatmap and its colour bar


def test_constrained_layout_stays_the_default_of_new_figure():
    from fdident.analysis.plots import new_figure

    assert new_figure((4, 3), 50).get_layout_engine() is not None
    assert new_figure((4, 3), 50, layout=None).get_layout_engine() is None
