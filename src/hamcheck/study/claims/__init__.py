"""The claims of the paper that ``results.md`` answers, one module each: its verdict rule,
its table and its verdict line (:class:`~hamcheck.study.claims.claim.Claim`). The page lists
the verdicts and then the sections in :data:`CLAIMS` order, numbered by it, so adding,
dropping or moving a claim is its module and its line here."""

from __future__ import annotations

from hamcheck.study.claims import guidance, latency, lengths, policies, rollout, sweep
from hamcheck.study.claims.claim import Claim

CLAIMS: tuple[Claim, ...] = (
    guidance.CLAIM,
    lengths.CLAIM,
    policies.CLAIM,
    sweep.CLAIM,
    latency.CLAIM,
    rollout.CLAIM,
)


def claim_number(claim: Claim) -> int:
    """The claim's number on the page: its place in :data:`CLAIMS`, from 1."""
    return next(i for i, c in enumerate(CLAIMS, start=1) if c is claim)
