"""The minimum detectable ratio (hamcheck.study.power) and the verdicts it splits
(hamcheck.study.rules): the MDR against a closed form and against the bootstrap's own CIs on
paired data with a known effect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hamcheck.metrics.aggregate import GroupedSummary
from hamcheck.study import power
from hamcheck.study.rules import unresolved, verdict_sentence, word


def _paired_ratio(guided: np.ndarray, unguided: np.ndarray) -> dict:
    """The paired ratio of medians with its bootstrap CI, as hamcheck eval computes it."""
    summary = GroupedSummary(n_boot=2000, seed=0)
    summary.add("guided", {"rmse_q": guided})
    summary.add("unguided", {"rmse_q": unguided})
    return summary.paired_ratio("guided", "unguided", "rmse_q")


def _pairs(n: int, effect: float, noise: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Log-normal unguided errors; guided = (1 - effect) x unguided x log-normal noise."""
    rng = np.random.default_rng(seed)
    unguided = rng.lognormal(mean=-7.0, sigma=0.8, size=n)
    guided = (1 - effect) * unguided * rng.lognormal(mean=0.0, sigma=noise, size=n)
    return guided, unguided


@pytest.mark.parametrize("mu, sigma, n", [(0.0, 0.5, 8), (-0.2, 0.5, 48), (0.1, 1.2, 100)])
def test_mdr_of_a_ci_symmetric_in_log_space_is_its_lower_half_width(mu, sigma, n):
    # The CI of the mean of n log-normal logs: exp(mu ± 1.96 sigma / sqrt(n)); the true ratio
    # that puts its upper end at 1 is exp(-1.96 sigma / sqrt(n)), whatever mu is.
    half = 1.959964 * sigma / math.sqrt(n)
    row = {"ratio": math.exp(mu), "ci_low": math.exp(mu - half), "ci_high": math.exp(mu + half)}
    assert power.mdr(row) == pytest.approx(math.exp(-half))
    assert power.resolves(row) is (math.exp(-half) >= 0.8)


def test_a_true_ratio_below_the_mdr_puts_the_bootstrap_ci_below_one():
    """Scale the guided values of a no-effect sample so that their ratio is just below, then
    just above, the sample's MDR: the bootstrap's CI lies below 1 exactly in the first case."""
    guided, unguided = _pairs(48, effect=0.0, noise=0.3, seed=1)
    measured = _paired_ratio(guided, unguided)
    m = power.mdr(measured)
    assert 0 < m < 1
    for target, below in ((0.98 * m, True), (1.02 * m, False)):
        scaled = _paired_ratio(target / measured["ratio"] * guided, unguided)
        assert scaled["ratio"] == pytest.approx(target)
        assert (scaled["ci_high"] < 1) is below


def test_a_20_percent_effect_is_resolved_at_large_n_and_not_at_small_n():
    big = _paired_ratio(*_pairs(2000, effect=0.2, noise=0.5, seed=2))
    assert big["ratio"] == pytest.approx(0.8, rel=0.05)
    assert big["ci_high"] < 1 and power.resolves(big) is True
    small = _paired_ratio(*_pairs(8, effect=0.2, noise=0.5, seed=2))
    assert power.mdr(small) < 0.8 and power.resolves(small) is False


def test_rows_without_a_ci_have_no_mdr():
    assert math.isnan(power.mdr(None))
    assert math.isnan(power.mdr({"ratio": 0.9, "ci_high": math.nan}))
    assert power.resolves({"ratio": math.nan, "ci_high": 1.1}) is None
    rows = [{"ratio": 0.9, "ci_high": 1.8}, None, {"ratio": 1.0, "ci_high": 1.25}]
    assert power.median_mdr(rows) == pytest.approx((0.5 + 0.8) / 2)
    assert math.isnan(power.median_mdr([None]))


def test_does_not_hold_needs_every_case_to_resolve_the_effect():
    narrow = {"ratio": 1.0, "ci_low": 0.95, "ci_high": 1.05}  # MDR 0.95
    wide = {"ratio": 0.9, "ci_low": 0.5, "ci_high": 1.5}  # MDR 0.6
    below = {"ratio": 0.7, "ci_low": 0.6, "ci_high": 0.8}
    assert unresolved([narrow, wide, None]) == 1
    assert word(0, 2, unresolved([narrow, narrow])) == "does not hold"
    assert word(0, 2, unresolved([narrow, wide])) == "cannot tell at this n"
    assert word(1, 2, unresolved([below, wide])) == "holds partly"
    assert verdict_sentence([narrow, narrow], "x").startswith("**Does not hold**: x in 0 of 2")
    sentence = verdict_sentence([narrow, wide, None], "x")
    assert sentence.startswith("**Cannot tell at this n**: x in 0 of 2")
    assert "resolvable (MDR ≥ 0.8) in 1 of 2" in sentence
    assert verdict_sentence([below, below], "x").startswith("**Holds**")
    assert verdict_sentence([None], "x").startswith("**No data**")
