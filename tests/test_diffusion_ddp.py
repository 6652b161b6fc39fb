"""DistributedDataParallel training: 2 CPU processes with gloo through torchrun; the process
group's set-up and take-down (CUDA's through stand-ins: there is no GPU here)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
import torch.distributed as dist

from diffusion_helpers import oscillator_data
from hamcheck.errors import InputError
from hamcheck.train.diffusion_presets import DPF_PRESETS
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.train.distributed import process_group

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"

SCRIPT = textwrap.dedent(
    """
    import os, sys
    import torch
    import torch.distributed as dist
    torch.set_num_threads(1)
    from diffusion_helpers import oscillator_data
    from hamcheck.train.diffusion_training import train_diffusion
    from hamcheck.train.diffusion_presets import DPF_PRESETS
    out = sys.argv[1]
    result = train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], os.path.join(out, "ddp.pt"),
                             steps=3, batch_size=8, progress=False)
    assert not dist.is_initialized(), "train_diffusion left its process group up"
    assert result.config["training"]["device"] == "cpu"
    rank = int(os.environ["RANK"])
    torch.save(result.model.state_dict(), os.path.join(out, f"rank{rank}.pt"))
    """
)


@pytest.mark.slow
def test_two_gloo_ranks_hold_equal_weights(tmp_path):
    script = tmp_path / "ddp_train.py"
    script.write_text(SCRIPT)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), str(TESTS)]),
        "OMP_NUM_THREADS": "1",
    }
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(script), str(tmp_path)]  # fmt: skip
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    rank0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    rank1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    for name, value in rank0.items():
        assert torch.equal(value, rank1[name]), name
    assert (tmp_path / "ddp.pt").exists()
    # Gradients were averaged: rank 0 alone (same seed, its 4 trajectories) ends elsewhere.
    torch.set_num_threads(1)
    alone = train_diffusion(
        oscillator_data(), DPF_PRESETS["tiny"], steps=3, batch_size=4, progress=False
    ).model.state_dict()
    assert any(not torch.equal(alone[n], rank0[n]) for n in rank0 if n.startswith("net."))


@pytest.fixture
def stand_ins(monkeypatch):
    """torchrun's environment for local rank 1 of 2, and torch.distributed and CUDA calls that
    only record themselves."""
    calls, up = [], []
    env = {"WORLD_SIZE": "2", "LOCAL_WORLD_SIZE": "2", "RANK": "1", "LOCAL_RANK": "1"}
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    monkeypatch.setattr(torch.cuda, "set_device", lambda d: calls.append(f"set_device {d}"))
    monkeypatch.setattr(dist, "is_initialized", lambda: bool(up))
    monkeypatch.setattr(
        dist, "init_process_group", lambda backend: (calls.append(f"init {backend}"), up.append(1))
    )
    monkeypatch.setattr(dist, "get_rank", lambda: 1)
    monkeypatch.setattr(dist, "get_world_size", lambda: 2)
    monkeypatch.setattr(dist, "destroy_process_group", lambda: calls.append("destroy"))
    monkeypatch.setattr(
        dist.distributed_c10d, "_abort_process_group", lambda: calls.append("abort"), raising=False
    )
    return calls, up


def test_a_cuda_rank_pins_its_gpu_and_takes_its_group_down(stand_ins):
    calls, up = stand_ins
    with process_group("cuda:1") as (rank, world):
        assert (rank, world) == (1, 2) and calls == ["set_device cuda:1", "init nccl"]
    assert calls[-1] == "destroy"
    up.clear()
    with pytest.raises(KeyboardInterrupt), process_group("cpu"):
        raise KeyboardInterrupt  # other ranks may be inside a collective: abort, not destroy
    assert calls[-2:] == ["init gloo", "abort"]


def test_a_group_the_caller_initialised_stays_up(stand_ins):
    calls, up = stand_ins
    up.append(1)
    with process_group("cpu"):
        pass
    with pytest.raises(RuntimeError), process_group("cpu"):
        raise RuntimeError
    assert calls == []


def test_a_shared_gpu_is_refused_before_the_group_is_initialised(stand_ins, monkeypatch):
    calls, _ = stand_ins
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    with pytest.raises(InputError, match="would put all 2 processes of this node on one GPU"):
        train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], steps=1, device="cuda:0")
    assert calls == []
