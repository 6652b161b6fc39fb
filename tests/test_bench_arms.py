"""``hamcheck bench arms`` at tiny sizes: the structure of its figures, the exponent fit
against a closed form, the arm list's parsing (no wall-clock time is asserted)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import run_main
from hamcheck.bench import arms as bench_arms
from hamcheck.errors import InputError


@pytest.fixture(scope="module")
def measured():
    return bench_arms.run(
        ("2dof", "3dof"), n=2, length=12, repeats=1, hnn_preset="tiny", ddim_steps=1,
        candidates=2, progress=False,
    )  # fmt: skip


def test_every_operation_is_timed_on_every_arm(measured):
    assert measured["operations"] == list(bench_arms.OPERATIONS)
    assert [(r["name"], r["dof"]) for r in measured["arms"]] == [("2dof", 2), ("3dof", 3)]
    for row in measured["arms"]:
        assert row["oracle_parser"] == "mujoco-compile"  # MJCF arms
        assert set(row["operations"]) == set(bench_arms.OPERATIONS)
        for op, record in row["operations"].items():
            cost = record["seconds_per_row"]
            assert math.isfinite(cost) and cost > 0, op
            assert len(record["seconds"]) == measured["repeats"] == 1
            assert record["seconds_per_row"] == pytest.approx(
                float(np.median(record["seconds"])) / record["rows"], rel=1e-4
            )
            expected_rows = row["hnn_batch"] if op == "hnn_step" else 2 * 12
            assert record["rows"] == expected_rows, op
        # tiny preset, time stride 4: 3 of the 10 interior rows of each of the 2 trajectories
        assert row["hnn_batch"] == 6


def test_exponents_are_fitted_and_flagged(measured):
    assert set(measured["fit"]) == set(bench_arms.OPERATIONS)
    for op, fit in measured["fit"].items():
        costs = [r["operations"][op]["seconds_per_row"] for r in measured["arms"]]
        # two points: the line through them
        assert fit["exponent"] == pytest.approx(math.log(costs[1] / costs[0]) / math.log(1.5))
        assert fit["r2"] == pytest.approx(1.0)
    flagged = [op for op, f in measured["fit"].items() if f["exponent"] > bench_arms.CUBIC]
    assert measured["above_cubic"] == flagged
    table = bench_arms.format_table(measured)
    assert table.count("\n") >= 5 and "exponent k" in table and "fit R²" in table
    assert "3dof" in table


def test_torch_threads_are_held_during_the_run_and_restored(measured):
    import torch

    assert measured["torch_threads"] == 1
    before = torch.get_num_threads()
    bench_arms.run(("2dof",), n=1, length=3, repeats=1, hnn_preset="tiny", ddim_steps=1,
                   candidates=1, threads=1, progress=False)  # fmt: skip
    assert torch.get_num_threads() == before


@pytest.mark.parametrize("k", [0.0, 0.5, 1.0, 2.0, 3.0, 3.7])
def test_fit_gives_back_the_exponent_of_c_times_d_to_the_k(k):
    dofs = [2, 3, 6, 7, 9]
    fit = bench_arms.fit_exponent(dofs, [2.5e-6 * d**k for d in dofs])
    assert fit["exponent"] == pytest.approx(k, abs=1e-9)
    assert fit["prefactor"] == pytest.approx(2.5e-6)
    assert fit["r2"] == pytest.approx(1.0)


def test_fit_is_least_squares_in_log_space():
    dofs = np.array([2.0, 3, 6, 7, 9])
    noise = np.array([1.1, 0.9, 1.05, 0.95, 1.0])
    fit = bench_arms.fit_exponent(dofs, 1e-5 * dofs**2 * noise)
    k, log_c = np.polyfit(np.log(dofs), np.log(1e-5 * dofs**2 * noise), 1)
    assert fit["exponent"] == pytest.approx(k) and fit["prefactor"] == pytest.approx(np.exp(log_c))
    assert 0.9 < fit["r2"] < 1


def test_fit_needs_two_distinct_dofs_and_positive_costs():
    assert bench_arms.fit_exponent([3, 3], [1e-6, 2e-6]) is None
    with pytest.raises(ValueError, match="positive"):
        bench_arms.fit_exponent([2, 3], [1e-6, 0.0])
    with pytest.raises(ValueError, match="positive"):
        bench_arms.fit_exponent([2, 3], [1e-6, math.nan])


def test_arm_list_keeps_lock_lists_together():
    assert bench_arms.split_arm_specs(",".join(bench_arms.DEFAULT_ARMS)) == bench_arms.DEFAULT_ARMS
    assert bench_arms.split_arm_specs(" 2dof , r.urdf?lock=a=0,b=0.1 ,3dof") == (
        "2dof", "r.urdf?lock=a=0,b=0.1", "3dof",
    )  # fmt: skip
    with pytest.raises(InputError, match="empty"):
        bench_arms.split_arm_specs("2dof,,3dof")


def test_cli_prints_json_and_the_table(capsys, monkeypatch):
    seen = {}

    def fake_run(arms, **options):
        seen.update(arms=arms, **options)
        ops = {op: {"seconds_per_row": 1e-6 * d, "rows": 4, "seconds": [4e-6 * d]}
               for d, op in enumerate(bench_arms.OPERATIONS, 1)}  # fmt: skip
        rows = [{"name": name, "dof": d, "operations": ops} for name, d in (("a", 2), ("b", 4))]
        fit = {op: {"exponent": 3.5 if op == "score" else 1.0, "r2": 0.9}
               for op in bench_arms.OPERATIONS}  # fmt: skip
        return {"operations": list(bench_arms.OPERATIONS), "arms": rows, "fit": fit,
                "above_cubic": ["score"]}  # fmt: skip

    monkeypatch.setattr(bench_arms, "run", fake_run)
    code, out, err = run_main(capsys, "bench", "arms", "--arms", "2dof,x.urdf?lock=j=0,k=1",
                              "--n", "3", "--json")  # fmt: skip
    assert code == 0, err
    assert seen["arms"] == ("2dof", "x.urdf?lock=j=0,k=1") and seen["n"] == 3
    assert json.loads(out)["above_cubic"] == ["score"]
    code, out, err = run_main(capsys, "bench", "arms")
    assert code == 0, err
    assert seen["arms"] == bench_arms.DEFAULT_ARMS and seen["threads"] == 1
    assert "ABOVE d^3: score" in out and "3.50" in out


def test_cli_refuses_an_empty_arm_entry(capsys):
    code, _, err = run_main(capsys, "bench", "arms", "--arms", "2dof,")
    assert code == 2 and "empty" in err and "Traceback" not in err
