"""ShootingProblem: the value-only evaluation kept for the next call at the same point."""

from __future__ import annotations

import numpy as np

import fdident.identify.problem as problem_module
from fdident.identify import FitSettings
from fdident.identify.problem import ShootingProblem


def test_a_repeated_value_evaluation_reuses_the_last_and_nothing_else(
    small_traces, fd_truth, monkeypatch
):
    """The Newton check and model_forces after a solve ask for the same w: one sample-map
    pass serves both. A different w, other weights or other inputs are evaluated afresh, and
    every answer equals that of a problem that has evaluated nothing before."""
    free = ["g_PVR", "A_CO"]
    problem = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
    w = problem.initial_guess(np.array([0.05, -0.05]))
    moved = w.copy()
    moved[problem.index_nodes.start + 5] += 1e-3  # a node state: g changes
    weights = np.array([2.0, 0.5])
    # References, each from a problem that has evaluated nothing before.
    references = {}
    for label, point, run_weights in (("w", w, None), ("moved", moved, None),
                                      ("weighted", moved, weights)):  # fmt: skip
        fresh = ShootingProblem(list(small_traces), fd_truth, free, FitSettings())
        if run_weights is not None:
            fresh.set_run_weights(run_weights)
        references[label] = (fresh.evaluate(point, jacobian=False), fresh.model_forces(point))
    calls = []
    chains = problem_module.run_chains
    monkeypatch.setattr(problem_module, "run_chains",
                        lambda *a, **k: calls.append(1) or chains(*a, **k))  # fmt: skip

    g, _, newton = problem.evaluate(w, jacobian=False)
    g[:] = np.nan  # the caller's copy: the kept one stays intact
    forces, measured = problem.model_forces(w)
    assert len(calls) == 1
    (expected_g, _, expected_newton), (expected_forces, expected_measured) = references["w"]
    np.testing.assert_array_equal(problem.evaluate(w, jacobian=False)[0], expected_g)
    assert newton == expected_newton
    np.testing.assert_array_equal(forces, expected_forces)
    np.testing.assert_array_equal(measured, expected_measured)
    assert len(calls) == 1

    np.testing.assert_array_equal(problem.evaluate(moved, jacobian=False)[0],
                                  references["moved"][0][0])  # fmt: skip
    assert not np.array_equal(references["moved"][0][0], expected_g)
    assert len(calls) == 2
    problem.evaluate(moved, jacobian=True)  # the Jacobian is never taken from the kept values
    assert len(calls) == 3

    problem.set_run_weights(weights)
    np.testing.assert_array_equal(problem.model_forces(moved)[0], references["weighted"][1][0])
    np.testing.assert_array_equal(problem.evaluate(moved, jacobian=False)[0],
                                  references["weighted"][0][0])  # fmt: skip
    assert len(calls) == 4

    problem.inputs = problem.inputs + 1e-6  # other inputs (a noise copy, as the weights make)
    problem.evaluate(moved, jacobian=False)
    assert len(calls) == 5
