"""The one read-time upgrade of run folders written in an earlier format.

A run folder's format is told by its metrics.csv header:

- **format 1** (the study runs of 2026-12-15 in ``docs/study-runs/``): the robust oracle
  HamRes is called ``hamres_oracle``, and there is no ``seed`` column and no authors' columns;
- **format 2** (what ``hamcheck eval`` writes): ``hamres_oracle_robust``.

Every reader of a run folder (``read_metrics``, ``--resume``, ``hamcheck report`` and
``merge``, the study's write-up) goes through :func:`upgrade_fields` / :func:`upgrade_row`,
so a format-1 folder reads as format 2: the renamed column under its format-2 name, the
columns format 1 lacks as missing (``OPTIONAL_COLUMNS``: NaN, the seed the run's one
``--seed``). Nothing is written back until a command writes the folder anyway (``report``
rewrites results.json; ``--resume`` rewrites metrics.csv in format 2).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

#: Format-1 column name -> its format-2 name.
RENAMED = {"hamres_oracle": "hamres_oracle_robust"}


def upgrade_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A metrics.csv row (or header, as a dict of names) in format 2: each format-1 name
    replaced in place by its format-2 one, and dropped where the row has both."""
    return {RENAMED.get(k, k): v for k, v in row.items() if not _shadowed(k, row)}


def upgrade_fields(fields: Iterable[str]) -> list[str]:
    """A metrics.csv header in format 2 (:func:`upgrade_row`'s names)."""
    return list(upgrade_row(dict.fromkeys(fields)))


def upgrade_summary_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Summary rows of a results.json (``{"metric": ..., ...}``) with format-2 metric names;
    a format-1 name's row is dropped where the same summary has the format-2 one."""
    rows = list(rows)
    have = {r.get("metric") for r in rows}
    return [
        {**r, "metric": RENAMED.get(r["metric"], r["metric"])} if "metric" in r else dict(r)
        for r in rows
        if not _shadowed(r.get("metric"), have)
    ]


def _shadowed(name: Any, names: Any) -> bool:
    """``name`` is a format-1 name whose format-2 name is also in ``names``."""
    return name in RENAMED and RENAMED[name] in names
