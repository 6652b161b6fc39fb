"""Which method reaches a matched error at less cost, on a frontier's points.

**Matched error**: a point's median RMSE_q is within ``factor`` (1.5) times the lowest median
RMSE_q of any point of the frontier. Per batch size and family (a method with all its
settings: ``dpf+snis`` at every step count and M), the family's *matched point* is its
cheapest point (fewest seconds per trajectory) at matched error. A family with a matched point
is beaten at matched error by every family whose matched point costs less; a family without
one reaches no matched error at any of its settings, and every family with a matched point
beats it on error.
"""

from __future__ import annotations

import math
from typing import Any

MATCH_FACTOR = 1.5


def _rmse(point: dict[str, Any]) -> float:
    value = point.get("rmse_q")
    return math.nan if value is None else float(value)


def matched_error(points: list[dict[str, Any]], factor: float = MATCH_FACTOR) -> dict[str, Any]:
    """The rule's outcome: ``best`` (the lowest-RMSE_q point), ``band`` (factor x its RMSE_q)
    and per batch, per family in order of first appearance, ``{"family", "matched" (its
    matched point's method, seconds per trajectory, RMSE_q; None if it has none),
    "best_rmse_q" (the family's lowest at this batch), "cheaper" ([{"family", "method",
    "seconds_per_trajectory", "times_less"}], cheapest first: the families that reach
    matched error at less cost; for a family without a matched point, every family with one,
    "times_less" None)}``."""
    if not factor >= 1:
        raise ValueError(f"the matched-error factor must be at least 1, got {factor}")
    scored = [p for p in points if math.isfinite(_rmse(p))]
    rule = (
        f"matched error: median RMSE_q within {factor:g}x the frontier's lowest; per batch and "
        "family, its cheapest point at matched error"
    )
    if not scored:
        return {"rule": rule, "factor": factor, "best": None, "band": None, "by_batch": {}}
    best = min(scored, key=_rmse)
    band = factor * _rmse(best)
    by_batch: dict[str, list[dict[str, Any]]] = {}
    for batch in sorted({p["batch"] for p in points}):
        here = [p for p in points if p["batch"] == batch]
        families = list(dict.fromkeys(p["family"] for p in here))
        matched = {}
        for family in families:
            inside = [p for p in here if p["family"] == family and _rmse(p) <= band]
            matched[family] = min(inside, key=lambda p: p["seconds_per_trajectory"], default=None)
        entries = []
        for family in families:
            own = matched[family]
            others = [(g, p) for g, p in matched.items() if g != family and p is not None]
            if own is not None:
                others = [
                    (g, p)
                    for g, p in others
                    if p["seconds_per_trajectory"] < own["seconds_per_trajectory"]
                ]
            others.sort(key=lambda gp: gp[1]["seconds_per_trajectory"])
            lows = [_rmse(p) for p in here if p["family"] == family and math.isfinite(_rmse(p))]
            entries.append(
                {
                    "family": family,
                    "matched": None if own is None else _summary(own),
                    "best_rmse_q": min(lows) if lows else None,
                    "cheaper": [
                        {
                            **_summary(p),
                            "family": g,
                            "times_less": None
                            if own is None
                            else _ratio(own["seconds_per_trajectory"], p["seconds_per_trajectory"]),
                        }
                        for g, p in others
                    ],
                }
            )
        by_batch[str(batch)] = entries
    return {
        "rule": rule,
        "factor": factor,
        "best": _summary(best),
        "band": band,
        "by_batch": by_batch,
    }


def _ratio(a: float, b: float) -> float:
    return math.inf if b == 0 else a / b


def _summary(point: dict[str, Any]) -> dict[str, Any]:
    return {
        "method": point["method"],
        "seconds_per_trajectory": point["seconds_per_trajectory"],
        "rmse_q": point.get("rmse_q"),
    }
