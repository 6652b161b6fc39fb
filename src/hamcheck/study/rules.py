"""The verdict rules every claim follows: a paired ratio *holds* when its whole 95 % CI lies
below 1, and a claim holds, holds partly or does not hold as all, some or none of its cases
do. Fixed here, so that no claim's write-up can be tuned to look good."""

from __future__ import annotations

import math
from typing import Any


def holds(r: dict[str, Any] | None) -> bool | None:
    """Whether a ratio's whole CI lies below 1; None without a finite CI."""
    if r is None or not math.isfinite(r.get("ci_high", math.nan)):
        return None
    return r["ci_high"] < 1.0


def word(n_yes: int, n: int) -> str:
    """The verdict of ``n_yes`` cases holding out of ``n``."""
    return "holds" if n_yes == n else ("does not hold" if n_yes == 0 else "holds partly")


def verdict_sentence(flags: list[bool | None], what: str) -> str:
    """One sentence: the verdict on ``what`` over the cases with a CI, and how many held."""
    known = [f for f in flags if f is not None]
    if not known:
        return f"**No data** for {what}."
    n_yes = sum(known)
    return (
        f"**{word(n_yes, len(known)).capitalize()}**: {what} in {n_yes} of {len(known)} cases "
        "(95 % CI below 1)."
    )
