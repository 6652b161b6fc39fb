"""``hamcheck.data.simulate``: datasets of filtered MuJoCo trajectories under a torque policy."""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np

from hamcheck.arms import Arm, load, mechanics
from hamcheck.arms.record import record
from hamcheck.data.filters import REASONS, Filters, TooFewKept, default_filters, rejections
from hamcheck.data.policies import TRACKING, check_policy, sample_policy
from hamcheck.data.reference import GLIDE_RATE, MARGIN, joint_bounds
from hamcheck.data.rollout import check_actuators, rollout
from hamcheck.data.tracking import held_starts, track
from hamcheck.errors import InputError
from hamcheck.mujoco_warnings import captured
from hamcheck.types import Trajectories

DEFAULT_DT = 2e-4  # s between recorded rows (the paper's Δt)
INIT_RANGE = math.pi / 3  # q and q̇ each ~ U(−π/3, π/3) per joint
MAX_INIT_RANGE = 2 * math.pi  # one turn: a hinge's draws beyond it only repeat angles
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


@captured()  # MuJoCo's warnings of the whole call: counted, one MujocoWarning at most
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
    torque_scale: float = 1.0,
    head: int | None = None,
) -> Trajectories:
    """Simulate ``n`` kept trajectories of ``length`` rows of ``arm`` under ``policy``.

    Initial q and q̇ are uniform in (−r, r) per joint, r = ``init_range`` (default π/3),
    except that a limited joint's q is drawn inside its range (:func:`initial_angle_ranges`);
    torques come from
    :func:`hamcheck.data.policies.sample_policy`, times ``torque_scale`` (the paper's four
    policies are sized for the shipped arms: a heavier arm needs a larger scale), or for the
    ``tracking`` policy from its controller (:mod:`hamcheck.data.tracking`); trajectories failing the Appendix B filters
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

    ``head``: return only the first ``head`` of the ``n`` trajectories, bit for bit those of
    the whole set, simulating only the rounds they need (the rounds are sized for ``n``): how
    a training record's ``data.head`` hash is checked without re-simulating the whole set.
    """
    check_actuators(actuators)
    policy = check_policy(policy)
    torque_scale = _check_torque_scale(torque_scale, policy)
    if momenta not in MOMENTA:
        raise InputError(f"unknown momenta {momenta!r}; choose one of {', '.join(MOMENTA)}")
    arm = load(arm)
    _check_counts(n, length, init_range, max_draws)
    if head is not None and not 1 <= head <= n:
        raise InputError(f"head must be in 1..n ({n}), got {head}")
    wanted = n if head is None else head
    filters = filters or default_filters(arm.name)
    max_draws = max_draws or 10 * n + 1000
    # tracking starts inside the band its reference keeps to, so that it can brake in time
    margin = MARGIN if policy == TRACKING else 0.0
    centre, half = initial_angle_ranges(arm.model, init_range, margin)
    # ... at a speed its glide can shed inside that band (a 2 cm finger at 1 m/s cannot)
    speed = tracking_speeds(arm.model, half) if policy == TRACKING else None
    seeds = np.random.SeedSequence(seed)
    kept = _Kept()
    bar = _bar(progress, n, f"simulate {arm.name}/{policy}")
    try:
        while kept.count < wanted:
            if kept.drawn >= max_draws:  # worded for simulate; eval re-words it (reworded)
                raise TooFewKept(kept.count, n, kept.drawn, kept.rejected)
            batch = kept.next_batch(n, max_draws)
            # One generator per round, spawned in order: a round's draws depend on the seed
            # and the round alone.
            rng = np.random.default_rng(seeds.spawn(1)[0])
            q0, qdot0 = _initial_states(rng, batch, init_range, centre, half, speed)
            if policy == TRACKING:  # from a start the arm can hold (held_starts says why)
                redraw = partial(_initial_states, rng, init_range=init_range, centre=centre,
                                 half=half, speed=speed)  # fmt: skip
                q0, qdot0, redrawn = held_starts(arm.model, q0, qdot0, redraw, length, dt)
                kept.redrawn += redrawn
                qpos, qvel, tau, params = track(
                    arm, q0, qdot0, length, dt, rng, integrator=integrator, substeps=substeps,
                    hold=hold, actuators=actuators, nthread=nthread,
                )  # fmt: skip
            else:
                tau, params = sample_policy(
                    policy, arm.dof, batch, length, dt, rng, arm_name=arm.name
                )
                tau = tau * torque_scale if torque_scale != 1.0 else tau
                qpos, qvel = rollout(
                    arm, q0, qdot0, tau, dt, integrator=integrator, substeps=substeps,
                    hold=hold, nthread=nthread, actuators=actuators,
                )  # fmt: skip
            p, potential = _momenta(arm, qpos, qvel, momenta, nthread)
            energy = 0.5 * np.einsum("ntd,ntd->nt", qvel, p) + potential
            fails = rejections(qpos, qvel, energy, dt, filters)
            if policy == TRACKING:  # its reference never leaves a range: one that does failed
                fails["joint_range"] |= outside_ranges(arm.model, qpos)
            added = kept.add(fails, wanted, qpos, qvel, p, tau, params)
            if bar is not None:
                bar.update(added)
                bar.set_postfix(drawn=kept.drawn, rejected=kept.n_rejected)
    finally:
        if bar is not None:
            bar.close()

    from hamcheck import __version__

    meta = {
        **record(arm),  # the compiled arm (MJB) and its hashes: hamcheck.arms.record
        "policy": policy,
        "params": _concat(kept.params),
        "torque_scale": float(torque_scale),
        "seed": int(seed),
        "integrator": integrator.lower(),
        "substeps": int(substeps),
        "torque_hold": hold,
        "actuators": actuators,
        "momenta": momenta,
        "init_range": float(init_range),
        "init_q_centre": centre,
        "init_q_halfwidth": half,
        **(
            {}
            if speed is None
            else {"init_qdot_bound": np.minimum(speed, init_range), "init_redrawn": kept.redrawn}
        ),
        "filters": {
            k: (list(v) if isinstance(v, tuple) else v) for k, v in filters.as_dict().items()
        },
        "drawn": int(kept.drawn),
        "rejected": kept.rejected,
        "n_rejected": int(kept.n_rejected),
        "hamcheck_version": __version__,
    }
    if arm.conservative:
        return kept.trajectories(dt, meta)
    from hamcheck.arms.forces import DEFINITION
    from hamcheck.data.arm_forces import with_arm_forces

    meta["f_arm"] = DEFINITION
    return with_arm_forces(
        kept.trajectories(dt, meta), arm, integrator=integrator, substeps=substeps,
        from_momenta=False, actuators=actuators,
    )  # fmt: skip


