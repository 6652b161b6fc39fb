"""A dataset carries its arm: the compiled model (MJB) and its sha256, used by default and
checked by hash against ``--arm``."""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from conftest import run_main
from hamcheck.arms import load
from hamcheck.arms.record import model_sha256, record, recorded_arm, resolve
from hamcheck.errors import InputError

BODY = """<mujoco model="arm">
  <compiler angle="radian"/>
  <include file="parts.xml"/>
  <worldbody><body name="a">
    <joint name="j1" type="hinge" axis="0 1 0" damping="{damping}"/>
    <geom class="link" fromto="0 0 0 0 0 -0.5"/>
    <body pos="0 0 -0.5"><joint name="j2" type="hinge" axis="0 1 0"/>
      <geom class="link" fromto="0 0 0 0 0 -0.4"/></body>
  </body></worldbody>
</mujoco>"""
PARTS = """<mujoco><default><default class="link">
  <geom type="capsule" size="0.04" mass="1" contype="0" conaffinity="0"/>
</default></default></mujoco>"""


def user_arm(folder, name="mine", damping=0.2):
    """An MJCF file that includes another: its text alone does not compile."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "parts.xml").write_text(PARTS)
    path = folder / f"{name}.xml"
    path.write_text(BODY.format(name=name, damping=damping))
    return path


def quiet_load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load(path)


def test_record_rebuilds_the_compiled_arm(tmp_path):
    arm = quiet_load(user_arm(tmp_path / "a"))
    meta = record(arm)
    assert meta["arm_model_sha256"] == model_sha256(arm.model)
    shutil.rmtree(tmp_path / "a")  # the files are gone: the record alone rebuilds the arm
    again = recorded_arm(meta, "d.h5")
    assert again.name == "mine" and again.dof == 2
    assert model_sha256(again.model) == meta["arm_model_sha256"]
    np.testing.assert_array_equal(again.model.dof_damping, arm.model.dof_damping)


def test_given_arm_is_checked_by_the_compiled_models_hash(tmp_path):
    arm = quiet_load(user_arm(tmp_path / "a"))
    meta = record(arm)
    same = quiet_load(user_arm(tmp_path / "b", name="renamed"))  # same model, another file
    assert resolve(meta, str(tmp_path / "b" / "renamed.xml"), "d.h5").dof == 2
    other = user_arm(tmp_path / "c", damping=0.3)
    with pytest.raises(InputError) as err:
        resolve(meta, str(other), "d.h5")
    message = str(err.value)
    assert "\n" not in message and "'mine'" in message and str(other) in message
    assert meta["arm_model_sha256"][:12] in message and model_sha256(same.model)[:12] in message


def test_old_records_fall_back_to_the_shipped_arms_name():
    meta = {"arm": "2dof"}  # a dataset written before the record
    assert resolve(meta, None, "old.h5").name == "2dof"
    with pytest.raises(InputError, match="made on arm '2dof', not on '3dof'"):
        resolve(meta, "3dof", "old.h5")
    with pytest.raises(InputError, match="pass --arm PATH"):
        resolve({"arm": "someone-elses"}, None, "old.h5")


def test_commands_use_the_datasets_arm(tmp_path, capsys):
    from hamcheck.data import save, simulate

    arm = quiet_load(user_arm(tmp_path / "a"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(arm, "gp", n=3, length=40, seed=0)
    data = tmp_path / "d.h5"
    save(traj, data)
    shutil.rmtree(tmp_path / "a")
    copy = user_arm(tmp_path / "b", name="copy")  # the same model in another file
    code, out, err = run_main(
        capsys, "score", data, "--arm", copy, "--scale-q", "1", "--scale-p", "1"
    )
    assert code == 0, err
    assert "steps of copy" in out
    code, out, err = run_main(capsys, "score", data, "--arm", "2dof")
    assert code == 2 and err.count("\n") == 1 and "'mine'" in err and "'2dof'" in err
    pytest.importorskip("torch")
    code, out, err = run_main(
        capsys, "train", "hnn", "--data", data, "--out", tmp_path / "h.pt", "--preset", "tiny",
        "--no-progress",
    )  # fmt: skip
    assert code == 0, err
