"""The smooth random joint reference that the ``tracking`` policy follows.

Per trajectory and joint, starting at the drawn state (q0, q̇0):

    r(t) = q0 + q̇0 (1 − e^{−λt}) / λ + c · Σ_k a_k (1 − cos ω_k t),

- a glide that starts with the arm's own velocity and sheds it at rate λ (``GLIDE_RATE``,
  raised up to 4× where the glide would otherwise run into a joint's margin), so the
  controller is not asked for a velocity jump at t = 0, nor for a braking harder than a
  heavy arm's effort limits allow;
- a few low-frequency bumps with a_k ~ U(−amplitude, amplitude) / n_sines rad and
  ω_k ~ U(0, max_frequency) rad/s: zero velocity at t = 0, |excursion| ≤ 2·amplitude;
- c ∈ [0, 1], the largest factor up to 1 that keeps a limited joint's reference inside its
  range less a margin at each end (``margin`` × the range's width) at every recorded time:
  a reference that fits is unchanged, a joint that starts inside a margin does not move
  deeper into it. Unlimited joints keep c = 1: their excursion is bounded by the amplitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hamcheck.data.policies import record_times

N_SINES = 3
AMPLITUDE = 0.15  # rad: Σ |a_k| ≤ this
MAX_FREQUENCY = 6 * math.pi  # rad/s, the sinusoidal policy's band
MARGIN = 0.1  # of a limited joint's range, kept free at each end
_ROOM_FLOOR = 1e-9  # rad: no division by zero for a joint on its margin
GLIDE_RATE = 10.0  # 1/s: sheds 1 rad/s over 0.1 rad at 10 rad/s², 86 % of it in 0.2 s
MAX_GLIDE = 4.0  # the glide's rate is at most this × GLIDE_RATE


@dataclass(frozen=True)
class Reference:
    """Drawn reference: ``q0``, ``qdot0``, ``glide_rate`` (λ, 1/s) and ``scale`` (c) [n, d];
    ``amplitude`` (rad) and ``omega`` (rad/s) [n, d, n_sines]."""

    q0: np.ndarray
    qdot0: np.ndarray
    glide_rate: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    scale: np.ndarray

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, ṙ, r̈) [n, d] at time ``t`` (s)."""
        decay = np.exp(-self.glide_rate * t)
        a = self.amplitude * self.scale[..., None]
        wt = self.omega * t
        r = self.q0 + self.qdot0 * _glide(self.glide_rate, t) + (a * (1 - np.cos(wt))).sum(-1)
        rdot = self.qdot0 * decay + (a * self.omega * np.sin(wt)).sum(-1)
        rddot = -self.glide_rate * self.qdot0 * decay + (a * self.omega**2 * np.cos(wt)).sum(-1)
        return r, rdot, rddot

    def params(self) -> dict[str, np.ndarray]:
        return {
            "amplitude": self.amplitude,
            "omega": self.omega,
            "glide_rate": self.glide_rate,
            "reference_scale": self.scale,
        }


def _glide(rate: np.ndarray, t: Any) -> np.ndarray:
    """(1 − e^{−λt}) / λ, accurate for small λt."""
    return -np.expm1(-rate * t) / rate


def joint_bounds(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [nv] of each dof's range: ±inf where its joint is not limited."""
    return per_dof_bounds(model, model.jnt_limited, model.jnt_range)


def per_dof_bounds(model: Any, limited: Any, ranges: Any) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [nv]: ``ranges[j]`` at the dof of each joint j with ``limited[j]`` (a
    model's joints are hinges and slides, one dof each), ±inf elsewhere."""
    low = np.full(model.nv, -np.inf)
    high = np.full(model.nv, np.inf)
    for j in range(model.njnt):
        if limited[j]:
            dof = int(model.jnt_dofadr[j])
            low[dof], high[dof] = (float(x) for x in ranges[j])
    return low, high


def draw_reference(
    rng: np.random.Generator,
    q0: np.ndarray,
    qdot0: np.ndarray,
    model: Any,
    length: int,
    dt: float,
    *,
    rate: float = GLIDE_RATE,
    amplitude: float = AMPLITUDE,
    max_frequency: float = MAX_FREQUENCY,
    margin: float = MARGIN,
) -> Reference:
    """One reference per row of ``q0``, ``qdot0`` [n, d]: a, then ω, drawn from ``rng``;
    ``rate``: the glide's λ where the joint's range leaves room for it."""
    n, dof = q0.shape
    shape = (n, dof, N_SINES)
    a = rng.uniform(-amplitude, amplitude, size=shape) / N_SINES
    omega = rng.uniform(0.0, max_frequency, size=shape)
    low, high = _band(model, margin)
    glide_rate = glide_rates(model, q0, qdot0, rate=rate, margin=margin)
    t = record_times(length, dt)[None, :, None]
    base = q0[:, None] + qdot0[:, None] * _glide(glide_rate[:, None], t)
    bumps = (a[:, None] * (1 - np.cos(omega[:, None] * t[..., None]))).sum(-1)  # [n, T, d]
    scale = _fit(base, bumps, low, high)
    return Reference(q0.copy(), qdot0.copy(), glide_rate, a, omega, scale)


def glide_rates(
    model: Any,
    q0: np.ndarray,
    qdot0: np.ndarray,
    *,
    rate: float = GLIDE_RATE,
    margin: float = MARGIN,
) -> np.ndarray:
    """λ [n, d]: ``rate``, raised (up to ``MAX_GLIDE`` × it) where the glide from (q0, q̇0)
    would otherwise run into a limited joint's margin."""
    low, high = _band(model, margin)
    room = np.where(qdot0 > 0, high - q0, q0 - low)  # towards where the joint is going
    needed = np.abs(qdot0) / np.maximum(room, _ROOM_FLOOR)
    return np.clip(needed, rate, MAX_GLIDE * rate)


def glide_only(model: Any, q0: np.ndarray, qdot0: np.ndarray, margin: float = MARGIN) -> Reference:
    """The reference from (q0, q̇0) [n, d] without its bumps: the glide alone."""
    n, dof = q0.shape
    zeros = np.zeros((n, dof, N_SINES))
    rates = glide_rates(model, q0, qdot0, margin=margin)
    return Reference(q0.copy(), qdot0.copy(), rates, zeros, zeros.copy(), np.zeros((n, dof)))


def _band(model: Any, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Each dof's range less ``margin`` × its width at each end (±inf: unlimited)."""
    low, high = joint_bounds(model)
    limited = np.isfinite(low) & np.isfinite(high)
    width = np.where(limited, high - low, 0.0)
    return np.where(limited, low + margin * width, -np.inf), np.where(
        limited, high - margin * width, np.inf
    )


def _fit(base: np.ndarray, bumps: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The largest c ≤ 1 [n, d] with base + c·bumps [n, T, d] inside (low, high) at every t
    (the room left by ``base``, never negative: a joint past the band only holds)."""
    room_up = np.maximum(high - base, 0.0)
    room_down = np.maximum(base - low, 0.0)
    with np.errstate(invalid="ignore"):  # inf room over zero bumps: no constraint
        c_up = np.where(bumps > 0, room_up / np.where(bumps > 0, bumps, 1.0), np.inf)
        c_down = np.where(bumps < 0, room_down / np.where(bumps < 0, -bumps, 1.0), np.inf)
    return np.minimum(1.0, np.minimum(c_up, c_down).min(axis=1))
