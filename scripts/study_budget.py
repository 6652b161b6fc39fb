"""Estimated wall time of every evaluation, latency and frontier stage of a ``hamcheck
reproduce`` study, from the stage times of an earlier study's archive.

An estimate, not a measurement: each eval stage is scaled from the stage of the same name in
the archive (its marker's seconds, its command, its metrics.csv):

- generation: the archive's generator-call seconds per (method, policy, length), kept for the
  methods, policies and lengths the new command runs (a sweep's methods by their M) and scaled
  by test trajectories per group (``--n`` x seeds); a call that made several lengths at once
  (the HNN rollout) counts at its longest;
- everything else (start-up, the MuJoCo references, scoring): the rest of the stage's seconds,
  scaled by trajectories x rows.

Calls of more trajectories cost less per trajectory, which should make the estimate err
high; against the studies of 2026-12-22 it erred low, by 9 % on 2dof (most on the latency
and frontier stages) and 27 % on 3dof (most on the Transformer SNIS and momentum-form
stages; docs/reproduce.md, "Budget").
The latency stage is taken as it ran; the frontier, which the archive has no stage of, from
the archive's latency.json: per grid point the seconds of its calls (the quality calls at
``--n`` per seed, the warm-up and FLOP-count calls at batch 1, ``--repeat`` timed calls per
batch) at the latency cell of the same method, length and nearest batch, scaled by DDIM steps
and SNIS M; loading, simulating and scoring are left out (seconds).

    python scripts/study_budget.py docs/study-runs/cpu-2026-12-15.tar.gz [--preset cpu]
"""

from __future__ import annotations

import argparse
import json
import shlex
import tarfile
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

from hamcheck.evaluate import read_metrics
from hamcheck.study import recipes
from hamcheck.study import reproduce as rp

POLICIES = ("sinusoidal", "gp", "spline", "zero")
#: Latency method of each frontier family, and the factor on its cost per setting.
FAMILY_CELL = {"dpf": "dpf-none", "dpf+snis": "dpf-snis", "transformer": "transformer"}
#: The rollout's integrators cost at most four HNN gradients a step (RK4); the latency cell
#: is the default integrator's, so each is counted at four times it.
ROLLOUT_FACTOR = 4.0


