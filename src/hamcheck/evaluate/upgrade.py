"""The one read-time upgrade of run folders written in an earlier format.

A run folder's format is told by its metrics.csv header and its record (config.json and
results.json):

- **format 1** (the study runs of 2026-12-15 in ``docs/study-runs/``): the robust oracle
  HamRes is called ``hamres_oracle``, and there is no ``seed`` column and no authors' columns;
- **format 2**: ``hamres_oracle_robust``; the record's ``config`` has one field per built-in
  guidance flag (``eta``, ``candidates``, ``lam``, ``lag``, ``energy_form``), as format 1's;
- **format 3** (what ``hamcheck eval`` writes; the record says ``"format": 3``): format 2's
  metrics.csv; the record's ``config`` holds the user's guidance options by keyword in
  ``guidance_options`` (the flags with ``--guidance-option``) and the values of the swept
  option in ``sweep``.

Every reader of a run folder (``read_metrics``, ``--resume``, ``hamcheck report`` and
``merge``, the study's write-up) goes through :func:`upgrade_fields` / :func:`upgrade_row`
and :func:`upgrade_record`, so an earlier folder reads as format 3: the renamed column under
its format-2 name, the columns format 1 lacks as missing (``OPTIONAL_COLUMNS``: NaN, the seed
the run's one ``--seed``), the flag fields as the options they set. Nothing is written back
until a command writes the folder anyway (``report`` rewrites results.json; ``--resume``
rewrites metrics.csv and config.json).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

#: Format-1 column name -> its format-2 name.
RENAMED = {"hamres_oracle": "hamres_oracle_robust"}

#: The record's format, which :func:`upgrade_record` gives every record it reads.
RECORD_FORMAT = 3

#: Format-2 config field -> the keyword its flag set: the keyword the built-in strategies
#: declare for that flag, which format 2 also gave an undeclared plugin. (A plugin that
#: declared such a flag for a keyword of another name reads as a different run on --resume.)
FORMAT_2_FLAG_FIELDS = {"eta": "eta", "lam": "lam", "lag": "lag", "energy_form": "form"}
#: Format-2 config field holding the values of the swept option (``--candidates``).
FORMAT_2_SWEEP_FIELD = "candidates"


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


def upgrade_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """A run record (config.json / results.json, already checked to hold a ``config``
    object) in format 3: a format-1 or -2 config's flag fields moved to the options they set,
    ahead of its ``guidance_options``, ``candidates`` to ``sweep``."""
    out = dict(record)
    if out.get("format") == RECORD_FORMAT:
        return out
    config = dict(out["config"])
    options = {
        keyword: config[field]
        for field, keyword in FORMAT_2_FLAG_FIELDS.items()
        if config.get(field) is not None
    }
    for field in FORMAT_2_FLAG_FIELDS:
        config.pop(field, None)
    config["guidance_options"] = {**options, **(config.get("guidance_options") or {})}
    config["sweep"] = config.pop(FORMAT_2_SWEEP_FIELD, None)
    return {"format": RECORD_FORMAT, **out, "config": config}
