"""``linear-extrapolation``: a generator that needs no training and no checkpoint.

mode="velocity" (default): q(t) = q0 + t q̇0 with q̇0 = M(q0)⁻¹ p0, and p(t) = M(q(t)) q̇0.
mode="momentum": p(t) = p0 and q(t) = q0 + t M(q0)⁻¹ p0.

It implements the generator protocol of hamcheck (design.md, docs/plugins.md):
``load(arm, checkpoint=None, **options)`` and ``sample(request, guidance)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.types import SampleRequest, Trajectories

MODES = ("velocity", "momentum")


class LinearExtrapolation:
    name = "linear-extrapolation"
    causal = True  # the first L rows do not depend on later torques: one call serves all lengths

    def __init__(self, arm: Any, mode: str = "velocity") -> None:
        if mode not in MODES:
            raise InputError(f"linear-extrapolation mode must be one of {MODES}, got {mode!r}")
        from hamcheck.oracles import PinocchioHamiltonian

        self.arm = arm
        self.mode = mode
        self.hamiltonian = PinocchioHamiltonian(arm)  # M(q) of the arm

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> LinearExtrapolation:
        if checkpoint is not None:
            raise InputError("linear-extrapolation takes no checkpoint")
        unknown = set(options) - {"mode"}
        if unknown:
            raise InputError(f"linear-extrapolation has no option(s) {', '.join(sorted(unknown))}")
        if isinstance(arm, str):
            from hamcheck.arms import load as load_arm

            arm = load_arm(arm)
        return cls(arm, **options)

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories:
        name = getattr(guidance, "name", guidance)
        if name not in (None, "none"):
            raise InputError(f"linear-extrapolation takes no guidance (got {name!r}, use 'none')")
        t = np.arange(request.length) * request.dt  # [T]
        qdot0 = self.hamiltonian.velocity(request.q0, request.p0)  # [N, d]
        q = request.q0[:, None, :] + t[None, :, None] * qdot0[:, None, :]
        if self.mode == "velocity":
            p = self.hamiltonian.momentum(q, np.broadcast_to(qdot0[:, None, :], q.shape))
        else:
            p = np.broadcast_to(request.p0[:, None, :], q.shape).copy()
        q[:, 0], p[:, 0] = request.q0, request.p0  # exactly the requested first state
        return Trajectories(
            q=q, p=p, tau=request.tau, dt=request.dt,
            meta={"generator": self.name, "mode": self.mode, "seed": request.seed},
        )  # fmt: skip
