"""scripts/study_budget.py: a stage's estimate scales the archived stage's generator calls by
what the new command keeps and its other seconds by trajectories x rows."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "study_budget.py"


@pytest.fixture(scope="module")
def budget():
    spec = importlib.util.spec_from_file_location("study_budget", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows() -> list[dict]:
    """Two methods (M = 1 and M = 16), two lengths, one call of 2 trajectories each; and a
    rollout whose one call made both lengths."""
    rows, call = [], 0
    for m, label in ((1, "dpf+snis(M=1)"), (16, "dpf+snis(M=16)")):
        for length, seconds in ((50, 1.0), (100, 3.0)):
            call += 1
            for sample in range(2):
                rows.append({"method": label, "sweep": m, "policy": "sinusoidal",
                             "length": length, "call_id": call, "call_seconds": seconds * m,
                             "sample": sample})  # fmt: skip
    for length in (50, 100):
        rows.append({"method": "hnn-rollout", "sweep": None, "policy": "sinusoidal",
                     "length": length, "call_id": 99, "call_seconds": 0.5})  # fmt: skip
    return rows


OLD = "eval --n 2 --policies sinusoidal --candidates 1,16 --lengths 50,100".split()
# generation 1 + 3 + 16 + 48 + 0.5 = 68.5 s; the other 31.5 s scale with trajectories x rows


def test_the_same_command_costs_what_it_cost(budget):
    assert budget.eval_estimate(100.0, OLD, _rows(), OLD) == pytest.approx(100.0)


def test_more_trajectories_scale_both_parts(budget):
    new = "eval --n 4 --seeds 1,2,3 --policies sinusoidal --candidates 1,16 --lengths 50,100"
    assert budget.eval_estimate(100.0, OLD, _rows(), new.split()) == pytest.approx(600.0)


def test_a_dropped_length_or_m_drops_its_calls(budget):
    new = "eval --n 2 --policies sinusoidal --candidates 1 --lengths 100".split()
    # kept: M = 1 at 100 rows (3 s) and the rollout, counted at its longest length (0.5 s);
    # the rest: 31.5 s x 100 / 150 rows
    expected = 3.0 + 0.5 + 31.5 * 100 / 150
    assert budget.eval_estimate(100.0, OLD, _rows(), new) == pytest.approx(expected)


def test_a_frontier_is_priced_from_the_latency_cells(budget):
    cells = {"dpf-none": 0.01, "dpf-snis": 0.04, "transformer": 0.1, "hnn-rollout": 0.001}
    latency = {
        "ddim_steps": 20,
        "snis_m": 4,
        "rows": [
            {"method": m, "length": 100, "batch": b, "ms_per_trajectory": 1e3 * s / b**0.5}
            for m, s in cells.items()
            for b in (1, 16, 64)
        ],
    }
    args = (
        "bench frontier --seeds 1,2 --n 16 --length 100 --steps 10,30 --candidates 2,6 "
        "--batches 1,64 --repeat 3"
    ).split()

    def calls(s: float) -> float:  # 2 x 16 at batch 16, warm-up + FLOPs, 3 x (1 + 64)
        return 2 * 16 * s / 4 + 2 * s + 3 * (s + 64 * s / 8)

    expected = calls(0.01) * 2 + calls(0.04) * 2 * 2 + calls(0.1) * 2 + calls(0.001) * 4 * 3
    assert budget.frontier_estimate(latency, args) == pytest.approx(expected)
