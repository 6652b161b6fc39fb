import itertools

import numpy as np
import pytest

from hamcheck.errors import InputError
from hamcheck.metrics.aggregate import GroupedSummary


def _feed(agg, group, values, batch=97, keys=None):
    for start in range(0, values.size, batch):
        k = None if keys is None else keys[start : start + batch]
        agg.add(group, {"hamres": values[start : start + batch]}, keys=k)


def test_exact_mode_matches_numpy_on_all_values():
    x = np.random.default_rng(0).lognormal(size=5000)
    x_nan = x.copy()
    x_nan[[3, 17]] = np.nan
    agg = GroupedSummary(n_boot=200)
    _feed(agg, ("dpf", "sin", 100), x_nan)
    (row,) = agg.summary()
    finite = x_nan[np.isfinite(x_nan)]
    assert row["n"] == 4998 and row["n_nan"] == 2 and row["exact"]
    assert row["mean"] == pytest.approx(finite.mean(), rel=1e-12)
    q = np.quantile(finite, [0.25, 0.5, 0.75, 0.99])
    assert [row["p25"], row["median"], row["p75"], row["p99"]] == list(q)
    assert row["median_ci_low"] <= row["median"] <= row["median_ci_high"]


def test_bootstrap_ci_of_the_median_has_the_textbook_width():
    # median of n N(0,1) values: standard error √(π/2)/√n, so a 95% CI is about 2·1.96 of it
    n = 4000
    agg = GroupedSummary(n_boot=1000, seed=3)
    agg.add("g", {"m": np.random.default_rng(1).normal(size=n)})
    row = agg.stats("g", "m")
    width = row["median_ci_high"] - row["median_ci_low"]
    assert width == pytest.approx(2 * 1.96 * np.sqrt(np.pi / 2) / np.sqrt(n), rel=0.25)


def test_deterministic_for_a_seed_and_order_independent():
    x = np.random.default_rng(2).normal(size=300)

    def run(seed, reverse=False):
        agg = GroupedSummary(n_boot=300, seed=seed)
        agg.add("a", {"m": x})
        agg.add("b", {"m": 2 * x})
        rows = [agg.stats(g, "m") for g in (("b", "a") if reverse else ("a", "b"))]
        return sorted((r["group"], r["median_ci_low"], r["median_ci_high"]) for r in rows)

    assert run(0) == run(0) == run(0, reverse=True)
    assert run(0) != run(1)


def test_paired_ratio_pairs_by_key():
    # guided = unguided / 2 sample by sample (exact in binary), fed in a different order:
    # every paired resample then has median ratio exactly 0.5, so the CI collapses to 0.5.
    rng = np.random.default_rng(4)
    base = rng.lognormal(size=1000)
    keys = np.arange(1000)
    perm = rng.permutation(1000)
    agg = GroupedSummary(n_boot=200)
    _feed(agg, "unguided", base, keys=keys)
    _feed(agg, "guided", base[perm] / 2, keys=keys[perm])
    agg.add("guided", {"hamres": [np.nan]}, keys=[5000])  # no partner: not a pair
    r = agg.paired_ratio("guided", "unguided", "hamres")
    assert r["n_pairs"] == 1000
    assert r["ratio"] == r["ci_low"] == r["ci_high"] == 0.5
    # the same data unpaired (shuffled keys) is not a constant ratio any more
    agg.add("shuffled", {"hamres": base / 2}, keys=perm)
    r2 = agg.paired_ratio("shuffled", "unguided", "hamres")
    assert r2["ratio"] == 0.5 and r2["ci_low"] < 0.5 < r2["ci_high"]


def test_bounded_capacity_keeps_pairs_and_exact_counters():
    rng = np.random.default_rng(5)
    n, cap = 100_000, 2000
    base = rng.lognormal(size=n)
    agg = GroupedSummary(capacity=cap, n_boot=100, seed=7)
    _feed(agg, "unguided", base, batch=1000)
    _feed(agg, "guided", base * 0.25, batch=1000)
    row = agg.stats("unguided", "hamres")
    assert row["n"] == n and not row["exact"]
    assert row["mean"] == pytest.approx(base.mean(), rel=1e-12)  # exact over everything
    stored, _ = agg._column("unguided", "hamres").sample()
    assert stored.size == cap  # memory stays bounded
    # a uniform subsample of 2000: the median's standard error is ~2.5%, allow 4 of them
    assert row["median"] == pytest.approx(np.median(base), rel=0.1)
    r = agg.paired_ratio("guided", "unguided", "hamres")
    assert r["n_pairs"] == cap  # both groups kept the same keys
    assert r["ratio"] == r["ci_low"] == r["ci_high"] == 0.25


def test_bad_input():
    agg = GroupedSummary()
    with pytest.raises(InputError, match="differ in length"):
        agg.add("g", {"a": [1.0, 2.0], "b": [1.0]})
    with pytest.raises(InputError, match="keys must be 2 integers"):
        agg.add("g", {"a": [1.0, 2.0]}, keys=[0.5, 1.5])
    agg.add("g", {"a": [1.0, 2.0]}, keys=[0, 0])
    agg.add("h", {"a": [1.0]})
    with pytest.raises(InputError, match="repeated sample keys"):
        agg.paired_ratio("g", "h", "a")
    with pytest.raises(InputError, match="no values for group"):
        agg.stats("nope", "a")


def test_a_group_fed_in_batches_summarises_as_fed_value_by_value():
    """evaluate.summarize feeds each group in one batch: every statistic, the mean to the last
    bit included, is that of the same values fed one at a time in the same order."""
    rng = np.random.default_rng(3)
    values = rng.lognormal(size=1000) * 10.0 ** rng.integers(-8, 8, size=1000)
    values[::97] = np.nan
    one, batched = GroupedSummary(n_boot=200), GroupedSummary(n_boot=200)
    for i, v in enumerate(values):
        one.add("g", {"m": [v]}, keys=[i])
    cuts = [0, 1, 7, 300, 301, 1000]
    for a, b in itertools.pairwise(cuts):
        batched.add("g", {"m": values[a:b]}, keys=np.arange(a, b))
    assert one.stats("g", "m") == batched.stats("g", "m")
