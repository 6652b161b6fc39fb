"""Trajectory filters of Appendix B: keep moderate-energy, numerically tame trajectories."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Filters:
    """Rejection thresholds. ``max_abs_q``: per-joint bound on |q| (None = unbounded).

    ``max_energy_growth``: reject when E_t > growth · E_0 at any t. The ratio only means
    something for E_0 > 0, so it is applied to those trajectories alone (E is T + V with
    MuJoCo's potential, zero at the model's origin).
    """

    max_qvel: float = 10.0  # rad/s
    max_qacc: float = 100.0  # rad/s², from central differences of the recorded q̇
    max_energy: float = 500.0  # J
    max_energy_growth: float = 5.0
    max_abs_q: tuple[float, ...] | None = None

    def as_dict(self) -> dict:
        return asdict(self)


# The 3dof arm's mass matrix is singular at |q2| = π/2 (gimbal lock).
ARM_FILTERS = {"3dof": {"max_abs_q": (np.inf, np.pi / 2, np.inf)}}


def default_filters(arm_name: str) -> Filters:
    return Filters(**ARM_FILTERS.get(arm_name, {}))


REASONS = ("non_finite", "qvel", "qacc", "energy", "energy_growth", "joint_range")


def rejections(
    qpos: np.ndarray, qvel: np.ndarray, energy: np.ndarray, dt: float, filters: Filters
) -> dict[str, np.ndarray]:
    """For each reason, a boolean [N]: which trajectories fail it (reasons may overlap)."""
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(qpos).all(axis=(1, 2)) & np.isfinite(qvel).all(axis=(1, 2))
        finite &= np.isfinite(energy).all(axis=1)
        qacc = np.gradient(qvel, dt, axis=1) if qvel.shape[1] > 1 else np.zeros_like(qvel)
        e0 = energy[:, :1]
        out = {
            "non_finite": ~finite,
            "qvel": ~(np.abs(qvel) <= filters.max_qvel).all(axis=(1, 2)),
            "qacc": ~(np.abs(qacc) <= filters.max_qacc).all(axis=(1, 2)),
            "energy": ~(energy <= filters.max_energy).all(axis=1),
            "energy_growth": ((e0 > 0) & (energy > filters.max_energy_growth * e0)).any(axis=1),
        }
        if filters.max_abs_q is not None:
            bound = np.asarray(filters.max_abs_q, dtype=np.float64)
            out["joint_range"] = ~(np.abs(qpos) < bound).all(axis=(1, 2))
        else:
            out["joint_range"] = np.zeros(qpos.shape[0], dtype=bool)
    return out
