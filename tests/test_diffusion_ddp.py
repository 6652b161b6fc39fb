"""DistributedDataParallel training: 2 CPU processes with gloo through torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from diffusion_helpers import oscillator_data
from hamcheck.train.diffusion import train_diffusion
from hamcheck.train.diffusion_presets import DPF_PRESETS

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"

SCRIPT = textwrap.dedent(
    """
    import os, sys
    import torch
    torch.set_num_threads(1)
    from diffusion_helpers import oscillator_data
    from hamcheck.train.diffusion import train_diffusion
    from hamcheck.train.diffusion_presets import DPF_PRESETS
    out = sys.argv[1]
    result = train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], os.path.join(out, "ddp.pt"),
                             steps=3, batch_size=8, progress=False)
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
