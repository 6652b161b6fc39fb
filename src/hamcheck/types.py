"""Plain containers shared by every layer: Trajectories and SampleRequest, and the one check
that a generator's answer fits its request (:func:`check_answer`).

Both hold numpy arrays (torch/JAX arrays are accepted through ``np.asarray``) and validate
their shapes and values on construction, raising ``ValueError`` that names what is wrong.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hamcheck.errors import GeneratorOutputError, InputError


def _as_float_array(name: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not a numeric array: {exc}") from None
    if arr.ndim != ndim:
        raise InputError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    return arr


def _check_finite(name: str, arr: np.ndarray) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])
        shown = ", ".join(str(i) for i in rows[:10]) + (" ..." if rows.size > 10 else "")
        raise InputError(f"{name} has non-finite values in trajectories [{shown}]")


def _check_dt(dt: Any) -> float:
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise InputError(f"dt must be a number, got {dt!r}") from None
    if not np.isfinite(dt) or dt <= 0:
        raise InputError(f"dt must be a positive finite number of seconds, got {dt}")
    return dt


@dataclass(frozen=True, eq=False)
class Trajectories:
    """A batch of N trajectories of T steps.

    q, p: [N, T, d] positions and momenta p = M(q) q̇; tau: [N, T, d_tau] applied torques;
    dt: seconds between rows. ``qdot`` ([N, T, d]) is optional (simulated data carries it);
    ``meta`` holds provenance (policy, seed, arm, ...) and travels through save/load.
    ``f_arm`` ([N, T, d], optional) is the generalized force the arm's own model exerts on
    itself at each row (damping, friction, limits, its actuators:
    :mod:`hamcheck.arms.forces`), so that ṗ = −∂H/∂q + τ + f_arm; None means 0 (a
    conservative arm). :attr:`force` is the total τ + f_arm the residuals use.
    """

    q: np.ndarray
    p: np.ndarray
    tau: np.ndarray
    dt: float
    qdot: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    f_arm: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = _as_float_array("q", self.q, 3)
        p = _as_float_array("p", self.p, 3)
        tau = _as_float_array("tau", self.tau, 3)
        if p.shape != q.shape:
            raise InputError(f"p has shape {p.shape} but q has shape {q.shape}")
        if tau.shape[:2] != q.shape[:2]:
            raise InputError(
                f"tau has shape {tau.shape}; expected [N, T, d_tau] = {q.shape[:2]} x d_tau"
            )
        if q.shape[1] < 1:
            raise InputError("trajectories must have at least one time step")
        arrays = {"q": q, "p": p, "tau": tau}
        if self.qdot is not None:
            qdot = _as_float_array("qdot", self.qdot, 3)
            if qdot.shape != q.shape:
                raise InputError(f"qdot has shape {qdot.shape} but q has shape {q.shape}")
            arrays["qdot"] = qdot
        if self.f_arm is not None:
            f_arm = _as_float_array("f_arm", self.f_arm, 3)
            if f_arm.shape != q.shape:
                raise InputError(f"f_arm has shape {f_arm.shape} but q has shape {q.shape}")
            if tau.shape != q.shape:
                raise InputError(
                    f"f_arm needs one torque per coordinate: tau has shape {tau.shape}, q {q.shape}"
                )
            arrays["f_arm"] = f_arm
        for name, arr in arrays.items():
            _check_finite(name, arr)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "dt", _check_dt(self.dt))
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @property
    def length(self) -> int:
        return self.q.shape[1]

    @property
    def dof(self) -> int:
        return self.q.shape[2]

    @property
    def force(self) -> np.ndarray:
        """The total generalized force τ + f_arm [N, T, d] (``tau`` itself when f_arm is None)."""
        return self.tau if self.f_arm is None else self.tau + self.f_arm

    def window(self, length: int) -> Trajectories:
        """The first ``length`` steps of every trajectory."""
        if not 1 <= length <= self.length:
            raise InputError(f"window length must be in 1..{self.length}, got {length}")
        return replace(
            self,
            q=self.q[:, :length],
            p=self.p[:, :length],
            tau=self.tau[:, :length],
            qdot=None if self.qdot is None else self.qdot[:, :length],
            f_arm=None if self.f_arm is None else self.f_arm[:, :length],
        )

    def select(self, index: Any) -> Trajectories:
        """A subset of the trajectories (an index array, a slice or a boolean mask over N)."""
        pick = np.arange(self.n)[index]
        pick = np.atleast_1d(pick)
        return replace(
            self,
            q=self.q[pick],
            p=self.p[pick],
            tau=self.tau[pick],
            qdot=None if self.qdot is None else self.qdot[pick],
            f_arm=None if self.f_arm is None else self.f_arm[pick],
        )

    def __repr__(self) -> str:
        return (
            f"Trajectories(n={self.n}, length={self.length}, dof={self.dof}, "
            f"d_tau={self.tau.shape[2]}, dt={self.dt:g})"
        )


@dataclass(frozen=True, eq=False)
class SampleRequest:
    """What a generator is asked for: N trajectories of T steps from (q0, p0) under tau.

    q0, p0: [N, d]; tau: [N, T, d_tau]; dt: seconds between rows; seed: for the generator's
    noise. ``arm`` is an :class:`hamcheck.arms.Arm` (or anything with ``.dof``).
    """

    arm: Any
    q0: np.ndarray
    p0: np.ndarray
    tau: np.ndarray
    dt: float
    seed: int = 0

    def __post_init__(self) -> None:
        q0 = _as_float_array("q0", self.q0, 2)
        p0 = _as_float_array("p0", self.p0, 2)
        tau = _as_float_array("tau", self.tau, 3)
        if p0.shape != q0.shape:
            raise InputError(f"p0 has shape {p0.shape} but q0 has shape {q0.shape}")
        if tau.shape[0] != q0.shape[0]:
            raise InputError(f"tau has {tau.shape[0]} trajectories but q0 has {q0.shape[0]}")
        dof = getattr(self.arm, "dof", None)
        if dof is not None and q0.shape[1] != dof:
            raise InputError(f"q0 has {q0.shape[1]} dimensions but the arm has {dof} dof")
        for name, arr in {"q0": q0, "p0": p0, "tau": tau}.items():
            _check_finite(name, arr)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "dt", _check_dt(self.dt))
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def n(self) -> int:
        return self.q0.shape[0]

    @property
    def length(self) -> int:
        return self.tau.shape[1]


def check_answer(
    request: SampleRequest,
    traj: Any,
    *,
    where: str | None = None,
    generator: str | None = None,
    coerce: bool = False,
) -> Trajectories:
    """``traj`` if it answers ``request``, else :class:`~hamcheck.errors.GeneratorOutputError`.

    The one output check of the generator protocol, used by the built-in generators, by
    ``hamcheck.testing`` and by the evaluation pipeline. It checks, in this order:

    1. the type: :class:`Trajectories` (with ``coerce=True``, an object with ``q``, ``p``,
       ``tau`` and ``dt`` attributes is converted first, which validates it);
    2. the shape [N, T, d] = (request.n, request.length, dof of q0);
    3. ``dt`` equal to the request's;
    4. ``tau`` equal to the request's torques;
    5. the first state *exactly* (q0, p0), bit for bit;
    6. finite q and p.

    ``where`` (e.g. ``"length 100"``) is appended to the message in parentheses, and
    ``generator`` (a name) prefixes it, so one failure reads as one line.
    """

    def fail(what: str) -> GeneratorOutputError:
        who = f"generator {generator!r}: " if generator else ""
        return GeneratorOutputError(f"{who}{what}" + (f" ({where})" if where else ""))

    if not isinstance(traj, Trajectories):
        fields = ("q", "p", "tau", "dt")
        if not (coerce and all(hasattr(traj, f) for f in fields)):
            raise fail(f"sample() must return hamcheck.Trajectories, got {type(traj).__name__}")
        try:
            traj = Trajectories(q=traj.q, p=traj.p, tau=traj.tau, dt=traj.dt)
        except InputError as exc:
            raise fail(f"sample() returned invalid trajectories: {exc}") from None
    want = (request.n, request.length, request.q0.shape[1])
    got = (traj.n, traj.length, traj.dof)
    if got != want:
        raise fail(f"sample() returned [N, T, d] = {got}, the request asks {want}")
    if traj.dt != request.dt:
        raise fail(f"sample() returned dt={traj.dt}, the request has dt={request.dt}")
    if traj.tau.shape != request.tau.shape or not np.array_equal(traj.tau, request.tau):
        raise fail("sample() must return the request's torques as tau")
    for name, got_0, want_0 in (("q", traj.q[:, 0], request.q0), ("p", traj.p[:, 0], request.p0)):
        if not np.array_equal(got_0, want_0):
            raise fail(
                f"the first state's {name} is not exactly the request's {name}0: the output "
                "must start exactly at (q0, p0)"
            )
    if not (np.isfinite(traj.q).all() and np.isfinite(traj.p).all()):
        raise fail("sample() returned non-finite states")
    return traj
