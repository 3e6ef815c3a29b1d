"""Profile likelihood: the walk on known profiles, a parameter the data cannot see, agreement
with Wald where the fit is well determined, serial against a process pool, the CLI."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from fdident.cli import main
from fdident.errors import ConfigError, FitError
from fdident.identify import FitSettings, fit
from fdident.identify.batch import FitRequest, fit_request
from fdident.identify.profile import (
    FLAT_TOLERANCE,
    THRESHOLD,
    Profile,
    ProfileSettings,
    Side,
    profile_likelihood,
    profiles_table,
    walk,
)
from fdident.parameters import SPECS, save_parameters
from fdident.plan import TestPlan
from fdident.rig import read_measurements, write_measurements
from fdident.simulate import Simulator
from fdident.synth import readme_text, synthesize

CLOSED_FREE = ["A_PVO", "p_max"]  # p_max only acts once the FD valve opens
WELL_FREE = ["A_PVO", "A_BVO"]


# The walk on analytic profiles (no fit) ------------------------------------------------------


def analytic(delta_of_u, fail_beyond=math.inf):
    """An ``evaluate`` whose cost is reference + ½·s²·Δ(u) (reference 100, s² = 2)."""

    def evaluate(u, warm):
        if abs(u) > fail_beyond:
            raise FitError("the start did not settle")
        return u, 100.0 + delta_of_u(u), True, 1, {"x": u}, None

    return evaluate


def analytic_profile(delta_of_u, sigma=0.05, first=0.5, bound=(-2.0, 3.0), **kwargs):
    """The profile of Δ(u) walked both ways, with a Wald interval of ±1.96σ (in u = value)."""
    settings = ProfileSettings(**kwargs)
    sides = {
        side: walk(analytic(delta_of_u), direction, first * sigma, limit, 100.0, 2.0, settings)
        for side, direction, limit in (("lower", -1, bound[0]), ("upper", 1, bound[1]))
    }
    wald = (-1.959964 * sigma, 1.959964 * sigma)
    return Profile("x", 0.0, "affine", 1.0, sigma, wald, sides, 100.0, 2.0, 100.0, {"x": 0.0})


def test_a_parabola_gives_the_wald_interval():
    sigma = 0.05
    profile = analytic_profile(lambda u: (u / sigma) ** 2, sigma)
    low, high = profile.interval()
    assert low == pytest.approx(-math.sqrt(THRESHOLD) * sigma, rel=1e-9)
    assert high == pytest.approx(math.sqrt(THRESHOLD) * sigma, rel=1e-9)
    assert profile.verdict == "identifiable" and profile.agrees_with_wald(0.01)
    # About four aimed steps to the threshold, not a fixed grid of many.
    assert all(3 <= len(profile.sides[s].points) <= 5 for s in ("lower", "upper"))


def test_a_first_step_far_too_long_is_narrowed_to_the_crossing():
    """A cubic profile from a step of 40 SE: the interpolated end is refined within 2 %."""
    sigma = 0.05

    def delta(u):
        return (u / sigma) ** 2 + 20 * (u / sigma) ** 3 * (u > 0)

    profile = analytic_profile(delta, sigma, first=40.0)
    root = next(r.real for r in np.roots([20, 1, 0, -THRESHOLD]) if abs(r.imag) < 1e-12)
    assert profile.interval()[1] == pytest.approx(root * sigma, rel=0.02)
    assert profile.interval()[0] == pytest.approx(-math.sqrt(THRESHOLD) * sigma, rel=0.02)
    assert not profile.agrees_with_wald(0.2)  # the upper side is 4x shorter than Wald's


def test_flat_on_one_side_to_the_bound_is_practically_non_identifiable():
    profile = analytic_profile(lambda u: (u / 0.05) ** 2 if u > 0 else 1.0 - math.exp(u))
    assert profile.sides["lower"].end == "bound"
    assert profile.sides["lower"].points[-1].u == -2.0
    assert profile.interval()[0] is None and profile.interval()[1] is not None
    assert profile.verdict == "practically non-identifiable"


def test_flat_everywhere_is_structurally_non_identifiable_and_steps_grow():
    profile = analytic_profile(lambda u: 1e-4 * u**2)
    assert profile.verdict == "structurally non-identifiable"
    assert [profile.sides[s].end for s in ("lower", "upper")] == ["bound", "bound"]
    steps = np.diff([0.0, *(p.u for p in profile.sides["upper"].points)])
    assert steps[-2] > 4 * steps[0]  # doubling on a flat profile (at most max_step)
    assert max(steps) <= ProfileSettings().max_step + 1e-12


def test_a_failing_point_stops_its_side_and_is_reported():
    sigma = 0.05
    settings = ProfileSettings()
    failing = walk(analytic(lambda u: 1e-4 * u**2, fail_beyond=0.3), 1, 0.1, 3.0, 100.0, 2.0,
                   settings)  # fmt: skip
    assert failing.end == "failed" and "did not settle" in failing.message
    assert all(p.u <= 0.3 for p in failing.points)
    lower = walk(analytic(lambda u: 1e-4 * u**2), -1, 0.1, -2.0, 100.0, 2.0, settings)
    profile = Profile("x", 0.0, "affine", 1.0, sigma, (-0.1, 0.1),
                      {"lower": lower, "upper": failing}, 100.0, 2.0, 100.0, {})  # fmt: skip
    assert profile.verdict == "not determined"
    assert walk(analytic(lambda u: u), 1, 0.1, 0.0, 100.0, 2.0, settings) == Side(
        (), "at bound", "the estimate lies at this bound"
    )


def test_bad_profile_settings_are_refused():
    with pytest.raises(ConfigError, match="max_points"):
        ProfileSettings(max_points=0).validate()
    with pytest.raises(ConfigError, match="max_step"):
        ProfileSettings(max_step=-1.0).validate()
    with pytest.raises(ConfigError, match="first_step"):
        ProfileSettings(first_step=0.0).validate()


# A damper whose FD valve never opens in the data --------------------------------------------


@pytest.fixture(scope="module")
def closed_valve(tab1, tmp_path_factory):
    """Tab. 1 at 0.15 m/s, 6 and 12 Hz: the FD valve stays shut. Written and read back, so the
    CLI sees exactly these traces."""
    plan = TestPlan.grid([6.0, 12.0], [0.15], name="closed FD valve")
    traces, _ = synthesize(tab1, plan, noise=0.01, seed=5, force_offset=5.0, cycles=2)
    folder = tmp_path_factory.mktemp("profile") / "data"
    readme = readme_text("Tab. 1", "6 and 12 Hz at 0.15 m/s", "tests/identify/test_profile.py")
    write_measurements(traces, folder, readme, {"synthetic": True})
    return folder, read_measurements(folder), plan


@pytest.fixture(scope="module")
def closed_start(tab1, closed_valve):
    start = tab1.replace(A_PVO=tab1["A_PVO"] * 1.3, p_max=tab1["p_max"] * 0.7)
    path = save_parameters(start, closed_valve[0].parent / "start.yaml")
    return start, path


@pytest.fixture(scope="module")
def closed_fit(closed_valve, closed_start):
    return fit(closed_valve[1], closed_start[0], CLOSED_FREE, FitSettings())


def test_p_max_is_structurally_non_identifiable_when_the_fd_valve_never_opens(
    tab1, closed_valve, closed_fit
):
    simulator = Simulator()
    for sine in closed_valve[2].runs:  # the premise, from the simulator itself
        t = np.arange(0.0, 2 / sine.frequency, 1e-3)
        x = sine.amplitude * np.sin(2 * math.pi * sine.frequency * t)
        assert np.max(simulator.run_measured(tab1, t, x, frequency=sine.frequency).fd_opening) == 0
    assert closed_fit.success
    (profile,) = profile_likelihood(closed_valve[1], closed_fit, ["p_max"])
    assert profile.verdict == "structurally non-identifiable"
    assert profile.interval() == (None, None)
    points = profile.points()
    # Walked to both declared bounds of p_max (1e-3 to 20 MPa), far beyond any Wald interval.
    assert points[0][1].value == pytest.approx(SPECS["p_max"].lower, rel=1e-9)
    assert points[-1][1].value == pytest.approx(SPECS["p_max"].upper, rel=1e-9)
    assert max(profile.delta(p.cost) for _, p in points) < FLAT_TOLERANCE
    assert all(p.converged for _, p in points)
    # A_PVO, re-fitted at every point, stays where the data put it (within 1 % of the truth).
    for _, point in points:
        assert point.parameters["A_PVO"] == pytest.approx(tab1["A_PVO"], rel=0.01)


def test_a_well_determined_parameter_agrees_with_wald_and_covers_the_truth(tab1, closed_valve):
    start = tab1.replace(A_PVO=tab1["A_PVO"] * 1.3, A_BVO=tab1["A_BVO"] * 0.7)
    result = fit(closed_valve[1], start, WELL_FREE, FitSettings())
    assert result.success
    profiles = profile_likelihood(closed_valve[1], result, WELL_FREE)
    for profile in profiles:
        low, high = profile.interval()
        assert profile.verdict == "identifiable", profile.name
        ratios = profile.wald_ratios()
        assert all(abs(r - 1) <= 0.2 for r in ratios), (profile.name, ratios)
        assert low < tab1[profile.name] < high, profile.name
        assert 1e-4 < (high - low) / tab1[profile.name] < 0.1  # a real, finite interval
    table = profiles_table(profiles)
    assert set(table["side"]) == {"lower", "optimum", "upper"}
    assert (table.groupby("parameter")["value"].apply(lambda v: v.is_monotonic_increasing)).all()
    # The re-fitted partner compensates along the profile, in the direction of the fit's
    # correlation of the two.
    a_pvo = table[table["parameter"] == "A_PVO"]
    moved = np.corrcoef(a_pvo["value"], a_pvo["A_BVO [mm^2]"])[0, 1]
    assert abs(moved) > 0.9 and np.sign(moved) == np.sign(result.correlation[0, 1])


def test_a_single_free_parameter_is_profiled_with_the_offsets_alone(tab1, closed_valve):
    """Nothing else to re-fit: each point is the cost with every run's offset at its optimum."""
    result = fit(closed_valve[1], tab1.replace(A_BVO=tab1["A_BVO"] * 0.7), ["A_BVO"])
    (profile,) = profile_likelihood(closed_valve[1], result, ["A_BVO"])
    low, high = profile.interval()
    assert profile.verdict == "identifiable" and profile.agrees_with_wald(0.2)
    assert low < tab1["A_BVO"] < high


