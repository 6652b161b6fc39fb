"""An eval run's folder: refusing to overwrite it by accident, resuming it (``hamcheck eval
--resume``), and naming the (method, policy, length, seed) groups an unfinished one lacks.

A group is *finished* when ``metrics.csv`` holds its ``n`` rows, samples 0..n-1. The run
writes groups in a fixed order and each generator call's noise depends on (seed, policy,
length) only, so the finished groups of an interrupted run are the first groups of an
uninterrupted one, and computing the rest gives the same rows. A shard of a split run
(``--shard K/N``) is finished when it holds the groups of its own calls.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.run_folder import RunFolder
from hamcheck.evaluate.upgrade import upgrade_record
from hamcheck.files import atomic_path

#: resolved-config keys that must match for --resume (``test_set``: a --test-set file's path
#: and sha256); figures, the latency figure's data and progress bars change no row.
COMPARED = ("config", "lengths", "seen_lengths", "methods", "causal", "seeds", "checkpoints",
            "hamiltonians", "test_set")  # fmt: skip
FREE_CONFIG_KEYS = ("figures", "latency", "progress")

Group = tuple[str, str, int, int | None]  # (method, policy, length, seed)


def check_out(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to replace an earlier run in ``out`` unless --resume or --overwrite says so."""
    if resume and overwrite:
        raise InputError("--resume and --overwrite exclude each other: pick one")
    if resume or overwrite:
        return
    results = out / "results.json"
    if results.is_file() and not _reported_unfinished(results):
        what = "a finished hamcheck eval run (results.json)"
    elif any((out / name).is_file() for name in ("results.json", "metrics.csv", "config.json")):
        what = "an unfinished hamcheck eval run"
    else:
        return
    raise InputError(
        f"--out {out} already holds {what}: pass --resume to finish it (finished groups are "
        "kept) or --overwrite to replace it, or choose another --out"
    )


def _reported_unfinished(path: Path) -> bool:
    """results.json written by ``hamcheck report`` for an interrupted run."""
    try:
        return "incomplete" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False


def check_same_run(out: Path, resolved: dict[str, Any]) -> None:
    """--resume only continues the same run: the first differing key of config.json is named."""
    path = out / "config.json"
    if not path.is_file():
        raise InputError(
            f"--resume: {out} has a metrics.csv but no config.json, so which run it belongs to "
            "is unknown; use --overwrite or another --out"
        )
    try:
        before = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"--resume: {path} is not valid JSON: {exc}") from None
    if isinstance(before, dict) and isinstance(before.get("config"), dict):
        before = upgrade_record(before)  # a run of an earlier format resumes as this one
    for key in COMPARED:
        a, b = before.get(key), resolved.get(key)
        if key == "config" and isinstance(a, dict) and isinstance(b, dict):
            # An option a config.json lacks and one set to None mean the same: its default.
            a = {k: v for k, v in a.items() if k not in FREE_CONFIG_KEYS and v is not None}
            b = {k: v for k, v in b.items() if k not in FREE_CONFIG_KEYS and v is not None}
        where = first_difference(a, b, key)
        if where is not None:
            name, old, new = where
            raise InputError(
                f"--resume: {out} holds a different run: {name} is {old} there, {new} here; "
                "resume with the same options, or use --overwrite or another --out"
            )


_ABSENT = object()


def first_difference(a: Any, b: Any, name: str) -> tuple[str, str, str] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in [*b, *(k for k in a if k not in b)]:
            found = first_difference(a.get(key, _ABSENT), b.get(key, _ABSENT), f"{name}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = first_difference(x, y, f"{name}[{i}]")
            if found:
                return found
        return None
    return None if a == b else (name, _show(a), _show(b))


def _show(value: Any) -> str:
    if value is _ABSENT:
        return "absent"
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def finished_groups(folder: RunFolder, n: int, columns: Sequence[str]) -> set[Group]:
    """The groups of a run folder read for --resume (:func:`~.run_folder.read_run_folder`:
    a torn last row already left out, every row checked) that hold all their n rows.

    A column the rewrite to ``columns`` would drop (a metric plugin's not installed here) is
    refused first."""
    lost = [name for name in folder.table.fields if name not in columns]
    if lost:
        raise InputError(
            f"--resume: {folder.table.path} has column{'s' * (len(lost) > 1)} "
            f"{', '.join(lost)} of a metric not installed here (a metric plugin of the run: its "
            "config.json names them under 'plugins'); install it again to resume, or use "
            "--overwrite"
        )
    # Each sample is in 0..n-1 and once in its group (the reader checks it): n rows are all.
    return {key for key, rows in folder.groups().items() if len(rows) == n}


def keep_finished(folder: RunFolder, done: set[Group], columns: Sequence[str]) -> None:
    """Rewrite ``metrics.csv`` with only the ``done`` groups' rows, as written, in
    ``columns``; a format-1 file (:mod:`hamcheck.evaluate.upgrade`) is rewritten in format 2,
    its rows without a seed given the run's one."""
    table = folder.table
    with atomic_path(table.path) as tmp, open(tmp, "x", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns), restval="", extrasaction="ignore")
        writer.writeheader()
        for key, indices in folder.groups().items():
            if key in done:
                writer.writerows({**table.cells[i], "seed": str(key[3])} for i in indices)


