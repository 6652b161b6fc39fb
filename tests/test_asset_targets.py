"""The shipped diffusion models against their accuracy targets (tests/asset_targets.py), and
the check itself against stand-ins: MuJoCo passes it, and holding still, constant velocity
and MuJoCo with zeroed or flipped torques each fail it on both arms."""

from __future__ import annotations

import pytest

from asset_targets import TARGETS, MujocoStandIn, measure, target_failures
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.generators.baselines import ConstantVelocity, Hold


@pytest.mark.slow
@pytest.mark.parametrize(("arm", "kind"), sorted(TARGETS))
def test_shipped_model_meets_its_targets(arm, kind):
    from hamcheck import registry

    gen = registry.get("generators", kind).load(arm, shipped_checkpoint(kind, arm))
    assert target_failures(measure(gen, arm), arm, kind) == []


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["2dof", "3dof"])
def test_mujoco_itself_meets_every_target(arm):
    measured = measure(MujocoStandIn(arm, 1.0), arm)  # judged against both kinds' targets
    for kind in ("dpf", "transformer"):
        assert target_failures(measured, arm, kind) == []


STAND_INS = {
    "hold": lambda arm: Hold.load(arm),
    "constant-velocity": lambda arm: ConstantVelocity.load(arm),
    "mujoco, zero torques": lambda arm: MujocoStandIn(arm, 0.0),
    "mujoco, flipped torques": lambda arm: MujocoStandIn(arm, -1.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["2dof", "3dof"])
@pytest.mark.parametrize("stand_in", sorted(STAND_INS))
def test_trivial_stand_ins_fail_the_targets(arm, stand_in):
    measured = measure(STAND_INS[stand_in](arm), arm)  # judged against both kinds' targets
    for kind in ("dpf", "transformer"):
        assert target_failures(measured, arm, kind), f"{stand_in} passes the {arm} {kind} targets"
