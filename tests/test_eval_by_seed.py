"""scripts/eval_by_seed.py: per-seed medians first, then their median and range."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "eval_by_seed.py"


def _script():
    spec = importlib.util.spec_from_file_location("eval_by_seed", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_medians_are_taken_per_seed_then_filtered():
    rows = []
    for seed, values in {1: [1.0, 2.0, 9.0], 2: [4.0, 5.0, 6.0], 3: [0.5]}.items():
        for v in values:
            rows.append({"method": "dpf", "length": 50, "policy": "sinusoidal", "seed": seed,
                         "nmse_q": v})  # fmt: skip
    rows.append({"method": "dpf", "length": 50, "policy": "gp", "seed": 1, "nmse_q": 100.0})
    rows.append({"method": "dpf", "length": 50, "policy": "sinusoidal", "seed": 1,
                 "nmse_q": float("nan")})  # fmt: skip
    medians = _script().seed_medians(rows, "nmse_q", "sinusoidal")
    assert medians == {("dpf", 50): {1: 2.0, 2: 5.0, 3: 0.5}}
    assert np.median(list(medians[("dpf", 50)].values())) == 2.0  # the pooled median is 4.0
    only = _script().seed_medians(rows, "nmse_q", "sinusoidal", seeds={2, 3})
    assert only == {("dpf", 50): {2: 5.0, 3: 0.5}}
