"""Batched native MuJoCo rollout of open-loop joint torques (the simulator behind
``hamcheck.data.simulate`` and ``hamcheck.oracles.MujocoOracle``).

Conventions
- Row i of a trajectory is the state at t_i = i·dt; row 0 is the initial state.
- ``tau[:, i]`` is the torque signal sampled at t_i. Between rows the simulator applies
  - ``hold="linear"`` (default): the linear interpolant of the samples, evaluated at the middle
    of each physics step (for one step per row: (τ_i + τ_{i+1}) / 2). This makes the recorded
    rows satisfy Hamilton's equations with the recorded τ to O(dt²), like the states do.
  - ``hold="zoh"``: τ_i held over the whole row interval (zero-order hold), as a plain control
    loop would do; the recorded data then satisfy ṗ = −∂H/∂q + τ only to O(dt).
- Torques are generalized joint forces, applied through ``qfrc_applied`` (bit-identical to
  gear-1 motors driven through ``ctrl``).
- ``substeps`` physics steps of dt/substeps per recorded row (the paper: implicit, 2 × 1e-4 s).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterator
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.mujoco_warnings import captured, stopped_steps

INTEGRATORS = ("rk4", "euler", "implicit", "implicitfast")
HOLDS = ("linear", "zoh")
#: What the arm's own MuJoCo actuators do while hamcheck drives it through ``qfrc_applied``:
#: "zero", they act at ``ctrl`` = 0 (a position servo pulls towards q = 0; their force is part
#: of f_arm); "off", MuJoCo's actuation is disabled and τ is the only drive.
ACTUATORS = ("zero", "off")


def check_actuators(actuators: str) -> str:
    if actuators not in ACTUATORS:
        raise InputError(
            f"unknown actuators setting {actuators!r}; choose one of {', '.join(ACTUATORS)}"
        )
    return actuators


def recorded_actuators(meta: Any) -> str:
    """The actuators setting a dataset's ``meta`` records ("zero" for data that record none)."""
    return check_actuators(str(meta.get("actuators", "zero")))


def configured_model(
    arm: Any, dt: float, integrator: str = "rk4", substeps: int = 1, actuators: str = "zero"
) -> Any:
    """A private copy of the arm's MjModel with the requested step and integrator, and its
    own actuators at zero control or switched off (``actuators``, :data:`ACTUATORS`)."""
    import mujoco

    key = str(integrator).lower()
    if key not in INTEGRATORS:
        raise InputError(
            f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}"
        )
    if int(substeps) < 1:
        raise InputError(f"substeps must be >= 1, got {substeps}")
    check_actuators(actuators)
    model = copy.deepcopy(arm.model)
    model.opt.timestep = float(dt) / int(substeps)
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{key.upper()}")
    if actuators == "off":
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    return model


def step_torques(tau: np.ndarray, substeps: int, hold: str) -> np.ndarray:
    """The generalized force of every physics step: [N, (T-1)·substeps, d]."""
    if hold not in HOLDS:
        raise InputError(f"unknown torque hold {hold!r}; choose one of {', '.join(HOLDS)}")
    start, end = tau[:, :-1], tau[:, 1:]
    if hold == "zoh":
        return np.repeat(start, substeps, axis=1)
    frac = (np.arange(substeps) + 0.5) / substeps  # middle of each physics step within a row
    steps = start[:, :, None, :] + frac[None, None, :, None] * (end - start)[:, :, None, :]
    return steps.reshape(tau.shape[0], -1, tau.shape[2])


def _chunks(n: int, size: int) -> Iterator[slice]:
    for lo in range(0, n, size):
        yield slice(lo, min(n, lo + size))


def rollout(
    arm: Any,
    q0: np.ndarray,
    qdot0: np.ndarray,
    tau: np.ndarray,
    dt: float,
    *,
    integrator: str = "rk4",
    substeps: int = 1,
    hold: str = "linear",
    nthread: int | None = None,
    chunk: int = 256,
    progress: Any = None,
    actuators: str = "zero",
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate N trajectories of T rows; returns (qpos, qvel), each [N, T, d].

    q0, qdot0: [N, d]; tau: [N, T, d]. ``progress``: an optional tqdm bar advanced by N.
    Runs MuJoCo's native multi-threaded ``mujoco.rollout`` over chunks of trajectories.
    ``actuators``: the arm's own actuators at zero control ("zero") or off (:data:`ACTUATORS`).
    A trajectory MuJoCo stopped as unstable is NaN from there on; MuJoCo's warnings are
    counted, not printed (:mod:`hamcheck.mujoco_warnings`).
    """
    import mujoco
    from mujoco import rollout as mj_rollout

    model = configured_model(arm, dt, integrator, substeps, actuators)
    q0, qdot0, tau = (np.asarray(a, dtype=np.float64) for a in (q0, qdot0, tau))
    n, length, dof = tau.shape
    if q0.shape != (n, dof) or qdot0.shape != (n, dof) or dof != model.nv:
        raise InputError(
            f"rollout shapes disagree: q0 {q0.shape}, qdot0 {qdot0.shape}, tau {tau.shape}, "
            f"arm dof {model.nv}"
        )
    qpos = np.empty((n, length, dof))
    qvel = np.empty((n, length, dof))
    qpos[:, 0], qvel[:, 0] = q0, qdot0
    if length == 1 or n == 0:
        return qpos, qvel

    spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    off_q = mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_TIME))
    off_v = off_q + model.nq
    nthread = nthread or os.cpu_count() or 1
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    scratch = datas[0]
    state_size = mujoco.mj_stateSize(model, spec)
    # One thread pool for all chunks; nthread=1 runs on the calling thread.
    with mj_rollout.Rollout(nthread=0 if nthread == 1 else nthread) as pool, captured() as tally:
        for part in _chunks(n, chunk):
            m_part = part.stop - part.start
            init = np.empty((m_part, state_size))
            for k, i in enumerate(range(part.start, part.stop)):
                mujoco.mj_resetData(model, scratch)
                scratch.qpos[:], scratch.qvel[:] = q0[i], qdot0[i]
                mujoco.mj_getState(model, scratch, init[k], spec)
            controls = step_torques(tau[part], substeps, hold)
            state, _ = pool.rollout(
                model,
                datas,
                init,
                controls,
                control_spec=int(mujoco.mjtState.mjSTATE_QFRC_APPLIED),
            )
            recorded = state[:, substeps - 1 :: substeps]
            qpos[part, 1:] = recorded[:, :, off_q : off_q + model.nq]
            qvel[part, 1:] = recorded[:, :, off_v : off_v + model.nv]
            # MuJoCo's reset state is no motion of the arm: NaN, which the filters reject.
            stopped = stopped_steps(state, model.opt.timestep)[:, substeps - 1 :: substeps]
            qpos[part, 1:][stopped] = qvel[part, 1:][stopped] = np.nan
            tally.stopped += int(stopped.any(axis=1).sum())
            if progress is not None:
                progress.update(m_part)
    return qpos, qvel
