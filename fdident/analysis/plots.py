"""PNG plots: relative-error heatmap, force loops, force falloff.

matplotlib is imported inside each function and drawn with the Agg canvas
(no pyplot, no global state, no display needed). Every figure has a fixed
pixel size ``size`` [in] x ``dpi``. The loop and falloff plots take the
measurement as optional, so a simulation alone can be plotted.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: Default figure size [in] and resolution [dots per inch].
SIZE = (10.0, 5.0)
DPI = 100


def new_figure(size: tuple[float, float], dpi: int, layout: str | None = "constrained"):
    """A matplotlib Figure on its own Agg canvas (no pyplot, no backend switch) [in, 1/in].

    ``layout=None``: no layout engine; the caller places the axes (:func:`fixed_margins`).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=dpi, layout=layout)
    FigureCanvasAgg(figure)
    return figure


def fixed_margins(
    figure,
    *,
    left: float = 0.0,
    right: float = 0.0,
    top: float = 0.0,
    bottom: float = 0.0,
    between: float = 0.0,
) -> None:
    """Place the figure's subplots with margins given in points (1/72 in) around the axes
    frames, and ``between`` points between neighbouring axes: what constrained layout
    measures from the labels on every draw (a third to a half of a figure's drawing time),
    sized here once from what the labels hold (:func:`label_points`)."""
    width, height = (72.0 * s for s in figure.get_size_inches())
    inner = max(width - left - right, 1.0)
    columns = max(len(figure.axes), 1)
    frame = (inner - between * (columns - 1)) / columns
    figure.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                           top=1 - top / height, wspace=between / max(frame, 1.0))  # fmt: skip


def label_points(texts, fontsize: float = 10.0) -> float:
    """A generous width [pt] of the widest of ``texts`` in matplotlib's default sans-serif
    font (DejaVu Sans: digits, minus and the decimal point at most 0.64 em wide)."""
    return 0.68 * fontsize * max((len(t) for t in texts), default=1)


def save_figure(figure, path):
    """Write ``figure`` as PNG at its own resolution, creating the folder; return the path.
    ``path`` may also be a binary file object (e.g. ``io.BytesIO``): the same bytes go to it."""
    if not hasattr(path, "write"):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
    # What savefig writes for a PNG at the figure's dpi, drawn once: savefig draws a figure
    # with a layout engine twice (once to lay it out, once to render it).
    from matplotlib.image import imsave

    canvas = figure.canvas
    canvas.draw()
    imsave(path, canvas.buffer_rgba(), format="png", origin="upper", dpi=figure.dpi,
           metadata=None)  # fmt: skip
    return path


def plot_error_heatmap(
    table: pd.DataFrame,
    path: str | Path,
    *,
    title: str = "Relative error δ (Eq. 24)",
    size: tuple[float, float] = SIZE,
    dpi: int = DPI,
) -> Path:
    """Heatmap of δ(f, v) with the value printed in each cell.

    Parameters
    ----------
    table
        The Tab. 4 layout of :func:`fdident.analysis.error_table` (rows peak
        velocity [m/s], columns frequency [Hz]). The ``"Avg"`` row and column
        are left out of the cells; the overall mean is printed in the title.
    path
        PNG file to write.
    title
        Figure title.
    size, dpi
        Figure size [in] and resolution [1/in].

    Returns
    -------
    Path
        The PNG written.
    """
    inner = table.drop(index="Avg", columns="Avg", errors="ignore")
    values = inner.to_numpy(dtype=float)
    figure = new_figure(size, dpi, layout=None)
    axes = figure.add_subplot()
    finite = values[np.isfinite(values)]
    upper = float(finite.max()) if finite.size else 1.0
    image = axes.imshow(
        values, origin="lower", aspect="auto", cmap="viridis", vmin=0, vmax=max(upper, 1e-9)
    )
    for (row, column), value in np.ndenumerate(values):
        if np.isfinite(value):
            dark = value > 0.6 * upper
            axes.text(
                column,
                row,
                f"{value:.0f}" if abs(value) >= 10 else f"{value:.1f}",
                ha="center",
                va="center",
                fontsize=8,
                color="black" if dark else "white",
                in_layout=False,  # inside its cell: the layout need not measure it
            )
    rows = [f"{v:g}" for v in inner.index]
    axes.set_xticks(range(values.shape[1]), [f"{f:g}" for f in inner.columns])
    axes.set_yticks(range(values.shape[0]), rows)
    axes.set_xlabel("frequency f [Hz]")
    axes.set_ylabel("peak velocity v [m/s]")
    overall = table.loc["Avg", "Avg"] if "Avg" in table.index and "Avg" in table.columns else None
    axes.set_title(title if overall is None else f"{title}; mean {float(overall):.1f} %")
    # the colour bar's ticks: at most a few digits of δ [%] ("0.25", "12.5")
    fixed_margins(figure, left=30 + label_points(rows), right=62, top=26, bottom=40)
    colour_bar = figure.colorbar(image, ax=axes, fraction=0.05, pad=0.025)
    colour_bar.set_label("δ [%]")
    return save_figure(figure, path)


