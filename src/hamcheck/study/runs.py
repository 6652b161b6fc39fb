"""The runs one arm's part of ``results.md`` reads: each evaluation run's ``results.json``
with lookups by method / policy / length, pooled over its test seeds and per seed, the latency
benchmark and the quality-cost frontier, each read once."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from hamcheck.evaluate.upgrade import upgrade_record, upgrade_summary_rows
from hamcheck.report.table import by_metric
from hamcheck.study import stages as S
from hamcheck.study.cells import number, ratio_cell, two, with_seeds

#: The reference rows of every claim table: doing nothing, first-order physics, learned physics.
BASELINES = ("hold", "constant-velocity", "hnn-rollout")
#: The MuJoCo test trajectory scored as if generated: each metric's floor (role "reference").
FLOOR = "reference"
#: The run which alone adds the HNN rollout. Its test sets are those of every eval of the same
#: longest length; a run of shorter lengths simulates its own at its longest length, and the
#: filters, which judge whole trajectories, may then keep other draws (seen on gp and spline).
BASELINE_RUN = S.DPF_SNIS


class Summary:
    """Lookups by method / policy / length into one summary: results.json's, pooled over the
    run's test seeds, or one seed's."""

    def __init__(self, summary: dict[str, list[dict[str, Any]]]):
        s = {k: upgrade_summary_rows(v) for k, v in summary.items()}
        self.by_group = by_metric(s["by_length_group"], ("method", "policy", "length_group"))
        self.by_length = by_metric(s["by_length"], ("method", "policy", "length"))
        self.ratios = by_metric(
            [r for r in s["ratios"] if "length_group" in r],
            ("method", "baseline", "policy", "length_group"),
        )
        self.ratios_at = by_metric(
            [r for r in s["ratios"] if "length" in r], ("method", "baseline", "policy", "length")
        )

    def median(self, method: str, policy: str, group: str, metric: str) -> float:
        row = self.by_group.get((method, policy, group, metric))
        return math.nan if row is None or row["median"] is None else row["median"]

    def at(self, method: str, policy: str, length: int, metric: str) -> float:
        row = self.by_length.get((method, policy, length, metric))
        return math.nan if row is None or row["median"] is None else row["median"]

    def ratio(self, method: str, baseline: str, policy: str, group: str, metric: str):
        return self.ratios.get((method, baseline, policy, group, metric))

    def ratio_at(self, method: str, baseline: str, policy: str, length: int, metric: str):
        """The paired ratio row at one length; None where there is none."""
        return self.ratios_at.get((method, baseline, policy, length, metric))

    def ratio_value(self, method: str, baseline: str, policy: str, group: str, metric: str):
        """The ratio alone; NaN where there is none."""
        r = self.ratio(method, baseline, policy, group, metric)
        value = None if r is None else r.get("ratio")
        return math.nan if value is None else value


class Run(Summary):
    """One evaluation run's results.json (its lookups pooled over the test seeds), with the
    same lookups per seed from its metrics.csv."""

    def __init__(self, path: Path):
        self.path = path
        self.data = upgrade_record(json.loads(path.read_text()))
        super().__init__(self.data["summary"])
        self._median_cis: dict[tuple[str, ...], dict[tuple[str, str, str], dict[str, Any]]] = {}
        self._by_seed: list[Summary] | None = None

    @property
    def seeds(self) -> list[int]:
        """The base test seeds the run pools."""
        config = self.data["config"]
        return list(config.get("seeds") or [config.get("seed", 0)])

    @property
    def n(self) -> int:
        """Test trajectories per (policy, length) and seed."""
        return int(self.data["config"]["n"])

    def label(self, role: str, sweep: object = None) -> str | None:
        """The label of the first method of ``role`` (at the swept value ``sweep``, if given)."""
        for m in self.data["methods"]:
            if m["role"] == role and (sweep is None or m.get("sweep") == sweep):
                return m["label"]
        return None

    def by_seed(self) -> list[Summary]:
        """One summary per test seed, by :func:`hamcheck.evaluate.summarize` (the pooled
        summary's definitions) on that seed's rows of metrics.csv; a one-seed run's is its
        pooled summary. Only the point values are read: one bootstrap resample."""
        if len(self.seeds) == 1:
            return [self]
        if self._by_seed is None:
            from hamcheck.evaluate import read_metrics, summarize

            rows = read_metrics(self.path.parent / "metrics.csv")
            self._by_seed = [
                Summary(summarize([r for r in rows if r.get("seed") == s], self.data["methods"],
                                  n_boot=1))
                for s in self.seeds
            ]  # fmt: skip
        return self._by_seed

    def across_seeds(self, value) -> list[float]:
        """``value(summary)`` of each seed's summary (:meth:`by_seed`)."""
        return [value(s) for s in self.by_seed()]

    def seed_medians(self, method: str, policy: str, group: str, metric: str) -> list[float]:
        """:meth:`median` of each test seed."""
        return [s.median(method, policy, group, metric) for s in self.by_seed()]

    def seed_at(self, method: str, policy: str, length: int, metric: str) -> list[float]:
        """:meth:`at` of each test seed."""
        return [s.at(method, policy, length, metric) for s in self.by_seed()]

    def seed_ratios(self, method: str, baseline: str, policy: str, group: str, metric: str):
        """The paired ratio's value of each test seed."""
        return [s.ratio_value(method, baseline, policy, group, metric) for s in self.by_seed()]

    def seed_ratios_at(self, method: str, baseline: str, policy: str, length: int, metric: str):
        """The paired ratio's value at one length, per test seed."""
        rows = [s.ratio_at(method, baseline, policy, length, metric) for s in self.by_seed()]
        return [math.nan if r is None or r.get("ratio") is None else r["ratio"] for r in rows]

    def pooled_median(self, method: str, policy: str, group: str, metric: str) -> str:
        """:meth:`median` as a claim table writes it, with its spread over the test seeds."""
        return with_seeds(
            number(self.median(method, policy, group, metric)),
            self.seed_medians(method, policy, group, metric),
        )

    def pooled_at(self, method: str, policy: str, length: int, metric: str) -> str:
        """:meth:`at` as a claim table writes it, with its spread over the test seeds."""
        return with_seeds(
            number(self.at(method, policy, length, metric)),
            self.seed_at(method, policy, length, metric),
        )

    def pooled_ratio(self, method: str, baseline: str, policy: str, group: str, metric: str) -> str:
        """The paired ratio with its CI, as a claim table writes it, with its spread over the
        test seeds."""
        return with_seeds(
            ratio_cell(self.ratio(method, baseline, policy, group, metric)),
            self.seed_ratios(method, baseline, policy, group, metric),
            two,
        )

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
    """The reference methods a run scored, in :data:`BASELINES` order, then the floor
    (:data:`FLOOR`) where the run has it."""
    if run is None:
        return []
    have = {m["label"] for m in run.data["methods"] if m["role"] == "baseline"}
    floor = [m["label"] for m in run.data["methods"] if m["role"] == FLOOR]
    return [b for b in BASELINES if b in have] + floor


def row_name(label: str) -> str:
    """A reference method as a claim table names it: the floor says what it is."""
    return f"{label} (floor: MuJoCo itself)" if label == FLOOR else f"{label} (baseline)"


class StudyRuns:
    """One arm of one study folder: its runs, each read once while one results.md is
    written."""

    def __init__(self, out: Path, arm: str):
        self.out, self.arm = Path(out), arm
        self._runs: dict[str, Run] = {}
        self._records: dict[Path, dict[str, Any]] = {}

    def load(self, name: str) -> Run | None:
        """The evaluation run ``name``; None while it has not finished. A name the study does
        not run is :class:`~hamcheck.study.stages.UnknownStage`."""
        path = S.eval_dir(self.out, self.arm, name) / "results.json"
        if name not in self._runs and path.is_file():
            self._runs[name] = Run(path)
        return self._runs.get(name)

    def finished(self) -> list[tuple[str, Run]]:
        """(name, run) of every evaluation run that finished, in the study's order."""
        return [(name, run) for name in S.EVAL_RUNS if (run := self.load(name)) is not None]

    def baseline(self) -> Run | None:
        """The run that scored the reference methods (:data:`BASELINE_RUN`)."""
        return self.load(BASELINE_RUN)

    def latency(self) -> dict[str, Any] | None:
        """What ``hamcheck bench latency --json`` printed; None before it ran."""
        return self._record(S.latency_path(self.out, self.arm))

    def frontier(self) -> dict[str, Any] | None:
        """``hamcheck bench frontier``'s frontier.json; None before it ran."""
        return self._record(S.frontier_dir(self.out, self.arm) / S.FRONTIER_FILE)

    def guidance_maps(self) -> list[dict[str, Any]]:
        """``hamcheck bench guidance-map``'s guidance-map.json of each generator the study
        maps that has one, in :data:`~hamcheck.study.stages.GUIDANCE_MAP_GENERATORS` order."""
        paths = [S.guidance_map_dir(self.out, self.arm, g) / S.GUIDANCE_MAP_FILE
                 for g in S.GUIDANCE_MAP_GENERATORS]  # fmt: skip
        return [r for path in paths if (r := self._record(path)) is not None]

    def _record(self, path: Path) -> dict[str, Any] | None:
        """A benchmark's JSON record, read on first use; None while it is not there."""
        if path not in self._records and path.is_file():
            self._records[path] = json.loads(path.read_text())
        return self._records.get(path)
