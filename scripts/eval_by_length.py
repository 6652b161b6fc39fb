"""Median of one metric per method and length from a ``hamcheck eval`` run, as markdown.

``hamcheck eval``'s table pools lengths into seen / unseen groups; this reads the per-length
summary of ``DIR/results.json`` (the medians the table is built from) for one policy.

    python scripts/eval_by_length.py results/ [--metric nmse_q] [--policy sinusoidal]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a hamcheck eval --out folder")
    parser.add_argument("--metric", default="nmse_q")
    parser.add_argument("--policy", default="sinusoidal")
    args = parser.parse_args()
    path = Path(args.run) / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no such file (is the run finished? hamcheck report rebuilds it)")
    results = json.loads(path.read_text())
    rows = [
        r
        for r in results["summary"]["by_length"]
        if r["policy"] == args.policy and r["metric"] == args.metric
    ]
    if not rows:
        raise SystemExit(f"{args.run}: no {args.metric} rows for policy {args.policy}")
    lengths = sorted({r["length"] for r in rows})
    medians = {(r["method"], r["length"]): r.get("median") for r in rows}
    print(f"| {args.metric}, {args.policy} | " + " | ".join(map(str, lengths)) + " |")
    print("|---" * (len(lengths) + 1) + "|")
    for method in dict.fromkeys(m["label"] for m in results["methods"]):
        cells = []
        for length in lengths:
            value = medians.get((method, length))
            cells.append("-" if value is None else f"{value:.3g}")
        print(f"| {method} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
