"""What a run records about itself (``config.json``, the head of ``results.json``): the config
as resolved, the methods, the seeds of every test set and call, the robust-HamRes scales, the
checkpoints' hashes, plugin origins, versions and the machine. ``--resume`` and ``hamcheck
merge`` compare these records (:mod:`hamcheck.evaluate.runs`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hamcheck.arms import pinocchio_parser
from hamcheck.errors import InputError
from hamcheck.evaluate.config import REFERENCE, is_seen
from hamcheck.evaluate.seeds import POLICY_ORDER, policy_test_seed, request_seed
from hamcheck.evaluate.upgrade import RECORD_FORMAT
from hamcheck.files import jsonable, machine, versions


@dataclass(frozen=True)
class RobustScales:
    """The σ_q, σ_p of both robust HamRes columns (``{"q": [d], "p": [d]}``) and their source."""

    scales: dict[str, Any]
    source: str


def robust_scales_for(
    hnn: Any,
    arm: Any,
    scale_q: Any = None,
    scale_p: Any = None,
    test_set: Callable[[], tuple[Any, str]] | None = None,
) -> RobustScales:
    """As ``hamcheck score`` does, for both robust columns: the given ``scale_q`` and
    ``scale_p`` (both), else the scales the checkpoint of ``hnn`` (the run's HNN, a
    HamiltonianChoice, or None) records, else a shipped arm's reference
    scales, else, for a user arm, those of the run's own test data (``test_set()`` returns
    the trajectories and what they are): no simulation of a user arm under settings of its
    own, which its filters could refuse."""
    from hamcheck.arms import is_shipped

    if (scale_q is None) != (scale_p is None):
        raise InputError("give both --scale-q and --scale-p, or neither")
    if scale_q is not None:
        from hamcheck.scoring.scales import checked_scales

        scales = {"q": checked_scales(scale_q, arm.dof, "--scale-q").tolist(),
                  "p": checked_scales(scale_p, arm.dof, "--scale-p").tolist()}  # fmt: skip
        return RobustScales(scales, "given")
    if hnn is not None and hnn.scale_q is not None:
        scales = {"q": np.asarray(hnn.scale_q).tolist(), "p": np.asarray(hnn.scale_p).tolist()}
        return RobustScales(scales, "hnn checkpoint residual_scales")
    from hamcheck.metrics.scales import residual_scales
    from hamcheck.scoring.scales import ARM_SCALE_FLOOR, ARM_SCALES_FROM, arm_oracle_scales

    if test_set is not None and not is_shipped(arm):
        data, what = test_set()
        return RobustScales(residual_scales(data, ARM_SCALE_FLOOR), f"the run's test data ({what})")
    return RobustScales(arm_oracle_scales(arm), ARM_SCALES_FROM)


def seeds_record(
    policies: Sequence[str], seeds: tuple[int, ...], lengths: tuple[int, ...], *, several: bool
) -> dict[str, Any]:
    """Every test seed and request seed of the run, and the rule that made them; ``several``:
    the run was given ``--seeds`` (else one ``--seed``, recorded in the older layout)."""

    def of(seed: int) -> tuple[dict, dict]:
        test = {p: policy_test_seed(seed, p) for p in policies}
        request = {p: {str(x): request_seed(seed, p, x) for x in lengths} for p in policies}
        return test, request

    record: dict[str, Any] = {
        "rule": "test seed = seed + 1000 * (1 + index in POLICY_ORDER); request seed = "
        "SeedSequence([seed, test seed, length])",
        "policy_order": list(POLICY_ORDER),
    }
    if not several:  # one --seed: the layout runs have always had
        record["test"], record["request"] = of(seeds[0])
    else:
        per_seed = {str(s): of(s) for s in seeds}
        record["seeds"] = list(seeds)
        record["test"] = {s: t for s, (t, _) in per_seed.items()}
        record["request"] = {s: r for s, (_, r) in per_seed.items()}
    return record


def plugin_origin(kind: str, name: str) -> str | None:
    from hamcheck import registry

    for entry in registry.registry_for(kind).entries():
        if entry.name == name:
            return entry.origin
    return None


def metric_plugins() -> dict[str, str]:
    """``{"metrics:NAME": origin}`` of the metric plugins whose columns a run computes."""
    from hamcheck import registry
    from hamcheck.metrics.catalog import metrics_for, plugin_metrics

    computed = [m for m in plugin_metrics() if any(m is e for e in metrics_for("eval"))]
    out = {}
    for entry in registry.metrics.entries():
        if entry.origin == registry.BUILTIN or entry.problem is not None:
            continue
        if any(registry.metrics.get(entry.name) is m for m in computed):
            out[f"metrics:{entry.name}"] = entry.origin
    return out


def resolved_record(plan: Any, scales: RobustScales) -> dict[str, Any]:
    """The config as run, with versions, seeds and checkpoint hashes."""
    from hamcheck.metrics.residuals import ROBUST
    from hamcheck.metrics.scales import DEFINITION as SCALES_DEFINITION

    c = plan.config
    hnn_scales = None if plan.hnn is None else plan.hnn.info["checkpoint_scales"]
    plugins = {}
    made = [m for m in plan.methods if m.role != REFERENCE]  # the reference has no generator
    for kind, name in {("generators", m.generator) for m in made} | {
        ("guidance", m.guidance) for m in plan.methods
    }:
        plugins[f"{kind}:{name}"] = plugin_origin(kind, name) or "fallback"
    plugins.update(metric_plugins())
    return {
        "format": RECORD_FORMAT,
        "config": {**c.as_dict(), "baselines": list(plan.baselines)},
        "lengths": list(plan.lengths),
        "seen_lengths": [x for x in plan.lengths if is_seen(x, c.seen_lengths)],
        "methods": [jsonable(asdict(m)) for m in plan.methods],
        # which arm, exactly: a name can be a path whose file changes
        "arm": {
            "name": plan.arm.name,
            "sha256": plan.arm.sha256,
            "joints": list(plan.arm.joint_names),
        },
        "causal": dict(plan.causal),
        "seeds": seeds_record(c.policies, plan.seeds, plan.lengths, several=c.seeds is not None),
        "reference": {
            "oracle": "mujoco",
            "how": "the simulated test set is the MuJoCo rollout from each initial state "
            "under the same torques (hamcheck.data.simulate); length L uses its first L rows",
        },
        "hamiltonians": {
            "hamres": "hnn" if plan.hnn is not None else None,
            "hamres_oracle": "pinocchio",
            "energy_checks": "pinocchio",
            # MuJoCo compiles every arm; Pinocchio parses a URDF arm itself.
            "oracle_parsers": {"mujoco": "mujoco", "pinocchio": pinocchio_parser(plan.arm)},
            "robust_scales": scales.scales,
            "robust_scales_from": scales.source,
            "robust_scales_definition": SCALES_DEFINITION,
            "robust_floor": ROBUST["floor"],
            "hnn_checkpoint_scales": hnn_scales,
        },
        "checkpoints": plan.checkpoints,
        "plugins": plugins,
        "versions": versions(),
        "machine": machine(),
    }
