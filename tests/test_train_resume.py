"""``hamcheck train ... --resume``: a total below what the checkpoint reached is refused (equal
is a no-op that succeeds)."""

from __future__ import annotations

import pytest
import torch

import hamcheck.data
from conftest import run_main
from hamcheck.nn.checkpoint import load_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("resume") / "train.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "sinusoidal", n=6, length=40, seed=0), path)
    return path


def _diffusion(kind, data, out):
    return ["train", kind, "--data", data, "--out", out, "--preset", "tiny", "--batch-size", "4",
            "--no-progress", "--threads", "1"]  # fmt: skip


def _hnn(data, out):
    return ["train", "hnn", "--data", data, "--out", out, "--preset", "tiny", "--no-oracle",
            "--no-progress"]  # fmt: skip


@pytest.mark.parametrize("kind", ["dpf", "transformer"])
def test_resume_to_fewer_steps_is_refused_and_equal_steps_succeed(
    capsys, data_file, tmp_path, kind
):
    out = tmp_path / f"{kind}.pt"
    args = _diffusion(kind, data_file, out)
    assert run_main(capsys, *args, "--steps", "4")[0] == 0
    before = out.read_bytes()
    code, stdout, err = run_main(capsys, *args, "--steps", "2", "--resume")
    assert code == 2 and stdout == "" and err.count("\n") == 1, err
    assert f"{out} is at step 4; --steps 2 would end before it: --steps must be at least 4" in err
    assert out.read_bytes() == before
    code, stdout, err = run_main(capsys, *args, "--steps", "4", "--resume")  # a finished run
    assert code == 0, err
    assert "4 steps" in stdout and load_checkpoint(out).config["training"]["step"] == 4


def test_hnn_resume_to_fewer_epochs_is_refused_and_equal_epochs_succeed(
    capsys, data_file, tmp_path
):
    out = tmp_path / "hnn.pt"
    args = _hnn(data_file, out)
    assert run_main(capsys, *args, "--epochs", "2")[0] == 0
    before = out.read_bytes()
    code, stdout, err = run_main(capsys, *args, "--epochs", "1", "--resume")
    assert code == 2 and stdout == "" and err.count("\n") == 1, err
    assert (
        f"{out} is at epoch 2; --epochs 1 would end before it: --epochs must be at least 2" in err
    )
    assert out.read_bytes() == before
    code, _, err = run_main(capsys, *args, "--epochs", "2", "--resume")
    assert code == 0, err
    training = load_checkpoint(out).config["training"]
    assert training["epochs_done"] == training["epochs_total"] == 2
