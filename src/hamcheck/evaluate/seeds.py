"""The seeds of an eval run: each policy's test set and each generator call's noise.

A policy's test seed is ``seed + 1000 * (1 + index of the policy in POLICY_ORDER)``
(sinusoidal 1000, gp 2000, spline 3000, zero 4000 for ``--seed 0``): never the seed itself, so
the default ``--seed 0`` never draws the training set of ``hamcheck simulate --seed 0``, and a
policy's test set does not depend on which other policies are evaluated. The request seed of a
generator call depends on (seed, policy, length) only, so guided and unguided runs draw the
same noise.
"""

from __future__ import annotations

import hashlib

import numpy as np

from hamcheck.data.policies import OPEN_LOOP

# The policies' tuple itself, not a copy: its order (sinusoidal, gp, spline, zero) fixes every
# test seed, so it must never change.
POLICY_ORDER = OPEN_LOOP

SEED_STRIDE = 1000


def policy_test_seed(seed: int, policy: str) -> int:
    """Seed of ``policy``'s test set: ``seed + 1000 * (1 + POLICY_ORDER.index(policy))``."""
    try:
        index = POLICY_ORDER.index(policy)
    except ValueError:
        index = len(POLICY_ORDER) + int.from_bytes(hashlib.sha256(policy.encode()).digest()[:2])
    return int(seed) + SEED_STRIDE * (1 + index)


def request_seed(seed: int, policy: str, length: int) -> int:
    """Generator noise seed of one (policy, length) group; the same for every method."""
    state = np.random.SeedSequence([int(seed), policy_test_seed(seed, policy), int(length)])
    return int(state.generate_state(1, np.uint32)[0])
