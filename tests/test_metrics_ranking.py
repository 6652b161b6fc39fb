"""candidate_ranking (hamcheck.metrics.ranking) against ranks computed by hand, closed forms,
and its refusals."""

import numpy as np
import pytest

from hamcheck.errors import InputError
from hamcheck.metrics.ranking import candidate_ranking


def _spearman_by_hand(a, b):
    # no ties in continuous random data: Spearman is Pearson's r of the ranks
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return np.corrcoef(ra, rb)[0, 1]


def test_within_and_pooled_are_spearmans_rank_correlations():
    rng = np.random.default_rng(0)
    errors = rng.lognormal(size=(4, 30))
    energies = errors + rng.normal(scale=0.5, size=errors.shape)  # noisy ranking
    got = candidate_ranking(energies, errors)
    within = np.mean([_spearman_by_hand(energies[:, i], errors[:, i]) for i in range(30)])
    assert got.within == pytest.approx(within, abs=1e-12)
    assert got.pooled == pytest.approx(
        _spearman_by_hand(energies.ravel(), errors.ravel()), abs=1e-12
    )
    assert got.requests == 30 and 0 < got.within < 1


def test_a_perfect_and_a_reversed_ranking():
    errors = np.random.default_rng(1).uniform(0.1, 1.0, size=(8, 5))
    assert candidate_ranking(np.exp(errors), errors).within == pytest.approx(1.0)  # monotone
    assert candidate_ranking(-errors, errors).within == pytest.approx(-1.0)


def test_spread_is_the_median_std_over_the_median_error():
    errors = np.array([[1.0, 2.0, 4.0], [3.0, 2.0, 6.0]])  # per request std 1, 0, 1
    energies = np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    got = candidate_ranking(energies, errors)
    assert got.spread == pytest.approx(1.0 / 2.5)  # median std 1 over the median error 2.5
    # request 1's errors are equal: no ranking there; requests 0 and 2 rank +1 and -1
    assert got.requests == 2 and got.within == pytest.approx(0.0)
    alike = candidate_ranking(energies, np.ones((2, 3)))
    assert alike.spread == 0.0 and alike.requests == 0
    assert np.isnan(alike.within) and np.isnan(alike.pooled)


@pytest.mark.parametrize(
    "energies, errors",
    [(np.ones((1, 4)), np.ones((1, 4))), (np.ones((3, 4)), np.ones((3, 5))),
     (np.ones(4), np.ones(4)), (np.full((2, 2), np.nan), np.ones((2, 2)))],
)  # fmt: skip
def test_bad_shapes_and_values_are_refused(energies, errors):
    with pytest.raises(InputError):
        candidate_ranking(energies, errors)
