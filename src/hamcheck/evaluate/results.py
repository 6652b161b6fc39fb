"""The files of a run folder: ``metrics.csv`` (its columns, the writer that appends group by
group, the reader), ``config.json`` / ``results.json``, and ``samples.npz`` (the trajectories
the qualitative figures draw)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.evaluate.methods import Method
from hamcheck.evaluate.upgrade import UNSEEDED, upgrade_fields, upgrade_record, upgrade_row
from hamcheck.files import atomic_path, atomic_write_json
from hamcheck.metrics import catalog

ID_COLUMNS = (
    "method", "generator", "guidance", "sweep", "arm", "policy", "length", "seen", "seed",
    "sample",
)  # fmt: skip

#: The paper authors' definitions (docs/metrics.md): NMSE over Var_t of the generated
#: trajectory; HamRes under the HNN as MSE(r)/σ² with its training scales, no robust loss.
AUTHORS_COLUMNS = ("nmse_q_authors", "nmse_p_authors", "hamres_authors")

#: The built-in metric columns, from the metric catalog; a run's own list adds the metric
#: plugins installed (metric_columns).
METRIC_COLUMNS = catalog.column_names("eval", plugins=False)

#: The columns the HNN judges (NaN without one). A run that leaves its HNN out (torch is not
#: installed, or ``--hnn none``) writes none of them: :func:`without_hnn`.
HNN_COLUMNS = ("hamres", "hamres_robust", "hamres_authors")

TIME_COLUMNS = ("seconds", "call_seconds", "call_n", "call_id")

COLUMNS = ID_COLUMNS + METRIC_COLUMNS + TIME_COLUMNS

#: Columns read back as text; every other column but the integer ones and the sweep is a
#: number.
TEXT_COLUMNS = ("method", "generator", "guidance", "arm", "policy")
INT_COLUMNS = ("length", "seed", "sample", "call_n", "call_id", "seen")
#: The swept option's value (:class:`~hamcheck.evaluate.methods.Method`'s ``sweep``): of the
#: type the strategy declares, read back as an integer, else a number, else the text.
SWEEP_COLUMN = "sweep"

#: Columns of the stdout table (label, metric), from the catalog.
TABLE_METRICS = tuple((c.label, c.name) for c in catalog.table_columns(plugins=False))


def metric_columns() -> tuple[str, ...]:
    """The metric columns of a run made now: the catalog's, metric plugins included."""
    return catalog.column_names("eval")


