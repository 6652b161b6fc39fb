"""The work of an eval run as generator calls, and which shard of a split run makes which.

A *call* is one ``generator.sample`` for all n test trajectories of one (seed, policy, method,
length). A causal generator (its first L rows do not depend on the torques after L) makes one
call at the longest length that serves every length, so there the call is the unit and its
lengths go together. Calls are numbered in the order a whole run makes them (seed, then policy,
then method, then length), and that number is the ``call_id`` column of metrics.csv.

Everything here is a pure function of the resolved config (``config.json``): a shard, a merge
and a launcher agree on the calls without loading a generator. Each call's noise depends on
(seed, policy, length) alone and each call scores its n trajectories by itself, so a shard's
rows equal the same rows of a whole run (bit for bit on the same device and thread count).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hamcheck.errors import InputError


@dataclass(frozen=True)
class Call:
    call_id: int  # 1-based, in a whole run's order
    seed: int
    policy: str
    method: str  # the method's label
    length: int  # rows generated
    windows: tuple[int, ...]  # lengths scored from it: (length,), or every length if causal
    cost: int  # rough work, for balancing shards: rows x SNIS candidates

    def groups(self) -> list[tuple[str, str, int, int]]:
        """The (method, policy, length, seed) groups of metrics.csv this call fills."""
        return [(self.method, self.policy, x, self.seed) for x in self.windows]


def expand(
    methods: Sequence[Mapping[str, Any]],
    causal: Mapping[str, bool],
    policies: Sequence[str],
    lengths: Sequence[int],
    seeds: Sequence[int],
) -> list[Call]:
    """Every call of a run, in its order. ``methods``: dicts with ``label``, ``generator`` and
    ``sweep`` (as config.json's ``methods``); ``causal``: per generator name."""
    lengths = sorted(lengths)
    calls: list[Call] = []
    for seed in seeds:
        for policy in policies:
            for method in methods:
                weight = max(1, int(method.get("sweep") or 1))
                if causal.get(method["generator"], False):
                    pending = [(lengths[-1], tuple(lengths))]
                else:
                    pending = [(x, (x,)) for x in lengths]
                for length, windows in pending:
                    calls.append(
                        Call(len(calls) + 1, int(seed), policy, method["label"], length, windows,
                             length * weight)
                    )  # fmt: skip
    return calls


def run_seeds(resolved: Mapping[str, Any]) -> list[int]:
    """The test seeds of a resolved config: ``--seeds``, else the one ``--seed``."""
    config = resolved.get("config", {})
    seeds = config.get("seeds")
    return [int(s) for s in seeds] if seeds else [int(config.get("seed", 0))]


def from_resolved(resolved: Mapping[str, Any]) -> list[Call]:
    """Every call of the run a config.json / results.json describes."""
    return expand(
        resolved.get("methods", []),
        resolved.get("causal", {}),
        resolved.get("config", {}).get("policies", []),
        resolved.get("lengths", []),
        run_seeds(resolved),
    )


# ---------------------------------------------------------------------------- shards


def parse_shard(text: str | Sequence[int] | None) -> tuple[int, int] | None:
    """``--shard K/N`` -> (K, N), 1 <= K <= N."""
    if text is None:
        return None
    if not isinstance(text, str):
        k, n = (int(x) for x in text)
    else:
        k_text, slash, n_text = text.strip().partition("/")
        try:
            if not slash:
                raise ValueError
            k, n = int(k_text), int(n_text)
        except ValueError:
            raise InputError(
                f"--shard must be K/N, shard K of N (e.g. 1/4), got {text!r}"
            ) from None
    if n < 1:
        raise InputError(f"--shard {k}/{n}: the number of shards must be at least 1")
    if not 1 <= k <= n:
        raise InputError(f"--shard {k}/{n}: K counts from 1 to N, so it must be in 1..{n}")
    return k, n


def assign(calls: Sequence[Call], count: int) -> dict[int, int]:
    """call_id -> shard (1..count): the costliest call first, each to the least loaded shard
    (ties to the lowest shard): deterministic, so every process that splits the same run
    agrees on it."""
    if count < 1:
        raise InputError(f"the number of shards must be at least 1, got {count}")
    load = [0] * count
    owner: dict[int, int] = {}
    for call in sorted(calls, key=lambda c: (-c.cost, c.call_id)):
        shard = min(range(count), key=lambda s: (load[s], s))
        load[shard] += call.cost
        owner[call.call_id] = shard + 1
    return owner


def shard_calls(calls: Sequence[Call], shard: tuple[int, int] | None) -> list[Call]:
    """The calls shard (K, N) makes, in run order; all of them for ``None``."""
    if shard is None:
        return list(calls)
    k, n = shard
    owner = assign(calls, n)
    return [c for c in calls if owner[c.call_id] == k]


def shard_of(resolved: Mapping[str, Any]) -> tuple[int, int] | None:
    shard = resolved.get("config", {}).get("shard")
    return None if shard is None else parse_shard(shard)


def expected_groups(resolved: Mapping[str, Any]) -> list[tuple[str, str, int, int]]:
    """The (method, policy, length, seed) groups a run (or a shard of one) writes, in order."""
    return [g for c in shard_calls(from_resolved(resolved), shard_of(resolved)) for g in c.groups()]


def group_order(calls: Iterable[Call]) -> dict[tuple[str, str, int, int], int]:
    """Position of each group in a whole run's metrics.csv."""
    return {g: i for i, g in enumerate(g for c in calls for g in c.groups())}
