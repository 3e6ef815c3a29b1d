"""Plots of the quarter-car study: Fig. 15 time histories and Fig. 16 bar charts.

Drawn like the damper plots (:mod:`fdident.analysis.plots`): matplotlib is imported
inside each function and the figure has its own Agg canvas, without pyplot, so
``import fdident`` stays light and a notebook's backend is left alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdident.analysis.plots import new_figure, save_figure

DPI = 120
_COLOURS = {"conventional": "tab:blue", "fd": "tab:orange"}
_LABELS = {"conventional": "conventional damper", "fd": "FD damper"}


def plot_time_history(
    histories: dict[str, dict[str, np.ndarray]],
    path: str | Path,
    title: str,
    window: tuple[float, float] = (2.0, 4.0),
) -> Path:
    """Fig. 15: body acceleration and tyre normal force, FD against conventional.

    Parameters
    ----------
    histories
        ``{"fd": {...}, "conventional": {...}}``, each with ``time`` [s],
        ``body_acceleration`` [m/s²] and ``tyre_force`` [N] arrays.
    path
        PNG file to write.
    title
        Road and speed, e.g. ``"ISO C-D at 20 m/s"``.
    window
        Time section shown [s] (the paper shows about 2 s).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    figure = new_figure((8, 6), DPI)
    top, bottom = figure.subplots(2, 1, sharex=True)
    for damper in ("conventional", "fd"):
        history = histories[damper]
        t = np.asarray(history["time"])
        shown = (t >= window[0]) & (t <= window[1])
        style = {"color": _COLOURS[damper], "label": _LABELS[damper], "linewidth": 1.0}
        top.plot(t[shown], np.asarray(history["body_acceleration"])[shown], **style)
        bottom.plot(t[shown], np.asarray(history["tyre_force"])[shown] / 1e3, **style)
    top.set_ylabel("body acceleration z̈1 [m/s²]")
    bottom.set_ylabel("tyre normal force F_t [kN]")
    bottom.set_xlabel("time t [s]")
    top.set_title(f"Fig. 15 style: {title}")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper right")
    return save_figure(figure, path)


def plot_reductions(summary, path: str | Path) -> Path:
    """Fig. 16: RMS body acceleration and dynamic tyre force per road × speed, with δ.

    Parameters
    ----------
    summary
        :func:`fdident.ride.study.summarise` table (means and standard deviations).
    path
        PNG file to write.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    panels = (
        ("body_acceleration_rms [m/s^2]", "delta_body_acceleration_rms [%]",
         "RMS body acceleration [m/s²]", "(a) body acceleration z̈1"),
        ("dynamic_tyre_force_rms [N]", "delta_dynamic_tyre_force_rms [%]",
         "RMS dynamic tyre force [N]", "(b) tyre normal force F_t"),
    )  # fmt: skip
    labels = [f"{road}\n{speed:g} m/s" for road, speed in zip(
        summary["road"], summary["speed [m/s]"], strict=True)]  # fmt: skip
    x = np.arange(len(labels))
    figure = new_figure((max(8, 0.9 * len(labels)), 8), DPI)
    axes = figure.subplots(2, 1)
    for axis, (metric, delta, ylabel, title) in zip(axes, panels, strict=True):
        for offset, damper in ((-0.2, "conventional"), (0.2, "fd")):
            column = f"{damper}_{metric}"
            axis.bar(
                x + offset,
                summary[f"{column} mean"],
                0.4,
                yerr=summary[f"{column} std"],
                color=_COLOURS[damper],
                label=_LABELS[damper],
            )
        for position, value in zip(x, summary[f"{delta} mean"], strict=True):
            axis.annotate(f"δ {value:+.1f} %", (position, 0), xytext=(0, 3),
                          textcoords="offset points", ha="center", fontsize=8)  # fmt: skip
        axis.set_xticks(x, labels)
        axis.set_ylabel(ylabel)
        axis.set_title(f"Fig. 16 style: {title}; δ = (1 − FD/conv.)·100 %")
        axis.legend(loc="upper left")
        axis.grid(True, axis="y", alpha=0.3)
    return save_figure(figure, path)
