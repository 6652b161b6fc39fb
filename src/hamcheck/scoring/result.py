"""What a scoring run returns: per-trajectory values, the settings used, and notes."""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.files import atomic_write_text, jsonable


@dataclass
class ScoreResult:
    """Per-trajectory values (``values[metric]``: [N]), the settings used, and notes."""

    values: dict[str, np.ndarray]
    settings: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(next(iter(self.values.values())).size)

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per metric: n (finite values), n_nan, median, p25, p75, mean, p99, median CI."""
        from hamcheck.metrics.aggregate import GroupedSummary

        agg = GroupedSummary(seed=0)
        agg.add("all", self.values)
        keep = ("n", "n_nan", "median", "p25", "p75", "mean", "p99")
        out = {}
        for row in agg.summary():
            stats = {k: row[k] for k in keep}
            stats["median_ci95"] = [row["median_ci_low"], row["median_ci_high"]]
            out[row["metric"]] = stats
        return out

    @property
    def columns(self) -> list[str]:
        """The metric columns, in order (the catalog's score columns)."""
        return list(self.values)

    def rows(self) -> list[dict[str, Any]]:
        arm, length = self.settings["arm"], self.settings["length"]
        return [
            {"sample": i, "arm": arm, "length": length}
            | {m: float(self.values[m][i]) for m in self.columns}
            for i in range(self.n)
        ]

    def csv_text(self) -> str:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=["sample", "arm", "length", *self.columns])
        writer.writeheader()
        for row in self.rows():
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return buf.getvalue()

    def write_csv(self, path: str | os.PathLike) -> Path:
        """One row per trajectory, written atomically (temporary file + rename)."""
        return atomic_write_text(path, self.csv_text())

    def to_json(self) -> dict[str, Any]:
        """Settings, summary and notes; NaN and infinities become null (strict JSON)."""
        return jsonable({"settings": self.settings, "summary": self.summary(), "notes": self.notes})
