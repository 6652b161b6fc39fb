"""URDF arms: loading, locks, refusals, and the two parsers judged against each other.

The robots are example-robot-data's (the ``robots`` extra); the agreement is checked against
MuJoCo's own computation of M (``mj_fullM``), gravity and Coriolis (``qfrc_bias``), an
independent engine on an independent parse."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("pinocchio")

from hamcheck import arms
from hamcheck.arms import robots
from hamcheck.arms.pinocchio_urdf import (
    TOLERANCE,
    ParserDisagreementWarning,
    check_parsers,
    sample_states,
)
from hamcheck.errors import InputError

needs_robots = pytest.mark.skipif(robots.robots_dir() is None, reason="example-robot-data")
NAMED = ("panda", "ur5", "so101", "kinova", "double_pendulum")


def _load(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # f_arm and MuJoCo's compile notes
        return arms.load(spec)


URDF_TWO_LINKS = """<robot name="two">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0 0 -0.25"/><mass value="1.0"/>
      <inertia ixx="0.02" iyy="0.02" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://nowhere/upper.dae"/></geometry></visual>
    <collision><geometry><mesh filename="meshes/upper.stl"/></geometry></collision>
  </link>
  <link name="slider">
    <inertial><mass value="0.5"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="5" velocity="1"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="upper"/><child link="slider"/><origin xyz="0 0 -0.5" rpy="0.1 0.2 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="2" velocity="1"/>
  </joint>
