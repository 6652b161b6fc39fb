"""The simulator as an oracle: MuJoCo's rollout from a trajectory's initial state and torques."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hamcheck.arms import Arm, load, mechanics
from hamcheck.data.rollout import check_actuators, recorded_actuators, rollout
from hamcheck.errors import InputError
from hamcheck.types import Trajectories


class MujocoOracle:
    """Reference trajectories by MuJoCo, with the same integrator settings as the dataset.

    ``integrator``, ``substeps``, ``hold`` and ``actuators`` (the arm's own actuators at zero
    control or off) follow :mod:`hamcheck.data.rollout`; build one
    that matches a dataset with :meth:`for_dataset`.
    """

    def __init__(
        self,
        arm: Arm | str,
        *,
        integrator: str = "rk4",
        substeps: int = 1,
        hold: str = "linear",
        nthread: int | None = None,
        actuators: str = "zero",
    ):
        self.arm = load(arm)
        self.integrator = integrator
        self.substeps = int(substeps)
        self.hold = hold
        self.nthread = nthread
        self.actuators = check_actuators(actuators)

    @classmethod
    def for_dataset(cls, arm: Arm | str, meta: Mapping[str, Any], **overrides: Any) -> MujocoOracle:
        """An oracle with the simulation settings recorded in a dataset's ``meta``."""
        settings = {
            "integrator": meta.get("integrator", "rk4"),
            "substeps": meta.get("substeps", 1),
            "hold": meta.get("torque_hold", "linear"),
            "actuators": recorded_actuators(meta),
        }
        return cls(arm, **{**settings, **overrides})

    def __repr__(self) -> str:
        return (
            f"MujocoOracle({self.arm.name!r}, integrator={self.integrator!r}, "
            f"substeps={self.substeps}, hold={self.hold!r})"
        )

    def rollout(
        self, q0: Any, p0: Any, tau: Any, dt: float, *, qdot0: Any = None, progress: Any = None
    ) -> Trajectories:
        """Roll out from (q0, p0) [N, d] under tau [N, T, d]; p0 becomes q̇0 through M(q0).

        ``qdot0``: the initial velocities when they are known (a dataset records them), which
        skips the round trip through M⁻¹ and makes the rollout bit-identical to the data's.
        A trajectory MuJoCo goes unstable on has no reference: one :class:`InputError`.
        """
        q0 = np.asarray(q0, dtype=np.float64)
        p0 = np.asarray(p0, dtype=np.float64)
        model = self.arm.model
        if qdot0 is None:
            qdot0 = mechanics.velocity(model, q0, p0)
        qpos, qvel = rollout(
            self.arm,
            q0,
            qdot0,
            tau,
            dt,
            integrator=self.integrator,
            substeps=self.substeps,
            hold=self.hold,
            nthread=self.nthread,
            progress=progress,
            actuators=self.actuators,
        )
        unstable = np.flatnonzero(np.isnan(qpos).any(axis=(1, 2)))  # rollout's mark
        if unstable.size:
            shown = ", ".join(map(str, unstable[:10])) + (" ..." if unstable.size > 10 else "")
            raise InputError(
                f"MuJoCo went unstable on trajectories [{shown}] of the reference rollout (it "
                "warned and reset them): their first states or torques are beyond the "
                "simulator, so they have no MuJoCo reference"
            )
        p = mechanics.momentum(model, qpos, qvel)
        p[:, 0] = p0  # exactly the given state, not its round trip through M⁻¹ and M
        meta = {
            "arm": self.arm.name,
            "arm_sha256": self.arm.sha256,
            "integrator": self.integrator,
            "substeps": self.substeps,
            "torque_hold": self.hold,
            "actuators": self.actuators,
            "source": "mujoco-oracle",
        }
        return Trajectories(q=qpos, p=p, tau=tau, dt=dt, qdot=qvel, meta=meta)

    def reference(self, traj: Trajectories, progress: Any = None) -> Trajectories:
        """The MuJoCo reference for each trajectory: its first state and its torques."""
        qdot0 = None if traj.qdot is None else traj.qdot[:, 0]
        return self.rollout(
            traj.q[:, 0], traj.p[:, 0], traj.tau, traj.dt, qdot0=qdot0, progress=progress
        )