def options(args: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """The options of an eval command that decide its cost."""
    args = list(args)

    def value(name: str) -> str | None:
        return args[args.index(name) + 1] if name in args else None

    def ints(name: str) -> tuple[int, ...] | None:
        text = value(name)
        return None if text is None else tuple(int(x) for x in text.split(","))

    seeds = ints("--seeds")
    policies = value("--policies")
    return {
        "n": int(value("--n")),
        "seeds": len(seeds) if seeds else 1,
        "lengths": ints("--lengths"),
        "policies": tuple(policies.split(",")) if policies else POLICIES,
        "candidates": ints("--candidates"),
    }


def call_seconds(rows: list[dict]) -> dict[tuple[str, int | None, str, int], float]:
    """Seconds of the generator calls per (method, M, policy, length), each call once, at the
    longest length it made."""
    calls: dict[Any, dict[str, Any]] = {}
    for row in rows:
        if row.get("call_id") is None:
            continue
        key = (row["method"], row["call_id"])
        seen = calls.setdefault(key, {"row": row, "length": row["length"]})
        seen["length"] = max(seen["length"], row["length"])
    out: dict[tuple[str, int | None, str, int], float] = defaultdict(float)
    for (method, _), c in calls.items():
        out[(method, c["row"].get("sweep"), c["row"]["policy"], c["length"])] += c["row"][
            "call_seconds"
        ]
    return out


def eval_estimate(old_seconds: float, old_args: list[str], rows: list[dict], new_args) -> float:
    """Seconds of a new eval stage, from the archived stage of the same name."""
    old, new = options(old_args), options(new_args)
    missing = set(new["lengths"]) - set(old["lengths"])
    if missing:
        raise SystemExit(f"no archived time for lengths {sorted(missing)}")
    generation = call_seconds(rows)
    per_group = (new["n"] * new["seeds"]) / (old["n"] * old["seeds"])
    kept = 0.0
    for (_, m, policy, length), seconds in generation.items():
        swept_out = new["candidates"] is not None and m is not None and m not in new["candidates"]
        if policy in new["policies"] and length in new["lengths"] and not swept_out:
            kept += seconds * per_group
    rest = old_seconds - sum(generation.values())
    rows_old = old["n"] * old["seeds"] * len(old["policies"]) * sum(old["lengths"])
    rows_new = new["n"] * new["seeds"] * len(new["policies"]) * sum(new["lengths"])
    return kept + max(rest, 0.0) * rows_new / rows_old


def frontier_estimate(latency: dict[str, Any], args) -> float:
    """Seconds of the frontier's generator calls, from a latency benchmark's cells."""
    a = list(args)

    def ints(name: str) -> list[int]:
        return [int(x) for x in a[a.index(name) + 1].split(",")]

    n, length, repeat = ints("--n")[0], ints("--length")[0], ints("--repeat")[0]
    seeds, batches = len(ints("--seeds")), ints("--batches")
    cells = {(r["method"], r["length"], r["batch"]): r for r in latency["rows"]}
    timed = sorted({b for _, x, b in cells if x == length})

    def per_trajectory(method: str, batch: int) -> float:
        nearest = min(timed, key=lambda b: abs(b - batch))
        return cells[(method, length, nearest)]["ms_per_trajectory"] / 1e3

    def calls(method: str) -> float:
        quality = seeds * n * per_trajectory(method, n)
        warm = 2 * per_trajectory(method, 1)  # the warm-up and the FLOP count
        return quality + warm + sum(repeat * b * per_trajectory(method, b) for b in batches)

    steps = sum(ints("--steps")) / latency["ddim_steps"]
    m = sum(ints("--candidates")) / latency["snis_m"]
    total = calls("dpf-none") * steps + calls("dpf-snis") * steps * m
    total += calls("transformer") * steps
    total += calls("hnn-rollout") * ROLLOUT_FACTOR * 3  # three integrators
    return total


def estimates(archive: Path, preset: str) -> list[tuple[str, float]]:
    """(stage key, estimated seconds) of every eval, latency and frontier stage, both arms."""
    out: list[tuple[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        with tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
        for arm in recipes.ARMS:
            [study] = [p.parent.parent for p in Path(tmp).glob(f"*/.done/{arm}-latency.json")]
            for stage in rp.stages(preset, arm, Path("OUT")):
                marker = study / ".done" / f"{stage.key}.json"
                if stage.name == "latency":
                    out.append((stage.key, json.loads(marker.read_text())["seconds"]))
                elif stage.name == "frontier":
                    latency = json.loads((study / arm / "latency.json").read_text())
                    out.append((stage.key, frontier_estimate(latency, stage.args)))
                elif stage.name.startswith("eval-"):
                    rec = json.loads(marker.read_text())
                    rows = read_metrics(study / arm / "eval" / stage.name[5:] / "metrics.csv")
                    old_args = shlex.split(rec["command"])[1:]
                    out.append(
                        (stage.key, eval_estimate(rec["seconds"], old_args, rows, stage.args))
                    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("archive", type=Path)
    parser.add_argument("--preset", default="cpu")
    args = parser.parse_args()
    rows = estimates(args.archive, args.preset)
    minutes: dict[str, dict[str, float]] = defaultdict(dict)
    for key, seconds in rows:
        arm, stage = key.split("-", 1)
        minutes[stage][arm] = seconds / 60
    print(f"| stage | {' | '.join(f'{arm} (min)' for arm in recipes.ARMS)} |")
    print("|---" * (len(recipes.ARMS) + 1) + "|")
    for stage, by_arm in minutes.items():
        cells = " | ".join(f"{by_arm.get(arm, 0):.1f}" for arm in recipes.ARMS)
        print(f"| `{stage}` | {cells} |")
    totals = " | ".join(
        f"**{sum(m.get(arm, 0) for m in minutes.values()):.0f}**" for arm in recipes.ARMS
    )
    print(f"| total | {totals} |")
    total = sum(s for _, s in rows) / 60
    print(f"\nEstimated total: {total:.0f} min ({total / 60:.1f} h).")


if __name__ == "__main__":
    main()