</robot>
"""


def _write(tmp_path, text, name="two.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_urdf_loads_without_its_meshes_and_keeps_limits_damping_and_effort(tmp_path):
    arm = _load(_write(tmp_path, URDF_TWO_LINKS))
    m = arm.model
    assert (arm.format, arm.dof, arm.joint_names) == ("urdf", 2, ["shoulder", "slide"])
    assert m.ngeom == 0  # the geometry (a package:// .dae, a relative .stl) is dropped
    np.testing.assert_allclose(m.jnt_range, [[-2, 2], [-0.1, 0.1]])
    np.testing.assert_allclose(m.dof_damping, [0.1, 0.0])
    np.testing.assert_allclose(m.jnt_actfrcrange[:, 1], [5, 2])
    np.testing.assert_allclose(m.body_mass, [0.0, 0.0, 1.0, 0.5])  # world, base, links
    assert arms.pinocchio_parser(arm) == "pinocchio-urdf"


def test_mujocos_compile_notes_are_python_warnings_and_no_log_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default handler would write MUJOCO_LOG.TXT here
    text = URDF_TWO_LINKS.replace('lower="-2" upper="2"', 'lower="0" upper="0"')
    with pytest.warns(UserWarning, match="joint 'shoulder' has equal lower and upper limits"):
        arms.load(_write(tmp_path, text))
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_locking_a_joint_welds_it_where_the_free_joint_would_be(tmp_path):
    path = _write(tmp_path, URDF_TWO_LINKS)
    import mujoco

    free = _load(path)
    for joint, value, kept in (("slide", 0.07, "shoulder"), ("shoulder", 0.4, "slide")):
        locked = _load(f"{path}?lock={joint}={value}")
        assert locked.joint_names == [kept]
        q_free = np.array([0.3, -0.05])
        q_free[free.joint_names.index(joint)] = value
        d_free, d_locked = mujoco.MjData(free.model), mujoco.MjData(locked.model)
        d_free.qpos[:] = q_free
        d_locked.qpos[:] = q_free[free.joint_names.index(kept)]
        mujoco.mj_kinematics(free.model, d_free)
        mujoco.mj_kinematics(locked.model, d_locked)
        np.testing.assert_allclose(d_locked.xpos[-1], d_free.xpos[-1], atol=1e-12)
        np.testing.assert_allclose(d_locked.xmat[-1], d_free.xmat[-1], atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace('type="prismatic"', 'type="floating"'), "joint 'slide' is floating"),
        (lambda t: t.replace('type="prismatic"', 'type="planar"'), "joint 'slide' is planar"),
        (
            lambda t: t.replace(
                '<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/><mimic joint="shoulder"/>'
            ),
            "joint 'slide' mimics joint 'shoulder'",
        ),
        (
            lambda t: t.replace('<mass value="0.5"/>', '<mass value="0"/>'),
            "link 'slider' .moved by joint 'slide'. has no <inertial>",
        ),
    ],
)
def test_what_a_fixed_base_arm_cannot_have_is_one_line_naming_it(tmp_path, edit, message):
    path = _write(tmp_path, edit(URDF_TWO_LINKS))
    with pytest.raises(InputError, match=message):
        arms.load(path)


def test_bad_locks_are_refused(tmp_path):
    path = _write(tmp_path, URDF_TWO_LINKS)
    for spec, message in (
        (f"{path}?lock=elbow=0", "no joint of that name"),
        (f"{path}?lock=slide=0.5", r"outside its range \[-0.1, 0.1\]"),
        (f"{path}?lock=slide", "must be JOINT=VALUE"),
        (f"{path}?lock=slide=nan", "must be JOINT=VALUE"),
        (f"{path}?joints=slide", "only lock=JOINT=VALUE"),
    ):
        with pytest.raises(InputError, match=message):
            arms.load(spec)


def test_mjcf_refuses_a_lock():
    with pytest.raises(InputError, match="not URDF"):
        arms.load("2dof?lock=j=0")


@needs_robots
@pytest.mark.parametrize("name", NAMED)
def test_two_parsers_agree_on_every_named_robot(name):
    arm = _load(robots.PREFIX + name)
    worst = check_parsers(arm)
    assert max(worst["M"], worst["g"], worst["C"]) <= TOLERANCE


@needs_robots
@pytest.mark.parametrize("name", list(robots.ROBOTS))
def test_every_listed_robot_loads_as_a_hinge_chain(name):
    arm = _load(robots.PREFIX + name)
    assert arm.format == "urdf" and arm.dof >= 2


@needs_robots
def test_the_oracle_from_pinocchio_urdf_matches_mujoco_energy_and_mass_matrix():
    """Kinova: continuous joints are (cos, sin) pairs for Pinocchio, one angle for MuJoCo."""
    import mujoco

    from hamcheck.arms.mechanics import mass_matrix
    from hamcheck.oracles import PinocchioHamiltonian

    arm = _load(robots.PREFIX + "kinova")
    oracle = PinocchioHamiltonian(arm)
    assert oracle.parser == "pinocchio-urdf" and oracle.model.nq == 9 and oracle.dof == 6
    q, v = sample_states(arm.model, 20, seed=3)
    np.testing.assert_allclose(oracle.mass_matrix(q), mass_matrix(arm.model, q), atol=1e-12)
    p = oracle.momentum(q, v)
    data = mujoco.MjData(arm.model)
    theirs = []
    for i in range(q.shape[0]):
        data.qpos[:], data.qvel[:] = q[i], v[i]
        mujoco.mj_forward(arm.model, data)
        mujoco.mj_energyPos(arm.model, data)
        mujoco.mj_energyVel(arm.model, data)
        theirs.append(sum(data.energy))
    # MuJoCo counts the base link welded to the world in V: a constant, so differences.
    ours = oracle.energy(q, p)
    np.testing.assert_allclose(ours - ours[0], np.subtract(theirs, theirs[0]), atol=1e-11)
    other = PinocchioHamiltonian(arm, parser="mujoco-compile")
    np.testing.assert_allclose(other.grad(q, p), oracle.grad(q, p), rtol=1e-9, atol=1e-12)


def _with_heavier_link(arm, link="upper", factor=1.5):
    """The same URDF text beside a MuJoCo model whose ``link`` is heavier: a disagreeing pair."""
    import copy

    import mujoco

    from hamcheck.arms.record import model_bytes

    model = copy.deepcopy(arm.model)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link)
    model.body_mass[body] *= factor
    return arms.Arm(
        name="heavier", xml_path=None, xml=arm.xml, mjb=model_bytes(model), format="urdf"
    )


def test_a_disagreeing_pair_is_caught_naming_the_quantity_and_the_joint(tmp_path, monkeypatch):
    arm = _with_heavier_link(_load(_write(tmp_path, URDF_TWO_LINKS)))
    with pytest.raises(InputError, match=r"disagree on the mass matrix M\(q\) at joint 'shoulder'"):
        check_parsers(arm)
    with pytest.warns(ParserDisagreementWarning, match="mass matrix"):
        check_parsers(arm, on_disagreement="warn")
    monkeypatch.setenv("HAMCHECK_PARSERS", "warn")
    with pytest.warns(ParserDisagreementWarning):
        check_parsers(arm)


def test_a_urdf_arm_round_trips_through_a_dataset_record(tmp_path):
    from hamcheck.arms.record import model_sha256, record, recorded_arm, resolve

    path = _write(tmp_path, URDF_TWO_LINKS)
    arm = _load(f"{path}?lock=slide=0.05")
    meta = record(arm)
    assert meta["arm_format"] == "urdf"
    again = recorded_arm(meta, "d.h5")
    assert again.format == "urdf" and again.xml == arm.xml
    assert model_sha256(again.model) == model_sha256(arm.model)
    resolve(meta, f"{path}?lock=slide=0.05", "d.h5")  # the same lock: the same arm
    with pytest.raises(InputError, match="was made on arm"):
        resolve(meta, f"{path}?lock=slide=0.06", "d.h5")


def test_a_checkpoint_arm_record_keeps_the_urdf_for_the_oracle(tmp_path):
    pytest.importorskip("torch")
    from hamcheck.evaluate.arm import _compiled_arm
    from hamcheck.train.loop import arm_record

    arm = _load(_write(tmp_path, URDF_TWO_LINKS))
    rebuilt = _compiled_arm(arm_record(arm, arm.dof), "ckpt.pt")
    assert rebuilt.format == "urdf" and arms.pinocchio_parser(rebuilt) == "pinocchio-urdf"


def test_the_cli_names_a_missing_robot_and_lists_the_arms(tmp_path, capsys):
    from click.testing import CliRunner

    from hamcheck.cli.main import cli, main

    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--arm", "example-robot-data:pandaa", "--out", str(tmp_path / "x.h5")])
    assert exit_.value.code == 2 and not (tmp_path / "x.h5").exists()
    if robots.robots_dir() is not None:
        assert "did you mean example-robot-data:panda?" in capsys.readouterr().err
        runner = CliRunner()
        listed = runner.invoke(cli, ["arms"])
        assert listed.exit_code == 0
        assert "example-robot-data:so101" in listed.output and "2dof" in listed.output
