"""The one read-time upgrade of run folders written in an earlier format.

A run folder's format is told by its metrics.csv header and its record (config.json and
results.json):

- **format 1** (the study runs of 2026-12-15 in ``docs/study-runs/``): the robust oracle
  HamRes is called ``hamres_oracle``, and there is no ``seed`` column;
- **format 2**: ``hamres_oracle_robust``; the record's ``config`` has one field per built-in
  guidance flag (``eta``, ``candidates``, ``lam``, ``lag``, ``energy_form``), as format 1's;
- **format 3** (the record says ``"format": 3``): format 2's metrics.csv; the record's
  ``config`` holds the user's guidance options by keyword in ``guidance_options`` (the flags
  with ``--guidance-option``) and the values of the swept option in ``sweep``;
- **format 4** (what ``hamcheck eval`` writes): the swept option's value of a row, and of a
  method in the record's ``methods``, is called ``sweep``, whichever strategy sweeps
  (formats 1-3 called it ``candidates``, SNIS's word).

Every reader of a run folder (``read_metrics``, ``--resume``, ``hamcheck report`` and
``merge``, the study's write-up) goes through :func:`upgrade_fields` / :func:`upgrade_row`
and :func:`upgrade_record`, so an earlier folder reads as format 4: each renamed column under
its current name, the seed column format 1 lacks (:data:`UNSEEDED`) as None (the run's one
``--seed``), the flag fields as the options they set. A metric column an older folder lacks is
the reader's rule, not a format's (``hamcheck.evaluate.results``: NaN). Nothing is written
back until a command writes the folder anyway (``report`` rewrites results.json; ``--resume``
rewrites metrics.csv and config.json).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

#: Per format, the metrics.csv columns it renamed: earlier name -> its name from then on.
#: Applied in format order; an earlier name never comes back, so a header is upgraded by
#: its names alone.
RENAMED: dict[int, dict[str, str]] = {
    2: {"hamres_oracle": "hamres_oracle_robust"},
    4: {"candidates": "sweep"},
}

#: The identity column a format-1 header lacks: None in its rows, the run's one ``--seed``.
UNSEEDED = "seed"

#: The record's format, which :func:`upgrade_record` gives every record it reads.
RECORD_FORMAT = 4

#: Format-2 config field -> the keyword its flag set: the keyword the built-in strategies
#: declare for that flag, which format 2 also gave an undeclared plugin. (A plugin that
#: declared such a flag for a keyword of another name reads as a different run on --resume.)
FORMAT_2_FLAG_FIELDS = {"eta": "eta", "lam": "lam", "lag": "lag", "energy_form": "form"}
#: Format-2 config field holding the values of the swept option (``--candidates``).
FORMAT_2_SWEEP_FIELD = "candidates"
#: Format-3 method field holding the method's value of the swept option.
FORMAT_3_SWEEP_FIELD = "candidates"


def current_name(name: Any) -> Any:
    """A metrics.csv column's (or summary metric's) name in the current format."""
    for renames in RENAMED.values():
        name = renames.get(name, name)
    return name


def upgrade_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A metrics.csv row (or header, as a dict of names) in the current format: each earlier
    name replaced in place by its current one, and dropped where the row has both."""
    return {current_name(k): v for k, v in row.items() if not _shadowed(k, row)}


def upgrade_fields(fields: Iterable[str]) -> list[str]:
    """A metrics.csv header in the current format (:func:`upgrade_row`'s names)."""
    return list(upgrade_row(dict.fromkeys(fields)))


def upgrade_summary_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Summary rows of a results.json (``{"metric": ..., ...}``) with current metric names;
    an earlier name's row is dropped where the same summary has the current one."""
    rows = list(rows)
    have = {r.get("metric") for r in rows}
    return [
        {**r, "metric": current_name(r["metric"])} if "metric" in r else dict(r)
        for r in rows
        if not _shadowed(r.get("metric"), have)
    ]


def _shadowed(name: Any, names: Any) -> bool:
    """``name`` is an earlier name whose current name is also in ``names``."""
    current = current_name(name)
    return current != name and current in names


def upgrade_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """A run record (config.json / results.json, already checked to hold a ``config``
    object) in the current format, one format's step after another: a format-1 or -2
    config's flag fields moved to the options they set, ahead of its ``guidance_options``,
    ``candidates`` to ``sweep`` (format 3); each method's ``candidates`` to ``sweep``
    (format 4). A record of a later format than this hamcheck knows is left as it is."""
    written = record.get("format", 2)  # formats 1 and 2 wrote none; their records are alike
    if written >= RECORD_FORMAT:
        return dict(record)
    out = {"format": RECORD_FORMAT, **record}  # where a format-1 or -2 record has none, first
    out["format"] = RECORD_FORMAT
    if written < 3:
        out["config"] = _config_3(out["config"])
    if isinstance(out.get("methods"), list):
        out["methods"] = [_method_4(m) if isinstance(m, Mapping) else m for m in out["methods"]]
    return out


def _method_4(method: Mapping[str, Any]) -> dict[str, Any]:
    """A format-3 method in format 4: its ``candidates`` as ``sweep``, in place."""
    old = FORMAT_3_SWEEP_FIELD
    return {
        "sweep" if k == old else k: v
        for k, v in method.items()
        if k != old or "sweep" not in method
    }


def _config_3(config: Mapping[str, Any]) -> dict[str, Any]:
    """A format-1 or -2 ``config`` in format 3: each flag field as the option it set."""
    config = dict(config)
    options = {
        keyword: config[field]
        for field, keyword in FORMAT_2_FLAG_FIELDS.items()
        if config.get(field) is not None
    }
    for field in FORMAT_2_FLAG_FIELDS:
        config.pop(field, None)
    config["guidance_options"] = {**options, **(config.get("guidance_options") or {})}
    config["sweep"] = config.pop(FORMAT_2_SWEEP_FIELD, None)
    return config
