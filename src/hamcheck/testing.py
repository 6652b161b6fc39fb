"""Conformance checks for generator plugins (and the built-ins): run them in your own tests.

>>> from hamcheck.testing import check_generator
>>> check_generator(MyGenerator, "2dof")                         # raises ConformanceError
>>> check_generator(MyGenerator, "2dof", checkpoint="my.pt", options={"steps": 5})

What is checked, for every length in ``lengths`` (default 1, 2, 10, 100, 1000):

1. ``cls.load(arm, checkpoint=..., **options)`` returns an object with ``sample``;
2. ``sample(request, guidance)`` returns :class:`hamcheck.Trajectories` (finite values are
   enforced by the type) of shape [n, length, dof] with the request's dt and torques;
3. the first state is *exactly* (q0, p0), bit for bit (checks 2 and 3 are
   :func:`hamcheck.types.check_answer`, which raises :class:`GeneratorOutputError`, a
   :class:`ConformanceError`);
4. the same request (same seed) gives identical trajectories twice (determinism per seed);
5. causal generators (``causal = True``) are prefix-consistent: the first L rows of a longer
   request equal the answer to the shorter one.

Requests use random initial states in the simulator's range (q, q̇ ~ U(−π/3, π/3), p = M(q) q̇)
and sinusoidal torques, all from ``seed``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hamcheck.errors import ConformanceError, GeneratorOutputError
from hamcheck.types import SampleRequest, Trajectories, check_answer

__all__ = [
    "DEFAULT_LENGTHS",
    "ConformanceError",
    "GeneratorOutputError",
    "check_answer",
    "check_generator",
    "make_request",
]

DEFAULT_LENGTHS = (1, 2, 10, 100, 1000)


def make_request(
    arm: Any, n: int = 3, length: int = 100, seed: int = 0, dt: float = 2e-4
) -> SampleRequest:
    """A request of n trajectories of ``length`` rows from random states, sinusoidal torques."""
    from hamcheck.arms import load
    from hamcheck.data import torques
    from hamcheck.oracles import PinocchioHamiltonian

    arm = load(arm)
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-np.pi / 3, np.pi / 3, size=(n, arm.dof))
    qdot0 = rng.uniform(-np.pi / 3, np.pi / 3, size=(n, arm.dof))
    p0 = PinocchioHamiltonian(arm).momentum(q0, qdot0)
    tau = torques("sinusoidal", arm, n=n, length=length, dt=dt, seed=seed)
    return SampleRequest(arm=arm, q0=q0, p0=p0, tau=tau, dt=dt, seed=seed)


def _fail(what: str, length: int | None = None) -> ConformanceError:
    where = f" (length {length})" if length is not None else ""
    return ConformanceError(f"{what}{where}")


def check_generator(
    cls: Any,
    arm: Any = "2dof",
    *,
    checkpoint: Any = None,
    options: dict[str, Any] | None = None,
    guidance: Any = None,
    lengths: Sequence[int] = DEFAULT_LENGTHS,
    n: int = 3,
    seed: int = 0,
    causal: bool | None = None,
) -> dict[str, Any]:
    """Run every check; raise :class:`ConformanceError` on the first failure.

    ``guidance``: what ``sample`` gets (default None: no guidance). ``causal``: check prefix
    consistency (default: the generator's own ``causal`` attribute). Returns a small report:
    ``{"generator": name, "lengths": [...], "causal": bool}``.
    """
    from hamcheck.arms import load
    from hamcheck.generators.base import generator_causal

    arm = load(arm)
    if not callable(getattr(cls, "load", None)):
        raise _fail(f"{cls!r} has no load(arm, checkpoint=None, **options) classmethod")
    gen = cls.load(arm, checkpoint=checkpoint, **(options or {}))
    if not callable(getattr(gen, "sample", None)):
        raise _fail(f"{cls.__name__}.load() returned {type(gen).__name__}, which has no sample()")
    causal = generator_causal(gen) if causal is None else bool(causal)
    answers: dict[int, Trajectories] = {}
    lengths = sorted(set(int(x) for x in lengths))
    longest = make_request(arm, n=n, length=lengths[-1], seed=seed)
    for length in lengths:
        request = SampleRequest(arm=arm, q0=longest.q0, p0=longest.p0,
                                tau=longest.tau[:, :length], dt=longest.dt, seed=seed)  # fmt: skip
        where = f"length {length}"
        first = check_answer(request, gen.sample(request, guidance), where=where)
        again = check_answer(request, gen.sample(request, guidance), where=where)
        if not (np.array_equal(first.q, again.q) and np.array_equal(first.p, again.p)):
            raise _fail("the same request with the same seed gave different trajectories", length)
        answers[length] = first
    if causal:
        full = answers[lengths[-1]]
        for length, traj in answers.items():
            if not (np.allclose(full.q[:, :length], traj.q, rtol=1e-9, atol=1e-12)
                    and np.allclose(full.p[:, :length], traj.p, rtol=1e-9, atol=1e-12)):  # fmt: skip
                raise _fail("causal = True, but the first rows of a longer request differ", length)
    return {"generator": getattr(gen, "name", cls.__name__), "lengths": lengths, "causal": causal}
