"""Named URDF robots through every command: simulate → score → train hnn (tiny) → eval
hnn-rollout, with the arm carried by the dataset and the checkpoint, and the Pinocchio oracle
from Pinocchio's own URDF parser at every step."""

from __future__ import annotations

import json

import pytest

from conftest import run_main
from hamcheck.arms import robots

pytest.importorskip("torch")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(robots.robots_dir() is None, reason="needs example-robot-data"),
]

#: Small: the point is the path through the commands, not the numbers.
N, LENGTH = 4, 40


@pytest.mark.parametrize("name", ["panda", "so101", "kinova"])
def test_a_named_robot_through_every_command(tmp_path, capsys, name):
    spec = f"example-robot-data:{name}"
    data = tmp_path / "d.h5"
    code, out, err = run_main(
        capsys, "simulate", "--arm", spec, "--policy", "tracking", "--n", N, "--length", LENGTH,
        "--out", data, "--quiet",
    )  # fmt: skip
    assert code == 0, err
    from hamcheck.data import load as load_data

    meta = load_data(data).meta
    assert meta["arm"] == name and meta["arm_format"] == "urdf"

    code, out, err = run_main(capsys, "score", data, "--json", "--quiet")  # the dataset's arm
    assert code == 0, err
    scored = json.loads(out)
    assert scored["settings"]["oracle_parsers"]["pinocchio"] == "pinocchio-urdf"
    assert scored["summary"]["hamres_oracle_robust"]["median"] < 1e-6  # MuJoCo's own data

    model = tmp_path / "hnn.pt"
    code, out, err = run_main(
        capsys, "train", "hnn", "--data", data, "--out", model, "--preset", "tiny", "--no-progress"
    )
    assert code == 0, err

    run = tmp_path / "run"
    code, out, err = run_main(
        capsys, "eval", "--generator", "hnn-rollout", "--guidance", "none", "--checkpoint",
        model, "--hnn", model, "--policies", "tracking", "--lengths", "20", "--n", 2,
        "--out", run, "--no-figures", "--quiet",
    )  # fmt: skip
    assert code == 0, err
    record = json.loads((run / "results.json").read_text())
    assert record["config"]["arm"] in (name, str(model))
    assert record["hamiltonians"]["oracle_parsers"]["pinocchio"] == "pinocchio-urdf"
