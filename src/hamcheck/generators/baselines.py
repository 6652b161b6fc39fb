"""Reference generators that need no training: ``hold`` and ``constant-velocity``.

- ``hold``: (q_t, p_t) = (q0, p0) at every row, the arm frozen at its initial state.
- ``constant-velocity``: q_t = q0 + t·Δt·M(q0)⁻¹p0 and p_t = p0, the initial velocity kept.
  M(q0) is the arm's analytic mass matrix from the Pinocchio oracle (CRBA), so this baseline
  borrows the oracle's own physics for its first step: it is a reference to read the other
  rows against, not a learned competitor.

Both ignore the torques, take no checkpoint, option or guidance, draw no noise (the seed
changes nothing) and are causal: row t never depends on what comes after it. Numpy only.

:data:`BASELINES` is the one list of the rows ``hamcheck eval --baselines`` adds: these two
and :data:`REFERENCE`. Importing this module imports no numpy (it is imported inside the
functions), so ``hamcheck eval --help`` lists them from here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hamcheck.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from hamcheck.types import SampleRequest, Trajectories

#: The row of the test trajectories themselves, which ``hamcheck eval`` scores like a
#: generator's (each metric's floor there): its label, generator and role. No class makes it.
REFERENCE = "reference"


class _Untrained:
    """Shared load/sample plumbing; subclasses give the states in ``_states``."""

    name = "untrained"
    # Prefix-consistent: row t depends on (q0, p0), Δt and t only, never on the torques, so
    # one call at the longest length serves every length.
    causal = True
    max_length = None

    def __init__(self, arm: Any) -> None:
        self.arm = arm

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> _Untrained:
        if checkpoint is not None:
            raise InputError(f"{cls.name} needs no checkpoint (got {checkpoint})")
        if options:
            raise InputError(f"{cls.name} has no option(s) {', '.join(sorted(options))}")
        if isinstance(arm, str):
            from hamcheck.arms import load as load_arm

            arm = load_arm(arm)
        return cls(arm)

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories:
        from hamcheck.generators.base import guidance_name
        from hamcheck.types import Trajectories, check_answer

        if guidance_name(guidance) != "none":
            raise InputError(
                f"{self.name} is a fixed reference; it takes no guidance "
                f"(got {guidance_name(guidance)!r}, use 'none')"
            )
        q, p = self._states(request)
        q[:, 0], p[:, 0] = request.q0, request.p0  # exactly the requested first state
        traj = Trajectories(
            q=q, p=p, tau=request.tau, dt=request.dt,
            meta={"generator": self.name, "seed": request.seed},
        )  # fmt: skip
        return check_answer(request, traj, generator=self.name)

    def _states(self, request: SampleRequest) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


def _repeat(x: np.ndarray, length: int) -> np.ndarray:
    """[N, d] -> [N, length, d], a writable copy."""
    import numpy as np

    return np.repeat(x[:, None, :], length, axis=1)


class Hold(_Untrained):
    """``hold``: the initial state (q0, p0) at every row."""

    name = "hold"

    def _states(self, request: SampleRequest) -> tuple[np.ndarray, np.ndarray]:
        return _repeat(request.q0, request.length), _repeat(request.p0, request.length)


class ConstantVelocity(_Untrained):
    """``constant-velocity``: q moves at q̇0 = M(q0)⁻¹p0 (Pinocchio's CRBA), p stays p0."""

    name = "constant-velocity"

    def __init__(self, arm: Any) -> None:
        from hamcheck.oracles import PinocchioHamiltonian

        super().__init__(arm)
        self.oracle = PinocchioHamiltonian(arm)

    def _states(self, request: SampleRequest) -> tuple[np.ndarray, np.ndarray]:
        import numpy as np

        qdot0 = self.oracle.velocity(request.q0, request.p0)  # [N, d]
        t = np.arange(request.length) * request.dt  # [T]: row i at i·Δt, whatever the length
        q = request.q0[:, None, :] + t[None, :, None] * qdot0[:, None, :]
        return q, _repeat(request.p0, request.length)


#: What ``--baselines`` may add, in report order (all of them by default): the untrained
#: generators, then the reference.
BASELINES = (Hold.name, ConstantVelocity.name, REFERENCE)
