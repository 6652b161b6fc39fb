"""``hamcheck bench frontier``: the grid, the matched-error rule, and a tiny frontier end to end
with checkpoints trained here (``tiny`` presets). No wall-clock value is asserted: only that
the timings exist and are ordered, and that the quality figures equal an independent
computation."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest

from conftest import run_main
from eval_helpers import NoisyOracle, ensure_registered
from hamcheck.errors import InputError
from hamcheck.frontier.matched import matched_error
from hamcheck.frontier.measure import FAMILIES, INTEGRATORS, grid

LENGTH = 12
N = 2
SEEDS = (0, 1)


def _point(family, method, batch, seconds, rmse):
    return {"family": family, "method": method, "batch": batch,
            "seconds_per_trajectory": seconds, "rmse_q": rmse}  # fmt: skip


def test_matched_error_on_hand_made_points():
    """Lowest RMSE_q 1.0 (a@10 s), band 1.5: a's cheapest inside is a2 (1.4 @ 2 s), b's is b1
    (1.2 @ 1 s), c never gets inside; at batch 4 only b is there."""
    points = [
        _point("a", "a1", 1, 10.0, 1.0), _point("a", "a2", 1, 2.0, 1.4),
        _point("a", "a3", 1, 0.1, 3.0), _point("b", "b1", 1, 1.0, 1.2),
        _point("b", "b2", 1, 0.01, 2.0), _point("c", "c1", 1, 0.001, 5.0),
        _point("b", "b1", 4, 0.5, 1.2), _point("c", "c1", 4, 0.0005, 5.0),
        _point("d", "d1", 1, 0.5, None),
    ]  # fmt: skip
    out = matched_error(points, 1.5)
    assert out["best"]["method"] == "a1" and out["band"] == pytest.approx(1.5)
    one = {e["family"]: e for e in out["by_batch"]["1"]}
    assert list(one) == ["a", "b", "c", "d"]
    assert one["a"]["matched"]["method"] == "a2"
    assert [(c["family"], c["method"]) for c in one["a"]["cheaper"]] == [("b", "b1")]
    assert one["a"]["cheaper"][0]["times_less"] == pytest.approx(2.0)
    assert one["b"]["matched"]["method"] == "b1" and one["b"]["cheaper"] == []
    assert one["c"]["matched"] is None and one["c"]["best_rmse_q"] == 5.0
    # Without a matched point, every family with one beats it on error, cheapest first.
    assert [c["method"] for c in one["c"]["cheaper"]] == ["b1", "a2"]
    assert all(c["times_less"] is None for c in one["c"]["cheaper"])
    assert one["d"]["matched"] is None and one["d"]["best_rmse_q"] is None
    four = {e["family"]: e for e in out["by_batch"]["4"]}
    assert four["b"]["matched"]["method"] == "b1" and four["b"]["cheaper"] == []
    assert [c["method"] for c in four["c"]["cheaper"]] == ["b1"]
    # A band of 3 lets a3 (0.1 s) and b2 (0.01 s) in: b2 is then the cheaper of the two.
    wide = {e["family"]: e for e in matched_error(points, 3.0)["by_batch"]["1"]}
    assert wide["a"]["matched"]["method"] == "a3"
    assert [c["method"] for c in wide["a"]["cheaper"]] == ["b2"]
    assert wide["a"]["cheaper"][0]["times_less"] == pytest.approx(10.0)
    assert wide["b"]["matched"]["method"] == "b2" and wide["b"]["cheaper"] == []
    with pytest.raises(ValueError, match="at least 1"):
        matched_error(points, 0.5)


def test_the_default_grid():
    methods = grid()
    by_family = {f: [m for m in methods if m.family == f] for f in FAMILIES}
    assert [len(by_family[f]) for f in FAMILIES] == [4, 12, 4, 3, 1, 1]
    assert [m.settings for m in by_family["dpf+snis"][:3]] == [
        {"steps": 5, "candidates": 1}, {"steps": 5, "candidates": 4},
        {"steps": 5, "candidates": 8},
    ]  # fmt: skip
    assert {m.generator for m in by_family["dpf+snis"]} == {"dpf"}
    assert {m.guidance for m in by_family["dpf+snis"]} == {"snis"}
    assert [m.settings["integrator"] for m in by_family["hnn-rollout"]] == list(INTEGRATORS)
    mine = grid(["hold"], generators=["mine"])
    assert [(m.label, m.family, m.generator) for m in mine] == [
        ("hold", "hold", "hold"), ("mine", "mine", "mine"),
    ]  # fmt: skip


def test_the_integrators_are_the_rollouts():
    from hamcheck.generators import hnn_rollout

    assert tuple(hnn_rollout.INTEGRATORS) == INTEGRATORS


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(families=["dpf", "dfp"]), "unknown --methods dfp"),
        (dict(integrators=["euler"]), "unknown --integrators euler"),
        (dict(steps=[0]), "--steps must be positive"),
        (dict(families=["hold"], generators=["hold"]), "lists hold twice"),
    ],
)
def test_grid_refuses(kw, message):
    with pytest.raises(InputError, match=message):
        grid(**kw)


# ---------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module", autouse=True)
def _no_shipped(no_shipped_checkpoints):
    """The frontier's checkpoints are the tiny ones trained here, not the shipped ones."""
    ensure_registered("generators", "noisy-oracle", NoisyOracle)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    import torch

    from hamcheck.arms import load as load_arm
    from hamcheck.data import simulate
    from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS
    from hamcheck.train.diffusion_training import train_diffusion
    from hamcheck.train.hnn import train_hnn
    from hamcheck.train.presets import get_preset

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("frontier-checkpoints")
    data = simulate("2dof", "sinusoidal", n=6, length=40, seed=0)
    paths = {k: root / f"{k}.pt" for k in ("dpf", "transformer", "hnn")}
    train_diffusion(data, DPF_PRESETS["tiny"], paths["dpf"], arm="2dof", progress=False)
    train_diffusion(data, TRANSFORMER_PRESETS["tiny"], paths["transformer"], arm="2dof",
                    progress=False)  # fmt: skip
    train_hnn(data, get_preset("hnn", "tiny", epochs=1), seed=0, arm=load_arm("2dof"),
              out=paths["hnn"])  # fmt: skip
    torch.set_num_threads(threads)
    return paths


