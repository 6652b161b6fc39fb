"""The verdict rules every claim follows: a paired ratio *holds* when its whole 95 % CI lies
below 1, and a claim holds, holds partly or does not hold as all, some or none of its cases
do. Where none holds, "does not hold" needs every case to have resolved a 20 % effect
(:mod:`hamcheck.study.power`); else the study *cannot tell at this n*. Fixed here, so that no
claim's write-up can be tuned to look good."""

from __future__ import annotations

from typing import Any

from hamcheck.study.cells import finite
from hamcheck.study.power import EFFECT, resolves

#: How a verdict names the cases that could resolve the effect.
RESOLVES = f"a {EFFECT * 100:.0f} % effect resolvable (MDR ≥ {1 - EFFECT:g})"


def holds(r: dict[str, Any] | None) -> bool | None:
    """Whether a ratio's whole CI lies below 1; None without a finite CI."""
    if r is None or not finite(r.get("ci_high")):
        return None
    return r["ci_high"] < 1.0


def word(n_yes: int, n: int, n_unresolved: int = 0) -> str:
    """The verdict of ``n_yes`` cases holding out of ``n``, ``n_unresolved`` of which could not
    have resolved a 20 % effect."""
    if n_yes == n:
        return "holds"
    if n_yes > 0:
        return "holds partly"
    return "cannot tell at this n" if n_unresolved else "does not hold"


def unresolved(rows: list[dict[str, Any] | None]) -> int:
    """How many of the ratios (those with a CI) could not resolve a 20 % effect."""
    return sum(resolves(r) is False for r in rows if holds(r) is not None)


def resolved_note(rows: list[dict[str, Any] | None]) -> str:
    """``a 20 % effect resolvable (MDR ≥ 0.8) in 3 of 6``, over the ratios with a CI."""
    known = [r for r in rows if holds(r) is not None]
    return f"{RESOLVES} in {len(known) - unresolved(known)} of {len(known)}"


def verdict_sentence(rows: list[dict[str, Any] | None], what: str) -> str:
    """One sentence: the verdict on ``what`` over the ratios with a CI, how many held and how
    many could resolve a 20 % effect."""
    known = [r for r in rows if holds(r) is not None]
    if not known:
        return f"**No data** for {what}."
    n_yes = sum(bool(holds(r)) for r in known)
    verdict = word(n_yes, len(known), unresolved(known))
    return (
        f"**{verdict[0].upper() + verdict[1:]}**: {what} in {n_yes} of {len(known)} cases "
        f"(95 % CI below 1; {resolved_note(known)})."
    )