def run_columns(metrics: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """Every column of a metrics.csv with these metric columns (default: the built-ins)."""
    return ID_COLUMNS + (METRIC_COLUMNS if metrics is None else tuple(metrics)) + TIME_COLUMNS


def without_hnn(columns: tuple[str, ...]) -> tuple[str, ...]:
    """``columns`` but the HNN's (:data:`HNN_COLUMNS`)."""
    return tuple(c for c in columns if c not in HNN_COLUMNS)


def columns_of(columns: tuple[str, ...], rows: list[dict[str, Any]]) -> tuple[str, ...]:
    """``columns``, without the HNN's where no row has them (a run that left its HNN out)."""
    present = set().union(*(row.keys() for row in rows)) if rows else set()
    return columns if present & set(HNN_COLUMNS) else without_hnn(columns)


def prepare_out(out: str | os.PathLike) -> Path:
    """Create ``out`` (a directory) and check it is writable; one clear error otherwise."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".hamcheck-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"--out {out} is not writable: {exc.strerror or exc}") from None
    return out


def write_json(path: Path, data: Any) -> None:
    """Strict JSON, written atomically: never a half-written file."""
    atomic_write_json(path, data)


def save_samples(out: Path, samples: dict[str, np.ndarray], *, compress: bool = True) -> None:
    """``samples.npz``, atomically. A run saves it after every group it keeps samples of (so a
    resumed run finds them all) uncompressed, which is ten times faster, and compressed once
    at its end (about half the size)."""
    with atomic_path(out / "samples.npz", suffix=".npz") as tmp:
        (np.savez_compressed if compress else np.savez)(tmp, **samples)


def keep_samples(store: dict, label: str, policy: str, pred: Any, ref: Any, k: int) -> None:
    if k <= 0:
        return
    k = min(k, pred.n)
    store[f"{label}|{policy}|q"] = pred.q[:k]
    store[f"{label}|{policy}|p"] = pred.p[:k]
    if f"reference|{policy}|q" not in store:
        store[f"reference|{policy}|q"] = ref.q[:k]
        store[f"reference|{policy}|p"] = ref.p[:k]
        store[f"reference|{policy}|tau"] = ref.tau[:k]
        store[f"reference|{policy}|dt"] = np.array(ref.dt)


@dataclass(frozen=True)
class Group:
    """What the n rows of one (method, policy, length, seed) share."""

    method: Method
    arm: str
    policy: str
    length: int
    seen: bool
    seed: int


def group_rows(group: Group, values, call_seconds, n, call_id) -> list[dict]:
    m = group.method
    rows = []
    for i in range(n):
        row = {
            "method": m.label, "generator": m.generator, "guidance": m.guidance,
            "sweep": m.sweep, "arm": group.arm, "policy": group.policy,
            "length": group.length, "seen": group.seen, "seed": group.seed, "sample": i,
        }  # fmt: skip
        row.update({k: float(v[i]) for k, v in values.items()})
        row.update(seconds=call_seconds / n, call_seconds=call_seconds, call_n=n, call_id=call_id)
        rows.append(row)
    return rows


class MetricsWriter:
    """``metrics.csv``, appended group by group and flushed (and fsynced) after each.

    ``columns``: the file's columns (default: :data:`COLUMNS`, the built-in metrics'; a run
    passes its own, with the metric plugins it found when it started)."""

    def __init__(self, path: Path, append: bool = False, columns: tuple[str, ...] | None = None):
        self.path = Path(path)
        self.columns = COLUMNS if columns is None else tuple(columns)
        self._file = open(self.path, "a" if append else "w", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns)
        if not append:
            self._writer.writeheader()
        self._file.flush()
        self.rows = 0

    def write_group(self, rows: list[dict[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow({k: _csv_value(row.get(k)) for k in self.columns})
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows += len(rows)

    def close(self) -> None:
        self._file.close()


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, float | np.floating):
        return "nan" if not np.isfinite(value) else repr(float(value))
    return value


def _parse(key: str, value: str) -> Any:
    if value == "":
        return None
    if key in INT_COLUMNS:
        return int(value)
    if key in TEXT_COLUMNS:
        return value
    if key == SWEEP_COLUMN:
        return _sweep_value(value)
    try:  # a metric (a plugin's too) or a time
        return float(value)
    except ValueError:
        if key in METRIC_COLUMNS or key in TIME_COLUMNS:
            raise
        return value  # a column this version does not know: kept as written


def _sweep_value(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


@dataclass
class Table:
    """A ``metrics.csv`` as read (:func:`read_table`), in the current format
    (:mod:`~.upgrade`)."""

    path: Path
    fields: list[str]
    rows: list[dict[str, Any]]  # numbers parsed, empty -> None, absent metrics NaN
    cells: list[dict[str, str]]  # the same rows' cells as written
    lines: list[int]  # each row's line number in the file
    texts: list[str]  # each row's line as written, without its line end
    torn: int | None = None  # the line of a cut last row, left out


def read_table(path: str | os.PathLike) -> Table:
    """``metrics.csv``, checked: its columns, and every row's fields and numbers.

    A last line without its line end is *torn* (a writer stopped mid-row), whatever its field
    count: it is left out and its line number kept in ``torn``. Any other malformed line is
    an error naming it. A built-in metric column the file lacks reads as NaN in every row
    (:func:`absent_metrics`)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (not a finished or started hamcheck eval run?)")
    # A cut can split a character: only the torn line can hold such a byte.
    lines = list(io.StringIO(path.read_bytes().decode("utf-8", "replace"), newline=""))
    try:
        records = _records(lines)
    except csv.Error as exc:  # a NUL byte, a quote left open
        raise InputError(f"{path}: malformed metrics.csv ({exc})") from None
    header = records[0][1] if records else []
    fields = upgrade_fields(header)
    _check_fields(path, fields)
    absent = dict.fromkeys(absent_metrics(fields), math.nan)
    table = Table(path, fields, [], [], [], [])
    for index, (number, cells, text, ended) in enumerate(records[1:], start=1):
        if index == len(records) - 1 and not ended:
            table.torn = number
            break
        if len(cells) != len(header):
            few = "too few" if len(cells) < len(header) else "too many"
            raise InputError(f"{path}:{number}: malformed row ({few} fields)")
        named = upgrade_row(dict(zip(header, cells, strict=True)))
        try:
            row = {key: _parse(key, value) for key, value in named.items()}
        except ValueError as exc:
            raise InputError(f"{path}:{number}: malformed row ({exc})") from None
        table.rows.append({**row, **absent})
        table.cells.append(named)
        table.lines.append(number)
        table.texts.append(text)
    return table