def _args(checkpoints, out, *extra):
    given = [a for k, p in checkpoints.items() for a in ("--checkpoint", f"{k}={p}")]
    return ["bench", "frontier", "--steps", "2", "--candidates", "1,2", "--integrators",
            "leapfrog", "--batches", "1,2", "--seeds", ",".join(map(str, SEEDS)), "--n", str(N),
            "--length", str(LENGTH), "--repeat", "2", "--threads", "1", "--matmul-n", "64",
            "--quiet", *given, "--out", str(out), *extra]  # fmt: skip


@pytest.fixture(scope="module")
def tiny_frontier(checkpoints, tmp_path_factory):
    """Every family on a tiny grid, and a registered generator of the user's."""
    from hamcheck.cli.main import main

    out = tmp_path_factory.mktemp("frontier") / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    args = _args(checkpoints, out, "--methods", "dpf,dpf+snis,transformer,hnn-rollout,hold",
                 "--generator", "noisy-oracle")  # fmt: skip
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            main(args)
        except SystemExit as exc:
            assert exc.code in (0, None), stderr.getvalue()
    return out, stdout.getvalue(), json.loads((out / "frontier.json").read_text())


EXPECTED = ["dpf(steps=2)", "dpf+snis(steps=2,M=1)", "dpf+snis(steps=2,M=2)",
            "transformer(steps=2)", "hnn-rollout(leapfrog)", "hold", "noisy-oracle"]  # fmt: skip


def test_the_frontier_has_every_point(tiny_frontier):
    results = tiny_frontier[2]
    points = results["points"]
    assert [(p["method"], p["batch"]) for p in points] == [(m, b) for m in EXPECTED for b in (1, 2)]
    assert results["seeds"] == list(SEEDS) and results["test_seeds"] == [1000, 1001]
    assert results["length"] == LENGTH and results["batches"] == [1, 2]
    for p in points:
        assert p["n"] == N * len(SEEDS), p
        assert math.isfinite(p["rmse_q"]) and p["rmse_q"] > 0, p
        assert math.isfinite(p["hamres_oracle_robust"]) and p["hamres_oracle_robust"] > 0, p
        assert len(p["repeat_seconds"]) == 2
        assert 0 < p["seconds_per_trajectory"] <= p["seconds_per_trajectory_median"]
        assert p["seconds_per_trajectory_median"] <= p["seconds_per_trajectory_max"]
        assert p["seconds_per_trajectory"] == pytest.approx(min(p["repeat_seconds"]) / p["batch"])
        assert p["source"] == "measured"
    torch_methods = [p for p in points if p["family"] in ("dpf", "dpf+snis", "transformer",
                                                          "hnn-rollout")]  # fmt: skip
    for p in torch_methods:
        assert p["flops"] > 0 and p["fraction_of_matmul"] > 0, p
        assert p["flop_per_s"] == pytest.approx(p["flops"] / min(p["repeat_seconds"]))
    for p in points:
        if p["family"] in ("hold", "noisy-oracle"):  # numpy: no torch op to count
            assert p["flops"] is None and p["fraction_of_matmul"] is None
    by = {(p["method"], p["batch"]): p for p in points}
    for m in EXPECTED:  # counted at batch 1, times the batch; the quality is the method's
        one, two = by[m, 1], by[m, 2]
        assert two["flops"] == (None if one["flops"] is None else 2 * one["flops"])
        assert (one["rmse_q"], one["hamres_oracle_robust"]) == (two["rmse_q"],
                                                                two["hamres_oracle_robust"])  # fmt: skip
    snis = [p for p in points if p["family"] == "dpf+snis"]
    assert {p["settings"]["candidates"] for p in snis} == {1, 2}
    assert results["checkpoints"]["dpf"]["sha256"] and results["matmul_reference"]["n"] == 64


