"""Training throughput: the FLOPs a training run reports equal independent counts, the report
leaves the training bit-identical, and ``hamcheck bench train`` runs at tiny sizes with
consistent fields. No wall-clock threshold is asserted anywhere."""

from __future__ import annotations

import json
import math

import pytest
import torch
from click.testing import CliRunner

from hamcheck.bench.train import KINDS, _hnn_trajectories, synthetic
from hamcheck.bench.train import run as bench_run
from hamcheck.flops import FLOP_COUNTER, count_flops
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.nn.hnn import HNNArchitecture, SeparableHNN
from hamcheck.train.diffusion_presets import diffusion_preset
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.train.hnn import step_flops, train_hnn
from hamcheck.train.presets import get_preset
from hamcheck.train.throughput import StepLog, describe, summarise
from hnn_systems import Oscillator, simulate

RECORD_FIELDS = ("steps", "seconds", "steps_per_s", "samples_per_s", "samples_per_step",
                 "flops_per_step", "flop_per_s", "fraction_of_matmul", "flop_counter",
                 "matmul_reference", "torch_threads")  # fmt: skip


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every test here at one torch thread (conftest.one_torch_thread)."""


@pytest.fixture(scope="module")
def osc():
    return simulate(Oscillator(dof=2), n=8, length=60, dt=5e-3, seed=0)


@pytest.fixture(scope="module")
def arm_data():
    import hamcheck.data

    return hamcheck.data.simulate("2dof", "sinusoidal", n=6, length=40, seed=0)


def _finite_positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def _check_record(record: dict, samples_per_step: float | None = None) -> None:
    assert all(k in record for k in RECORD_FIELDS), record
    for key in ("steps_per_s", "samples_per_s", "flops_per_step", "flop_per_s"):
        assert _finite_positive(record[key]), (key, record[key])
    assert record["steps_per_s"] == pytest.approx(record["steps"] / record["seconds"])
    assert record["flop_per_s"] == pytest.approx(record["flops_per_step"] * record["steps_per_s"])
    ref = record["matmul_reference"]
    assert ref["dtype"] == "float32" and ref["threads"] == record["torch_threads"]
    assert record["fraction_of_matmul"] == pytest.approx(record["flop_per_s"] / ref["flop_per_s"])
    assert record["flop_counter"] == FLOP_COUNTER
    if samples_per_step is not None:
        assert record["samples_per_step"] == pytest.approx(samples_per_step)


def mlp_hnn_step_flops_per_state(dof: int, width: int, depth: int) -> int:
    """FLOPs of one HNN training step per state, by hand, for the "mlp" kinetic form.

    Each Linear layer (i -> o) costs 2·i·o per state for each matmul of its weight: the forward
    (1), the input gradient ∂H/∂x of the loss (1), and the loss's backward through both: the
    weight's gradient and the upstream gradient through the gradient's matmul (2), the
    weight's and the input's gradient through the forward (2): 12·i·o. The output layer (o = 1)
    costs 6·i·o: the loss sees ∂H only, not H's value, and H's upstream gradient is constant,
    so the backward needs neither its input gradient through the forward nor that through the
    gradient's matmul. K([p, q]) and V(q) are two such MLPs; AdamW, clipping and the
    activations are elementwise and not counted.
    """

    def mlp(n_in: int) -> int:
        hidden = [(n_in if i == 0 else width, width) for i in range(depth)]
        return sum(12 * i * o for i, o in hidden) + 6 * width * 1

    return mlp(2 * dof) + mlp(dof)


@pytest.mark.parametrize(("dof", "width", "depth", "batch"), [(2, 32, 2, 256), (3, 16, 3, 10)])
def test_hnn_step_flops_match_the_closed_form(dof, width, depth, batch):
    torch.manual_seed(0)
    model = SeparableHNN(HNNArchitecture(dof=dof, width=width, depth=depth))
    tensors = tuple(torch.randn(batch + 3, dof) for _ in range(4))
    preset = get_preset("hnn", "tiny", width=width, depth=depth)
    ones = torch.ones(dof)
    counted = step_flops(model, preset, tensors, ones, ones, batch)
    assert counted == batch * mlp_hnn_step_flops_per_state(dof, width, depth)


def test_hnn_training_reports_the_flops_of_its_steps(osc):
    preset = get_preset("hnn", "tiny", batch_size=64)
    res = train_hnn(osc, preset, seed=0, epochs=2)
    tr = res.config["training"]
    record = tr["throughput"]
    n_states = res.config["data"]["n_train_states"]
    assert record["epochs"] == 2 and record["steps"] == tr["step"] == 2 * tr["steps_per_epoch"]
    assert sum(res.steps.samples) == 2 * n_states  # every state of both epochs, once each
    per_state = mlp_hnn_step_flops_per_state(2, preset.width, preset.depth)
    assert sum(res.steps.flops) == 2 * n_states * per_state
    _check_record(record, n_states / tr["steps_per_epoch"])
    assert record["flops_per_step"] == pytest.approx(n_states * per_state / tr["steps_per_epoch"])
    assert _finite_positive(record["epochs_per_s"])
    assert record["epochs_per_s"] == pytest.approx(2 / record["epoch_seconds"])
    assert describe(record, "states").startswith(f"{record['epochs_per_s']:,.2f} epochs/s, ")


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_diffusion_training_flops_equal_counting_the_whole_run(arm_data, kind):
    """The per-shape accounting (a DPF step's N_q, and N_c linear) against the counter run over
    every step of a real training call. Without the velocity prior, whose fit is set-up
    outside the steps' record, the set-up counts nothing."""
    preset = diffusion_preset(kind, "tiny")
    kwargs = {"steps": 7, "batch_size": 4, "progress": False, "seed": 3, "velocity_prior_steps": 0}
    res = train_diffusion(arm_data, preset, **kwargs)
    whole = count_flops(lambda: train_diffusion(arm_data, preset, flops=False, **kwargs))
    assert len(res.steps.flops) == 7 and sum(res.steps.flops) == whole > 0
    record = res.config["training"]["throughput"]
    _check_record(record, 4)
    assert record["flops_per_step"] == pytest.approx(whole / 7)
    assert record["world_size"] == 1 and record["device"] == "cpu"
    if kind == "dpf":  # the tiny DPF's steps differ in N_q and N_c
        assert len(set(res.steps.flops)) > 1


def test_the_throughput_report_leaves_hnn_training_bit_identical(osc, tmp_path):
    preset = get_preset("hnn", "tiny", epochs=2)
    paths = {on: tmp_path / f"hnn-{on}.pt" for on in (True, False)}
    for on, out in paths.items():
        train_hnn(osc, preset, seed=1, out=out, flops=on, matmul_reference=on)
    a, b = (load_checkpoint(p) for p in paths.values())
    assert a.tensors.keys() == b.tensors.keys()
    assert all(torch.equal(a.tensors[k], b.tensors[k]) for k in a.tensors)
    assert a.config["training"]["history"] == b.config["training"]["history"]
    assert a.optimizer["state"].keys() == b.optimizer["state"].keys()
    for k, state in a.optimizer["state"].items():
        assert all(torch.equal(v, b.optimizer["state"][k][n]) for n, v in state.items())
    assert b.config["training"]["throughput"]["flops_per_step"] is None
    assert b.config["training"]["throughput"]["matmul_reference"] is None


def test_the_throughput_report_leaves_dpf_training_bit_identical(arm_data, tmp_path):
    preset = diffusion_preset("dpf", "tiny")
    outs = {on: tmp_path / f"dpf-{on}.pt" for on in (True, False)}
    losses = {}
    for on, out in outs.items():
        res = train_diffusion(arm_data, preset, out, steps=6, batch_size=4, progress=False,
                              flops=on, matmul_reference=on)  # fmt: skip
        losses[on] = res.losses
    a, b = (load_checkpoint(p) for p in outs.values())
    assert losses[True] == losses[False]
    assert all(torch.equal(a.tensors[k], b.tensors[k]) for k in a.tensors)
    assert a.config["training"]["throughput"]["flop_per_s"] > 0
    assert b.config["training"]["throughput"]["flop_per_s"] is None


def test_summarise_slices_and_empty_logs():
    log = StepLog()
    for s in (1.0, 0.5, 0.25, 0.25):
        log.add(s, 8)
    log.flops = [100, 200, 300, 400]
    ref = {"flop_per_s": 1000.0, "dtype": "float32", "threads": 1}
    r = summarise(log, ref, start=1, stop=3)
    assert r["steps"] == 2 and r["seconds"] == 0.75
    assert r["steps_per_s"] == pytest.approx(2 / 0.75)
    assert r["samples_per_s"] == pytest.approx(16 / 0.75)
    assert r["flops_per_step"] == 250 and r["flop_per_s"] == pytest.approx(500 / 0.75)
    assert r["fraction_of_matmul"] == pytest.approx(500 / 0.75 / 1000)
    empty = summarise(StepLog(), None)  # a resumed run that was already finished
    assert empty["steps"] == 0 and empty["steps_per_s"] is None and empty["flop_per_s"] is None
    assert describe(empty) == "no steps trained in this call"


def test_hnn_bench_data_fill_the_timed_steps_with_full_batches():
    preset = get_preset("hnn", "cpu")
    for timed in (1, 3, 22):
        n = _hnn_trajectories(preset, 1000, timed)
        n_val = min(n - 1, max(1, round(n * preset.val_fraction)))
        assert (n - n_val) * math.ceil(998 / preset.time_stride) >= timed * preset.batch_size
    traj = synthetic(3, 50, 2)
    assert traj.q.shape == traj.p.shape == traj.tau.shape == (3, 50, 2)


@pytest.fixture(scope="module")
def tiny_bench():
    return bench_run(preset="tiny", steps=3, warmup=1, length=48, threads=1, matmul_n=64,
                     progress=False)  # fmt: skip


def test_bench_train_fields_are_present_and_consistent(tiny_bench):
    res = tiny_bench
    assert [r["kind"] for r in res["rows"]] == list(KINDS)
    ref = res["matmul_reference"]
    assert ref["n"] == 64 and ref["threads"] == res["torch_threads"] == 1
    assert ref["flop_per_s"] == max(ref["flop_per_s_before"], ref["flop_per_s_after"])
    assert res["flop_counter"] == FLOP_COUNTER
    for key in ("machine", "load_average_1min_start", "load_average_1min_end"):
        assert key in res
    for r in res["rows"]:
        assert r["steps"] == 3 and r["warmup"] == 1 and r["preset"] == "tiny"
        for key in ("seconds", "steps_per_s", "samples_per_s", "flops_per_step", "flop_per_s",
                    "fraction_of_matmul", "parameters"):  # fmt: skip
            assert _finite_positive(r[key]), (r["kind"], key, r[key])
        assert r["steps_per_s"] == pytest.approx(r["steps"] / r["seconds"])
        assert r["samples_per_s"] == pytest.approx(r["samples_per_step"] * r["steps_per_s"])
        assert r["flop_per_s"] == pytest.approx(r["flops_per_step"] * r["steps_per_s"])
        assert r["fraction_of_matmul"] == pytest.approx(r["flop_per_s"] / ref["flop_per_s"])
        assert r["samples_per_step"] == r["batch_size"]  # the timed steps are full batches
    hnn = res["rows"][0]
    preset = get_preset("hnn", "tiny")
    assert hnn["samples"] == "states" and hnn["batch_size"] == preset.batch_size
    assert hnn["flops_per_step"] == preset.batch_size * mlp_hnn_step_flops_per_state(
        2, preset.width, preset.depth
    )


def test_bench_train_cli_without_flops():
    from hamcheck.cli.bench import bench

    args = ["train", "--kinds", "transformer", "--preset", "tiny", "--steps", "2", "--warmup",
            "0", "--length", "40", "--threads", "1", "--matmul-n", "32", "--no-flops", "--json"]  # fmt: skip
    out = CliRunner().invoke(bench, args, catch_exceptions=False)
    assert out.exit_code == 0, out.output
    res = json.loads(out.output)
    (row,) = res["rows"]
    assert row["kind"] == "transformer" and _finite_positive(row["steps_per_s"])
    assert row["flops_per_step"] is None and row["flop_per_s"] is None
    assert row["fraction_of_matmul"] is None and res["flop_counter"] is None
    bad = CliRunner().invoke(bench, ["train", "--kinds", "hnn,gan"])
    assert bad.exit_code != 0 and "gan" in str(bad.exception)
