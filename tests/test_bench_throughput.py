"""Throughput fields of ``hamcheck bench latency``: trajectories/s, FLOPs, the matmul reference.

Tiny architectures and cells, so this takes seconds. No wall-clock threshold is asserted: only
that the figures exist, are finite and positive, and that the FLOP counts (deterministic for a
shape) match closed forms.
"""

from __future__ import annotations

import json
import math
from functools import partial

import pytest
import torch
from click.testing import CliRunner

from hamcheck.bench.latency import METHODS, _build, run
from hamcheck.bench.timing import FLOP_COUNTER, count_flops, matmul_flops, matmul_reference

torch.set_num_threads(1)

NEW_ROW_FIELDS = ("trajectories_per_s", "flops", "flop_per_s", "fraction_of_matmul")
OLD_ROW_FIELDS = ("method", "length", "batch", "seconds", "ms_per_trajectory", "peak_rss_gib")


def _finite_positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.fixture(scope="module")
def tiny_run():
    return run(
        batches=(1, 2), lengths=(6,), preset="tiny", hnn_preset="tiny", progress=False,
        matmul_n=64,
    )  # fmt: skip


@pytest.fixture(scope="module")
def tiny_built():
    return _build("tiny", "tiny", 2, 4, "cpu")


def test_every_cell_has_finite_positive_throughput(tiny_run):
    rows = tiny_run["rows"]
    assert {r["method"] for r in rows} == set(METHODS)
    ref = tiny_run["matmul_reference"]
    for r in rows:
        assert all(k in r for k in OLD_ROW_FIELDS), r  # nothing removed
        for key in NEW_ROW_FIELDS:
            assert _finite_positive(r[key]), (r["method"], r["batch"], key, r[key])
        assert isinstance(r["flops"], int)
        assert r["trajectories_per_s"] == pytest.approx(r["batch"] / r["seconds"])
        assert r["flop_per_s"] == pytest.approx(r["flops"] / r["seconds"])
        assert r["fraction_of_matmul"] == pytest.approx(r["flop_per_s"] / ref["flop_per_s"])
    # The existing top-level fields stay.
    for key in ("benchmark", "preset", "torch_threads", "machine", "snis_vs_rollout"):
        assert key in tiny_run
    assert tiny_run["flop_counter"] == FLOP_COUNTER
    assert "elementwise ops not counted" in tiny_run["flop_counter"]


def test_matmul_reference_is_measured_in_the_run_at_the_same_threads(tiny_run):
    ref = tiny_run["matmul_reference"]
    assert ref["n"] == 64 and ref["dtype"] == "float32"
    assert ref["threads"] == tiny_run["torch_threads"] == torch.get_num_threads()
    assert ref["flops"] == 2 * 64**3
    for key in ("seconds", "flop_per_s", "flop_per_s_before", "flop_per_s_after"):
        assert _finite_positive(ref[key]), key
    assert ref["flop_per_s"] == max(ref["flop_per_s_before"], ref["flop_per_s_after"])


def test_flops_can_be_skipped():
    res = run(
        batches=(1,), lengths=(6,), methods=("hnn-rollout",), preset="tiny", hnn_preset="tiny",
        progress=False, flops=False, matmul_n=16,
    )  # fmt: skip
    (row,) = res["rows"]
    assert _finite_positive(row["trajectories_per_s"])
    assert row["flops"] is None and row["flop_per_s"] is None and row["fraction_of_matmul"] is None
    assert res["flop_counter"] is None and _finite_positive(res["matmul_reference"]["flop_per_s"])


@pytest.mark.parametrize("method", METHODS)
def test_flops_are_exactly_linear_in_the_batch(tiny_built, method):
    """What lets the benchmark count each (method, length) once at batch 1 and scale it."""
    count = {b: count_flops(partial(tiny_built["call"], method, b, 6)) for b in (1, 3)}
    assert count[1] > 0
    assert count[3] == 3 * count[1]
    assert count_flops(partial(tiny_built["call"], method, 1, 6)) == count[1]  # deterministic


