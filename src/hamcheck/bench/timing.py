"""Small timing helpers shared by the benchmarks.

The FLOP helpers live in :mod:`hamcheck.flops` (training reports FLOP/s too, and must not
depend on the benchmarks) and :func:`machine` in :mod:`hamcheck.files` (training records the
machine too); they are re-exported here.
"""

from __future__ import annotations

import os

from hamcheck.files import machine
from hamcheck.flops import (
    FLOP_COUNTER,
    best_of,
    count_flops,
    fraction_of_matmul,
    matmul_flops,
    matmul_reference,
    timed_calls,
)

__all__ = [
    "FLOP_COUNTER",
    "best_of",
    "count_flops",
    "fraction_of_matmul",
    "load_average",
    "machine",
    "matmul_flops",
    "matmul_reference",
    "timed_calls",
]


def load_average() -> float | None:
    """The 1-minute load average (other work on the machine disturbs the timings)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None
