"""``quadratic-extrapolation``: a generator that needs no training and no checkpoint.

It continues each initial state at constant joint acceleration,

    q(t) = q0 + t q̇0 + ½ t² q̈0,    p(t) = M(q(t)) (q̇0 + t q̈0),

with q̇0 = M(q0)⁻¹ p0 (the Pinocchio Hamiltonian's mass matrix) and q̈0 the arm's acceleration
at the initial state under the first torque sample (MuJoCo's forward dynamics, on the arm's
own model). ``torques=False`` leaves the torque out: the arm coasts under gravity.

It implements hamcheck's generator protocol (docs/plugins.md; hamcheck/generators/base.py):
``load(arm, checkpoint=None, **options)`` and ``sample(request, guidance)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.types import SampleRequest, Trajectories


class QuadraticExtrapolation:
    name = "quadratic-extrapolation"
    causal = True  # the first L rows do not depend on later torques: one call serves all lengths

    def __init__(self, arm: Any, torques: bool = True) -> None:
        if not isinstance(torques, bool):
            raise InputError(
                f"quadratic-extrapolation: torques must be true or false, not {torques!r}"
            )
        from hamcheck.oracles import PinocchioHamiltonian

        self.arm = arm
        self.torques = torques
        self.hamiltonian = PinocchioHamiltonian(arm)  # M(q) of the arm

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> QuadraticExtrapolation:
        if checkpoint is not None:
            raise InputError("quadratic-extrapolation takes no checkpoint")
        unknown = set(options) - {"torques"}
        if unknown:
            raise InputError(
                f"quadratic-extrapolation has no option(s) {', '.join(sorted(unknown))}"
            )
        if isinstance(arm, str):
            from hamcheck.arms import load as load_arm

            arm = load_arm(arm)
        return cls(arm, **options)

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories:
        name = getattr(guidance, "name", guidance)
        if name not in (None, "none"):
            raise InputError(
                f"quadratic-extrapolation takes no guidance (got {name!r}, use 'none')"
            )
        q0, p0 = request.q0, request.p0
        if request.tau.shape[2] != q0.shape[1]:
            raise InputError("quadratic-extrapolation needs one torque per joint")
        qdot0 = self.hamiltonian.velocity(q0, p0)  # [N, d]
        tau0 = request.tau[:, 0] if self.torques else np.zeros_like(q0)
        qddot0 = accelerations(self.arm.model, q0, qdot0, tau0)
        t = (np.arange(request.length) * request.dt)[None, :, None]  # [1, T, 1]
        qdot = qdot0[:, None] + t * qddot0[:, None]
        q = q0[:, None] + t * qdot0[:, None] + 0.5 * t**2 * qddot0[:, None]
        p = self.hamiltonian.momentum(q, qdot)
        q[:, 0], p[:, 0] = q0, p0  # exactly the requested first state
        return Trajectories(
            q=q, p=p, tau=request.tau, dt=request.dt,
            meta={"generator": self.name, "torques": self.torques, "seed": request.seed},
        )  # fmt: skip


def accelerations(model: Any, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """q̈ [N, d] by MuJoCo's forward dynamics, torques as generalized forces (as hamcheck
    simulates them)."""
    import mujoco

    data = mujoco.MjData(model)
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q[i], qdot[i], tau[i]
        mujoco.mj_forward(model, data)
        out[i] = data.qacc
    return out
