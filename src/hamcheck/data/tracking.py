"""The ``tracking`` torque policy: joint-space PD tracking of a smooth random reference through
the arm's own inverse dynamics (gravity compensation included), for any arm (a 2-DoF toy or
a 7-DoF Panda).

    τ = clip(ID(q̂, q̇, r̈ + ω² (r − q̂) + 2ζω (ṙ − q̇)) + b q̇,  effort limits)

- r: :mod:`hamcheck.data.reference` (a few low-frequency bumps from the drawn q0, kept inside
  each limited joint's range less a margin);
- ID(q, q̇, a) = M(q) a + C(q, q̇) q̇ + g(q): Pinocchio's RNEA on the arm's model, so the PD
  acts on each joint's acceleration alike (the same ω on a 20 kg shoulder and a 0.1 kg
  wrist) and gravity is held up exactly: one default for any arm. A PD on torques with
  diagonal gains is not enough: M's off-diagonal terms couple the joints, and on the Panda
  or the SO-101 most draws then exceed the default acceleration filter;
- ω = ``bandwidth``, ζ = ``damping_ratio``;
- clip: MuJoCo's joint force range (``jnt_actfrcrange`` where ``jnt_actfrclimited``; a URDF's
  ``<limit effort>``); a joint without one is not clipped.

The controller is closed-loop but causal with a one-row delay, so that the recorded τ replays
through the open-loop :func:`hamcheck.data.rollout.rollout` (the MuJoCo oracle) exactly: τ_0
comes from the state at row 0; at row i, τ_{i+1} comes from the state at row i predicted one
row ahead (q̂ = q_i + dt q̇_i) and the reference at t_{i+1}; the step from row i to i+1 then
applies τ between τ_i and τ_{i+1} as the open-loop rollout does (``hold``). The recorded τ
is the generalized force applied (``qfrc_applied``). The arm's viscous joint damping
(``<dynamics damping>``) is compensated too: on a light link (the double pendulum's) it
would otherwise decelerate the arm beyond the acceleration filter. Dry friction and joint
limits are not: they stay part of the arm's motion (f_arm), which the PD corrects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from hamcheck.data import reference as ref
from hamcheck.data.policies import record_times
from hamcheck.data.rollout import configured_model, step_torques
from hamcheck.devices import torch_threads_kept
from hamcheck.errors import InputError
from hamcheck.mujoco_warnings import captured

EFFORT_SHARE = 0.8  # of each effort limit, the most the reference itself may ask
SHRINK = (1.0, 0.5, 0.25, 0.0)  # the factors tried on a reference's bumps, largest first
EFFORT_CHECKS = 50  # times along the reference where its torque is checked
BANDWIDTH = 30.0  # rad/s: settles in ~0.15 s, within the default 0.2 s horizon
DAMPING_RATIO = 1.0
HOLD_TRIES = 50  # redraws of a start the arm cannot hold, before it is simulated as it is


def effort_bounds(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [nv] generalized-force bounds: the joint's force range where MuJoCo limits
    it (``jnt_actfrclimited``), ±inf elsewhere."""
    return ref.per_dof_bounds(model, model.jnt_actfrclimited, model.jnt_actfrcrange)


