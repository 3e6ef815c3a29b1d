"""Criteria and the exchange algorithm against brute force and closed forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fdident.design.exchange import Criterion, exchange, parse_weights
from fdident.errors import ConfigError


def _random_candidates(seed: int, k: int = 14, n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(k, 2, n)) * rng.uniform(0.2, 3.0, size=(k, 1, n))
    return np.einsum("kri,krj->kij", rows, rows)  # rank-2 information per candidate


def test_criteria_have_their_closed_forms_on_a_diagonal_information():
    info = np.diag([4.0, 1.0, 0.25])
    assert Criterion("D", (1, 1, 1)).value(info) == pytest.approx(np.log(0.25 * 1 * 4))
    assert Criterion("A", (1, 2, 0)).value(info) == pytest.approx(0.25 + 2 * 1.0)
    assert Criterion("E", (1, 1, 1)).value(info) == pytest.approx(4.0)
    # weight 0: a nuisance parameter, left out of D
    assert Criterion("D", (1, 1, 0)).value(info) == pytest.approx(np.log(0.25 * 1))


@pytest.mark.parametrize("kind", ["D", "A"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exchange_finds_the_brute_force_optimum(kind, seed):
    candidates = _random_candidates(seed)
    base = np.eye(4) * 1e-3
    criterion = Criterion(kind, (1.0, 2.0, 0.5, 1.0))
    best = min(
        itertools.combinations(range(len(candidates)), 3),
        key=lambda s: criterion.value(base + candidates[list(s)].sum(axis=0)),
    )
    result = exchange(candidates, 3, base, criterion)
    optimum = criterion.value(base + candidates[list(best)].sum(axis=0))
    assert result.value == pytest.approx(optimum, rel=1e-9, abs=1e-9)
    assert result.value <= result.greedy_value + 1e-12
    assert len(set(result.chosen)) == 3  # no test twice


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_e_optimal_exchange_ends_where_no_single_swap_improves(seed):
    # E (the largest eigenvalue) is not smooth: exchange promises a local optimum, checked
    # here by trying every swap by hand
    candidates = _random_candidates(seed)
    base = np.eye(4) * 1e-3
    criterion = Criterion("E", (1.0, 2.0, 0.5, 1.0))
    result = exchange(candidates, 3, base, criterion)
    chosen = list(result.chosen)
    for i, j in itertools.product(range(3), sorted(set(range(len(candidates))) - set(chosen))):
        swapped = chosen[:i] + [j] + chosen[i + 1 :]
        value = criterion.value(base + candidates[swapped].sum(axis=0))
        assert value >= result.value * (1 - 1e-9)
    assert result.value <= result.greedy_value + 1e-12


def test_what_is_held_already_is_not_bought_again():
    # parameter 0 is known from the existing data: the one test chosen must target parameter 1
    candidates = np.array([np.diag([10.0, 0.1]), np.diag([0.1, 5.0])])
    held = np.diag([1e6, 1e-4])
    assert exchange(candidates, 1, held, Criterion("D", (1, 1))).chosen == (1,)
    assert exchange(candidates, 1, np.diag([1e-4, 1e6]), Criterion("D", (1, 1))).chosen == (0,)


def test_more_runs_than_candidates_is_refused():
    with pytest.raises(ConfigError, match="--runs"):
        exchange(_random_candidates(0, k=3), 4, np.eye(4), Criterion("D", (1, 1, 1, 1)))


def test_weights_are_parsed_per_free_parameter():
    assert parse_weights("A_CO=2, p_max=0", ["A_CO", "k_a", "p_max"]) == (2.0, 1.0, 0.0)
    assert parse_weights(None, ["A_CO"]) == (1.0,)
    for bad in ("A_PVO=1", "A_CO", "A_CO=x"):
        with pytest.raises(ConfigError, match="--weights"):
            parse_weights(bad, ["A_CO", "k_a"])
    with pytest.raises(ConfigError, match="--weights"):
        Criterion("D", (0.0, 0.0))
    with pytest.raises(ConfigError, match="--weights"):
        Criterion("A", (1.0, -1.0))
