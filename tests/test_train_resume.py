"""``hamcheck train ... --resume``: a total below what the checkpoint reached is refused (equal
is a no-op that succeeds), and Ctrl-C says what was saved and how to continue."""

from __future__ import annotations

import pytest
import torch

import hamcheck.train.diffusion_training as diffusion_train
import hamcheck.train.hnn as hnn_train
from conftest import run_main
from hamcheck.nn.checkpoint import load_checkpoint

torch.set_num_threads(1)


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


def _interrupt_on_call(monkeypatch, module, name, call):
    real, calls = getattr(module, name), []

    def wrapped(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, wrapped)


def test_ctrl_c_in_diffusion_training_says_what_was_saved(capsys, monkeypatch, data_file, tmp_path):
    out, whole = tmp_path / "dpf.pt", tmp_path / "whole.pt"
    assert run_main(capsys, *_diffusion("dpf", data_file, whole), "--steps", "6")[0] == 0
    args = _diffusion("dpf", data_file, out)
    with monkeypatch.context() as m:
        _interrupt_on_call(m, diffusion_train, "diffusion_loss", 3)  # during the third step
        code, _, err = run_main(capsys, *args, "--steps", "6")
    assert code == 130
    assert err.strip().splitlines()[-1] == (
        f"hamcheck: interrupted; checkpoint {out} saved at step 2 of 6; rerun the same command "
        "with --resume to continue it"
    )
    assert load_checkpoint(out).config["training"]["step"] == 2
    code, stdout, err = run_main(capsys, *args, "--steps", "6", "--resume")
    assert code == 0 and "6 steps" in stdout, err
    resumed, uninterrupted = load_checkpoint(out).tensors, load_checkpoint(whole).tensors
    assert all(torch.equal(resumed[k], uninterrupted[k]) for k in uninterrupted)


def test_ctrl_c_in_hnn_training_says_what_was_saved(capsys, monkeypatch, data_file, tmp_path):
    out = tmp_path / "hnn.pt"
    args = _hnn(data_file, out)
    with monkeypatch.context() as m:
        _interrupt_on_call(m, hnn_train, "_evaluate", 1)  # the end of the first epoch
        code, _, err = run_main(capsys, *args, "--epochs", "3")
    assert code == 130 and not out.exists()
    assert err.strip().splitlines()[-1] == (
        f"hamcheck: interrupted; no epoch finished, nothing was saved to {out}; rerun the same "
        "command to start over"
    )
    with monkeypatch.context() as m:
        _interrupt_on_call(m, hnn_train, "_evaluate", 2)
        code, _, err = run_main(capsys, *args, "--epochs", "3")
    assert code == 130
    assert err.strip().splitlines()[-1] == (
        f"hamcheck: interrupted; checkpoint {out} saved at epoch 1 of 3; rerun the same command "
        "with --resume to continue it"
    )
    assert load_checkpoint(out).config["training"]["epochs_done"] == 1
    code, _, err = run_main(capsys, *args, "--epochs", "3", "--resume")
    assert code == 0, err
    assert load_checkpoint(out).config["training"]["epochs_done"] == 3
