"""``hamcheck eval``'s arm: ``--arm`` when given, else the arm the run's checkpoint was trained
on (a shipped arm by its name, a user arm through the dataset an HNN checkpoint names), else
2dof; a given ``--arm`` that disagrees with a checkpoint is one line naming both."""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from conftest import SRC, run_hamcheck
from hamcheck.errors import InputError
from hamcheck.evaluate import EvalConfig
from hamcheck.evaluate.arm import DEFAULT_ARM, default_arm, load_arm
from hamcheck.evaluate.testsets import with_defaults

pytest.importorskip("torch")

ASSETS = SRC / "hamcheck" / "assets"
TINY = ("--n", "2", "--lengths", "20", "--policies", "gp", "--quiet", "--no-figures",
        "--baselines", "none")  # fmt: skip


def test_a_shipped_checkpoint_gives_its_arm_by_name():
    dpf3, hnn3 = ASSETS / "3dof" / "dpf.pt", ASSETS / "3dof" / "hnn.pt"
    assert default_arm(str(dpf3), None) == "3dof"
    assert default_arm(None, str(hnn3)) == "3dof"
    assert default_arm(None, None) == DEFAULT_ARM == "2dof"
    assert default_arm(None, "none") == "2dof"
    given = EvalConfig(generator="dpf", arm="2dof-vertical", checkpoint=str(dpf3))
    assert with_defaults(given).arm == "2dof-vertical"  # --arm kept: checked on loading
    assert with_defaults(replace(given, arm=None)).arm == "3dof"  # else what it records


@pytest.fixture(scope="module")
def user_arm(tmp_path_factory):
    """A 2-dof arm of one's own (the shipped MJCF, denser), a dataset
    simulated on it, and a checkpoint whose config names that dataset as a training run
    writes it (its path as given, its file's sha256)."""
    import hamcheck.data
    from hamcheck.files import file_sha256
    from hamcheck.nn.checkpoint import save_checkpoint

    d = tmp_path_factory.mktemp("user-arm")
    xml = (SRC / "hamcheck" / "arms" / "models" / "2dof.xml").read_text()
    heavier = xml.replace('density="4000"', 'density="6000"', 1)
    assert heavier != xml
    (d / "mine.xml").write_text(heavier)
    traj = hamcheck.data.simulate(str(d / "mine.xml"), "gp", n=2, length=20, seed=0)
    hamcheck.data.save(traj, d / "data.h5")
    arm = {"name": "mine", "sha256": traj.meta["arm_sha256"], "dof": 2}
    data = {"path": "data.h5", "file_sha256": file_sha256(d / "data.h5")}
    save_checkpoint(d / "model.pt", "hnn", {"arm": arm, "data": data}, {})
    return d


def test_a_user_arms_checkpoint_gives_the_dataset_it_was_trained_on(user_arm, monkeypatch):
    from hamcheck.arms import load
    from hamcheck.arms.record import model_sha256

    monkeypatch.chdir(user_arm.parent)  # "data.h5" is found beside the checkpoint
    spec = default_arm(None, str(user_arm / "model.pt"))
    assert Path(spec).resolve() == (user_arm / "data.h5").resolve()
    rebuilt, own = load_arm(spec), load(user_arm / "mine.xml")
    assert model_sha256(rebuilt.model) == model_sha256(own.model)
    assert model_sha256(own.model) != model_sha256(load("2dof").model)


def test_a_user_arms_checkpoint_without_its_dataset_asks_for_the_arm(user_arm, tmp_path):
    shutil.copy(user_arm / "model.pt", tmp_path / "model.pt")  # no data.h5 beside it
    with pytest.raises(InputError) as caught:
        default_arm(None, str(tmp_path / "model.pt"))
    text = str(caught.value)
    assert "trained on arm 'mine', which is not shipped" in text and "pass --arm" in text
    (tmp_path / "data.h5").write_bytes((user_arm / "data.h5").read_bytes()[:-1] + b"x")
    with pytest.raises(InputError, match="pass --arm"):  # a changed file is not that dataset
        default_arm(None, str(tmp_path / "model.pt"))


def test_a_file_that_is_no_hamcheck_checkpoint_leaves_the_default(tmp_path):
    (tmp_path / "theirs.ckpt").write_bytes(b"a plugin's own format")
    assert default_arm(str(tmp_path / "theirs.ckpt"), None) == "2dof"


def _rows(out):
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_eval_runs_on_the_arm_of_the_checkpoint_it_is_given(tmp_path):
    out = tmp_path / "run"
    dpf3 = ASSETS / "3dof" / "dpf.pt"
    res = run_hamcheck("eval", "--generator", "dpf", "--checkpoint", str(dpf3), *TINY,
                       "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["arm"] == "3dof"
    assert results["checkpoints"]["hnn"]["path"] == str(ASSETS / "3dof" / "hnn.pt")
    assert {r["arm"] for r in _rows(out)} == {"3dof"}


def test_an_arm_that_disagrees_with_the_checkpoint_is_one_line_naming_both(tmp_path):
    out = tmp_path / "run"
    res = run_hamcheck("eval", "--generator", "dpf", "--checkpoint", str(ASSETS / "3dof" / "dpf.pt"),
                       "--arm", "2dof", *TINY, "--out", str(out))  # fmt: skip
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), res.stderr
    assert "was trained on arm '3dof', not '2dof'" in lines[0]
    assert not out.exists()


@pytest.mark.slow
def test_a_checkpoint_holds_its_compiled_arm_and_eval_runs_on_it_alone(tmp_path):
    """train hnn on a user arm, then take away the MJCF file and the dataset: eval without
    --arm rebuilds the arm from the checkpoint (the same compiled model) and runs on it; the
    shipped 2dof is refused as --arm, naming both."""
    import hamcheck.data
    from hamcheck.arms import load
    from hamcheck.arms.record import model_sha256

    xml = (SRC / "hamcheck" / "arms" / "models" / "2dof.xml").read_text()
    (tmp_path / "mine.xml").write_text(xml.replace('density="4000"', 'density="6000"', 1))
    own = model_sha256(load(tmp_path / "mine.xml").model)
    traj = hamcheck.data.simulate(str(tmp_path / "mine.xml"), "sinusoidal", n=8, length=40,
                                  seed=0)  # fmt: skip
    hamcheck.data.save(traj, tmp_path / "data.h5")
    res = run_hamcheck("train", "hnn", "--data", str(tmp_path / "data.h5"), "--out",
                       str(tmp_path / "hnn.pt"), "--preset", "tiny", "--seed", "0",
                       "--epochs", "1")  # fmt: skip
    assert res.returncode == 0, res.stderr
    (tmp_path / "mine.xml").unlink()
    (tmp_path / "data.h5").unlink()
    checkpoint = tmp_path / "hnn.pt"
    spec = default_arm(None, str(checkpoint))
    assert spec == str(checkpoint)
    assert model_sha256(load_arm(spec).model) == own != model_sha256(load("2dof").model)
    out = tmp_path / "run"
    res = run_hamcheck("eval", "--generator", "hnn-rollout", "--guidance", "none", "--hnn",
                       str(checkpoint), *TINY, "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert {r["arm"] for r in _rows(out)} == {str(checkpoint)}  # --arm as the run took it
    res = run_hamcheck("eval", "--generator", "hnn-rollout", "--guidance", "none", "--hnn",
                       str(checkpoint), "--arm", "2dof", *TINY, "--out", str(tmp_path / "x"))  # fmt: skip
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "mine" in res.stderr and "2dof" in res.stderr
