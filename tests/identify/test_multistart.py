"""Multi-start: seeded Latin-hypercube starts, the spread of the optima, the CLI outputs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from fdident.cli import main
from fdident.errors import FitError
from fdident.identify import FitSettings, fit
from fdident.identify.multistart import latin_hypercube_starts, multistart
from fdident.parameters import SPECS, save_parameters
from fdident.rig import write_measurements
from fdident.synth import readme_text

FREE = ["A_PVO", "g_PVR", "A_CO"]


def test_starts_are_seeded_latin_hypercube_inside_the_box_and_bounds(fd_truth):
    starts = latin_hypercube_starts(fd_truth, FREE, 8, seed=3, spread=2.0)
    assert starts == latin_hypercube_starts(fd_truth, FREE, 8, seed=3, spread=2.0)
    assert starts != latin_hypercube_starts(fd_truth, FREE, 8, seed=4, spread=2.0)
    for name in FREE:
        ratios = np.array([math.log(s[name] / fd_truth[name]) for s in starts])
        assert np.all(np.abs(ratios) <= math.log(2.0) + 1e-12)
        assert all(SPECS[name].lower <= s[name] <= SPECS[name].upper for s in starts)
        # Latin hypercube: one start in each of the 8 equal strata of every parameter.
        strata = np.floor((ratios + math.log(2.0)) / (2 * math.log(2.0)) * 8).astype(int)
        assert sorted(strata) == list(range(8))
    fixed = [k for k in fd_truth if k not in FREE]
    assert all(s[k] == fd_truth[k] for s in starts for k in fixed)


def test_bad_start_counts_and_spreads_are_refused(fd_truth):
    with pytest.raises(FitError, match="number of starts"):
        latin_hypercube_starts(fd_truth, FREE, 0)
    with pytest.raises(FitError, match="spread"):
        latin_hypercube_starts(fd_truth, FREE, 3, spread=1.0)


def test_optima_from_several_starts_agree_on_a_well_posed_fit(small_traces, fd_truth):
    settings = FitSettings()
    starts = multistart(fit, small_traces, fd_truth, ["A_PVO"], 2, seed=1, spread=1.5,
                        settings=settings)  # fmt: skip
    assert len(starts.results) == 2 and all(r.success for r in starts.results)
    assert {r.start["A_PVO"] for r in starts.results} != {fd_truth["A_PVO"]}
    low, high, inside = starts.agreement()["A_PVO"]
    assert inside and (high - low) / fd_truth["A_PVO"] < 1e-3
    assert "2 of 2 starts converged" in starts.report()
    table = starts.table()
    assert list(table["start"]) == ["lhs1", "lhs2"] and table["converged"].all()


def test_cli_multistart_writes_the_table_and_report_section(small_traces, fd_truth, tmp_path):
    readme = readme_text("test", "small", "test")
    data = write_measurements(small_traces, tmp_path / "data", readme, {"synthetic": True})
    start = save_parameters(fd_truth.replace(A_PVO=fd_truth["A_PVO"] * 1.3), tmp_path / "s.yaml")
    out = tmp_path / "out"
    args = ["fit", str(data), "--params", str(start), "--free", "A_PVO", "--out", str(out),
            "--quiet", "--no-heatmap", "--multistart", "2", "--seed", "5"]  # fmt: skip
    assert main(args) == 0
    table = pd.read_csv(out / "multistart.csv")
    assert list(table["start"]) == ["given", "lhs1", "lhs2"]
    assert "## Multi-start" in (out / "fit_report.md").read_text(encoding="utf-8")
    assert (out / "fitted.yaml").exists()
    # The starts on two worker processes: the same table.
    pooled = tmp_path / "pooled"
    assert main([*args[:7], str(pooled), *args[8:], "--workers", "2"]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(pooled / "multistart.csv"), table)
    bad = tmp_path / "bad"
    assert main([*args[:-6], "--out", str(bad), "--multistart", "2", "--spread", "0.5"]) == 2
    assert not bad.exists()


def test_starts_on_a_local_dask_cluster_give_the_serial_results_exactly(small_traces, fd_truth):
    settings, free = FitSettings(), ["A_PVO", "g_PVR"]
    places = {"serial": {"workers": 1}, "dask": {"workers": 2, "scheduler": "local"}}
    runs = {}
    for where, options in places.items():
        runs[where] = multistart(fit, small_traces, fd_truth, free, 3, seed=2, spread=1.5,
                                 settings=settings, **options)  # fmt: skip
    serial, dask = runs["serial"].results, runs["dask"].results
    assert len(serial) == len(dask) == 3 and all(r.success for r in serial)
    assert len({r.start["A_PVO"] for r in serial}) == 3  # three distinct starts
    for a, b in zip(serial, dask, strict=True):
        assert a.start == b.start and a.parameters == b.parameters
        assert (a.final_cost, a.iterations, a.status) == (b.final_cost, b.iterations, b.status)
        assert a.std_error == b.std_error and a.ci95 == b.ci95 and a.offsets == b.offsets
        assert np.array_equal(a.correlation, b.correlation)
    pd.testing.assert_frame_equal(runs["serial"].table(), runs["dask"].table())
