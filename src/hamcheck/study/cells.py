"""How ``results.md`` writes a number, a ratio with its CI, a span and a table."""

from __future__ import annotations

import math
from typing import Any


def number(x: float | None) -> str:
    """Three significant digits; a dash where there is no finite value."""
    return "–" if x is None or not math.isfinite(x) else f"{x:.3g}"


def ratio_cell(r: dict[str, Any] | None) -> str:
    """A paired ratio with its 95 % bootstrap CI, ``0.91 [0.80, 1.02]``."""
    if r is None or not math.isfinite(r.get("ratio", math.nan)):
        return "–"
    return f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


def span(values: list[float]) -> str:
    """The smallest and largest finite value, ``0.85–0.98``."""
    vals = [v for v in values if math.isfinite(v)]
    return "–" if not vals else f"{min(vals):.2f}–{max(vals):.2f}"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]
