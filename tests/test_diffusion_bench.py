"""``hamcheck bench latency`` on tiny architectures: every method and cell is timed."""

from __future__ import annotations

import pytest
import torch

from hamcheck.bench.latency import METHODS, compare, run

torch.set_num_threads(1)


@pytest.mark.slow
def test_latency_benchmark_times_every_method_in_one_run():
    res = run(batches=(1, 2), lengths=(6, 40), preset="tiny", hnn_preset="tiny", progress=False)
    cells = {(r["method"], r["length"], r["batch"]) for r in res["rows"]}
    for method in METHODS:
        assert (method, 6, 2) in cells
    assert ("transformer", 40, 1) not in cells  # longer than the tiny transformer's 32 rows
    assert all(r["ms_per_trajectory"] > 0 and r["peak_rss_gib"] > 0 for r in res["rows"])
    assert {(c["length"], c["batch"]) for c in res["snis_vs_rollout"]} == {
        (6, 1), (6, 2), (40, 1), (40, 2)
    }  # fmt: skip


def test_compare_ratio():
    rows = [
        {"method": "a", "length": 5, "batch": 1, "ms_per_trajectory": 2.0},
        {"method": "b", "length": 5, "batch": 1, "ms_per_trajectory": 4.0},
    ]
    assert compare(rows, "a", "b") == [{"length": 5, "batch": 1, "ratio": 0.5, "faster": True}]
