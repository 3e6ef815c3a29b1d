"""The fit's Radau IIA sample step and its compilation to C."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fdident.identify.compile import compiled
from fdident.identify.radau import RadauStep
from fdident.model.damper import DamperModel
from fdident.parameters import NAMES


@pytest.fixture(scope="module")
def stiff_inputs(fd_truth):
    """200 samples at 1 kHz of a 15 Hz, 0.5 m/s sine: the stiffest run of the plan."""
    t = np.arange(201) * 1e-3
    omega = 2 * np.pi * 15.0
    x = 0.5 / omega * np.sin(omega * t)
    return np.vstack([0.5 * (x[1:] + x[:-1]), np.diff(x) / np.diff(t), np.diff(t)])


def trajectory(step: RadauStep, inputs, params, x0=None):
    """States, forces [N] and Newton residuals along ``inputs`` (from rest unless ``x0``)."""
    n_x, n_d = step.model.n_states, step.n_directions
    run = step.sensitivity.mapaccum("run", inputs.shape[1], [0, 1], [0, 1])
    x0 = step.model.initial_state(params) if x0 is None else x0
    states, _, newton = run(x0, np.zeros((n_x, n_d)), inputs, params.vector())
    force = step.model.force.map(inputs.shape[1])(states, 0, 0, params.vector())
    return np.asarray(states), np.asarray(force).ravel(), np.asarray(newton).ravel()


def test_two_elements_per_sample_are_resolved_and_converge(stiff_inputs, fd_truth):
    """Against 64 elements per sample, from the periodic state: 2 elements are several times
    closer than 1, and the damped Newton iteration converges at every sample. (CasADi's
    ``collocation`` counts its elements over the whole horizon, which once gave 1 element
    per sample unnoticed: 29 N of force error here.)"""
    model = DamperModel()
    reference = RadauStep(model, [], elements=64)
    settled = trajectory(reference, stiff_inputs, fd_truth)[0][:, -1]  # 3 cycles from rest
    _, fine, _ = trajectory(reference, stiff_inputs, fd_truth, settled)
    errors = {}
    for elements in (1, 2):
        _, force, newton = trajectory(RadauStep(model, [], elements), stiff_inputs, fd_truth,
                                      settled)  # fmt: skip
        assert np.max(newton) < 1e-8
        errors[elements] = np.max(np.abs(force - fine))
    assert errors[2] < errors[1] / 3
    assert errors[2] < 5.0  # [N], of a 1330 N peak


def test_undamped_or_too_few_newton_steps_leave_a_residual(stiff_inputs, fd_truth):
    """The reported Newton residual can fail: two steps are not enough on this run."""
    *_, newton = trajectory(RadauStep(DamperModel(), [], 2, newton_iterations=2), stiff_inputs,
                            fd_truth)  # fmt: skip
    assert np.max(newton) > 1e-6


def test_sensitivities_match_finite_differences_of_the_step(stiff_inputs, fd_truth):
    model = DamperModel()
    free = [NAMES.index("A_CO"), NAMES.index("g_PVR")]
    step = RadauStep(model, free, 2)
    x0 = model.initial_state(fd_truth) + np.array([0.3, -0.1, 0.05, 0.2])
    u, p = stiff_inputs[:, 40], np.array(fd_truth.vector())
    seed = np.eye(model.n_states, step.n_directions)
    _, sens, _ = (np.asarray(a) for a in step.sensitivity(x0, seed, u, p))
    for direction in range(step.n_directions):
        dx, dp = np.zeros(model.n_states), np.zeros(len(p))
        if direction < model.n_states:
            dx[direction] = h = 1e-6
        else:
            index = free[direction - model.n_states]
            dp[index] = h = 1e-6 * p[index]
        up = np.asarray(step.value(x0 + dx, u, p + dp)).ravel()
        down = np.asarray(step.value(x0 - dx, u, p - dp)).ravel()
        finite = (up - down) / (2 * h)
        assert np.allclose(sens[:, direction], finite, rtol=1e-5, atol=1e-7 * np.abs(finite).max())


def test_compiled_step_equals_the_virtual_machine_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("cached_square", [x], [ca.vertcat(x[0] ** 2, ca.sin(x[1]))])
    c = compiled(f)
    assert isinstance(c, ca.Function) and c.class_name() == "External"
    assert np.allclose(np.asarray(c([1.5, 0.3])), np.asarray(f([1.5, 0.3])))
    assert len(list(tmp_path.glob("cached_square_*.so"))) == 1
    compiled(f)  # a second call loads the same library
    assert len(list(tmp_path.glob("cached_square_*.so"))) == 1


def test_without_a_compiler_the_step_runs_uncompiled_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("FDIDENT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    x = ca.SX.sym("x")
    f = ca.Function("uncompiled_square", [x], [x**2])
    with pytest.warns(UserWarning, match="uncompiled"):
        c = compiled(f)
    assert c.class_name() == "SXFunction"
    assert not list(tmp_path.glob("*.so"))
