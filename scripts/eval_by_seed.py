"""Per-seed and per-length medians of one metric from a ``hamcheck eval --seeds ...`` run.

For each method and length: the median over trajectories within each test seed, then the
median of those per-seed medians with their range [min, max] across seeds, so a number that
holds on one seed only shows as a wide range. ``--per-seed`` adds one column per seed.
``hamcheck eval`` puts the ``hold`` and ``constant-velocity`` baselines in every run, so they
are rows of the same table.

    python scripts/eval_by_seed.py RUN [--metric nmse_q] [--policy sinusoidal] [--per-seed]
        [--seeds 1,2,3]
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from hamcheck.evaluate.results import read_metrics


def seed_medians(
    rows: list[dict], metric: str, policy: str, seeds: set[int] | None = None
) -> dict[tuple, dict[int, float]]:
    """{(method, length): {seed: median of ``metric`` over that seed's trajectories}}, for the
    test seeds in ``seeds`` (None: all)."""
    values: dict[tuple, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        value = row.get(metric)
        seed = row.get("seed") or 0
        if row["policy"] != policy or value is None or not math.isfinite(value):
            continue
        if seeds is not None and seed not in seeds:
            continue
        values[(row["method"], row["length"])][seed].append(value)
    return {
        key: {seed: float(np.median(v)) for seed, v in sorted(by_seed.items())}
        for key, by_seed in values.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a hamcheck eval --out folder")
    parser.add_argument("--metric", default="nmse_q")
    parser.add_argument("--policy", default="sinusoidal")
    parser.add_argument("--per-seed", action="store_true", help="one column per seed too")
    parser.add_argument("--seeds", default=None, help="only these test seeds, e.g. 1,2,3")
    args = parser.parse_args()
    path = Path(args.run) / "metrics.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file (is it a hamcheck eval --out folder?)")
    chosen = None if args.seeds is None else {int(v) for v in args.seeds.split(",")}
    medians = seed_medians(read_metrics(path), args.metric, args.policy, chosen)
    if not medians:
        raise SystemExit(f"{args.run}: no {args.metric} rows for policy {args.policy}")
    lengths = sorted({length for _, length in medians})
    methods = list(dict.fromkeys(method for method, _ in medians))
    seeds = sorted({s for by_seed in medians.values() for s in by_seed})
    print(f"{args.metric}, {args.policy}: median over seeds {seeds} of the per-seed medians "
          "[range over seeds]\n")  # fmt: skip
    print(f"| method | {' | '.join(map(str, lengths))} |")
    print("|---" * (len(lengths) + 1) + "|")
    for method in methods:
        cells = []
        for length in lengths:
            by_seed = medians.get((method, length))
            if not by_seed:
                cells.append("-")
                continue
            v = list(by_seed.values())
            cells.append(f"{np.median(v):.3g} [{min(v):.3g}, {max(v):.3g}]")
        print(f"| {method} | " + " | ".join(cells) + " |")
    if args.per_seed:
        for length in lengths:
            print(f"\n{length} rows | " + " | ".join(f"seed {s}" for s in seeds) + " |")
            print("|---" * (len(seeds) + 1) + "|")
            for method in methods:
                by_seed = medians.get((method, length), {})
                cells = [f"{by_seed[s]:.3g}" if s in by_seed else "-" for s in seeds]
                print(f"| {method} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
