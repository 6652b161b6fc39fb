"""Summary rows of a run: per (method, policy, length) and per length group, with paired
ratios of each guided method to its unguided counterpart (bootstrap CIs,
:mod:`hamcheck.metrics.aggregate`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.evaluate.results import (
    ID_COLUMNS,
    METRIC_COLUMNS,
    TIME_COLUMNS,
    columns_of,
    metric_columns,
)
from hamcheck.files import jsonable


def summarize(
    rows: list[dict[str, Any]],
    methods: list[dict[str, Any]],
    n_boot: int = 2000,
    pooled: dict[str, Sequence[int]] | None = None,
) -> dict:
    """Summary rows per (method, policy, length) and per (method, policy, length group), and
    paired ratios of each compared method to its unguided counterpart.

    ``pooled``: per policy, the only lengths the length groups may pool (an unfinished run's
    lengths that every method finished), so no group row mixes lengths across methods.
    """
    from hamcheck.metrics.aggregate import GroupedSummary

    columns = summarized_columns(rows)
    by_length = GroupedSummary(n_boot=n_boot, seed=0)
    by_group = GroupedSummary(n_boot=n_boot, seed=0)
    # A trajectory is (seed, sample): the seed's rank in the run keys it, so a one-seed run
    # keeps the keys it always had and the pairs of a paired ratio are the same trajectory.
    rank = {s: i for i, s in enumerate(sorted({r.get("seed") for r in rows}, key=_seed_order))}
    # Each group's rows in file order, added in one batch per group (the groups in the order
    # they first appear): the summaries are those of adding the rows one by one, in a
    # fraction of the time.
    length_rows: dict[tuple, tuple[list[int], list[int]]] = {}
    group_rows: dict[tuple, tuple[list[int], list[int]]] = {}
    for i, row in enumerate(rows):
        key, seed_rank = (row["method"], row["policy"]), rank[row.get("seed")]
        at = length_rows.setdefault((*key, row["length"]), ([], []))
        at[0].append(i), at[1].append(seed_rank * _KEYS + row["sample"])
        if pooled is not None and row["length"] not in pooled.get(row["policy"], ()):
            continue
        pooled_key = (seed_rank * _KEYS + row["length"]) * _KEYS + row["sample"]
        for where in ("seen" if row["seen"] else "unseen", "all"):
            at = group_rows.setdefault((*key, where), ([], []))
            at[0].append(i), at[1].append(pooled_key)
    table = {
        name: np.array([np.nan if r.get(name) is None else r[name] for r in rows], np.float64)
        for name in (*columns, "seconds")
    }
    for summary, batches in ((by_length, length_rows), (by_group, group_rows)):
        for group, (index, keys) in batches.items():
            summary.add(group, {name: col[index] for name, col in table.items()}, keys=keys)

    def rows_of(summary: GroupedSummary, level: str) -> list[dict]:
        out = []
        for s in summary.summary():
            method, policy, where = s.pop("group")
            out.append({"method": method, "policy": policy, level: where, **jsonable(s)})
        return out

    pairs = _pairs(methods)
    ratios = []
    for summary, level in ((by_length, "length"), (by_group, "length_group")):
        groups = set(summary.groups())
        for num, den in pairs:
            for g in summary.groups():
                if g[0] != num or (den, *g[1:]) not in groups:
                    continue
                for metric in columns:
                    try:
                        r = summary.paired_ratio(g, (den, *g[1:]), metric)
                    except InputError:
                        continue
                    r.pop("numerator"), r.pop("denominator")
                    ratios.append({"method": num, "baseline": den, "policy": g[1],
                                   level: g[2], **jsonable(r)})  # fmt: skip
    return {
        "by_length": rows_of(by_length, "length"),
        "by_length_group": rows_of(by_group, "length_group"),
        "ratios": ratios,
    }


def summarized_columns(rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """The built-in metric columns (the HNN's only where the rows have them: a run that left
    its HNN out has none), the metric plugins' columns the rows have, then the
    rows' :func:`unknown_columns`."""
    present = set().union(*(row.keys() for row in rows)) if rows else set()
    extra = [c for c in metric_columns() if c not in METRIC_COLUMNS and c in present]
    return (*columns_of(METRIC_COLUMNS, rows), *extra, *unknown_columns(rows))


def unknown_columns(rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """The rows' numeric columns the metric catalog does not know, in the file's order: a
    metric plugin's that is not installed here. Their values are in the rows, so they are
    summarised like any metric, with nothing said of their units or direction."""
    if not rows:
        return ()
    known = {*ID_COLUMNS, *TIME_COLUMNS, *metric_columns()}
    return tuple(
        name
        for name in rows[0]
        if name not in known and all(isinstance(r.get(name), float | None) for r in rows)
    )


def unknown_metrics(rows: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, str]:
    """What a run folder's :func:`unknown_columns` are, as results.json records it: a
    metric plugin's column that this installation lacks, naming the run's metric plugins
    that are not installed (the run's ``plugins``)."""
    from hamcheck import registry

    columns = unknown_columns(rows)
    if not columns:
        return {}
    recorded = meta.get("plugins") or {}
    gone = [
        f"{key.removeprefix('metrics:')} ({origin})"
        for key, origin in recorded.items()
        if key.startswith("metrics:") and key.removeprefix("metrics:") not in registry.metrics
    ]
    source = "no installed metric declares it"
    if gone:
        source = f"the run's metric plugins not installed here: {', '.join(gone)}"
    what = (
        f"unknown metric ({source}); its summary is computed from metrics.csv, without its "
        "label, units or direction, and it is in no table or figure"
    )
    return dict.fromkeys(columns, what)


_KEYS = 1_000_003  # more than any sample index or length: packs (seed, length, sample) in one


def _seed_order(seed: int | None) -> tuple[bool, int]:
    return seed is not None, seed or 0  # a run written before the seed column: one seed


def _pairs(methods: list[dict[str, Any]]) -> list[tuple[str, str]]:
    unguided = [m["label"] for m in methods if m["role"] == "unguided"]
    if not unguided:
        return []
    return [(m["label"], unguided[0]) for m in methods if m["role"] in ("guided", "sweep")]
