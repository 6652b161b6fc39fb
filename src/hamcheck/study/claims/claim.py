"""The one shape of a claim of the paper in ``results.md``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hamcheck.study.runs import StudyRuns


@dataclass(frozen=True)
class Claim:
    """A claim: its name on the verdicts list, its section's heading, its verdict line (with
    the numbers that decide it) and its section's text under that heading (the tables behind
    the verdict, with the rule stated), each from one arm's runs. Its number is its place in
    :data:`hamcheck.study.claims.CLAIMS` (:func:`~hamcheck.study.claims.claim_number`), so the
    page's order is written once."""

    title: str
    heading: str
    verdict: Callable[[StudyRuns], str]
    section: Callable[[StudyRuns], list[str]]
