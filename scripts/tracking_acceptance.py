"""How often the tracking policy's draws pass the default filters, on the robots of
example-robot-data (and the shipped arms).

For each robot and seed, simulates ``--n`` kept trajectories of ``--length`` rows under
``--policy tracking`` with the default filters and initial ranges, and prints a markdown
table: the share of draws accepted per seed, their median, what the rejected ones failed,
the starts redrawn before simulating because the arm could not hold them (per simulated
draw, all seeds), and whether every kept trajectory stayed inside every limited joint's
range.

    python scripts/tracking_acceptance.py [--robots panda,ur5,so101,kinova,double_pendulum]
        [--seeds 21,22,23] [--n 128] [--length 1000]
"""

from __future__ import annotations

import argparse
import warnings
from collections import Counter

import numpy as np

NAMED = "panda,ur5,so101,kinova,double_pendulum"


def acceptance(name: str, seeds: list[int], n: int, length: int) -> dict:
    from hamcheck import arms
    from hamcheck.arms import BUILTIN
    from hamcheck.data import simulate
    from hamcheck.data.reference import joint_bounds

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the arms' f_arm notes
        arm = arms.load(name if name in BUILTIN else f"example-robot-data:{name}")
    low, high = joint_bounds(arm.model)
    shares, rejected, inside, redrawn, drawn = [], Counter(), True, 0, 0
    for seed in seeds:
        traj = simulate(arm, "tracking", n, length, seed, max_draws=10 * n)
        shares.append(1 - traj.meta["n_rejected"] / traj.meta["drawn"])
        rejected.update({k: v for k, v in traj.meta["rejected"].items() if v})
        redrawn += traj.meta["init_redrawn"]
        drawn += traj.meta["drawn"]
        inside &= bool(((traj.q >= low) & (traj.q <= high)).all())
    return {"robot": name, "dof": arm.dof, "shares": shares, "rejected": rejected,
            "inside": inside, "redrawn": redrawn / drawn}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default=NAMED)
    parser.add_argument("--seeds", default="21,22,23")
    parser.add_argument("--n", type=int, default=128)
    parser.add_argument("--length", type=int, default=1000)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"| robot | dof | accepted, seeds {args.seeds} | median | rejected (all seeds) | "
          "starts redrawn | inside the ranges |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in args.robots.split(","):
        row = acceptance(name, seeds, args.n, args.length)
        shares = " / ".join(f"{s:.1%}" for s in row["shares"])
        why = ", ".join(f"{k} {v}" for k, v in row["rejected"].most_common()) or "none"
        print(f"| {name} | {row['dof']} | {shares} | {np.median(row['shares']):.1%} | {why} | "
              f"{row['redrawn']:.2f} | {'yes' if row['inside'] else 'NO'} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
