"""docs/metrics.md says what the code does: its table of the built-in columns is the
catalog's, row for row, and the robust-HamRes defaults it quotes are the functions'."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hamcheck.metrics import catalog
from hamcheck.metrics.residuals import ROBUST

DOC = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"
HEADER = "| column | metric | label | units | HamRes | lower is better | scope | table |"


def catalog_rows() -> list[str]:
    """The table's rows as the catalog's built-in metrics give them, in report order."""
    rows = []
    for metric in catalog.BUILTIN:
        for c in metric.columns:
            kind = {True: "robust", False: "raw", None: "—"}[c.robust]
            cells = [
                f"`{c.name}`",
                f"`{metric.name}`",
                c.label,
                c.units,
                kind,
                "yes" if c.lower_is_better else "no",
                ", ".join(s for s in catalog.SCOPES if s in c.scopes),
                "yes" if c.table else "—",
            ]
            rows.append("| " + " | ".join(cells) + " |")
    return rows


def doc_rows(text: str) -> list[str]:
    """The rows of the table under :data:`HEADER` (the separator line skipped)."""
    lines = text.splitlines()
    if HEADER not in lines:
        raise AssertionError(f"docs/metrics.md has no table with the header {HEADER!r}")
    rows = []
    for line in lines[lines.index(HEADER) + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(" ".join(line.split()))
    return rows


def test_the_docs_table_is_the_catalogs():
    assert doc_rows(DOC.read_text(encoding="utf-8")) == catalog_rows()


def test_a_docs_table_that_disagrees_is_caught():
    text = DOC.read_text(encoding="utf-8")
    for wrong in (
        text.replace(
            "| `rmse_p` | `rmse` | RMSE_p | kg·m²/s |", "| `rmse_p` | `rmse` | RMSE_p | rad |"
        ),
        text.replace("| `nmse_p` | `nmse` | NMSE_p | 1 | — | yes | score, eval | — |\n", ""),
    ):
        assert wrong != text
        assert doc_rows(wrong) != catalog_rows()


def _quoted_defaults(text: str) -> dict[str, float]:
    match = re.search(r"`hamres_robust\(traj, H, \*, scale_q, scale_p, ([^)]*)\)`", text)
    assert match, "docs/metrics.md no longer shows hamres_robust's signature"
    pairs = (item.split("=") for item in match.group(1).split(", "))
    return {key.strip(): float(value) for key, value in pairs}


def test_the_docs_quote_the_robust_defaults():
    assert _quoted_defaults(DOC.read_text(encoding="utf-8")) == ROBUST


@pytest.mark.parametrize("shown", ["smooth_sigma=1, delta=1, floor=1e-2", "delta=1, floor=1e-3"])
def test_wrongly_quoted_defaults_are_caught(shown):
    text = f"`hamres_robust(traj, H, *, scale_q, scale_p, {shown})`"
    assert _quoted_defaults(text) != ROBUST