def test_guided_counts_include_the_energy_and_its_backward(tiny_built):
    count = {
        m: count_flops(partial(tiny_built["call"], m, 2, 6))
        for m in ("dpf-none", "dpf-gradient", "dpf-snis")
    }
    assert count["dpf-none"] < count["dpf-gradient"]
    assert count["dpf-none"] < count["dpf-snis"]


def test_matmul_flops_closed_form():
    assert matmul_flops(8) == 2 * 8**3 == 1024
    a, b = torch.randn(8, 8), torch.randn(8, 8)
    assert count_flops(lambda: torch.mm(a, b)) == matmul_flops(8)  # the counter agrees
    ref = matmul_reference(16, repeat=2, warmup=1)
    assert ref["n"] == 16 and ref["flops"] == 2 * 16**3
    assert ref["threads"] == torch.get_num_threads()
    assert _finite_positive(ref["flop_per_s"])
    assert ref["flop_per_s"] == pytest.approx(ref["flops"] / ref["seconds"])


def test_linear_forward_counts_2_batch_in_out():
    lin = torch.nn.Linear(5, 7)
    x = torch.randn(3, 5)
    assert count_flops(lambda: lin(x)) == 2 * 3 * 5 * 7
    with torch.no_grad():
        assert count_flops(lambda: lin(x)) == 2 * 3 * 5 * 7


def test_counter_survives_autograd_grad_and_no_grad_parameter_views():
    """The two cases where a plain FlopCounterMode's module tracker raises (the guidance's
    autograd.grad, the DPF's latents expanded under no_grad); counts stay the closed form."""
    lin = torch.nn.Linear(5, 7)
    x = torch.randn(3, 5, requires_grad=True)
    # Forward 2·B·in·out plus the input gradient (another 2·B·in·out); the weight gradient
    # is not asked for, so autograd does not compute it.
    grad = partial(torch.autograd.grad, inputs=x)
    assert count_flops(lambda: grad(lin(x).sum())) == 2 * (2 * 3 * 5 * 7)

    class Latents(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.latents = torch.nn.Parameter(torch.randn(4, 5))
            self.lin = lin

        def forward(self, b: int) -> torch.Tensor:
            return self.lin(self.latents.expand(b, -1, -1))

    with torch.no_grad():
        assert count_flops(lambda: Latents()(2)) == 2 * (2 * 4) * 5 * 7


def test_cli_shows_and_prints_the_new_fields():
    from hamcheck.cli.bench import bench

    args = ["latency", "--preset", "tiny", "--hnn-preset", "tiny", "--batches", "1",
            "--lengths", "6", "--methods", "dpf-none,hnn-rollout", "--threads", "1",
            "--matmul-n", "32"]  # fmt: skip
    text = CliRunner().invoke(bench, args, catch_exceptions=False)
    assert text.exit_code == 0, text.output
    assert "traj/s" in text.output and "GFLOP/s" in text.output and "of matmul" in text.output
    assert "matmul n=32 threads=1" in text.output
    res = CliRunner().invoke(bench, [*args, "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["matmul_reference"]["n"] == 32 and data["matmul_reference"]["threads"] == 1
    assert all(_finite_positive(r["fraction_of_matmul"]) for r in data["rows"])


def test_cpu_attention_is_counted_like_its_two_matmuls():
    """torch's registry has no formula for the CPU flash-attention op SDPA uses on CPU; the
    counter's own SDPA formula is added, and agrees with an explicit q kᵀ, softmax, @ v."""
    gen = torch.Generator().manual_seed(0)
    q = torch.randn(2, 4, 10, 16, generator=gen)
    k = torch.randn(2, 4, 7, 16, generator=gen)
    v = torch.randn(2, 4, 7, 8, generator=gen)
    sdpa = torch.nn.functional.scaled_dot_product_attention
    explicit = count_flops(lambda: torch.softmax(q @ k.transpose(-1, -2) / 4, -1) @ v)
    assert explicit == 2 * 2 * 4 * 10 * 7 * (16 + 8)
    assert count_flops(lambda: sdpa(q, k, v)) == explicit
    leaf = q.clone().requires_grad_(True)
    assert count_flops(lambda: torch.autograd.grad(sdpa(leaf, k, v).sum(), leaf)) > explicit
