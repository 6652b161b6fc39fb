"""The minimum detectable ratio (MDR) of a paired guided / unguided ratio at the study's n.

A ratio r with its 95 % bootstrap CI [lo, hi] has the upper half-width h = log(hi / r) in
log space. Were the true ratio ρ, with the same half-width, the CI's upper end would be
ρ·e^h, below 1 exactly when ρ < e^-h = r / hi: so **MDR = r / hi** is the largest true ratio
this n tells from 1, and 1 − MDR the smallest effect it resolves. The CI of a paired ratio of
medians scales with the ratio (multiply the guided values by c and the ratio and both ends of
its bootstrap CI are multiplied by c), so the half-width does not depend on the effect.

A case *resolves a 20 % effect* when MDR ≥ 0.8: a true ratio of 0.8 would have put its CI
below 1. A verdict of "does not hold" needs every case to resolve it; where some do not, the
study cannot tell at this n (:mod:`hamcheck.study.rules`).
"""

from __future__ import annotations

import math
import statistics
from typing import Any

from hamcheck.study.cells import finite

#: The effect the study is sized to resolve: a true ratio of 1 − EFFECT.
EFFECT = 0.2


def mdr(r: dict[str, Any] | None) -> float:
    """``ratio / ci_high`` of a paired-ratio row; NaN without a finite positive CI."""
    if r is None:
        return math.nan
    ratio, high = r.get("ratio"), r.get("ci_high")
    if not (finite(ratio) and finite(high)) or ratio <= 0 or high <= 0:
        return math.nan
    return ratio / high


def resolves(r: dict[str, Any] | None, effect: float = EFFECT) -> bool | None:
    """Whether the ratio's n tells a true ratio of ``1 - effect`` from 1 (MDR ≥ 1 − effect);
    None without a finite MDR."""
    m = mdr(r)
    return None if not math.isfinite(m) else m >= 1 - effect


def median_mdr(rows: list[dict[str, Any] | None]) -> float:
    """The median MDR over the rows with one; NaN if none has."""
    values = [m for r in rows if math.isfinite(m := mdr(r))]
    return statistics.median(values) if values else math.nan


#: What a page says after a median MDR.
RESOLVABLE_WHERE = f"a {EFFECT * 100:.0f} % effect is resolvable where MDR ≥ {1 - EFFECT:g}"
