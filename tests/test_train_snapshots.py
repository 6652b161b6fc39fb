"""Checkpoints saved along one diffusion training run (``--save-at``): each holds the state
of its step (checked against the EMA weights seen at that step and against resuming from it)."""

from __future__ import annotations

import shutil

import pytest
import torch

import hamcheck.data
from conftest import run_main
from hamcheck.errors import InputError
from hamcheck.generators.dpf import DPF
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.train.diffusion_presets import diffusion_preset
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.train.loss_log import loss_path, read_loss_csv
from hamcheck.train.snapshots import parse_save_at, snapshot_path

torch.set_num_threads(1)
STEPS = 6


@pytest.fixture(scope="module")
def traj():
    return hamcheck.data.simulate("2dof", "sinusoidal", n=6, length=40, seed=0)


def _train(traj, out, **kwargs):
    kwargs = {"steps": STEPS, "batch_size": 4, "arm": "2dof", "progress": False, "flops": False,
              "matmul_reference": False} | kwargs  # fmt: skip
    return train_diffusion(traj, diffusion_preset("dpf", "tiny"), out, **kwargs)


def _ema(tensors):
    return {k[4:]: v for k, v in tensors.items() if k.startswith("ema.")}


def test_each_snapshot_holds_the_ema_weights_of_its_step(traj, tmp_path):
    seen = {}  # the EMA weights after each step, as the training loop holds them

    def on_step(step, ema):
        seen[step] = {k: v.clone() for k, v in ema.state_dict().items()}

    out = tmp_path / "dpf.pt"
    _train(traj, out, save_at=(2, 4), on_step=on_step)
    for step in (2, 4):
        ckpt = load_checkpoint(snapshot_path(out, step), kind="dpf")
        assert ckpt.config["training"]["step"] == step
        saved = _ema(ckpt.tensors)
        assert saved.keys() == seen[step].keys()
        assert all(torch.equal(saved[k], seen[step][k]) for k in saved)
        assert any(not torch.equal(saved[k], seen[STEPS][k]) for k in saved)  # not the last one
    assert not snapshot_path(out, 1).exists() and not snapshot_path(out, 3).exists()
    final = load_checkpoint(out).config["training"]
    assert final["snapshots"] == ["dpf.step2.pt", "dpf.step4.pt"]
    curve = read_loss_csv(loss_path(snapshot_path(out, 2)))  # its training curve, to its step
    assert [row[0] for row in curve] == [1, 2]


def test_a_snapshot_resumes_to_the_same_final_model(traj, tmp_path):
    """A snapshot is a whole checkpoint: continued with --resume it ends where the run did."""
    whole = tmp_path / "whole.pt"
    _train(traj, whole, save_at=(3,))
    cont = tmp_path / "cont.pt"
    shutil.copy(snapshot_path(whole, 3), cont)
    _train(traj, cont, resume=True)
    a, b = load_checkpoint(whole).tensors, load_checkpoint(cont).tensors
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_saving_snapshots_leaves_the_final_model_as_it_was(traj, tmp_path):
    """The study trains its base models with --save-at: the snapshots must not change the
    model the run ends with (no extra random draw, no reordered step)."""
    plain, saved = tmp_path / "plain.pt", tmp_path / "saved.pt"
    _train(traj, plain)
    _train(traj, saved, save_at=(2, 5))
    a, b = load_checkpoint(plain).tensors, load_checkpoint(saved).tensors
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_snapshot_samples_like_any_checkpoint(traj, tmp_path):
    from hamcheck.types import SampleRequest

    out = tmp_path / "dpf.pt"
    _train(traj, out, save_at=(2,))
    gen = DPF.load("2dof", snapshot_path(out, 2))
    request = SampleRequest(arm=None, q0=traj.q[:2, 0], p0=traj.p[:2, 0], tau=traj.tau[:2, :10],
                            dt=traj.dt, seed=0)  # fmt: skip
    sample = gen.sample(request, None)
    assert sample.q.shape == (2, 10, 2) and torch.equal(
        torch.as_tensor(sample.q[:, 0]), torch.as_tensor(traj.q[:2, 0])
    )


@pytest.mark.parametrize(
    "text, total, steps",
    [("2,4", 6, (2, 4)), ("4, 2,2", 6, (2, 4)), ("1%,10%,50%", 1000, (10, 100, 500)),
     ("1%", 20, (1,)), ("", 6, ()), (None, 6, ())],
)  # fmt: skip
def test_save_at_reads_steps_and_percentages(text, total, steps):
    assert parse_save_at(text, total) == steps


@pytest.mark.parametrize(
    "text", ["0", "6", "100%", "150%", "-1", "abc", "2;4", "10%%", "nan%", "inf%"]
)
def test_save_at_refuses_what_is_not_a_step_before_the_last(text):
    with pytest.raises(InputError, match="--save-at"):
        parse_save_at(text, 6)


def test_snapshot_path_sits_beside_the_checkpoint(tmp_path):
    assert snapshot_path(tmp_path / "m" / "dpf.pt", 500) == tmp_path / "m" / "dpf.step500.pt"


def _cli_args(data, out, *extra):
    return ["train", "dpf", "--data", data, "--out", out, "--preset", "tiny", "--batch-size", "4",
            "--steps", str(STEPS), "--no-progress", "--threads", "1", "--no-flops", *extra]  # fmt: skip


def test_the_command_writes_snapshots_and_refuses_to_replace_one(traj, tmp_path, capsys):
    data = tmp_path / "train.h5"
    hamcheck.data.save(traj, data)
    out = tmp_path / "dpf.pt"
    code, stdout, err = run_main(capsys, *_cli_args(data, out, "--save-at", "2,50%"))
    assert code == 0, err
    assert "snapshots along the run (steps 2, 3): dpf.step2.pt, dpf.step3.pt" in stdout
    assert load_checkpoint(snapshot_path(out, 3)).config["training"]["step"] == 3
    # A new run into another --out whose snapshot name exists is refused before any work.
    other = tmp_path / "other.pt"
    snapshot_path(other, 2).write_bytes(b"mine")
    code, _, err = run_main(capsys, *_cli_args(data, other, "--save-at", "2"))
    assert code == 2 and "already exists; pass --overwrite" in err
    assert snapshot_path(other, 2).read_bytes() == b"mine" and not other.exists()
    code, _, err = run_main(capsys, *_cli_args(data, tmp_path / "x.pt", "--save-at", "6"))
    assert code == 2 and "outside 1 .. 5" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.pt").exists()
