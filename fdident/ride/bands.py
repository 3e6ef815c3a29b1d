"""Prediction bands of the ride study: the fit's parameter uncertainty in the QCM metrics.

Every evaluation is a whole study (:func:`fdident.ride.study.run_study`) with one parameter
set, the same roads, speeds and seeds; the band of each Fig. 16 number (the mean over seeds
per road × speed, :data:`fdident.ride.study.SUMMARY_COLUMNS`) comes from the covariance of
the fitted.yaml's ``ci95`` method (:mod:`fdident.bands`). Both dampers use the parameter
set, so the band of a reduction δ counts the change of both. The road seeds are held: the
band is the parameters' share of the uncertainty, not the roads' (that is the ± over seeds
in summary.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from fdident.bands import ParameterUncertainty, propagate
from fdident.ride.study import SUMMARY_COLUMNS, run_study


def study_bands(params, uncertainty: ParameterUncertainty, settings, quarter_car, *,
                propagation: str = "delta", workers: int = 1, scheduler=None,
                samples: int = 32) -> tuple[pd.DataFrame, str]:  # fmt: skip
    """Per road × speed and metric: the value at ``params``, the 95 % band (low, high) and
    its half-width as a share of the value; and the line that says where the band comes from.
    Units are the metric's (in its column name)."""
    columns = [column for column, _ in SUMMARY_COLUMNS]
    keys: list = []

    def quantity(parameters):
        result = run_study(parameters, settings, quarter_car, workers=workers,
                           scheduler=scheduler)  # fmt: skip
        summary = result.summary
        keys[:] = list(zip(summary["road"], summary["speed [m/s]"], strict=True))
        return summary[[f"{c} mean" for c in columns]].to_numpy(dtype=float).ravel()

    band = propagate(quantity, params, uncertainty, propagation, samples=samples)
    rows = []
    shape = (len(keys), len(columns))
    value, low, high = (np.reshape(a, shape) for a in (band.centre, band.low, band.high))
    for i, (road, speed) in enumerate(keys):
        for j, (column, heading) in enumerate(SUMMARY_COLUMNS):
            rows.append({
                "road": road, "speed [m/s]": speed, "metric": column, "heading": heading,
                "value": value[i, j], "low": low[i, j], "high": high[i, j],
            })  # fmt: skip
    return pd.DataFrame(rows), f"{band.description} ({band.evaluations} studies)"


def write_bands(frame: pd.DataFrame, description: str, folder: Path) -> list[Path]:
    """``bands.csv`` (one row per road × speed × metric) and a section appended to
    ``summary.md`` in ``folder``."""
    folder = Path(folder)
    csv_path = folder / "bands.csv"
    frame.drop(columns="heading").to_csv(csv_path, index=False, float_format="%.8g")
    lines = ["", "## Prediction band of the metrics", "",
             f"{description}: the Fig. 16 numbers (means over the seeds, seeds held) the fit's "
             "parameter uncertainty allows (bands.csv).", "",
             "| road | v [m/s] | metric | value | 95 % band |",
             "|---|---|---|---|---|"]  # fmt: skip
    for _, row in frame.iterrows():
        digits = 3 if row["metric"].endswith("[-]") or "m/s^2" in row["metric"] else 2
        lines.append(f"| {row['road']} | {row['speed [m/s]']:g} | {row['heading']} | "
                     f"{row['value']:.{digits}f} | [{row['low']:.{digits}f}, "
                     f"{row['high']:.{digits}f}] |")  # fmt: skip
    summary = folder / "summary.md"
    summary.write_text(summary.read_text(encoding="utf-8") + "\n".join(lines) + "\n",
                       encoding="utf-8")  # fmt: skip
    return [csv_path]