class InverseDynamics:
    """τ [n, nv] = ID(q, q̇, q̈) for a batch of states: Pinocchio's RNEA, threaded."""

    def __init__(self, model: Any, nthread: int) -> None:
        import pinocchio as pin

        from hamcheck.arms.pinocchio_model import build_pinocchio_model

        self._pin = pin
        self._model = build_pinocchio_model(model)
        self._nthread = max(1, int(nthread))
        self._pool = pin.ModelPool(self._model, self._nthread)
        self._qpos0 = np.asarray(model.qpos0, dtype=np.float64)

    def __call__(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        q_pin = np.asfortranarray((q - self._qpos0).T)  # Pinocchio's zero is qpos0
        v, a = (np.asfortranarray(x.T) for x in (qdot, qddot))
        with torch_threads_kept():
            tau = self._pin.rneaInParallel(self._nthread, self._pool, q_pin, v, a)
        return np.ascontiguousarray(np.reshape(tau, q_pin.shape).T)  # one state comes back 1-D


class EffortCheck:
    """Whether following a reference exactly asks at most ``EFFORT_SHARE`` of each joint's
    effort limit: the arm's inverse dynamics, its viscous damping and its effort bounds."""

    def __init__(self, model: Any, nthread: int | None = None) -> None:
        self.low, self.high = effort_bounds(model)
        self.limited = bool(np.isfinite(self.low).any() or np.isfinite(self.high).any())
        self.dynamics = InverseDynamics(model, nthread or 1)
        self.damping = np.asarray(model.dof_damping, dtype=np.float64)

    def fits(self, reference: ref.Reference, length: int, dt: float) -> np.ndarray:
        """[n] bool, checked at ``EFFORT_CHECKS`` times along the ``length`` rows."""
        times = record_times(length, dt)[:: max(1, (length - 1) // EFFORT_CHECKS)]
        low, high = EFFORT_SHARE * self.low, EFFORT_SHARE * self.high
        ok = np.ones(reference.q0.shape[0], dtype=bool)
        for t in times:
            r, rdot, rddot = reference.at(float(t))
            tau = self.dynamics(r, rdot, rddot) + self.damping * rdot
            ok &= ((tau >= low) & (tau <= high)).all(axis=1)
        return ok


def within_effort(
    reference: ref.Reference, check: EffortCheck, length: int, dt: float
) -> ref.Reference:
    """The reference with each trajectory's bumps shrunk (a factor in :data:`SHRINK`, the
    largest that fits) until following it exactly asks at most ``EFFORT_SHARE`` of each
    joint's effort limit at every checked time: the feedback then has headroom, and a heavy
    arm (the Panda's shoulder holds ~60 N·m of gravity against an 87 N·m limit) is not asked
    for more than it has. A trajectory whose glide alone does not fit keeps no bumps."""
    if not check.limited:
        return reference
    fits = np.stack([
        check.fits(replace(reference, scale=reference.scale * factor), length, dt)
        for factor in SHRINK
    ])  # fmt: skip
    # the first factor that fits, else the smallest (0: the glide alone)
    chosen = np.where(fits.any(axis=0), np.argmax(fits, axis=0), len(SHRINK) - 1)
    factors = np.asarray(SHRINK)[chosen]
    return replace(reference, scale=reference.scale * factors[:, None])


def held_starts(
    model: Any,
    q0: np.ndarray,
    qdot0: np.ndarray,
    redraw: Callable[[int], tuple[np.ndarray, np.ndarray]],
    length: int,
    dt: float,
    nthread: int | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """(q0, q̇0, redrawn): the starts [n, d] with each one the arm cannot hold redrawn by
    ``redraw(k)`` (k new starts), up to ``HOLD_TRIES`` times, and the count of redraws.

    A start is held when the reference's glide alone from it asks at most ``EFFORT_SHARE``
    of each effort limit. Where it does not, the arm cannot hold itself there (Baxter's
    shoulders, whose real springs the URDF leaves out, or Talos's wrist), the controller
    saturates and the arm falls: a trajectory the filters reject, which says nothing about
    the controller. An arm that holds every start draws nothing more, bit for bit."""
    check = EffortCheck(model, nthread)
    if not check.limited:
        return q0, qdot0, 0
    q0, qdot0, redrawn = q0.copy(), qdot0.copy(), 0
    for _ in range(HOLD_TRIES):
        bad = np.flatnonzero(~check.fits(ref.glide_only(model, q0, qdot0), length, dt))
        if not bad.size:
            break
        q0[bad], qdot0[bad] = redraw(bad.size)
        redrawn += int(bad.size)
    return q0, qdot0, redrawn


def track(
    arm: Any,
    q0: np.ndarray,
    qdot0: np.ndarray,
    length: int,
    dt: float,
    rng: np.random.Generator,
    *,
    integrator: str = "rk4",
    substeps: int = 1,
    hold: str = "linear",
    actuators: str = "zero",
    nthread: int | None = None,
    bandwidth: float = BANDWIDTH,
    damping_ratio: float = DAMPING_RATIO,
    amplitude: float = ref.AMPLITUDE,
    max_frequency: float = ref.MAX_FREQUENCY,
    margin: float = ref.MARGIN,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Simulate the tracking controller from ``q0``, ``qdot0`` [n, d] for ``length`` rows.

    Returns ``(qpos, qvel, tau, params)``, the first three [n, length, d]; ``rng`` draws the
    reference (:func:`hamcheck.data.reference.draw_reference`). ``params``: the reference's
    ``amplitude``, ``omega`` [n, d, 3], ``glide_rate`` and ``reference_scale`` [n, d];
    ``effort_low``, ``effort_high`` [n, d] (the same row for every trajectory); the knobs
    (``kp`` = ω² in 1/s², ``kd`` = 2ζω in 1/s among them) as 0-d arrays. The other keywords are those of :func:`hamcheck.data.rollout.rollout`.
    """
    import mujoco

    from hamcheck.arms import load

    _check_knobs(bandwidth, damping_ratio, amplitude, max_frequency, margin)
    model = configured_model(load(arm), dt, integrator, substeps, actuators)
    q0, qdot0 = (np.asarray(a, dtype=np.float64) for a in (q0, qdot0))
    n, dof = q0.shape
    if qdot0.shape != (n, dof) or dof != model.nv:
        raise InputError(
            f"tracking shapes disagree: q0 {q0.shape}, qdot0 {qdot0.shape}, arm dof {model.nv}"
        )
    reference = ref.draw_reference(
        rng, q0, qdot0, model, length, dt, amplitude=amplitude, max_frequency=max_frequency,
        margin=margin,
    )  # fmt: skip
    kp, kd = bandwidth**2, 2 * damping_ratio * bandwidth
    check = EffortCheck(model, nthread)
    low, high, dynamics, damping = check.low, check.high, check.dynamics, check.damping
    times = record_times(length, dt)
    reference = within_effort(reference, check, length, dt)

    def control(q: np.ndarray, qdot: np.ndarray, t: float) -> np.ndarray:
        r, rdot, rddot = reference.at(t)
        wanted = rddot + kp * (r - q) + kd * (rdot - qdot)
        return np.clip(dynamics(q, qdot, wanted) + damping * qdot, low, high)

    qpos, qvel, tau = (np.empty((n, length, dof)) for _ in range(3))
    qpos[:, 0], qvel[:, 0] = q0, qdot0
    tau[:, 0] = control(q0, qdot0, times[0])
    # One MjData per trajectory, as the open-loop rollout keeps one through each trajectory:
    # the solver's warm start then matches step for step.
    datas = [mujoco.MjData(model) for _ in range(n)]
    for data, q, qdot in zip(datas, q0, qdot0, strict=True):
        data.qpos[:], data.qvel[:] = q, qdot
    with captured() as tally:  # MuJoCo's warnings: counted, not printed
        for i in range(length - 1):
            predicted = qpos[:, i] + dt * qvel[:, i]
            tau[:, i + 1] = control(predicted, qvel[:, i], times[i + 1])
            forces = step_torques(tau[:, i : i + 2], substeps, hold)  # [n, substeps, d]
            for k, data in enumerate(datas):
                for force in forces[k]:
                    data.qfrc_applied[:] = force
                    mujoco.mj_step(model, data)
                qpos[k, i + 1], qvel[k, i + 1] = data.qpos, data.qvel
        # MuJoCo resets a state it cannot integrate and goes on from the model's initial one:
        # such a trajectory is no motion of the arm (NaN, which the filters reject)
        unstable = [k for k, data in enumerate(datas) if _went_unstable(mujoco, data)]
        qpos[unstable] = qvel[unstable] = np.nan
        tally.stopped += len(unstable)
    params = {
        **reference.params(),
        "effort_low": np.tile(low, (n, 1)),
        "effort_high": np.tile(high, (n, 1)),
        **{
            k: np.asarray(float(v))
            for k, v in (
                ("bandwidth", bandwidth),
                ("kp", kp),
                ("kd", kd),
                ("damping_ratio", damping_ratio),
                ("max_amplitude", amplitude),
                ("max_frequency", max_frequency),
                ("margin", margin),
            )
        },
    }
    return qpos, qvel, tau, params


def _went_unstable(mujoco: Any, data: Any) -> bool:
    bad = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
           mujoco.mjtWarning.mjWARN_BADQPOS)  # fmt: skip
    return any(data.warning[int(w)].number > 0 for w in bad)


def _check_knobs(bandwidth, damping_ratio, amplitude, max_frequency, margin) -> None:
    for name, value in (
        ("bandwidth", bandwidth), ("damping_ratio", damping_ratio), ("amplitude", amplitude),
        ("max_frequency", max_frequency),
    ):  # fmt: skip
        if not _is_number(value) or not 0 < float(value) < math.inf:
            raise InputError(f"tracking {name} must be a positive finite number, got {value!r}")
    if not _is_number(margin) or not 0 <= float(margin) < 0.5:
        raise InputError(f"tracking margin must be in [0, 0.5), got {margin!r}")


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.number)
