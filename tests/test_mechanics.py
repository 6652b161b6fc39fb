"""The batched momenta and potential of the simulation against MuJoCo, one state at a time."""

from __future__ import annotations

import numpy as np
import pytest

from hamcheck import arms
from hamcheck.arms import mechanics

USER_ARM = """<mujoco><option gravity='0 -3 -9.81'/>
<default><geom contype='0' conaffinity='0'/></default>
<worldbody><body pos='0.1 0 0.2' quat='0.9 0.1 0.3 0'>
  <joint type='slide' axis='1 1 0' armature='0.02' stiffness='{stiffness}'/>
  <geom type='box' size='0.1 0.05 0.02' density='900'/>
  <body pos='0.2 0 0'><joint type='hinge' axis='0 1 1' pos='0.05 0 0' ref='0.4' armature='0.01'/>
    <geom type='capsule' fromto='0 0 0 0 0 -0.4' size='0.03'/>
    <body pos='0 0 -0.4'><geom type='sphere' size='0.05'/></body>
  </body></body></worldbody></mujoco>"""


def _states(dof, shape=(7, 50), seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.2, 1.2, (*shape, dof)), rng.uniform(-3, 3, (*shape, dof))


def _agree(model, q, qdot):
    p, v = mechanics.momentum_and_potential(model, q, qdot)
    p_ref, v_ref = mechanics.momentum_and_potential_mujoco(model, q, qdot)
    assert p.shape == p_ref.shape == q.shape and v.shape == v_ref.shape == q.shape[:-1]
    scale = max(1.0, float(np.abs(p_ref).max()))
    assert np.abs(p - p_ref).max() <= 1e-12 * scale
    assert np.abs(v - v_ref).max() <= 1e-12 * max(1.0, float(np.abs(v_ref).max()))


@pytest.mark.parametrize("name", ["2dof", "3dof", "2dof-vertical"])
def test_batched_momenta_and_potential_equal_mujoco(name):
    arm = arms.load(name)
    _agree(arm.model, *_states(arm.dof))
    if name == "2dof-vertical":  # swings in gravity's plane: the potential is no constant
        assert np.ptp(mechanics.momentum_and_potential(arm.model, *_states(2))[1]) > 0.1


@pytest.mark.filterwarnings("ignore::hamcheck.arms.NonConservativeArmWarning")  # the springs
@pytest.mark.parametrize("stiffness", [0, 3])
def test_user_arm_with_slide_tilted_axis_armature_and_springs(tmp_path, stiffness):
    path = tmp_path / "user.xml"
    path.write_text(USER_ARM.format(stiffness=stiffness))
    arm = arms.load(path)
    _agree(arm.model, *_states(2, seed=3))


@pytest.mark.parametrize("nthread", [1, 2, 3])
def test_threads_and_empty_input_change_nothing(nthread):
    model = arms.load("3dof").model
    q, qdot = _states(3, shape=(5, 11))
    p1, _ = mechanics.momentum_and_potential(model, q, qdot, nthread=1)
    p, _ = mechanics.momentum_and_potential(model, q, qdot, nthread=nthread)
    assert np.array_equal(p, p1)  # each state is computed alone: bit for bit
    p0, v0 = mechanics.momentum_and_potential(model, q[:0], qdot[:0])
    assert p0.shape == (0, 11, 3) and v0.shape == (0, 11)