def load_samples(path: Path) -> dict[str, Any]:
    """The qualitative samples an interrupted run saved (``samples.npz``), if any."""
    import numpy as np

    if not path.is_file():
        return {}
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError):  # cut short: the groups' figures lose their sample, no more
        return {}


# ---------------------------------------------------------------------------- report


def completeness(rows: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any] | None:
    """None for a finished run; else the missing groups and, per policy, the lengths that
    every method with rows finished (the only ones the seen/unseen rows may pool)."""
    from hamcheck.evaluate.calls import expected_groups, run_seeds

    cfg = meta.get("config", {})
    labels = [m.get("label") for m in meta.get("methods", [])]
    policies, lengths, n = cfg.get("policies"), meta.get("lengths"), cfg.get("n")
    if not (labels and policies and lengths and n):
        return None  # too little recorded to know what the run was meant to hold
    counts = _counts(rows, run_seeds(meta)[0])
    expected = expected_groups(meta)
    missing = [
        {"method": m, "policy": p, "length": x, "seed": s, "rows": counts.get((m, p, x, s), 0)}
        for m, p, x, s in expected
        if counts.get((m, p, x, s), 0) != n
    ]
    if not missing:
        return None
    finished = {g for g in expected if counts.get(g) == n}
    pooled = {}
    for p in policies:
        present = {(m, s) for m, q, _, s in finished if q == p}
        if present:
            pooled[p] = [x for x in lengths if all((m, p, x, s) in finished for m, s in present)]
    return {"missing": missing, "groups": len(expected), "pooled_lengths": pooled, "n": n}


def _counts(rows: list[dict[str, Any]], seed: int) -> dict[Group, int]:
    counts: dict[Group, int] = {}
    for row in rows:
        key = (row["method"], row["policy"], row["length"], _seed(row, seed))
        counts[key] = counts.get(key, 0) + 1
    return counts


def _seed(row: dict[str, Any], seed: int) -> int:
    return seed if row.get("seed") is None else row["seed"]


def describe(incomplete: dict[str, Any], limit: int = 12) -> str:
    """One line: which groups are missing and what the pooled rows then cover."""
    several_seeds = len({g.get("seed") for g in incomplete["missing"]}) > 1
    by_pair: dict[tuple[str, str], list[str]] = {}
    for g in incomplete["missing"]:
        partial = f" ({g['rows']} of {incomplete['n']} rows)" if g["rows"] else ""
        where = f"{g['policy']} seed {g.get('seed')}" if several_seeds else g["policy"]
        by_pair.setdefault((g["method"], where), []).append(f"{g['length']}{partial}")
    parts = [f"{m} {p} {', '.join(xs)}" for (m, p), xs in by_pair.items()]
    if len(parts) > limit:
        parts = [*parts[:limit], f"and {len(parts) - limit} more (results.json 'incomplete')"]
    pooled = "; ".join(
        f"{p} {', '.join(map(str, xs)) or 'none'}" for p, xs in incomplete["pooled_lengths"].items()
    )
    return (
        f"unfinished run: {len(incomplete['missing'])} of {incomplete['groups']} (method, "
        f"policy, length, seed) groups missing: {'; '.join(parts)}. The seen/unseen rows pool only "
        f"the lengths every method with rows finished: {pooled or 'none'}"
    )


def finished_rows(rows: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """Rows of groups with all n rows: a partial group (a write cut short) is not summarised."""
    counts = _counts(rows, 0)
    return [r for r in rows if counts[(r["method"], r["policy"], r["length"], _seed(r, 0))] == n]