def test_cli_profile_with_a_process_pool_matches_the_serial_api(
    closed_valve, closed_start, closed_fit, tmp_path
):
    """The CLI re-fits from --params and runs the two sides on two processes; the API runs
    them serially from the same fit: the same points to the last digit written."""
    folder, traces, _ = closed_valve
    serial = profile_likelihood(traces, closed_fit, ["p_max"], ProfileSettings(max_points=2))
    out = tmp_path / "profile"
    code = main(["profile", str(folder), "--params", str(closed_start[1]), "--free",
                 ",".join(CLOSED_FREE), "--profile", "p_max", "--max-points", "2",
                 "--workers", "2", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    written = pd.read_csv(out / "profiles.csv")
    pd.testing.assert_frame_equal(written, profiles_table(serial), check_exact=False, rtol=1e-9)
    assert len(written) == 5  # two points per side and the optimum
    assert sorted(p.name for p in out.iterdir()) == [
        "profile_p_max.png", "profile_report.md", "profile_summary.csv", "profiles.csv",
    ]  # fmt: skip
    report = (out / "profile_report.md").read_text(encoding="utf-8")
    assert "| p_max | MPa |" in report and "none (range)" in report
    summary = pd.read_csv(out / "profile_summary.csv").set_index("parameter")
    assert summary.loc["p_max", "lower_end"] == "range"  # 2 points do not reach 1e-3 MPa
    assert summary.loc["p_max", "verdict"] == "not determined"  # flat, but bounds not reached


def test_fit_report_suggests_a_profile_for_the_intervals_it_distrusts(closed_fit):
    report = closed_fit.report("data", "out/fit")
    assert "## Profile likelihood" in report
    assert "p_max: its standard error is undetermined" in report
    # A_PVO keeps its interval (the undetermined direction is p_max's alone)
    assert "A_PVO:" not in report.split("## Profile likelihood")[1]
    assert ("fdident profile data --params out/fit/fitted.yaml --free A_PVO,p_max "
            "--profile p_max --out out/fit/profile") in report  # fmt: skip
    assert "[profile/profile_report.md](profile/profile_report.md)" in report
    # A determined but strongly correlated, wide pair: both named, with the reasons.
    a, p = closed_fit.parameters["A_PVO"], closed_fit.parameters["p_max"]
    doubtful = replace(
        closed_fit,
        std_error={"A_PVO": 0.02 * a, "p_max": 0.6 * p},
        ci95={"A_PVO": (a / 1.04, a * 1.04), "p_max": (p / 3.5, p * 3.5)},
        correlation=np.array([[1.0, 0.95], [0.95, 1.0]]),
    )
    why = doubtful.distrusted_intervals()
    assert why["A_PVO"] == ["correlated with p_max (+0.95)"]
    assert why["p_max"][0] == "its 95 % interval spans a factor 12.2"
    trusted = replace(doubtful, ci95={"A_PVO": (a / 1.04, a * 1.04), "p_max": (p / 1.1, p * 1.1)},
                      correlation=np.eye(2))  # fmt: skip
    assert trusted.distrusted_intervals() == {}
    beyond = replace(trusted, ci95={**trusted.ci95, "A_PVO": (a - 0.1, a + 0.1)})
    assert (
        beyond.distrusted_intervals()["A_PVO"][-1] == "its interval reaches beyond a declared bound"
    )
    assert "No 95 % interval above looks suspect" in trusted.report()
    # An interval wide because it counts the held parameters' errors: the profile counts
    # the noise only, and the report says that it does not replace the interval.
    assert "counts the force noise only" not in "\n".join(doubtful.profile_section())
    held = "\n".join(replace(doubtful, interval_method="jackknife-floor+held").profile_section())
    assert ("It counts the force noise only, not the errors of the parameters held at their "
            "given values") in held  # fmt: skip


def test_a_fit_report_names_the_data_and_output_folders_in_its_profile_command(
    closed_valve, closed_start, closed_fit, tmp_path
):
    """The fit report written for a data set (single or batch fit) gives the command with
    that data folder and that output folder, not placeholders."""
    folder, traces, _ = closed_valve
    out = tmp_path / "fit"
    request = FitRequest("data", traces, closed_start[0], CLOSED_FREE, FitSettings(), out_dir=out)
    outcome = fit_request(request, lambda *args, **kwargs: closed_fit)
    assert (f"fdident profile {folder} --params {out}/fitted.yaml --free A_PVO,p_max "
            f"--profile p_max --out {out}/profile") in outcome.report  # fmt: skip
    assert "MEASUREMENTS_DIR" not in outcome.report and "FIT_DIR" not in outcome.report


def test_cli_help_and_bad_input_give_named_errors_and_no_output(
    closed_valve, closed_start, tmp_path, capsys
):
    with pytest.raises(SystemExit) as exit_info:
        main(["profile", "--help"])
    assert exit_info.value.code == 0
    help_text = capsys.readouterr().out
    assert "--profile" in help_text and "--scheduler" in help_text and "3.84" in help_text
    folder, params = str(closed_valve[0]), str(closed_start[1])
    base = ["profile", folder, "--params", params, "--free", "A_PVO,p_max"]
    cases = [
        (["--profile", "A_XYZ"], "unknown parameter"),
        (["--profile", "g_PVR"], "are not free"),
        (["--profile", "p_max,p_max"], "repeated"),
        (["--profile", "p_max", "--max-points", "0"], "max_points"),
        (["--profile", "p_max", "--max-step", "-1"], "--max-step"),
        (["--profile", "p_max", "--workers", "0"], "workers"),
        (["--profile", "p_max", "--scheduler", "nowhere"], "scheduler"),
    ]
    for extra, message in cases:
        out = tmp_path / "never"
        assert main([*base, *extra, "--out", str(out)]) == 2, extra
        error = capsys.readouterr().err
        assert "fdident profile: error:" in error and message in error, (extra, error)
        assert not out.exists() and not list(tmp_path.glob(".never-*"))
    missing = ["profile", str(tmp_path / "no-data"), "--params", params, "--free", "A_PVO",
               "--profile", "A_PVO", "--out", str(tmp_path / "never")]  # fmt: skip
    assert main(missing) == 2
    assert "no-data" in capsys.readouterr().err and not (tmp_path / "never").exists()
