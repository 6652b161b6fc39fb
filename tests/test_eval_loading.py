"""What one ``hamcheck eval`` loads, and how often: each checkpoint file is read once per
command, and the HNN is loaded once and handed to guidance as it is."""

from __future__ import annotations

import collections
import hashlib
from pathlib import Path

import pytest

from conftest import run_main
from eval_helpers import NoisyOracle, ensure_registered
from hamcheck import evaluate
from hamcheck.errors import InputError
from hamcheck.files import file_sha256


def _shipped(kind: str) -> Path:
    path = Path(evaluate.loading.__file__).parent.parent / "assets" / "2dof" / f"{kind}.pt"
    if not path.is_file():
        pytest.skip(f"the shipped 2dof {kind} checkpoint is not in this checkout")
    return path


@pytest.fixture
def reads(monkeypatch):
    """sha256 of each file torch.load parses -> how many times it did."""
    import torch

    counted: collections.Counter = collections.Counter()
    real = torch.load

    def counting(f, *args, **kwargs):
        data = f.getvalue() if hasattr(f, "getvalue") else Path(f).read_bytes()
        counted[hashlib.sha256(data).hexdigest()] += 1
        return real(f, *args, **kwargs)

    monkeypatch.setattr(torch, "load", counting)
    return counted


def test_each_checkpoint_is_read_once_per_command(capsys, tmp_path, reads):
    """The arm (from --checkpoint), the training-seed check, the DPF, the HNN judge, the
    hnn-rollout baseline and both SNIS strategies' energy: one read per file."""
    dpf, hnn = _shipped("dpf"), _shipped("hnn")
    code, _, err = run_main(
        capsys, "eval", "--generator", "dpf", "--guidance", "snis", "--candidates", "2",
        "--checkpoint", dpf, "--hnn", hnn, "--n", "2", "--lengths", "20", "--policies", "zero",
        "--steps", "2", "--baselines", "none", "--no-figures", "--quiet", "--out", tmp_path / "run",
    )  # fmt: skip
    assert code == 0, err
    assert reads == {file_sha256(dpf): 1, file_sha256(hnn): 1}
    record = evaluate.read_json(tmp_path / "run" / "results.json")
    assert record["checkpoints"] == {
        "generator": {"path": str(dpf), "sha256": file_sha256(dpf)},
        "hnn": {"path": str(hnn), "sha256": file_sha256(hnn)},
    }
    assert {m["label"] for m in record["methods"]} >= {"dpf+snis", "hnn-rollout"}


def test_the_plan_hands_its_hnn_to_guidance(reads):
    from hamcheck.guidance.sources import TorchEnergy, resolve_energy

    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    hnn = _shipped("hnn")
    config = evaluate.EvalConfig(generator="noisy-oracle", guidance="snis", hnn=str(hnn),
                                 baselines=(), compare=False, hnn_rollout=False, n=2,
                                 lengths=(20,), policies=("zero",), progress=False)  # fmt: skip
    plan = evaluate.Plan(config)
    [strategy] = [plan.guidance_objects[m.label] for m in plan.methods if m.guidance == "snis"]
    assert strategy.energy_spec is plan.hnn
    source = resolve_energy(strategy.energy_spec, plan.arm)
    assert isinstance(source, TorchEnergy) and source.hamiltonian is plan.hnn.model
    assert source.label == f"hnn:{hnn.name}"
    [method] = [m for m in plan.methods if m.guidance == "snis"]
    assert method.guidance_options["energy"] == str(hnn)  # recorded by its path, as before
    assert reads == {file_sha256(hnn): 1}
    by_path = resolve_energy(str(hnn), plan.arm)  # a user's path still works: read again
    assert isinstance(by_path, TorchEnergy) and by_path.label == source.label
    assert reads == {file_sha256(hnn): 2}


def test_latency_is_read_into_the_config_and_recorded(capsys, tmp_path):
    import json

    timings = {"benchmark": "fake", "rows": [{"batch": 1, "ms_per_trajectory": 2.0}]}
    (tmp_path / "latency.json").write_text(json.dumps(timings))
    args = ["eval", "--generator", "hold", "--n", "2", "--lengths", "20", "--policies", "zero",
            "--hnn", "none", "--baselines", "none", "--no-figures", "--quiet"]  # fmt: skip
    code, _, err = run_main(capsys, *args, "--latency", tmp_path / "latency.json",
                            "--out", tmp_path / "run")  # fmt: skip
    assert code == 0, err
    for name in ("config.json", "results.json"):
        assert evaluate.read_json(tmp_path / "run" / name)["config"]["latency"] == timings
    assert not (tmp_path / "run" / "latency.json").exists()  # no copy beside the run
    (tmp_path / "bad.json").write_text("not json")
    code, _, err = run_main(capsys, *args, "--latency", tmp_path / "bad.json",
                            "--out", tmp_path / "other")  # fmt: skip
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "hamcheck: error: --latency" in err and "not a readable JSON file" in err
    assert not (tmp_path / "other").exists()


def test_run_takes_the_plan_and_the_plan_the_latency_json_itself():
    with pytest.raises(TypeError, match="run takes a Plan"):
        evaluate.run(evaluate.EvalConfig(generator="hold"), "unused")
    with pytest.raises(InputError, match="latency must be the latency JSON itself"):
        evaluate.Plan(evaluate.EvalConfig(generator="hold", latency="latency.json"))


def test_the_hnn_keeps_the_path_it_was_given(monkeypatch):
    """The record names the energy by the --hnn path as given, as a run resumed from it has."""
    from hamcheck.arms import load as load_arm
    from hamcheck.evaluate.loading import CheckpointReader, run_hnn

    hnn = _shipped("hnn")
    monkeypatch.chdir(hnn.parent)
    assert run_hnn("./hnn.pt", load_arm("2dof"), CheckpointReader()).name == "./hnn.pt"
