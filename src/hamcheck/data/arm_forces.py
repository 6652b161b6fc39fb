"""f_arm for trajectories: the arm's own generalized force at every row, by MuJoCo.

:func:`with_arm_forces` returns the trajectories with ``f_arm`` set (:mod:`hamcheck.arms.forces`)
for an arm that is not conservative, and unchanged (``f_arm`` None, i.e. 0) for one that is,
so that every number on a conservative arm stays what it was, bit for bit. The model is the
arm's with the simulation's physics step (``dt / substeps``): the soft constraints' forces
depend on the step, as they do in the rollout.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from hamcheck.arms import forces, load
from hamcheck.data.rollout import configured_model
from hamcheck.mujoco_warnings import captured
from hamcheck.types import Trajectories


def with_arm_forces(
    traj: Trajectories,
    arm: Any,
    *,
    integrator: str = "rk4",
    substeps: int = 1,
    from_momenta: bool = True,
    actuators: str = "zero",
) -> Trajectories:
    """``traj`` with ``f_arm`` [N, T, d] computed at each of its rows (None on a conservative
    arm). ``from_momenta``: the velocity of a row is M(q)⁻¹p (a generated state: q and p only);
    False uses the recorded ``qdot`` (the simulator's own rows). ``actuators``: as the data
    were simulated (:data:`hamcheck.data.rollout.ACTUATORS`)."""
    arm = load(arm)
    if arm.conservative:
        return replace(traj, f_arm=None)
    model = configured_model(arm, traj.dt, integrator, substeps, actuators)
    with captured():  # mj_forward at wild states warns too: counted, not printed
        if from_momenta or traj.qdot is None:
            f_arm = forces.arm_forces_of_momenta(model, traj.q, traj.p, traj.tau)
        else:
            f_arm = forces.arm_forces(model, traj.q, traj.qdot, traj.tau)
    return replace(traj, f_arm=f_arm)