def plot_loops(
    path: str | Path,
    model: Mapping[str, Any],
    measured: Mapping[str, Any] | None = None,
    *,
    title: str | None = None,
    size: tuple[float, float] = SIZE,
    dpi: int = DPI,
    bands: Mapping[str, tuple[Any, Any]] | None = None,
    band_note: str | None = None,
) -> Path:
    """Force-velocity and force-displacement loops, model (lines) vs measurement (dots).

    Parameters
    ----------
    path
        PNG file to write.
    model
        Label -> series with ``displacement`` [m], ``velocity`` [m/s], ``force``
        [N] arrays, e.g. :func:`fdident.analysis.last_cycle` of a simulation, or
        the settled cycle of ``Simulator.run_sine``.
    measured
        Optional label -> measured series (same labels get the same colour).
    title
        Figure title.
    size, dpi
        Figure size [in] and resolution [1/in].
    bands
        Optional label -> (low, high) model force [N] at each of the model series' samples:
        a 95 % prediction band (:mod:`fdident.analysis.prediction`), drawn as a ribbon.
    band_note
        Which interval the band comes from, or why there is none (printed on the figure).
    """
    figure = new_figure(size, dpi, layout=None)
    velocity_axes, displacement_axes = figure.subplots(1, 2)
    colours = _colours(list(dict.fromkeys([*model, *(measured or {})])))
    measured_style = {"linestyle": "none", "marker": ".", "markersize": 3}
    for kind, curves, style in (("measured", measured or {}, measured_style), ("model", model, {})):
        for label, series in curves.items():
            for axes, x in (
                (velocity_axes, np.asarray(series.velocity)),
                (displacement_axes, 1e3 * np.asarray(series.displacement)),
            ):
                axes.plot(x, series.force, color=colours[label], label=f"{label} {kind}", **style)
                if kind == "model" and bands and label in bands:
                    _ribbon(axes, x, *bands[label], colours[label])
    velocity_axes.set_xlabel("velocity v [m/s] (rebound +)")
    displacement_axes.set_xlabel("displacement x [mm] (rebound +)")
    for axes in (velocity_axes, displacement_axes):
        axes.set_ylabel("force F [N] (rebound +)")
        axes.grid(True, alpha=0.3)
        axes.axhline(0, color="grey", linewidth=0.5)
    velocity_axes.legend(fontsize=7, loc="best")
    heading = "\n".join(t for t in (title, band_note) if t)
    if heading:
        figure.suptitle(heading, fontsize=10)
    # force tick labels of up to six characters ("−12500")
    force_labels = 30 + label_points(["−12500"])
    fixed_margins(figure, left=force_labels, right=8, bottom=40, between=force_labels + 16,
                  top=8 + 12 * heading.count("\n") + (14 if heading else 0))  # fmt: skip
    return save_figure(figure, path)


def _ribbon(axes, x, low, high, colour) -> None:
    """A band between ``low`` and ``high`` along the path ``x`` (not monotone: a loop), as
    one quadrilateral per pair of neighbouring samples."""
    from matplotlib.collections import PolyCollection

    x, low, high = (np.asarray(a, dtype=float) for a in (x, low, high))
    quads = np.stack([np.column_stack([x[:-1], low[:-1]]), np.column_stack([x[1:], low[1:]]),
                      np.column_stack([x[1:], high[1:]]),
                      np.column_stack([x[:-1], high[:-1]])], axis=1)  # fmt: skip
    axes.add_collection(PolyCollection(quads, facecolors=colour, edgecolors="none", alpha=0.3))


