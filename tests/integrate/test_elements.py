"""The generated element functions with their common subexpressions merged."""

from __future__ import annotations

import numpy as np

from fdident.integrate.elements import merged, sine_element
from fdident.model.damper import DamperModel
from fdident.parameters import ParameterSet


def test_merged_functions_compute_the_same_values_in_fewer_operations():
    model = DamperModel({"variant": "fd"})
    params = ParameterSet.default()
    x = model.initial_state(params)
    rng = np.random.default_rng(3)
    for original, fewer in zip(sine_element(model, 2), merged(sine_element(model, 2)), strict=True):
        assert fewer.name() == original.name()
        assert fewer.n_instructions() < original.n_instructions()
        for _ in range(5):
            stages = np.concatenate([x, x]) * (1.0 + 0.01 * rng.standard_normal(2 * x.size))
            args = [stages, x, [0.02, 6.0, rng.uniform()], params.vector(), 0.5 / 400]
            for a, b in zip(original.call(args), fewer.call(args), strict=True):
                assert np.array_equal(np.asarray(a), np.asarray(b))  # to the last bit
