"""How ``results.md`` writes a number, a ratio with its CI, the spread over test seeds, a span
and a table."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


def finite(x: float | None) -> bool:
    """Whether ``x`` is a finite number (results.json writes NaN as null)."""
    return x is not None and math.isfinite(x)


def number(x: float | None) -> str:
    """Three significant digits; a dash where there is no finite value."""
    return f"{x:.3g}" if finite(x) else "–"


def two(x: float) -> str:
    """Two decimals: how a ratio is written."""
    return f"{x:.2f}"


def ratio_cell(r: dict[str, Any] | None) -> str:
    """A paired ratio with its 95 % bootstrap CI, ``0.91 [0.80, 1.02]``."""
    if r is None or not finite(r.get("ratio")):
        return "–"
    return f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


def seed_spread(values: list[float], fmt: Callable[[float], str] = number) -> str:
    """``per seed 0.91–1.04`` over several seeds' values; ``1 seed`` for one."""
    if len(values) == 1:
        return "1 seed"
    vals = [v for v in values if finite(v)]
    return "–" if not vals else f"per seed {fmt(min(vals))}–{fmt(max(vals))}"


def with_seeds(cell: str, values: list[float], fmt: Callable[[float], str] = number) -> str:
    """A pooled cell and, beside it, its spread over the seeds (none beside a dash)."""
    return cell if cell == "–" else f"{cell}; {seed_spread(values, fmt)}"


def span(values: list[float]) -> str:
    """The smallest and largest finite value, ``0.85–0.98``."""
    vals = [v for v in values if finite(v)]
    return "–" if not vals else f"{min(vals):.2f}–{max(vals):.2f}"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]
