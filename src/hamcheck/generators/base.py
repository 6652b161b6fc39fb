"""The generator protocol: what ``hamcheck eval`` and plugins rely on. (Its design notes,
``design.md``, are not in this repository: they live in ``../shared/`` beside the checkout.)

A generator class provides

- ``load(arm, checkpoint=None, **options)`` (classmethod): a ready-to-sample instance for
  ``arm``; unknown options and a checkpoint of another kind or arm are :class:`InputError`;
- ``sample(request, guidance) -> Trajectories``: ``request.n`` trajectories of
  ``request.length`` steps whose first state is exactly ``(request.q0, request.p0)``.

:func:`check_sample` is the part of that contract a generator can check on its own output.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from hamcheck.types import SampleRequest, Trajectories


@runtime_checkable
class Generator(Protocol):
    name: str

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> Generator: ...

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories: ...


def guidance_name(guidance: Any) -> str:
    """'none' for no guidance (None, the string 'none' or an object named 'none')."""
    if guidance is None:
        return "none"
    if isinstance(guidance, str):
        return guidance
    return str(getattr(guidance, "name", type(guidance).__name__))


def check_sample(request: SampleRequest, traj: Trajectories) -> Trajectories:
    """Raise ``AssertionError`` unless ``traj`` answers ``request`` (shape, first state)."""
    want = (request.n, request.length, request.q0.shape[1])
    got = (traj.n, traj.length, traj.dof)
    if got != want:
        raise AssertionError(f"generator returned [N, T, d] = {got}, the request asks {want}")
    if not (np.array_equal(traj.q[:, 0], request.q0) and np.array_equal(traj.p[:, 0], request.p0)):
        raise AssertionError("generator output does not start exactly at (q0, p0)")
    return traj
