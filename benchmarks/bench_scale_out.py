"""What a split eval run costs and gains: one process against ``--launcher dask``.

    python benchmarks/bench_scale_out.py [--shards 2] [--workers 2] [--out bench-scale-out]
        [-- EVAL OPTIONS...]

Runs the same ``hamcheck eval`` three ways, one after the other on this machine: in one process
(torch at its default threads), in one process at one thread (what each worker gets), and as
``--shards`` shards on a local Dask cluster of ``--workers`` single-threaded processes, merged.
Then it times ``hamcheck merge`` of those shards alone. It checks that the merged rows equal
the one-process rows and prints JSON: wall seconds of each, the speed-up of the cluster over
each one-process run, the speed-up per worker (the fraction of ideal scaling), and the
cluster's fixed cost (start-up and merge: wall time minus the slowest shard's own time).
Default eval options: the README's first command (the shipped DPF with SNIS guidance).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from hamcheck.files import machine

DEFAULT_EVAL = ["--generator", "dpf", "--guidance", "snis"]


def _hamcheck(args: list[str], env: dict[str, str] | None = None) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hamcheck", *args], check=True,
                   stdout=subprocess.DEVNULL, env={**os.environ, **(env or {})})  # fmt: skip
    return time.perf_counter() - start


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in ("seconds", "call_seconds")}
                for r in csv.DictReader(f)]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shards", type=int, default=2)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default="bench-scale-out")
    parser.add_argument("eval_options", nargs="*", help="after --: options of hamcheck eval")
    args = parser.parse_args()
    options = [*(args.eval_options or DEFAULT_EVAL), "--quiet", "--no-figures"]
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    env_default = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    t_default = time.perf_counter()
    subprocess.run([sys.executable, "-m", "hamcheck", "eval", *options, "--out",
                    str(out / "one-process")], check=True, stdout=subprocess.DEVNULL,
                   env=env_default)  # fmt: skip
    t_default = time.perf_counter() - t_default
    t_one_thread = _hamcheck(["eval", *options, "--out", str(out / "one-thread")],
                             {"OMP_NUM_THREADS": "1"})  # fmt: skip
    t_cluster = _hamcheck(["eval", *options, "--launcher", "dask", "--shards", str(args.shards),
                           "--workers", str(args.workers), "--out", str(out / "cluster")])  # fmt: skip
    shards = sorted((out / "cluster" / "shards").iterdir())
    t_merge = _hamcheck(["merge", str(out / "merged"), *map(str, shards), "--no-figures"])
    slowest = max(json.loads((s / "results.json").read_text())["wall_seconds"] for s in shards)
    same = _rows(out / "cluster" / "metrics.csv") == _rows(out / "one-thread" / "metrics.csv")
    report = {
        "machine": machine(),
        "eval_options": options,
        "shards": args.shards,
        "workers": args.workers,
        "seconds": {
            "one_process_default_threads": round(t_default, 2),
            "one_process_one_thread": round(t_one_thread, 2),
            "cluster": round(t_cluster, 2),
            "merge_alone": round(t_merge, 2),
            "slowest_shard": round(slowest, 2),
        },
        "speedup_over_one_process": round(t_default / t_cluster, 3),
        "speedup_over_one_thread": round(t_one_thread / t_cluster, 3),
        "fraction_of_ideal_scaling": round(t_one_thread / t_cluster / args.workers, 3),
        "cluster_fixed_seconds": round(t_cluster - slowest, 2),
        "merged_rows_equal_one_process": same,
    }
    print(json.dumps(report, indent=2))
    if not same:
        sys.exit("the merged rows differ from the one-process rows")


if __name__ == "__main__":
    main()