def _records(lines: list[str]) -> list[tuple[int, list[str], str, bool]]:
    """(first line number, cells, text without its line end, whether it has one) of each
    CSV record."""
    reader = csv.reader(lines)
    records, start = [], 0
    for cells in reader:
        text = "".join(lines[start : reader.line_num])
        if cells:  # a blank line is no row (as csv.DictReader reads it)
            records.append((start + 1, cells, text.rstrip("\r\n"), text.endswith("\n")))
        start = reader.line_num
    return records


def _check_fields(path: Path, fields: list[str]) -> None:
    """Every identity column is there: they key a run's rows. A format-1 header lacks the
    seed (its rows are the run's one ``--seed``); time and metric columns may be missing."""
    missing = [c for c in ID_COLUMNS if c not in fields and c != UNSEEDED]
    if missing:
        raise InputError(f"{path} is not a hamcheck metrics.csv: missing {sorted(missing)}")


def absent_metrics(fields: list[str]) -> tuple[str, ...]:
    """The built-in metric columns a header lacks, which its rows read as NaN: a metric the
    catalog gained after the folder was written. A run that left its HNN out (none of the
    HNN's columns) keeps none of them; a metric plugin's column is the plugin's to have."""
    columns = catalog.column_names("eval", plugins=False)
    if not set(HNN_COLUMNS) & set(fields):
        columns = without_hnn(columns)
    return tuple(c for c in columns if c not in fields)


def read_metrics(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a ``metrics.csv`` with numbers parsed (empty -> None), in the current format
    (:mod:`hamcheck.evaluate.upgrade`), a built-in metric the file lacks as NaN; a torn last
    row left out (:func:`read_table`). The
    rows alone: :func:`hamcheck.evaluate.run_folder.read_run_folder` checks them against
    the run's record too."""
    return read_table(path).rows


def read_run_record(path: Path) -> dict[str, Any]:
    """A config.json or results.json, checked (:func:`check_run_record`) and upgraded to
    the current format."""
    return upgrade_record(check_run_record(read_json(path), path))


def check_run_record(meta: Any, path: Path) -> dict[str, Any]:
    """``meta`` if it has the shape ``hamcheck eval`` writes to config.json / results.json (an
    object with a ``config`` object and a ``methods`` list of objects with a ``label``, its
    lengths lists of integers); one clear error naming the file otherwise."""

    def bad(what: str) -> InputError:
        return InputError(f"{path} is not a hamcheck eval run record: {what}")

    if not isinstance(meta, dict):
        kind = {list: "an array", str: "a string", type(None): "null"}.get(type(meta), "a number")
        raise bad(f"{kind}, not an object")
    if not isinstance(meta.get("config"), dict):
        raise bad("no 'config' object")
    methods = meta.get("methods")
    if not isinstance(methods, list) or not all(
        isinstance(m, dict) and isinstance(m.get("label"), str) for m in methods
    ):
        raise bad("'methods' is not a list of methods with a label")
    if type(meta.get("format", 0)) is not int:  # formats 1 and 2 wrote none
        raise bad("'format' is not an integer")
    for key in ("lengths", "seen_lengths"):
        value = meta.get(key, [])
        if not isinstance(value, list) or not all(type(x) is int for x in value):
            raise bad(f"{key!r} is not a list of integers")
    return meta


def read_json(path: Path) -> Any:
    """A run's config.json or results.json; one clear error if it does not parse."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None
