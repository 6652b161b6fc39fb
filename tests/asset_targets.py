"""The accuracy targets of the shipped diffusion models, as a check any generator can be put
through: the shipped checkpoints must pass it, and trivial stand-ins (holding still,
constant velocity, MuJoCo with its torques zeroed or sign-flipped) must fail it.

Two parts:
- NMSE_q per length (50, 100, 250, 500 rows) on three fixed test seeds, n 16 each, sinusoidal
  torques: the median over the seeds of the per-seed medians against a bound, and every
  seed against a ceiling (on 3dof: below holding still on every seed).
- The response to the torques: from the same initial states and noise, the samples under
  the test torques minus those under another trajectory's torques, against the same
  difference in MuJoCo. A model that ignores the torques has no difference; one that flips
  them has a difference pointing the other way. Both fail, whatever their NMSE.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

import hamcheck.data
from hamcheck.generators.baselines import Hold
from hamcheck.metrics import nmse
from hamcheck.oracles import MujocoOracle
from hamcheck.types import SampleRequest, Trajectories

#: Test seeds of the targets: not the docs' (0-3) nor the recipe's selection seeds (10, 11).
TARGET_SEEDS = (20, 21, 22)
LENGTHS = (50, 100, 250, 500)
N_PER_SEED = 16
#: The torque response is measured over this many rows, where the torques' effect on q is
#: well above what an unguided sample's noise moves.
RESPONSE_ROWS = 250


@dataclass(frozen=True)
class Targets:
    """Bounds on NMSE_q: ``median[length]`` for the median over seeds, ``ceiling[length]``
    for every seed (None: below holding still on that seed)."""

    median: dict[int, float]
    ceiling: dict[int, float | None]


TARGETS = {
    ("2dof", "dpf"): Targets(
        median={50: 0.01, 100: 0.01, 250: 0.0091, 500: 0.0091},
        ceiling={n: 0.03 for n in LENGTHS},
    ),
    ("2dof", "transformer"): Targets(
        median={n: 0.02 for n in LENGTHS}, ceiling={n: None for n in LENGTHS}
    ),
    ("3dof", "dpf"): Targets(
        median={50: np.inf, 100: np.inf, 250: 1.13, 500: 1.13},
        ceiling={n: None for n in LENGTHS},
    ),
}
TARGETS[("3dof", "transformer")] = TARGETS[("3dof", "dpf")]


@functools.cache
def sinusoidal_test_set(arm: str, seed: int, length: int = max(LENGTHS)) -> Trajectories:
    """The sinusoidal test set of eval's ``--seeds`` value ``seed`` (test seed 1000 + seed),
    simulated once per test run: every generator put through the targets meets the same
    trajectories (they are read, never written)."""
    from hamcheck.evaluate.seeds import policy_test_seed

    return hamcheck.data.simulate(
        arm, "sinusoidal", n=N_PER_SEED, length=length,
        seed=policy_test_seed(seed, "sinusoidal"), progress=False,
    )  # fmt: skip


@dataclass(frozen=True)
class Measured:
    """What the targets judge, measured once per generator: NMSE_q and holding still's per
    (seed, length), and the torque response (median cosine, median size ratio)."""

    nmse_q: dict[tuple[int, int], float]
    hold_q: dict[tuple[int, int], float]
    response: tuple[float, float]


def measure(gen, arm: str) -> Measured:
    nmse_q, hold_q = {}, {}
    for seed in TARGET_SEEDS:
        full = sinusoidal_test_set(arm, seed)
        for length in LENGTHS:
            ref = full.window(length)
            request = SampleRequest(None, ref.q[:, 0], ref.p[:, 0], ref.tau, ref.dt, seed=seed)
            nmse_q[seed, length] = float(np.median(nmse(gen.sample(request), ref)["q"]))
            hold_q[seed, length] = float(np.median(nmse(Hold(arm).sample(request), ref)["q"]))
    return Measured(nmse_q, hold_q, torque_response(gen, arm))


def nmse_failures(measured: Measured, targets: Targets) -> list[str]:
    """What misses the NMSE_q targets: one line per (length) or (seed, length)."""
    failures = []
    for seed in TARGET_SEEDS:
        for length in LENGTHS:
            value, ceiling = measured.nmse_q[seed, length], targets.ceiling[length]
            if ceiling is None:
                ceiling = measured.hold_q[seed, length]
            if not value < ceiling:
                failures.append(f"seed {seed}, {length} rows: NMSE_q {value:.4g} >= {ceiling:.4g}")
    for length in LENGTHS:
        bound = targets.median[length]
        median = float(np.median([measured.nmse_q[seed, length] for seed in TARGET_SEEDS]))
        if not median <= bound:
            failures.append(f"{length} rows: median NMSE_q {median:.4g} > {bound:.4g}")
    return failures


def torque_response(gen, arm: str, seed: int = TARGET_SEEDS[0]) -> tuple[float, float]:
    """(median cosine, median norm ratio) of the generator's q difference between the test
    torques and another trajectory's torques, against MuJoCo's, over ``RESPONSE_ROWS`` rows."""
    ref = sinusoidal_test_set(arm, seed, RESPONSE_ROWS)
    other_tau = np.roll(ref.tau, 1, axis=0)
    q0, p0 = ref.q[:, 0], ref.p[:, 0]
    mujoco_other = MujocoOracle(arm).rollout(q0, p0, other_tau, ref.dt)
    a = gen.sample(SampleRequest(None, q0, p0, ref.tau, ref.dt, seed=11))
    b = gen.sample(SampleRequest(None, q0, p0, other_tau, ref.dt, seed=11))
    model = (a.q - b.q).reshape(ref.n, -1)
    physics = (ref.q - mujoco_other.q).reshape(ref.n, -1)
    norms = np.linalg.norm(model, axis=1) * np.linalg.norm(physics, axis=1)
    cosine = (model * physics).sum(1) / np.maximum(norms, 1e-300)
    ratio = np.linalg.norm(model, axis=1) / np.linalg.norm(physics, axis=1)
    return float(np.median(cosine)), float(np.median(ratio))


def response_failures(measured: Measured) -> list[str]:
    cosine, ratio = measured.response
    failures = []
    if not cosine > 0.7:
        failures.append(f"torque response: median cosine with MuJoCo's {cosine:.3f} <= 0.7")
    if not 0.5 < ratio < 2.0:
        failures.append(f"torque response: median size {ratio:.3g}x MuJoCo's, not in (0.5, 2)")
    return failures


def target_failures(measured: Measured, arm: str, kind: str) -> list[str]:
    """What misses the targets of the shipped ``kind`` on ``arm``: [] when all are met."""
    return response_failures(measured) + nmse_failures(measured, TARGETS[(arm, kind)])


class MujocoStandIn:
    """MuJoCo itself with its torques scaled by ``scale`` (0: ignored, -1: flipped)."""

    causal = True
    max_length = None

    def __init__(self, arm: str, scale: float) -> None:
        self.oracle, self.scale = MujocoOracle(arm), scale

    def sample(self, request: SampleRequest, guidance=None) -> Trajectories:
        tau = self.scale * np.asarray(request.tau)
        return self.oracle.rollout(request.q0, request.p0, tau, request.dt)
