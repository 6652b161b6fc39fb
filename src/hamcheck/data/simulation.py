"""``hamcheck.data.simulate``: datasets of filtered MuJoCo trajectories under a torque policy."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hamcheck.arms import Arm, load, mechanics
from hamcheck.arms.record import record
from hamcheck.data.filters import REASONS, Filters, default_filters, rejections
from hamcheck.data.policies import sample_policy
from hamcheck.data.rollout import check_actuators, rollout
from hamcheck.errors import InputError
from hamcheck.types import Trajectories

DEFAULT_DT = 2e-4  # s between recorded rows (the paper's Δt)
INIT_RANGE = math.pi / 3  # q and q̇ each ~ U(−π/3, π/3) per joint
ROUND_SIZE = 512  # trajectories simulated per round: bounds memory, keeps the bar moving
MIN_ROUND = 16  # redraw in batches of at least this many (a round has fixed overheads)


def _take(params: dict, index: np.ndarray, batch: int) -> dict:
    """Select kept trajectories from per-trajectory parameter arrays (leading axis = batch)."""
    out = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out[key] = _take(value, index, batch)
        elif isinstance(value, np.ndarray) and value.ndim and value.shape[0] == batch:
            out[key] = value[index]
        else:
            out[key] = value
    return out


def _concat(parts: list[dict]) -> dict:
    out = {}
    for key, first in parts[0].items():
        if isinstance(first, dict):
            out[key] = _concat([p[key] for p in parts])
        elif isinstance(first, np.ndarray) and first.ndim:
            out[key] = _pad_concat([p[key] for p in parts])
        else:
            out[key] = first
    return out


def _pad_concat(arrays: list[np.ndarray]) -> np.ndarray:
    """Concatenate along axis 0, NaN-padding ragged trailing axes (spline waypoints)."""
    shape = np.max([a.shape for a in arrays], axis=0)
    if all(a.shape[1:] == tuple(shape[1:]) for a in arrays):
        return np.concatenate(arrays)
    padded = []
    for a in arrays:
        full = np.full((a.shape[0], *shape[1:]), np.nan)
        full[tuple(slice(0, s) for s in a.shape)] = a
        padded.append(full)
    return np.concatenate(padded)


#: How p = M(q)q̇ and V(q) are computed (see :func:`simulate`).
MOMENTA = ("batched", "mujoco")


# Over 100 lines with its argument list and docstring: the one documented entry point, whose
# seeded draws run in a fixed order and whose meta record rebuilds a dataset bit for bit.
def simulate(
    arm: Arm | str,
    policy: str,
    n: int,
    length: int = 1000,
    seed: int = 0,
    *,
    dt: float = DEFAULT_DT,
    integrator: str = "rk4",
    substeps: int = 1,
    hold: str = "linear",
    filters: Filters | None = None,
    max_draws: int | None = None,
    nthread: int | None = None,
    progress: bool = False,
    momenta: str = "batched",
    init_range: float = INIT_RANGE,
    actuators: str = "zero",
) -> Trajectories:
    """Simulate ``n`` kept trajectories of ``length`` rows of ``arm`` under ``policy``.

    Initial q and q̇ are uniform in (−r, r) per joint, r = ``init_range`` (default π/3),
    except that a limited joint's q is drawn inside its range (:func:`initial_angle_ranges`);
    torques come from
    :func:`hamcheck.data.policies.sample_policy`; trajectories failing the Appendix B filters
    are redrawn until ``n`` are kept, at most ``max_draws`` in all (default 10·n + 1000).
    Rejections per reason are in ``meta["rejected"]``. Reproducible from ``seed``. On an arm
    that is not conservative, each row's ``f_arm`` (the arm's own force,
    :mod:`hamcheck.arms.forces`) is recorded too.

    ``actuators``: the arm's own MuJoCo actuators at zero control ("zero": a servo's pull
    towards q = 0 is part of the motion and of f_arm) or switched off ("off"); recorded in
    ``meta["actuators"]``. The policy's torques are always generalized forces
    (``qfrc_applied``), whatever the arm's actuators.

    ``momenta``: "batched" (:func:`hamcheck.arms.mechanics.momentum_and_potential`) or
    "mujoco", MuJoCo one state at a time, which the two agree with to 1e-12 but not bit for
    bit: the shipped checkpoints' training sets were made with "mujoco", which rebuilds them
    (and their recorded sha256) exactly.
    """
    check_actuators(actuators)
    if momenta not in MOMENTA:
        raise InputError(f"unknown momenta {momenta!r}; choose one of {', '.join(MOMENTA)}")
    arm = load(arm)
    if n < 1 or length < 2:
        raise InputError(f"need n >= 1 and length >= 2, got n={n}, length={length}")
    if not (math.isfinite(init_range) and init_range > 0):
        raise InputError(f"init_range must be a positive number, got {init_range}")
    if max_draws is not None and int(max_draws) < 1:
        raise InputError(f"max_draws must be >= 1, got {max_draws}")
    filters = filters or default_filters(arm.name)
    max_draws = max_draws or 10 * n + 1000
    centre, half = initial_angle_ranges(arm.model, init_range)
    limited = (half != init_range) | (centre != 0)  # joints whose q0 is mapped into a range
    seeds = np.random.SeedSequence(seed)
    dof = arm.dof

    kept_q, kept_v, kept_p, kept_tau, kept_params = [], [], [], [], []
    rejected = dict.fromkeys(REASONS, 0)
    n_kept = drawn = n_rejected = 0
    bar = _bar(progress, n, f"simulate {arm.name}/{policy}")
    try:
        while n_kept < n:
            if drawn >= max_draws:
                raise InputError(
                    f"kept only {n_kept} of {n} trajectories after {drawn} draws "
                    f"(rejected: {_fmt(rejected)}); relax the filters (hamcheck simulate "
                    "--max-qvel, --max-qacc, --max-energy, --max-energy-growth; Filters in "
                    "Python), start gentler (--init-range) or allow more draws (--max-draws)"
                )
            # First round: exactly n. Later rounds: what the observed keep rate needs, +10%.
            rate, margin = (n_kept / drawn, 1.1) if drawn else (1.0, 1.0)
            want = math.ceil((n - n_kept) / max(rate, 0.05) * margin)
            batch = int(min(ROUND_SIZE, max_draws - drawn, max(want, MIN_ROUND)))
            rng = np.random.default_rng(seeds.spawn(1)[0])
            q0 = rng.uniform(-init_range, init_range, size=(batch, dof))
            if limited.any():  # the same draws, mapped into each limited joint's range
                q0[:, limited] = centre[limited] + q0[:, limited] * (half[limited] / init_range)
            qdot0 = rng.uniform(-init_range, init_range, size=(batch, dof))
            tau, params = sample_policy(policy, dof, batch, length, dt, rng, arm_name=arm.name)
            qpos, qvel = rollout(
                arm, q0, qdot0, tau, dt, integrator=integrator, substeps=substeps, hold=hold,
                nthread=nthread, actuators=actuators,
            )  # fmt: skip
            if momenta == "mujoco":  # the per-state loop the shipped data were made with
                p, potential = mechanics.momentum_and_potential_mujoco(arm.model, qpos, qvel)
            else:
                p, potential = mechanics.momentum_and_potential(arm.model, qpos, qvel, nthread)
            energy = 0.5 * np.einsum("ntd,ntd->nt", qvel, p) + potential
            fails = rejections(qpos, qvel, energy, dt, filters)
            bad = np.zeros(batch, dtype=bool)
            for reason, mask in fails.items():
                rejected[reason] += int(mask.sum())
                bad |= mask
            good = np.flatnonzero(~bad)[: n - n_kept]
            drawn += batch
            n_rejected += int(bad.sum())
            kept_q.append(qpos[good])
            kept_v.append(qvel[good])
            kept_p.append(p[good])
            kept_tau.append(tau[good])
            kept_params.append(_take(params, good, batch))
            n_kept += good.size
            if bar is not None:
                bar.update(good.size)
                bar.set_postfix(drawn=drawn, rejected=n_rejected)
    finally:
        if bar is not None:
            bar.close()

    from hamcheck import __version__

    meta = {
        **record(arm),  # the compiled arm (MJB) and its hashes: hamcheck.arms.record
        "policy": policy,
        "params": _concat(kept_params),
        "seed": int(seed),
        "integrator": integrator.lower(),
        "substeps": int(substeps),
        "torque_hold": hold,
        "actuators": actuators,
        "momenta": momenta,
        "init_range": float(init_range),
        "init_q_centre": centre,
        "init_q_halfwidth": half,
        "filters": {
            k: (list(v) if isinstance(v, tuple) else v) for k, v in filters.as_dict().items()
        },
        "drawn": int(drawn),
        "rejected": rejected,
        "n_rejected": int(n_rejected),
        "hamcheck_version": __version__,
    }
    if not arm.conservative:
        from hamcheck.arms.forces import DEFINITION

        meta["f_arm"] = DEFINITION
    traj = Trajectories(
        q=np.concatenate(kept_q),
        p=np.concatenate(kept_p),
        tau=np.concatenate(kept_tau),
        dt=dt,
        qdot=np.concatenate(kept_v),
        meta=meta,
    )
    if arm.conservative:
        return traj
    from hamcheck.data.arm_forces import with_arm_forces

    return with_arm_forces(
        traj, arm, integrator=integrator, substeps=substeps, from_momenta=False,
        actuators=actuators,
    )  # fmt: skip


def initial_angle_ranges(
    model: Any, init_range: float = INIT_RANGE
) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half-width) [nv] of each joint's initial q: (0, ``init_range``) for a joint
    without limits; for a limited joint with range (lo, hi), the window of half-width
    min(init_range, (hi − lo)/2) at the middle of its range, so that every draw starts inside
    the range (a joint started beyond its limit is thrown back by the limit's force)."""
    centre = np.zeros(model.nv)
    half = np.full(model.nv, float(init_range))
    for j in range(model.njnt):
        if not model.jnt_limited[j]:
            continue
        lo, hi = (float(x) for x in model.jnt_range[j])
        dof = int(model.jnt_dofadr[j])
        centre[dof] = 0.5 * (lo + hi)
        half[dof] = min(float(init_range), 0.5 * (hi - lo))
    return centre, half


def _fmt(rejected: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in rejected.items() if v) or "none"


def _bar(enabled: bool, total: int, desc: str) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="traj", dynamic_ncols=True)
