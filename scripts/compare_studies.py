"""Side by side: median RMSE_q and oracle HamRes per eval and method, for two study folders.

For two runs of ``hamcheck reproduce`` (say, before and after a change to the models), reads
every ``ARM/eval/*/metrics.csv`` and prints a Markdown table over the methods that both share.

    python scripts/compare_studies.py runs/reproduce-cpu-absolute runs/reproduce-cpu [--arm 2dof]
"""

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from hamcheck.evaluate import read_metrics

COLUMNS = ("rmse_q", "hamres_oracle_robust")


def medians(study: Path, arm: str) -> dict[tuple[str, str], dict[str, float]]:
    """(eval name, method label) -> median of each column over all its rows."""
    values: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted((study / arm / "eval").glob("*/metrics.csv")):
        for row in read_metrics(path):
            for column in COLUMNS:
                value = row[column]
                values[path.parent.name, row["method"]][column].append(
                    np.nan if value is None else value
                )
    return {
        key: {c: float(np.nanmedian(v)) for c, v in cols.items()} for key, cols in values.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--arm", default="2dof")
    args = parser.parse_args()
    before, after = medians(args.before, args.arm), medians(args.after, args.arm)
    print(
        "| eval | method | median RMSE_q before → after | median HamRes (oracle) before → after |"
    )
    print("|---|---|---|---|")
    for key in sorted(before.keys() & after.keys()):
        b, a = before[key], after[key]
        print(f"| {key[0]} | {key[1]} | {b['rmse_q']:.3g} → {a['rmse_q']:.3g} "
              f"| {b['hamres_oracle_robust']:.3g} → {a['hamres_oracle_robust']:.3g} |")  # fmt: skip


if __name__ == "__main__":
    main()
