"""The runs one arm's part of ``results.md`` reads: each evaluation run's ``results.json``
with lookups by method / policy / length, and the latency benchmark, each read once."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from hamcheck.evaluate.upgrade import upgrade_record, upgrade_summary_rows
from hamcheck.report.table import by_metric
from hamcheck.study import stages as S

#: The reference rows of every claim table: doing nothing, first-order physics, learned physics.
BASELINES = ("hold", "constant-velocity", "hnn-rollout")
#: The run whose test set every eval of a study shares and which alone adds the HNN rollout.
BASELINE_RUN = S.DPF_SNIS


class Run:
    """One evaluation run's results.json, with lookups by method / policy / length."""

    def __init__(self, path: Path):
        self.path = path
        self.data = upgrade_record(json.loads(path.read_text()))
        s = {k: upgrade_summary_rows(v) for k, v in self.data["summary"].items()}
        self.by_group = by_metric(s["by_length_group"], ("method", "policy", "length_group"))
        self.by_length = by_metric(s["by_length"], ("method", "policy", "length"))
        self.ratios = by_metric(
            [r for r in s["ratios"] if "length_group" in r],
            ("method", "baseline", "policy", "length_group"),
        )
        self._median_cis: dict[tuple[str, ...], dict[tuple[str, str, str], dict[str, Any]]] = {}

    def label(self, role: str, candidates: int | None = None) -> str | None:
        for m in self.data["methods"]:
            if m["role"] == role and (candidates is None or m.get("candidates") == candidates):
                return m["label"]
        return None

    def median(self, method: str, policy: str, group: str, metric: str) -> float:
        row = self.by_group.get((method, policy, group, metric))
        return math.nan if row is None else row["median"]

    def at(self, method: str, policy: str, length: int, metric: str) -> float:
        row = self.by_length.get((method, policy, length, metric))
        return math.nan if row is None else row["median"]

    def ratio(self, method: str, baseline: str, policy: str, group: str, metric: str):
        return self.ratios.get((method, baseline, policy, group, metric))

    def median_cis(self, metrics: tuple[str, ...]) -> dict[tuple[str, str, str], dict[str, Any]]:
        """(method, policy, metric) -> median over all lengths with its 95 % bootstrap CI,
        from the run's metrics.csv (results.json holds quartiles, not the median's CI);
        computed once per set of metrics."""
        if metrics not in self._median_cis:
            from hamcheck.evaluate import read_metrics
            from hamcheck.metrics.aggregate import GroupedSummary

            summary = GroupedSummary()
            for row in read_metrics(self.path.parent / "metrics.csv"):
                values = {m: math.nan if row.get(m) is None else row[m] for m in metrics}
                summary.add((row["method"], row["policy"]), values)
            self._median_cis[metrics] = {
                (*g, m): summary.stats(g, m) for g in summary.groups() for m in summary.metrics()
            }
        return self._median_cis[metrics]


def baselines(run: Run | None) -> list[str]:
    """The reference methods a run scored, in :data:`BASELINES` order."""
    if run is None:
        return []
    have = {m["label"] for m in run.data["methods"] if m["role"] == "baseline"}
    return [b for b in BASELINES if b in have]


class StudyRuns:
    """One arm of one study folder: its runs, each read once while one results.md is
    written."""

    def __init__(self, out: Path, arm: str):
        self.out, self.arm = Path(out), arm
        self._runs: dict[str, Run] = {}

    def load(self, name: str) -> Run | None:
        """The evaluation run ``name``; None while it has not finished. A name the study does
        not run is :class:`~hamcheck.study.stages.UnknownStage`."""
        path = S.eval_dir(self.out, self.arm, name) / "results.json"
        if name not in self._runs and path.is_file():
            self._runs[name] = Run(path)
        return self._runs.get(name)

    def baseline(self) -> Run | None:
        """The run that scored the reference methods (:data:`BASELINE_RUN`)."""
        return self.load(BASELINE_RUN)

    def latency(self) -> dict[str, Any] | None:
        """What ``hamcheck bench latency --json`` printed; None before it ran."""
        path = S.latency_path(self.out, self.arm)
        return json.loads(path.read_text()) if path.is_file() else None