def test_hold_quality_equals_a_direct_computation(tiny_frontier):
    """hold's medians, recomputed from the test sets (seed + 1000 for sinusoidal torques) with
    hamcheck.metrics and the frontier's scales, not through the frontier."""
    from hamcheck.data import simulate
    from hamcheck.metrics import hamres_robust, rmse
    from hamcheck.oracles import PinocchioHamiltonian
    from hamcheck.types import Trajectories

    _, _, results = tiny_frontier
    scales = results["robust_scales"]
    oracle = PinocchioHamiltonian("2dof")
    errors, residuals = [], []
    for seed in SEEDS:
        test = simulate("2dof", "sinusoidal", N, LENGTH, 1000 + seed)
        held = Trajectories(q=np.repeat(test.q[:, :1], LENGTH, axis=1),
                            p=np.repeat(test.p[:, :1], LENGTH, axis=1), tau=test.tau, dt=test.dt)  # fmt: skip
        errors.append(rmse(held, test)["q"])
        residuals.append(hamres_robust(held, oracle, scale_q=scales["q"], scale_p=scales["p"]))
    hold = next(p for p in results["points"] if p["method"] == "hold")
    assert hold["rmse_q"] == pytest.approx(float(np.median(np.concatenate(errors))), rel=1e-12)
    direct = float(np.median(np.concatenate(residuals)))
    assert hold["hamres_oracle_robust"] == pytest.approx(direct, rel=1e-12)


def test_the_files_table_and_figure(tiny_frontier):
    out, stdout, results = tiny_frontier
    with open(out / "frontier.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["method"], int(r["batch"])) for r in rows] == [
        (p["method"], p["batch"]) for p in results["points"]
    ]
    assert rows[2]["settings"] == "steps=2 M=1"
    for row, p in zip(rows, results["points"], strict=True):
        assert float(row["rmse_q"]) == p["rmse_q"]
        assert float(row["seconds_per_trajectory"]) == p["seconds_per_trajectory"]
    figure = out / "frontier-2dof.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and figure.stat().st_size > 20_000
    assert "wrote" in stdout and "frontier-2dof.png" in stdout
    for m in EXPECTED:
        assert m in stdout
    # One matched-error line per (batch, family).
    lines = [ln for ln in stdout.splitlines() if ln.startswith("batch ")]
    families = ["dpf", "dpf+snis", "transformer", "hnn-rollout", "hold", "noisy-oracle"]
    assert [ln.split()[2] for ln in lines] == families * 2
    assert results["matched"]["factor"] == 1.5
    best = min(p["rmse_q"] for p in results["points"])
    assert results["matched"]["band"] == pytest.approx(1.5 * best)


def test_out_is_not_overwritten_without_overwrite(tiny_frontier, checkpoints, capsys):
    out, _, _ = tiny_frontier
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = run_main(capsys, *_args(checkpoints, out, "--methods", "hold"))
    assert code == 2 and err.count("\n") == 1 and "--overwrite" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_overwrite_replaces_it(checkpoints, tmp_path, capsys):
    out = tmp_path / "again"
    assert run_main(capsys, *_args(checkpoints, out, "--methods", "hold", "--no-flops"))[0] == 0
    code, _, err = run_main(capsys, *_args(checkpoints, out, "--methods", "hold,constant-velocity",
                                           "--no-flops", "--overwrite"))  # fmt: skip
    assert code == 0, err
    methods = {p["method"] for p in json.loads((out / "frontier.json").read_text())["points"]}
    assert methods == {"hold", "constant-velocity"}


def test_a_runs_swept_value_is_its_points_setting():
    """SNIS's swept value is the grid's own setting (M, ``candidates``); another strategy's
    is ``sweep``."""
    from hamcheck.frontier.from_runs import run_points

    methods = [
        {"label": "dpf+snis(M=4)", "generator": "dpf", "guidance": "snis", "sweep": 4},
        {"label": "dpf+mine(K=0.5)", "generator": "dpf", "guidance": "mine", "sweep": 0.5},
        {"label": "hold", "generator": "hold", "guidance": "none", "sweep": None},
    ]
    meta = {"lengths": [20], "config": {"policies": ["gp"]}, "methods": methods}
    rows = [{"method": m["label"], "policy": "gp", "length": 20, "call_id": i, "call_seconds": 1.0,
             "call_n": 2, "rmse_q": 0.1, "hamres_oracle_robust": 0.2}
            for i, m in enumerate(methods)]  # fmt: skip
    points = run_points(rows, meta, policy="gp", length=20, name="run")
    assert [p["settings"] for p in points] == [{"candidates": 4}, {"sweep": 0.5}, {}]


