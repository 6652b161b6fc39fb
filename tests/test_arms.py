import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hamcheck import arms
from hamcheck.errors import InputError

RADIUS, LENGTH, DENSITY = 0.05, 0.5, 4000.0


def capsule_mass_and_inertia():
    """Capsule (cylinder + two hemispheres) along x, about its centre: mass, I_xx, I_perp."""
    m_cyl = DENSITY * math.pi * RADIUS**2 * LENGTH
    m_hemi = DENSITY * 2.0 / 3.0 * math.pi * RADIUS**3
    i_axis = m_cyl * RADIUS**2 / 2 + 2 * m_hemi * 2 * RADIUS**2 / 5
    # hemisphere: own centroid at 3r/8 from its flat face, I_perp about centroid 83/320 m r²
    d = LENGTH / 2 + 3 * RADIUS / 8
    i_perp = m_cyl * (RADIUS**2 / 4 + LENGTH**2 / 12) + 2 * m_hemi * (83 / 320 * RADIUS**2 + d**2)
    return m_cyl + 2 * m_hemi, i_axis, i_perp


@pytest.mark.parametrize("name", arms.BUILTIN)
def test_shipped_arms_load(name):
    arm = arms.load(name)
    # one hinge per DoF in the MJCF's bodies (the <default> joint is no joint)
    dof = len(list(ET.parse(arm.xml_path).getroot().find("worldbody").iter("joint")))
    assert arm.dof == dof and arm.name == name and arm.xml_path.exists()
    assert arm.sha256 == arms.load(name).sha256
    m = arm.model
    assert m.nu == dof and np.all(m.actuator_gear[:, 0] == 1)
    assert not m.dof_damping.any() and not m.dof_frictionloss.any() and not m.dof_armature.any()
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert np.allclose(m.opt.gravity, [0, 0, -9.81])


def test_capsule_mass_and_inertia_match_the_paper_geometry():
    mass, i_axis, i_perp = capsule_mass_and_inertia()
    for name in ("2dof", "3dof"):
        m = arms.load(name).model
        for b in range(1, m.nbody):
            assert m.body_mass[b] == pytest.approx(mass, rel=1e-12)
            assert np.allclose(m.body_ipos[b], [0.25, 0, 0])
            assert sorted(m.body_inertia[b]) == pytest.approx(
                sorted([i_axis, i_perp, i_perp]), rel=1e-9
            )


def test_pinocchio_parser_reads_the_shipped_files():
    """Pinocchio's own MJCF parser loads them and agrees on the kinematics (it drops the
    geom-derived masses, which is why the oracle builds its model from the compiled MjModel)."""
    import mujoco
    import pinocchio as pin

    for name in arms.BUILTIN:
        arm = arms.load(name)
        model = pin.buildModelFromMJCF(str(arm.xml_path))
        assert model.nq == arm.dof
        data = model.createData()
        m = arm.model
        d = mujoco.MjData(m)
        rng = np.random.default_rng(1)
        for _ in range(5):
            q = rng.uniform(-1, 1, arm.dof)
            pin.forwardKinematics(model, data, q)
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            last = data.oMi[model.njoints - 1]
            assert np.allclose(last.rotation, d.xmat[m.nbody - 1].reshape(3, 3), atol=1e-12)
            assert np.allclose(last.translation, d.xpos[m.nbody - 1], atol=1e-12)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="neither a shipped arm"):
        arms.load(tmp_path / "nope.xml")
    with pytest.raises(InputError, match="is a directory"):
        arms.load(tmp_path)


def test_not_mjcf(tmp_path):
    junk = tmp_path / "junk.xml"
    junk.write_text("this is not xml <")
    with pytest.raises(InputError, match="not MJCF: XML parse error"):
        arms.load(junk)
    sdf = tmp_path / "world.xml"
    sdf.write_text("<sdf version='1.6'/>")
    with pytest.raises(InputError, match="neither MJCF nor URDF: root element is <sdf>"):
        arms.load(sdf)
    urdf = tmp_path / "robot.xml"  # URDF by its root element, whatever the file's suffix
    urdf.write_text("<robot name='r'/>")
    with pytest.raises(InputError, match="has no joints"):
        arms.load(urdf)
    broken = tmp_path / "broken.xml"
    broken.write_text(
        "<mujoco><worldbody><body><joint type='hinge'/><geom type='nosuch'/></body></worldbody></mujoco>"
    )
    with pytest.raises(InputError, match="MuJoCo cannot compile"):
        arms.load(broken)


@pytest.mark.parametrize("joint", ["ball", "free"])
def test_rejects_joints_other_than_hinge_and_slide(tmp_path, joint):
    path = tmp_path / "arm.xml"
    path.write_text(
        f"<mujoco><worldbody><body><joint name='j' type='{joint}'/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    with pytest.raises(InputError, match=f"other than hinges/slides: j \\({joint}\\)"):
        arms.load(path)


def test_user_chain_of_hinges_and_slides_loads(tmp_path):
    path = tmp_path / "mine.xml"
    path.write_text(
        """<mujoco><worldbody><body><joint type='slide' axis='1 0 0'/><geom size='0.1'/>
        <body pos='0 0 -0.3'><joint type='hinge' axis='0 1 0'/><geom size='0.05'/></body>
        </body></worldbody></mujoco>"""
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # contacts are on by default in this file
        with pytest.raises(arms.NonConservativeArmWarning, match="contacts"):
            arms.load(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = arms.load(path)
    assert arm.dof == 2 and arm.name == "mine"
