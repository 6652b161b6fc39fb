"""``--device``: an unknown or unavailable device is one line and exit 2 before any work, in
every command that takes one; under torchrun each process gets its own device."""

from __future__ import annotations

import pytest
import torch

import hamcheck.data
from conftest import run_main
from hamcheck.devices import check_device, check_rank_device, rank_device, world_size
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


TORCHRUN = {"WORLD_SIZE": "4", "LOCAL_WORLD_SIZE": "2", "RANK": "3", "LOCAL_RANK": "1"}


@pytest.mark.parametrize(
    "requested, env, chosen",
    [
        ("cuda", {}, "cuda"),  # one process: as given
        ("cuda:1", {}, "cuda:1"),
        ("cuda", {"WORLD_SIZE": "1", "LOCAL_RANK": "0"}, "cuda"),
        ("cuda", TORCHRUN, "cuda:1"),  # each process of a node on its own GPU
        ("cuda", TORCHRUN | {"LOCAL_RANK": "0", "RANK": "2"}, "cuda:0"),
        ("cpu", TORCHRUN, "cpu"),  # gloo: no GPU to pick
        ("cpu", {"WORLD_SIZE": "2"}, "cpu"),  # nor a LOCAL_RANK needed
        ("cuda:3", TORCHRUN | {"LOCAL_WORLD_SIZE": "1"}, "cuda:3"),  # one process per node
        ("gpu", TORCHRUN, "gpu"),  # not a name: left to check_device
    ],
)
def test_the_device_of_a_rank_comes_from_the_environment(requested, env, chosen):
    assert rank_device(requested, env) == chosen


@pytest.mark.parametrize(
    "requested, env, message",
    [
        ("cuda", {"WORLD_SIZE": "2"}, "WORLD_SIZE is 2 but LOCAL_RANK is not set: --device cuda "
         "needs it to pick this process's GPU (cuda:LOCAL_RANK); launch with torchrun"),
        ("cuda", TORCHRUN | {"LOCAL_RANK": "one"}, "LOCAL_RANK='one' is not a whole number"),
        ("cuda", TORCHRUN | {"LOCAL_RANK": "-1"}, "LOCAL_RANK=-1 is not a GPU index"),
        ("cuda", {"WORLD_SIZE": "two"}, "WORLD_SIZE='two' is not a whole number"),
        ("cpu", {"WORLD_SIZE": "0"}, "WORLD_SIZE=0 is not a number of processes"),
        ("cuda:0", TORCHRUN, "--device cuda:0 under torchrun (WORLD_SIZE=4) would put all 2 "
         "processes of this node on one GPU; pass --device cuda: each process then uses "
         "cuda:LOCAL_RANK"),
        ("cuda:0", {"WORLD_SIZE": "2", "LOCAL_RANK": "0"}, "--device cuda:0 under torchrun "
         "(WORLD_SIZE=2) would put every process of this node on one GPU unless it runs only "
         "one, and LOCAL_WORLD_SIZE (how many it runs) is not set; pass --device cuda"),
        ("mps", TORCHRUN, "--device mps cannot train under torchrun (WORLD_SIZE=4): "
         "torch.distributed has no backend for MPS"),
    ],
)  # fmt: skip
def test_a_rank_without_a_device_of_its_own_is_refused(requested, env, message):
    with pytest.raises(InputError) as info:
        rank_device(requested, env)
    assert str(info.value).startswith(message)


def test_the_world_size_is_one_without_torchrun():
    assert world_size({}) == 1 and world_size(TORCHRUN) == 4


def test_a_rank_beyond_the_gpus_of_the_machine_is_refused(one_gpu):
    assert check_rank_device("cuda", TORCHRUN | {"LOCAL_RANK": "0"}) == "cuda:0"
    assert check_rank_device("cpu", TORCHRUN) == "cpu" and check_rank_device("cuda", {}) == "cuda"
    with pytest.raises(InputError, match=r"^--device cuda: this process \(LOCAL_RANK 1\) would "
                       r"use cuda:1, but this machine has 1 CUDA GPU; start at most 1 process "
                       r"per node \(torchrun --nproc_per_node 1\)$"):  # fmt: skip
        check_rank_device("cuda", TORCHRUN)


def test_an_unavailable_device_is_refused_before_the_rank_is_looked_at(no_gpu):
    with pytest.raises(InputError, match=r"^--device cuda is not available: this torch has no "):
        check_rank_device("cuda", {"WORLD_SIZE": "2"})  # not the missing LOCAL_RANK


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
