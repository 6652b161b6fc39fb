"""``hamcheck bench simulate`` and ``bench oracle`` at tiny sizes: every figure present and
consistent with the others (no wall-clock time is asserted)."""

from __future__ import annotations

import json

import pytest

from conftest import run_hamcheck

pytestmark = pytest.mark.slow


def test_bench_simulate_reports_efficiency_against_the_native_rollout():
    # 100 rows: at 20 the file's fixed part (the compiled arm it carries) hides what gzip
    # saves on the arrays
    result = run_hamcheck("bench", "simulate", "--n", "3", "--length", "100", "--pipeline-n", "3",
                          "--process-n", "2", "--json")  # fmt: skip
    assert result.returncode == 0, result.stderr
    res = json.loads(result.stdout)
    for r in res["arms"].values():
        native, pipe = r["batched_rollout_steps_per_s"], r["pipeline_steps_per_s"]
        assert r["pipeline_fraction_of_native_rollout"] == pytest.approx(pipe / native)
        assert r["pipeline_speedup_vs_python_loop"] == pytest.approx(
            pipe / r["python_loop_steps_per_s"]
        )
        m = r["momenta"]
        assert m["speedup"] == pytest.approx(
            m["mujoco_loop_us_per_state"] / m["batched_us_per_state"]
        )
        w = r["write"]
        assert w["raw_bytes_per_trajectory"] > w["gzip_bytes_per_trajectory"] > 0
    p = res["whole_process"]
    assert p["repeat"] == len(p["simulate_fraction_per_round"]) >= 1
    assert min(p["simulate_fraction_per_round"]) <= p["simulate_fraction_of_native_rollout"]
    assert p["simulate_fraction_of_native_rollout"] <= max(p["simulate_fraction_per_round"])
    assert all(p[k] > 0 for k in ("python_loop_s", "native_rollout_s", "simulate_no_compress_s"))


def test_bench_oracle_reports_states_per_second():
    result = run_hamcheck("bench", "oracle", "--n", "2", "--length", "30", "--json")
    assert result.returncode == 0, result.stderr
    for r in json.loads(result.stdout)["arms"].values():
        assert r["states_per_s"] == pytest.approx(1e6 / r["batched_us_per_state"])
        assert r["max_abs_difference"] < 1e-9
