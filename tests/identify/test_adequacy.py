"""The adequacy verdict's rule, as benchmarks/bench_adequacy.py calibrates it."""

from __future__ import annotations

import math

import numpy as np

from fdident.identify.adequacy import (
    MISFIT_SHARE,
    SYSTEMATIC_LIMIT,
    TOTAL_LIMIT,
    overall_ratio,
    verdict_from_table,
)


def test_verdict_turns_on_the_share_of_misfit_runs_and_on_the_overall_ratio():
    """Nine runs at the noise level: adequate while no more than MISFIT_SHARE of them repeat a
    residual above SYSTEMATIC_LIMIT, not adequate with one more or with the overall residual
    above TOTAL_LIMIT × the noise; a run of one cycle (NaN) is no misfit."""
    noise = np.full(9, 10.0)
    rms = noise.copy()
    allowed = math.floor(MISFIT_SHARE * 9)
    systematic = np.where(np.arange(9) < allowed, 2 * SYSTEMATIC_LIMIT, 0.5 * SYSTEMATIC_LIMIT)
    assert verdict_from_table(systematic, rms, noise)
    systematic[allowed] = 2 * SYSTEMATIC_LIMIT
    assert not verdict_from_table(systematic, rms, noise)
    systematic[allowed] = math.nan
    assert verdict_from_table(systematic, rms, noise)
    loud = rms * (TOTAL_LIMIT + 0.01)
    assert overall_ratio(loud, noise) > TOTAL_LIMIT
    assert not verdict_from_table(np.zeros(9), loud, noise)
    assert verdict_from_table(np.zeros(9), loud, noise, total_limit=TOTAL_LIMIT + 0.02)
