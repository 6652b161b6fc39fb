"""``hamcheck merge``: the shards of a split eval run (``--shard K/N``) joined into one run.

The merged folder holds what the whole run would have written: metrics.csv in the whole run's
row order, the figures' samples, config.json and results.json with the summary computed from
all rows (so the table, the paired ratios and the bootstrap intervals are the whole run's),
and the figures. Every check runs before the first file is written: shards of different
configs or checkpoints, a folder given twice, a shard missing, present twice or unfinished.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.evaluate.results import columns_of
from hamcheck.evaluate.runs import COMPARED
from hamcheck.evaluate.runs import FREE_CONFIG_KEYS as RESUME_FREE_KEYS
from hamcheck.evaluate.summary import unknown_metrics

#: Keys of config.json that every shard of one run shares, as --resume compares them (the
#: machine and versions may differ); the config and the checkpoints are compared on their own.
SHARED = tuple(k for k in COMPARED if k not in ("config", "checkpoints"))
#: Config keys the shards may set differently: which shard, and what changes no row.
FREE_CONFIG_KEYS = ("shard", *RESUME_FREE_KEYS)


def read_shard(folder: str | os.PathLike) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(config.json, rows) of a finished shard (or a finished whole run, taken as shard 1/1)."""
    return read_shard_folder(folder)[1:]


def read_shard_folder(
    folder: str | os.PathLike,
) -> tuple[list[str], dict[str, Any], list[dict[str, Any]]]:
    """(the reader's notes, config.json, rows) of a finished shard: read as report and
    --resume read a run folder (:mod:`hamcheck.evaluate.run_folder`)."""
    from hamcheck.evaluate import runs as eval_runs
    from hamcheck.evaluate.run_folder import read_run_folder

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder")
    if not (folder / "config.json").is_file():
        raise InputError(f"{folder} has no config.json: not a hamcheck eval run or shard")
    read = read_run_folder(folder)
    resolved, rows = read.record, read.rows
    incomplete = eval_runs.completeness(rows, resolved)
    if incomplete is not None or not (folder / "results.json").is_file():
        k, n = shard_label(resolved)
        missing = len(incomplete["missing"]) if incomplete else 0
        what = f"{missing} of its groups missing" if missing else "no results.json"
        raise InputError(
            f"{folder} is an unfinished shard ({k}/{n}, {what}): finish it with the same "
            f"hamcheck eval command and --resume --out {folder}"
        )
    return read.notes, resolved, rows


def shard_label(resolved: dict[str, Any]) -> tuple[int, int]:
    from hamcheck.evaluate.calls import shard_of

    return shard_of(resolved) or (1, 1)


def check_same_run(first: tuple[Path, dict], other: tuple[Path, dict]) -> None:
    """Two shards belong to one run: same config but for the shard, same checkpoints."""
    from hamcheck.evaluate.runs import first_difference

    (path_a, a), (path_b, b) = first, other
    pairs = [("config", _config(a), _config(b)), ("checkpoints", _hashes(a), _hashes(b))]
    pairs += [(key, a.get(key), b.get(key)) for key in SHARED]
    for key, x, y in pairs:
        where = first_difference(x, y, key)
        if where is not None:
            name, old, new = where
            raise InputError(
                f"{path_a} and {path_b} are not shards of one run: {name} is {old} in the first, "
                f"{new} in the second"
            )


def _config(resolved: dict[str, Any]) -> dict[str, Any]:
    config = resolved.get("config", {})
    return {k: v for k, v in config.items() if k not in FREE_CONFIG_KEYS}


def _hashes(resolved: dict[str, Any]) -> dict[str, Any]:
    """The checkpoints by content: a shard may find the same file at another path."""
    return {role: c.get("sha256") for role, c in resolved.get("checkpoints", {}).items()}


