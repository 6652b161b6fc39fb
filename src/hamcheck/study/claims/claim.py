"""The one shape of a claim of the paper in ``results.md``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hamcheck.study.runs import StudyRuns


@dataclass(frozen=True)
class Claim:
    """A claim: its name on the verdicts list, its verdict line (with the numbers that decide
    it) and its section (the tables behind the verdict, with the rule stated), each from one
    arm's runs."""

    title: str
    verdict: Callable[[StudyRuns], str]
    section: Callable[[StudyRuns], list[str]]
