"""The one reader of an eval run folder, for ``hamcheck report``, ``hamcheck merge`` and
``--resume`` alike: ``metrics.csv`` checked against the run's record and the checksums its
``results.json`` keeps.

- A last line without its line end is *torn* (a writer stopped mid-row), whatever its field
  count: it is left out, with one note (:attr:`RunFolder.notes`). Any other malformed line
  is an error.
- Every row's method, policy, length, seed and sample must be one of the run's (its
  ``config.json``; ``results.json`` in a folder without one), its group one of those the run
  (or shard) writes, and each sample once in its group: else an error naming the line.
- ``results.json``'s ``checksums`` (the sha256 of each group's lines as written) must be those
  of the file: else an error naming the group. A folder written before checksums existed has
  none, so nothing to verify.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.calls import expected_groups, run_seeds
from hamcheck.evaluate.results import Table, read_run_record, read_table

Key = tuple[str, str, int, int]  # (method, policy, length, seed)


@dataclass
class RunFolder:
    """A run folder as read: its record, its results (if written) and its rows."""

    path: Path
    record: dict[str, Any]  # config.json, else results.json: what the rows must fit
    results: dict[str, Any] | None  # results.json
    table: Table
    notes: list[str]  # one line each: what the reader left out

    @property
    def rows(self) -> list[dict[str, Any]]:
        return self.table.rows

    @property
    def meta(self) -> dict[str, Any]:
        """results.json, else config.json: what a rebuilt results.json starts from."""
        return self.record if self.results is None else self.results

    @property
    def seed(self) -> int:
        """The seed of a row without one (format 1): the run's one ``--seed``."""
        return run_seeds(self.record)[0]

    def key(self, row: dict[str, Any]) -> Key:
        seed = self.seed if row.get("seed") is None else row["seed"]
        return row["method"], row["policy"], row["length"], seed

    def groups(self) -> dict[Key, list[int]]:
        """Each group's row indices, in the order the file holds them."""
        groups: dict[Key, list[int]] = {}
        for index, row in enumerate(self.rows):
            groups.setdefault(self.key(row), []).append(index)
        return groups

    def checksums(self) -> list[dict[str, Any]]:
        """What results.json records: per group, its rows and the sha256 of their lines."""
        out = []
        for (method, policy, length, seed), indices in self.groups().items():
            digest = hashlib.sha256()
            for i in indices:  # the line end left out: a CRLF -> LF conversion changes no row
                digest.update(self.table.texts[i].encode("utf-8") + b"\n")
            out.append({"method": method, "policy": policy, "length": length, "seed": seed,
                        "rows": len(indices), "sha256": digest.hexdigest()})  # fmt: skip
        return out


def read_run_folder(out: str | os.PathLike) -> RunFolder:
    """The run folder ``out``, checked (the module's rules); one line naming the file or
    group that disagrees otherwise."""
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: no such run directory")
    config_path, results_path = out / "config.json", out / "results.json"
    config = read_run_record(config_path) if config_path.is_file() else None
    results = read_run_record(results_path) if results_path.is_file() else None
    record = config if config is not None else results
    if record is None:
        raise InputError(f"{out} has neither results.json nor config.json: not a hamcheck eval run")
    table = read_table(out / "metrics.csv")
    notes = []
    if table.torn is not None:
        notes.append(
            f"{table.path}:{table.torn}: the last row is cut short (no line end: a writer "
            "stopped mid-row); left out"
        )
    folder = RunFolder(out, record, results, table, notes)
    check_rows(folder, (config_path if config is not None else results_path).name)
    if results is not None:
        verify(folder, results.get("checksums"))
    return folder


def check_rows(folder: RunFolder, source: str) -> None:
    """Every row fits the run's record (``source`` names it): see the module's rules."""
    record, table = folder.record, folder.table
    config = record.get("config", {})
    allowed = {
        "method": [m["label"] for m in record.get("methods", [])],
        "policy": config.get("policies") or [],
        "length": record.get("lengths") or [],
    }
    seeds, n = run_seeds(record), config.get("n")
    expected = set(expected_groups(record)) if all(allowed.values()) else None
    first: dict[tuple[Key, int], int] = {}
    for line, row in zip(table.lines, table.rows, strict=True):
        where = f"{table.path}:{line}"
        for column, values in allowed.items():
            if values and row.get(column) not in values:
                raise InputError(
                    f"{where}: {column} {_show(row.get(column))} is not one of the run's "
                    f"({source}: {', '.join(map(str, values))})"
                )
        key = folder.key(row)
        if key[3] not in seeds:
            raise InputError(f"{where}: seed {key[3]} is not one of the run's ({source}: "
                             f"{', '.join(map(str, seeds))})")  # fmt: skip
        if expected is not None and key not in expected:
            raise InputError(f"{where}: group {describe(key)} is not one this run or shard "
                             f"writes ({source})")  # fmt: skip
        sample = row.get("sample")
        if isinstance(n, int) and not (isinstance(sample, int) and 0 <= sample < n):
            raise InputError(
                f"{where}: sample {_show(sample)} is not one of the run's (n {n} in {source}: "
                f"samples 0..{n - 1})"
            )
        if (key, sample) in first:
            raise InputError(f"{where}: sample {sample} of group {describe(key)} again (line "
                             f"{first[key, sample]} has it)")  # fmt: skip
        first[key, sample] = line


def verify(folder: RunFolder, recorded: Any) -> None:
    """The file's groups are those results.json's ``checksums`` record (none: nothing to
    verify); the first group that differs is named."""
    if recorded is None:
        return
    path = folder.table.path
    now = {(c["method"], c["policy"], c["length"], c["seed"]): c for c in folder.checksums()}
    try:
        entries = [((c["method"], c["policy"], c["length"], c["seed"]), c) for c in recorded]
    except (TypeError, KeyError):
        raise InputError(f"{folder.path / 'results.json'}: 'checksums' is not a list of "
                         "groups with a sha256") from None  # fmt: skip
    for key, entry in entries:
        found = now.pop(key, None)
        if found is None:
            why = f"results.json records {entry.get('rows')} rows of it, metrics.csv has none"
        elif found["sha256"] != entry.get("sha256"):
            why = (f"its {found['rows']} rows differ from the {entry.get('rows')} results.json "
                   "records (sha256)")  # fmt: skip
        else:
            continue
        raise _changed(path, key, why)
    if now:
        raise _changed(path, next(iter(now)), "results.json records no checksum of it")


def _changed(path: Path, key: Key, why: str) -> InputError:
    return InputError(
        f"{path}: group {describe(key)} was changed after the run wrote it: {why}; restore "
        "the rows as written, or compute the run again (hamcheck eval --overwrite)"
    )


def describe(key: Key) -> str:
    method, policy, length, seed = key
    return f"({method}, {policy}, length {length}, seed {seed})"


def _show(value: Any) -> str:
    return "(empty)" if value is None else repr(value) if isinstance(value, str) else str(value)


def load_run(out: str | os.PathLike) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """(rows of metrics.csv, results or config JSON) of a run directory, read and checked
    as :func:`read_run_folder` reads it, in the current format."""
    folder = read_run_folder(out)
    return folder.rows, folder.meta