def _check_counts(n: int, length: int, init_range: float, max_draws: int | None) -> None:
    if n < 1 or length < 2:
        raise InputError(f"need n >= 1 and length >= 2, got n={n}, length={length}")
    check_init_range(init_range)
    if max_draws is not None and int(max_draws) < 1:
        raise InputError(f"max_draws must be >= 1, got {max_draws}")


def tracking_speeds(model: Any, half: np.ndarray) -> np.ndarray:
    """[nv] bound on each joint's initial |q̇| under the tracking policy: the speed its
    reference's glide sheds over the half-width of the joint's initial window (inf where the
    joint is not limited)."""
    low, high = joint_bounds(model)
    limited = np.isfinite(low) & np.isfinite(high)
    return np.where(limited, GLIDE_RATE * half, np.inf)


def outside_ranges(model: Any, qpos: np.ndarray) -> np.ndarray:
    """[N] booleans: which trajectories leave a limited joint's range at some row."""
    low, high = joint_bounds(model)
    with np.errstate(invalid="ignore"):
        return ~((qpos >= low) & (qpos <= high)).all(axis=(1, 2))


def _check_torque_scale(scale: Any, policy: str) -> float:
    try:
        ok = not isinstance(scale, bool) and 0 < float(scale) < math.inf
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"torque_scale must be a positive finite number, got {scale!r}")
    if policy == TRACKING and float(scale) != 1.0:
        raise InputError(
            "torque_scale scales the open-loop policies (sinusoidal, gp, spline); the tracking "
            "policy's torques are what its controller asks of the arm"
        )
    return float(scale)


def check_init_range(init_range: float) -> float:
    """``init_range`` if it is a number in (0, 2π] (:func:`initial_angle_ranges` says why),
    else one :class:`InputError`."""
    try:
        ok = 0 < float(init_range) <= MAX_INIT_RANGE  # nan fails both
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(
            f"init_range must be in (0, 2π] (q and q̇ are drawn from (−r, r); beyond one turn "
            f"a hinge's angles only repeat), got {init_range!r}"
        )
    return float(init_range)


