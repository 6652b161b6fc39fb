"""``train dpf`` / ``train transformer`` commands on a small simulated 2dof dataset."""

from __future__ import annotations

import json
import sys

import click
import numpy as np
import pytest
import torch
from click.testing import CliRunner

import hamcheck.data
from hamcheck.cli.train_diffusion import register
from hamcheck.files import data_sha256
from hamcheck.generators.dpf import DPF
from hamcheck.generators.transformer import TransformerDiffusion
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.types import SampleRequest

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    traj = hamcheck.data.simulate("2dof", "sinusoidal", n=6, length=40, seed=0)
    path = tmp_path_factory.mktemp("cli") / "train.h5"
    hamcheck.data.save(traj, path)
    return path, traj


def _group() -> click.Group:
    group = click.Group("train")
    register(group)
    return group


@pytest.mark.parametrize("kind, cls", [("dpf", DPF), ("transformer", TransformerDiffusion)])
def test_train_command_writes_a_loadable_checkpoint(data_file, tmp_path, kind, cls, monkeypatch):
    path, traj = data_file
    out = tmp_path / f"{kind}.pt"
    args = [kind, "--data", str(path), "--out", str(out), "--preset", "tiny", "--batch-size", "4",
            "--no-progress", "--threads", "1"]  # fmt: skip
    # The command line a checkpoint records is sys.argv (CliRunner does not set it).
    monkeypatch.setattr(sys, "argv", ["hamcheck", "train", *args, "--steps", "6"])
    result = CliRunner().invoke(_group(), [*args, "--steps", "6"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.output and "6 steps" in result.output
    # The last line's throughput: steps/s, trajectories/s, FLOP/s and the matmul share.
    assert " steps/s, " in result.output and " trajectories/s, " in result.output
    assert " GFLOP/s (" in result.output and "% of matmul)" in result.output
    throughput = json.loads(out.with_name(f"{kind}.train.json").read_text())["throughput"]
    assert throughput["steps"] == 6 and throughput["samples_per_step"] == 4
    assert throughput["flop_per_s"] > 0 and throughput["fraction_of_matmul"] > 0
    gen = cls.load("2dof", out)  # the arm came from the data file
    request = SampleRequest(
        arm=None, q0=traj.q[:2, 0], p0=traj.p[:2, 0], tau=traj.tau[:2, :20], dt=traj.dt, seed=0
    )
    sample = gen.sample(request, None)
    assert np.array_equal(sample.q[:, 0], traj.q[:2, 0])
    monkeypatch.setattr(sys, "argv", ["hamcheck", "train", *args, "--steps", "8", "--resume"])
    resumed = CliRunner().invoke(_group(), [*args, "--steps", "8", "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert "8 steps" in resumed.output
    # The training record beside it: both commands, the data's identity, the time.
    record = json.loads(out.with_name(f"{kind}.train.json").read_text())
    assert record["steps"] == 8 and len(record["commands"]) == 2
    assert record["train_command"].startswith(f"hamcheck train {kind} --data")
    assert "--resume" in record["commands"][1] and record["train_seconds"] > 0
    assert record["data"] == {"arm": "2dof", "policy": "sinusoidal", "seed": 0,
                              "integrator": "rk4", "n": 6, "length": 40}  # fmt: skip
    # ... and its first trajectories' hash, which a provenance check re-simulates alone
    assert record["data_head"] == {"n": 6, "sha256": data_sha256(traj)}  # 6 < 50: all of it
    # The throughput is the resumed call's own: its 2 steps, in the checkpoint and the record.
    assert record["throughput"]["steps"] == 2
    assert load_checkpoint(out).config["training"]["throughput"]["steps"] == 2


def test_train_command_refuses_an_arm_of_another_dof(data_file, tmp_path):
    path, _ = data_file
    args = ["dpf", "--data", str(path), "--out", str(tmp_path / "x.pt"), "--arm", "3dof"]
    result = CliRunner().invoke(_group(), args)
    assert "3dof" in str(result.exception) and not (tmp_path / "x.pt").exists()