def merge(
    out: str | os.PathLike,
    folders: list[str | os.PathLike],
    *,
    overwrite: bool = False,
    figures: bool = True,
) -> dict[str, Any]:
    """Merge the shard ``folders`` of one split run into ``out``; returns its results."""
    from hamcheck import evaluate
    from hamcheck.evaluate.calls import from_resolved, group_order
    from hamcheck.evaluate.run_folder import read_run_folder

    if not folders:
        raise InputError("hamcheck merge needs the folders of the shards to merge")
    paths = [Path(f) for f in folders]
    seen: dict[Path, Path] = {}
    for path in paths:
        real = path.resolve()
        if real in seen:
            same = "is given twice" if str(seen[real]) == str(path) else f"is {seen[real]} again"
            raise InputError(f"{path} {same}: give each shard's folder once")
        seen[real] = path
    if Path(out).resolve() in seen:
        raise InputError(f"OUT {out} is one of the shards; merge into another folder")
    read = [(path, read_shard_folder(path)) for path in paths]
    shards = [(path, resolved, rows) for path, (_, resolved, rows) in read]
    read_notes = [note for _, (notes, _, _) in read for note in notes]
    first = shards[0]
    by_index: dict[int, Path] = {}
    count = shard_label(first[1])[1]
    for path, resolved, _ in shards:
        check_same_run((first[0], first[1]), (path, resolved))
        k, n = shard_label(resolved)
        if n != count:
            raise InputError(f"{first[0]} is a shard of {count}, {path} of {n}: not one split")
        if k in by_index:
            raise InputError(f"{by_index[k]} and {path} are both shard {k}/{n}")
        by_index[k] = path
    missing = sorted(set(range(1, count + 1)) - set(by_index))
    if missing:
        raise InputError(
            f"shard{'s' * (len(missing) > 1)} {', '.join(map(str, missing))} of {count} "
            "missing: merge needs every shard of the run"
        )

    resolved = json.loads(json.dumps(first[1]))
    resolved["config"]["shard"] = None
    order = group_order(from_resolved(resolved))
    rows = [row for _, _, shard_rows in shards for row in shard_rows]
    rows.sort(key=lambda r: (order[_group(r, resolved)], r["sample"]))
    samples = _merged_samples([path for path, _, _ in shards])

    held = [n for n in ("results.json", "metrics.csv", "config.json") if (Path(out) / n).exists()]
    if held and not overwrite:
        raise InputError(
            f"OUT {out} already holds a hamcheck eval run ({', '.join(held)}): pass --overwrite "
            "to replace it, or choose another folder"
        )
    target = evaluate.prepare_out(out)  # every check passed: now write
    for stale in ("results.json", "samples.npz", "metrics.csv", "report.html"):
        (target / stale).unlink(missing_ok=True)
    ordered = sorted(shards, key=lambda s: shard_label(s[1]))
    resolved["merged_from"] = [
        {"folder": str(path), "shard": list(shard_label(r)), "machine": r.get("machine"),
         "versions": r.get("versions")}
        for path, r, _ in ordered
    ]  # fmt: skip
    evaluate.write_json(target / "config.json", resolved)
    writer = evaluate.MetricsWriter(target / "metrics.csv", columns=_columns(rows))
    try:
        writer.write_group(rows)
    finally:
        writer.close()
    if samples:
        evaluate.save_samples(target, samples)
    results = {
        **resolved,
        "wall_seconds": round(sum(_wall(path) for path in paths), 3),
        "n_rows": len(rows),
        "summary": evaluate.summarize(rows, resolved["methods"]),
        "checksums": read_run_folder(target).checksums(),  # of the merged file as written
    }
    if read_notes:  # a shard's torn last row, left out: the command prints the note
        results["read_notes"] = read_notes
    unknown = unknown_metrics(rows, resolved)
    if unknown:  # a metric plugin's column, the plugin not installed here: said so
        results["unknown_metrics"] = unknown
    notes = [note for path, _, _ in ordered for note in _notes(path)]
    if notes:
        results["notes"] = list(dict.fromkeys(notes))
    evaluate.write_json(target / "results.json", results)
    if figures:
        from hamcheck.report import figures as fig

        results["figures"] = fig.write_all(target, rows, results)
        evaluate.write_json(target / "results.json", results)
    return results


def _columns(rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """The merged metrics.csv's columns: the built-ins', and the shards' other metric
    columns (a metric plugin's) after them, as the run writes them; the HNN's only where the
    shards have them."""
    from hamcheck.evaluate.results import COLUMNS, METRIC_COLUMNS, run_columns

    extra = [name for name in (rows[0] if rows else ()) if name not in COLUMNS]
    return columns_of(run_columns((*METRIC_COLUMNS, *extra)), rows)


def _group(row: dict[str, Any], resolved: dict[str, Any]) -> tuple[str, str, int, int]:
    from hamcheck.evaluate.calls import run_seeds

    seed = run_seeds(resolved)[0] if row.get("seed") is None else row["seed"]
    return row["method"], row["policy"], row["length"], seed


def _merged_samples(folders: list[Path]) -> dict[str, np.ndarray]:
    """The figures' samples: each (method, policy) comes from the one shard that made it."""
    from hamcheck.evaluate.runs import load_samples

    merged: dict[str, np.ndarray] = {}
    for folder in folders:
        for key, value in load_samples(folder / "samples.npz").items():
            merged.setdefault(key, value)
    return merged


def _shard_results(folder: Path) -> dict[str, Any]:
    """A shard's results.json, or {} where it cannot be read."""
    try:
        results = json.loads((folder / "results.json").read_text())
    except (OSError, ValueError):
        return {}
    return results if isinstance(results, dict) else {}


def _notes(folder: Path) -> list[str]:
    """A shard's notes (the warnings its metrics raised), in its order."""
    notes = _shard_results(folder).get("notes") or []
    return [str(note) for note in notes] if isinstance(notes, list) else []


def _wall(folder: Path) -> float:
    """A shard's wall time: the merged run's is their sum, the work a single process did."""
    try:
        return float(_shard_results(folder).get("wall_seconds", 0))
    except (TypeError, ValueError):
        return 0.0