def _initial_states(
    rng: np.random.Generator,
    batch: int,
    init_range: float,
    centre: np.ndarray,
    half: np.ndarray,
    speed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """q0, q̇0 [batch, dof]: q0 then q̇0 drawn from ``rng`` (the order the seed fixes);
    ``speed`` [dof]: each joint's bound on |q̇0| where it is below ``init_range`` (the same
    draws, scaled)."""
    dof = centre.shape[0]
    limited = (half != init_range) | (centre != 0)  # joints whose q0 is mapped into a range
    q0 = rng.uniform(-init_range, init_range, size=(batch, dof))
    if limited.any():  # the same draws, mapped into each limited joint's range
        q0[:, limited] = centre[limited] + q0[:, limited] * (half[limited] / init_range)
    qdot0 = rng.uniform(-init_range, init_range, size=(batch, dof))
    if speed is not None:
        qdot0 *= np.minimum(speed, init_range) / init_range
    return q0, qdot0


def _momenta(
    arm: Arm, qpos: np.ndarray, qvel: np.ndarray, momenta: str, nthread: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """(p, V) of every recorded state, by the route ``momenta`` names."""
    if momenta == "mujoco":  # the per-state loop the shipped data were made with
        return mechanics.momentum_and_potential_mujoco(arm.model, qpos, qvel)
    return mechanics.momentum_and_potential(arm.model, qpos, qvel, nthread)


class _Kept:
    """The trajectories kept so far and the count of draws and of rejections per reason:
    what decides the next round's size and what the dataset records."""

    def __init__(self) -> None:
        self.q: list[np.ndarray] = []
        self.qdot: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.tau: list[np.ndarray] = []
        self.params: list[dict] = []
        self.rejected = dict.fromkeys(REASONS, 0)
        self.count = self.drawn = self.n_rejected = 0
        self.redrawn = 0  # starts redrawn before simulating (tracking: held_starts)

    def next_batch(self, n: int, max_draws: int) -> int:
        """Trajectories to draw next: exactly n at first, then what the observed keep rate
        needs for the rest, +10 %, within the round size and the draws left."""
        rate, margin = (self.count / self.drawn, 1.1) if self.drawn else (1.0, 1.0)
        want = math.ceil((n - self.count) / max(rate, 0.05) * margin)
        return int(min(ROUND_SIZE, max_draws - self.drawn, max(want, MIN_ROUND)))

    def add(
        self,
        fails: dict[str, np.ndarray],
        n: int,
        qpos: np.ndarray,
        qvel: np.ndarray,
        p: np.ndarray,
        tau: np.ndarray,
        params: dict,
    ) -> int:
        """Keep a round's trajectories that no filter rejected (``fails``: reason -> mask),
        up to ``n`` in all; returns how many it kept."""
        batch = qpos.shape[0]
        bad = np.zeros(batch, dtype=bool)
        for reason, mask in fails.items():
            self.rejected[reason] += int(mask.sum())
            bad |= mask
        good = np.flatnonzero(~bad)[: n - self.count]
        self.drawn += batch
        self.n_rejected += int(bad.sum())
        self.q.append(qpos[good])
        self.qdot.append(qvel[good])
        self.p.append(p[good])
        self.tau.append(tau[good])
        self.params.append(_take(params, good, batch))
        self.count += good.size
        return int(good.size)

    def trajectories(self, dt: float, meta: dict) -> Trajectories:
        return Trajectories(
            q=np.concatenate(self.q),
            p=np.concatenate(self.p),
            tau=np.concatenate(self.tau),
            dt=dt,
            qdot=np.concatenate(self.qdot),
            meta=meta,
        )


def initial_angle_ranges(
    model: Any, init_range: float = INIT_RANGE, margin: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half-width) [nv] of each joint's initial q: (0, ``init_range``) for a joint
    without limits; for a limited joint with range (lo, hi), the window of half-width
    min(init_range, (hi − lo)/2 − margin·(hi − lo)) at the middle of its range, so that every
    draw starts inside the range (a joint started beyond its limit is thrown back by the
    limit's force) and ``margin`` × its width away from each limit (the tracking policy's).

    So no ``init_range`` puts a limited joint's q outside its range: one wider than a joint's
    half-range draws that joint over its whole range, which is not refused. What is refused
    (:func:`check_init_range`) is an ``init_range`` that is not a number in (0, 2π]: it bounds
    q and q̇ alike, and beyond one turn an unlimited hinge's draws only repeat angles."""
    centre = np.zeros(model.nv)
    half = np.full(model.nv, float(init_range))
    for j in range(model.njnt):
        if not model.jnt_limited[j]:
            continue
        lo, hi = (float(x) for x in model.jnt_range[j])
        dof = int(model.jnt_dofadr[j])
        centre[dof] = 0.5 * (lo + hi)
        half[dof] = min(float(init_range), (0.5 - margin) * (hi - lo))
    return centre, half


def _bar(enabled: bool, total: int, desc: str) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="traj", dynamic_ncols=True)