def _colours(labels: list) -> dict:
    from matplotlib import colormaps

    palette = colormaps["tab10"] if len(labels) <= 10 else colormaps["viridis"]
    count = max(len(labels) - 1, 1)
    return {
        label: palette(index if len(labels) <= 10 else index / count)
        for index, label in enumerate(labels)
    }


def plot_falloff(
    path: str | Path,
    model: pd.DataFrame,
    measured: pd.DataFrame | None = None,
    *,
    title: str = "Force falloff: peak force vs frequency",
    size: tuple[float, float] = SIZE,
    dpi: int = DPI,
    decimals: int = 4,
    band: pd.DataFrame | None = None,
    band_note: str | None = None,
) -> Path:
    """Peak rebound and compression force vs frequency, one line per peak velocity (Fig. 14b).

    Parameters
    ----------
    path
        PNG file to write.
    model
        A :func:`fdident.analysis.peak_table` of the model (lines).
    measured
        Optional :func:`~fdident.analysis.peak_table` of the measurement (markers).
    title
        Figure title.
    size, dpi
        Figure size [in] and resolution [1/in].
    decimals
        Peak velocities are rounded to this many decimals to group runs.
    band
        Optional 95 % prediction band of the model's peaks, row by row with ``model``:
        ``rebound_low [N]``, ``rebound_high [N]``, ``compression_low [N]``,
        ``compression_high [N]`` (:mod:`fdident.analysis.prediction`), shaded.
    band_note
        Which interval the band comes from, or why there is none (in the title).
    """
    figure = new_figure(size, dpi, layout=None)
    rebound_axes, compression_axes = figure.subplots(1, 2, sharex=True)
    frames = {"model": model, "measured": measured}
    # Rounded as the groups below are (pandas): Python's round(0.09425, 4) is 0.0943, the
    # Series' 0.0942, and a velocity of the one was missing from the colours of the other.
    velocities = sorted(
        {
            float(v)
            for frame in frames.values()
            if frame is not None
            for v in frame["peak_velocity [m/s]"].round(decimals)
        }
    )
    colours = _colours(velocities)
    for kind, frame in frames.items():
        if frame is None:
            continue
        grouped = frame.assign(v=frame["peak_velocity [m/s]"].round(decimals)).groupby("v")
        for velocity, group in grouped:
            group = group.sort_values("frequency [Hz]")
            style = (
                {"linestyle": "-", "marker": None}
                if kind == "model"
                else {"linestyle": "none", "marker": "o", "markersize": 4}
            )
            for axes, column in (
                (rebound_axes, "rebound [N]"),
                (compression_axes, "compression [N]"),
            ):
                axes.plot(
                    group["frequency [Hz]"],
                    group[column],
                    color=colours[velocity],
                    label=f"{velocity:g} m/s {kind}",
                    **style,
                )
                if kind == "model" and band is not None:
                    name = column.split(" ")[0]
                    rows = band.loc[group.index]
                    axes.fill_between(group["frequency [Hz]"], rows[f"{name}_low [N]"],
                                      rows[f"{name}_high [N]"], color=colours[velocity],
                                      alpha=0.25, linewidth=0)  # fmt: skip
    rebound_axes.set_title("rebound (max force)")
    compression_axes.set_title("compression (|min force|)")
    for axes in (rebound_axes, compression_axes):
        axes.set_xlabel("frequency f [Hz]")
        axes.set_ylabel("peak force [N]")
        axes.grid(True, alpha=0.3)
    rebound_axes.legend(fontsize=7, loc="best")
    heading = title if not band_note else f"{title}\n{band_note}"
    figure.suptitle(heading, fontsize=10)
    # peak force tick labels of up to six characters ("12500"); each axes has its title
    force_labels = 30 + label_points(["−12500"])
    fixed_margins(figure, left=force_labels, right=8, bottom=40, between=force_labels + 16,
                  top=30 + 12 * heading.count("\n") + 14)  # fmt: skip
    return save_figure(figure, path)
