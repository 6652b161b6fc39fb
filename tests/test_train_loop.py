"""The one training skeleton (hamcheck.train.loop) under both loops: Ctrl-C leaves a
checkpoint of the last finished unit that ``resume`` continues to the uninterrupted result,
both loops write the same record fields, and records with the earlier field names load
under the current ones."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

import hamcheck
import hamcheck.train.hnn as hnn_train
from diffusion_helpers import oscillator_data
from hamcheck.nn.checkpoint import load_checkpoint, save_checkpoint
from hamcheck.train.diffusion_presets import DPF_PRESETS
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.train.hnn import train_hnn
from hamcheck.train.loop import TRAINING_FIELDS, TrainingInterrupted
from hamcheck.train.presets import get_preset
from hnn_systems import Oscillator, simulate

ARM = SimpleNamespace(name="oscillator", sha256="0" * 64)


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every test here at one torch thread (conftest.one_torch_thread)."""


@pytest.fixture(scope="module")
def osc():
    return simulate(Oscillator(dof=2), n=24, length=120, dt=5e-3, seed=0)


def _same_tensors(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_ctrl_c_half_way_through_an_hnn_epoch_saves_the_last_finished_one(
    osc, tmp_path, monkeypatch
):
    """Checkpoints every 3 epochs, Ctrl-C in the middle of the third: the file holds epoch 2
    (the loop's copy, not the half-trained weights) and resuming gives the straight run."""
    preset = get_preset("hnn", "tiny", epochs=4)
    straight = train_hnn(osc, preset, seed=1, arm=ARM, out=tmp_path / "straight.pt")
    per_epoch = straight.config["training"]["steps_per_epoch"]
    assert per_epoch >= 2
    out = tmp_path / "hnn.pt"
    real, calls = hnn_train._optimiser_step, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2 * per_epoch + per_epoch // 2 + 1:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(hnn_train, "_optimiser_step", interrupted)
        with pytest.raises(TrainingInterrupted) as stop:
            train_hnn(osc, preset, seed=1, arm=ARM, out=out, checkpoint_every=3, command="A")
    assert str(stop.value) == (
        f"checkpoint {out} saved at epoch 2 of 4; rerun the same command with --resume to "
        "continue it"
    )
    training = load_checkpoint(out).config["training"]
    assert training["epochs_done"] == 2 and training["step"] == 2 * per_epoch
    assert len(training["history"]) == 2 and training["commands"] == ["A"]
    resumed = train_hnn(osc, preset, seed=1, arm=ARM, out=out, resume=True, command="B")
    _same_tensors(resumed.model.state_dict(), straight.model.state_dict())
    assert resumed.config["training"]["history"] == straight.config["training"]["history"]
    assert resumed.config["training"]["commands"] == ["A", "B"]


def test_ctrl_c_in_a_diffusion_step_callback_saves_that_step(tmp_path):
    """Ctrl-C from ``on_step`` after step 3 (the preset checkpoints every 10): the checkpoint
    holds step 3, and resuming ends where the straight run ends, tensor for tensor."""
    data, preset = oscillator_data(), DPF_PRESETS["tiny"]
    straight = train_diffusion(data, preset, tmp_path / "straight.pt", steps=6, progress=False)
    out = tmp_path / "dpf.pt"

    def stop_after_3(step, ema):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted, match=f"checkpoint {out} saved at step 3 of 6"):
        train_diffusion(data, preset, out, steps=6, progress=False, on_step=stop_after_3)
    assert load_checkpoint(out).config["training"]["step"] == 3
    resumed = train_diffusion(data, preset, out, steps=6, resume=True, progress=False)
    assert resumed.losses == straight.losses
    _same_tensors(load_checkpoint(out).tensors, load_checkpoint(tmp_path / "straight.pt").tensors)


def test_ctrl_c_in_the_first_step_saves_nothing(tmp_path, monkeypatch):
    import hamcheck.train.diffusion_training as diffusion_train

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(diffusion_train, "diffusion_loss", interrupted)
    out = tmp_path / "dpf.pt"
    with pytest.raises(TrainingInterrupted, match="no step finished, nothing was saved"):
        train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], out, steps=4, progress=False)
    assert not out.exists()


def test_both_loops_write_the_same_record_fields(osc, tmp_path):
    hnn = train_hnn(osc, get_preset("hnn", "tiny", epochs=1), arm=ARM, out=tmp_path / "h.pt",
                    command="hamcheck train hnn X", flops=False)  # fmt: skip
    dpf = train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], tmp_path / "d.pt", steps=2,
                          arm=ARM, progress=False, command="hamcheck train dpf X",
                          flops=False)  # fmt: skip
    records = [load_checkpoint(tmp_path / name).config for name in ("h.pt", "d.pt")]
    for cfg, command in zip(records, ("hamcheck train hnn X", "hamcheck train dpf X"), strict=True):
        assert cfg["versions"] == {"hamcheck": hamcheck.__version__, "torch": torch.__version__}
        assert "hamcheck_version" not in cfg and "command" not in cfg["training"]
        assert set(TRAINING_FIELDS) <= set(cfg["training"])
        assert cfg["training"]["commands"] == [command] and cfg["training"]["seed"] == 0
        assert cfg["arm"] == {"name": "oscillator", "sha256": "0" * 64, "dof": 2}
    shared = {"arm", "data", "kind", "normalisation", "preset", "training", "versions"}
    assert shared <= set(records[0]) & set(records[1])
    assert records[0]["training"]["step"] == hnn.config["training"]["steps_per_epoch"]
    assert records[1]["training"]["step"] == dpf.config["training"]["step"] == 2


def test_records_with_the_earlier_field_names_load_and_resume(osc, tmp_path):
    """An HNN record's ``training.command`` and a diffusion record's ``hamcheck_version``
    read as ``training.commands`` and ``versions``; a resumed run keeps the old command."""
    path = tmp_path / "hnn.pt"
    preset = get_preset("hnn", "tiny", epochs=2)
    train_hnn(osc, preset, arm=ARM, out=path, stop_after=1, command="first", flops=False)
    ckpt = load_checkpoint(path)
    cfg = dict(ckpt.config)
    training = dict(cfg["training"])
    training["command"] = training.pop("commands")[0]
    cfg["training"] = training
    save_checkpoint(path, "hnn", cfg, ckpt.tensors, ckpt.optimizer)
    assert load_checkpoint(path).config["training"]["commands"] == ["first"]
    resumed = train_hnn(osc, preset, arm=ARM, out=path, resume=True, command="second", flops=False)
    assert resumed.config["training"]["commands"] == ["first", "second"]

    path = tmp_path / "dpf.pt"
    train_diffusion(oscillator_data(), DPF_PRESETS["tiny"], path, steps=2, progress=False,
                    flops=False)  # fmt: skip
    ckpt = load_checkpoint(path)
    cfg = {k: v for k, v in ckpt.config.items() if k != "versions"} | {"hamcheck_version": "0.1.0"}
    save_checkpoint(path, "dpf", cfg, ckpt.tensors, ckpt.optimizer)
    upgraded = load_checkpoint(path).config
    assert upgraded["versions"] == {"hamcheck": "0.1.0"} and "hamcheck_version" not in upgraded
