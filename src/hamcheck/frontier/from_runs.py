"""Points of a finished ``hamcheck eval`` run on a frontier (``hamcheck bench frontier
--from-run``).

An eval run records every call's wall time and batch size (``call_seconds``, ``call_n`` in
metrics.csv), so each of its methods becomes a point at the run's own batch (its ``--n``),
machine and robust-HamRes scales.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.frontier.measure import median

#: A strategy's swept value under the name the frontier's own grid gives that setting (SNIS's
#: M: ``candidates``); any other strategy's is ``sweep``.
GRID_SETTINGS = {"snis": "candidates"}


def run_points(
    rows: list[dict[str, Any]], meta: dict[str, Any], *, policy: str, length: int, name: str
) -> list[dict[str, Any]]:
    """Points of a finished eval run (its metrics.csv rows and results.json): per method, the
    medians of its rows at ``policy`` and ``length`` (every seed), and the seconds per
    trajectory of the calls that made them (best, median, slowest over its calls, one per
    seed) at the run's batch, its ``--n``. A causal method's call made the run's longest
    length (``call_length``). The ``reference`` row is no method: it is left out."""
    lengths = meta.get("lengths", [])
    if length not in lengths:
        raise InputError(
            f"--from-run {name} scored lengths {lengths}; --length {length} is not one of them"
        )
    policies = meta.get("config", {}).get("policies", [])
    if policy not in policies:
        raise InputError(
            f"--from-run {name} has policies {', '.join(policies)}; --policy {policy} is not "
            "one of them"
        )
    config, causal = meta.get("config", {}), meta.get("causal", {})
    points = []
    for m in meta.get("methods", []):
        if m.get("role") == "reference":
            continue
        mine = [
            r
            for r in rows
            if r["method"] == m["label"] and r["policy"] == policy and r["length"] == length
        ]
        if not mine:
            continue
        calls = {r.get("call_id"): (r.get("call_seconds"), r.get("call_n")) for r in mine}
        if any(s is None or not n for s, n in calls.values()):
            raise InputError(f"--from-run {name}: metrics.csv records no call times")
        per = sorted(s / n for s, n in calls.values())
        settings = {}
        if m.get("sweep") is not None:
            settings[GRID_SETTINGS.get(m.get("guidance"), "sweep")] = m["sweep"]
        if m.get("generator") == config.get("generator") and config.get("steps") is not None:
            settings["steps"] = config["steps"]
        label = f"{m['label']} ({name})"
        points.append(
            {
                "method": label,
                "family": label,
                "generator": m.get("generator"),
                "guidance": m.get("guidance"),
                "settings": settings,
                "batch": int(max(n for _, n in calls.values())),
                "seconds_per_trajectory": per[0],
                "seconds_per_trajectory_median": float(np.median(per)),
                "seconds_per_trajectory_max": per[-1],
                "repeat_seconds": None,
                "call_length": max(lengths) if causal.get(m.get("generator")) else length,
                "flops": None,
                "flop_per_s": None,
                "fraction_of_matmul": None,
                "rmse_q": median(np.asarray([_number(r.get("rmse_q")) for r in mine])),
                "hamres_oracle_robust": median(
                    np.asarray([_number(r.get("hamres_oracle_robust")) for r in mine])
                ),
                "n": int(sum(math.isfinite(_number(r.get("rmse_q"))) for r in mine)),
                "source": f"run {name}",
                "machine": meta.get("machine"),
            }
        )
    return points


def same_scales(a: Any, b: Any) -> bool:
    """Whether two records of robust-HamRes scales (``{"q": [d], "p": [d]}``) agree."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return False
    try:
        return all(np.allclose(a[k], b[k], rtol=1e-9, atol=0) for k in ("q", "p"))
    except (KeyError, TypeError, ValueError):
        return False


def _number(x: Any) -> float:
    return math.nan if x is None else float(x)
