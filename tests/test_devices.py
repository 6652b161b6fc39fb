"""``--device``: an unknown or unavailable device is one line and exit 2 before any work, in
every command that takes one."""

from __future__ import annotations

import pytest
import torch

import hamcheck.data
from conftest import run_main
from hamcheck.devices import check_device
from hamcheck.errors import InputError


@pytest.fixture
def no_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.version, "cuda", None)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)


@pytest.fixture
def one_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("devices") / "train.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "sinusoidal", n=4, length=40, seed=0), path)
    return path


def test_cpu_is_always_available(no_gpu):
    assert check_device("cpu") == "cpu"


@pytest.mark.parametrize(
    "name, message",
    [
        ("cuda", "--device cuda is not available: this torch has no CUDA; available: cpu"),
        ("cuda:1", "--device cuda:1 is not available: this torch has no CUDA; available: cpu"),
        ("gpu", "--device gpu is not a device name (cpu, cuda, cuda:N or mps); available: cpu"),
        ("mps", "--device mps is not available: "),
        ("meta", "--device meta is not a device hamcheck runs on"),
    ],
)
def test_unknown_and_unavailable_devices_name_what_is_available(no_gpu, name, message):
    with pytest.raises(InputError) as info:
        check_device(name)
    assert str(info.value).startswith(message) and str(info.value).endswith("available: cpu")


def test_a_gpu_index_beyond_the_machine_is_refused(one_gpu):
    assert check_device("cuda") == "cuda" and check_device("cuda:0") == "cuda:0"
    with pytest.raises(InputError, match=r"^--device cuda:3 is not available: this machine has 1 "
                       r"CUDA GPU; available: cpu, cuda:0$"):  # fmt: skip
        check_device("cuda:3")


def _commands(data, tmp_path):
    out = tmp_path / "out"
    return {
        "eval": ["eval", "--generator", "dpf", "--guidance", "none", "--n", "2", "--lengths",
                 "50", "--out", out],
        "train dpf": ["train", "dpf", "--data", data, "--out", out, "--preset", "tiny"],
        "train transformer": ["train", "transformer", "--data", data, "--out", out, "--preset",
                              "tiny"],
        "bench latency": ["bench", "latency", "--preset", "tiny", "--batches", "1", "--lengths",
                          "10", "--json"],
    }  # fmt: skip


@pytest.mark.parametrize("command", ["eval", "train dpf", "train transformer", "bench latency"])
@pytest.mark.parametrize("device", ["cuda", "gpu"])
def test_every_command_checks_its_device_first(
    capsys, no_gpu, data_file, tmp_path, command, device
):
    args = _commands(data_file, tmp_path)[command]
    code, out, err = run_main(capsys, *args, "--device", device)
    assert code == 2, err
    assert err.startswith(f"hamcheck: error: --device {device} is ") and err.count("\n") == 1
    assert err.rstrip().endswith("available: cpu") and "Traceback" not in err and out == ""
    assert not (tmp_path / "out").exists()  # nothing written