def test_a_run_adds_its_recorded_timings(checkpoints, tmp_path, capsys):
    """An eval run's methods become points at its batch, timed by what its metrics.csv
    records; its hold has the frontier's own hold medians (the same test sets)."""
    run = tmp_path / "run"
    code, _, err = run_main(capsys, "eval", "--generator", "hold", "--n", str(N), "--lengths",
                            f"{LENGTH},20", "--policies", "sinusoidal", "--seeds", "0,1",
                            "--baselines", "constant-velocity,reference", "--hnn",
                            str(checkpoints["hnn"]), "--no-hnn-rollout", "--no-figures",
                            "--quiet", "--out", str(run))  # fmt: skip
    assert code == 0, err
    out = tmp_path / "frontier"
    code, stdout, err = run_main(capsys, *_args(checkpoints, out, "--methods", "hold",
                                                "--no-flops", "--from-run", str(run)))  # fmt: skip
    assert code == 0, err
    points = json.loads((out / "frontier.json").read_text())["points"]
    by = {(p["method"], p["batch"]): p for p in points}
    assert set(by) == {("hold", 1), ("hold", 2), ("hold+none (run)", N),
                       ("constant-velocity (run)", N)}  # fmt: skip
    with open(run / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == "hold+none"]
    calls = {r["call_id"]: float(r["call_seconds"]) / int(r["call_n"]) for r in rows}
    from_run = by["hold+none (run)", N]
    assert from_run["seconds_per_trajectory"] == pytest.approx(min(calls.values()))
    assert from_run["seconds_per_trajectory_max"] == pytest.approx(max(calls.values()))
    assert from_run["call_length"] == 20  # hold is causal: one call made both lengths
    assert from_run["source"] == "run run" and from_run["flops"] is None
    assert from_run["rmse_q"] == pytest.approx(by["hold", 1]["rmse_q"], rel=1e-12)
    assert from_run["hamres_oracle_robust"] == pytest.approx(
        by["hold", 1]["hamres_oracle_robust"], rel=1e-12
    )  # the same HNN's scales
    assert "note:" not in stdout
    judged_apart = tmp_path / "run-arm-scales"  # no HNN: the arm's scales, not the frontier's
    code, _, err = run_main(capsys, "eval", "--generator", "hold", "--n", str(N), "--lengths",
                            str(LENGTH), "--policies", "sinusoidal", "--hnn", "none",
                            "--baselines", "none", "--no-figures", "--quiet", "--out",
                            str(judged_apart))  # fmt: skip
    assert code == 0, err
    code, stdout, err = run_main(capsys, *_args(checkpoints, tmp_path / "f1", "--methods", "hold",
                                                "--no-flops", "--from-run", str(judged_apart)))  # fmt: skip
    assert code == 0, err
    notes = [ln for ln in stdout.splitlines() if ln.startswith("note: ")]
    assert len(notes) == 1 and "not comparable" in notes[0] and str(judged_apart) in notes[0]
    code, _, err = run_main(capsys, *_args(checkpoints, tmp_path / "f2", "--methods", "hold",
                                           "--from-run", str(run), "--length", "30"))  # fmt: skip
    assert code == 2 and "is not one of them" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--methods", "dpf,holdd"], "unknown --methods holdd"),
        (["--methods", "hold", "--generator", "no-such-gen"], "no-such-gen"),
        (["--methods", "hold", "--checkpoint", "mine=x.pt"], "--checkpoint mine"),
        (["--methods", "hold", "--batches", "1,x"], "--batches"),
        (["--methods", "transformer", "--length", "40"], "at most 32 rows"),
        (["--methods", "hold", "--policy", "sinus"], "unknown torque policy"),
        (["--methods", "hold", "--seeds", "0,0"], "must be distinct"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(checkpoints, tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    code, _, err = run_main(capsys, *_args(checkpoints, out), *extra)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("hamcheck: error: ") and message in err, err
    assert not (out / "frontier.json").exists()


def test_a_missing_checkpoint_is_named(tmp_path, capsys):
    code, _, err = run_main(capsys, "bench", "frontier", "--methods", "dpf+snis", "--quiet",
                            "--out", str(tmp_path / "o"))  # fmt: skip
    assert code == 2 and "needs a dpf checkpoint" in err and "--checkpoint dpf=PATH" in err, err
