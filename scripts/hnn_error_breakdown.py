"""Where an HNN's gradient error comes from: training against held-out states, and by the
condition number of M(q) and the size of p.

Rebuilds the checkpoint's own split (its recorded held-out trajectory indices and the preset's
time stride) from the data it was trained on, and prints the relative errors of ∂H/∂q and
∂H/∂p against the Pinocchio oracle (‖ĝ − g‖ / ‖g‖ over all states, as the accuracy report
beside a checkpoint) on the training and the held-out states, then on the held-out states
split into bins of cond(M(q)) and of ‖p‖, with each bin's share of the squared ∂H/∂p error.
A training error far below the held-out one says the fit is limited by the data (variance);
equal errors say the model or the optimisation limit it (bias).

    python scripts/hnn_error_breakdown.py --checkpoint src/hamcheck/assets/3dof/hnn.pt \
        --data train.h5 [--arm 3dof] [--max-states 40000]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from hamcheck import arms
from hamcheck.data import load as load_trajectories
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.nn.hnn import HNNHamiltonian
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.train.hnn import central_difference_targets
from hamcheck.train.hnn_accuracy import relative_error


def _states(traj, indices: np.ndarray, stride: int, cap: int, seed: int):
    t = central_difference_targets(traj.select(indices), stride)
    keep = np.random.default_rng(seed).permutation(len(t))[:cap]
    return t.q[keep], t.p[keep]


def _errors(hnn, oracle, q, p) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    dq, dp = hnn.grad(q, p)
    gq, gp = oracle.grad(q, p)
    return np.asarray(dq), np.asarray(dp), np.asarray(gq), np.asarray(gp)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True, help="the file the checkpoint was trained on")
    parser.add_argument("--arm", default="3dof")
    parser.add_argument("--max-states", type=int, default=40000, help="per split")
    parser.add_argument("--bins", type=int, default=4)
    args = parser.parse_args()

    arm = arms.load(args.arm)
    ckpt = load_checkpoint(args.checkpoint, kind="hnn", arm=arm)
    traj = load_trajectories(args.data)
    stride = int(ckpt.config["preset"].get("time_stride", 1))
    val = np.asarray(ckpt.config["data"]["val_indices"], dtype=int)
    train = np.setdiff1d(np.arange(traj.n), val)
    hnn, oracle = HNNHamiltonian.from_checkpoint(args.checkpoint, arm), PinocchioHamiltonian(arm)

    print(f"{args.checkpoint} on {args.data}: {len(train)} training and {len(val)} held-out "
          f"trajectories, stride {stride}, at most {args.max_states} states each")  # fmt: skip
    print("| states | n | ∂H/∂q rel. error | ∂H/∂p rel. error |")
    print("|---|---|---|---|")
    held = None
    for name, idx in (("training", train), ("held out", val)):
        q, p = _states(traj, idx, stride, args.max_states, seed=0)
        dq, dp, gq, gp = _errors(hnn, oracle, q, p)
        print(
            f"| {name} | {len(q)} | {relative_error(dq, gq):.2%} | {relative_error(dp, gp):.2%} |"
        )
        held = (q, p, dp, gp)

    q, p, dp, gp = held
    mass = oracle.mass_matrix(q)
    cond = np.linalg.cond(mass)
    norm_p = np.linalg.norm(p, axis=1)
    total = float(np.square(dp - gp).sum())
    for label, values in (("cond(M)", cond), ("‖p‖", norm_p)):
        edges = np.quantile(values, np.linspace(0, 1, args.bins + 1))
        print(f"\nHeld-out states by {label} (quantile bins):")
        print(f"| {label} | n | ∂H/∂p rel. error | share of the squared ∂H/∂p error |")
        print("|---|---|---|---|")
        for lo, hi in itertools.pairwise(edges):
            inside = (values >= lo) & (values <= hi)
            err = float(np.square(dp[inside] - gp[inside]).sum())
            print(f"| {lo:.3g}–{hi:.3g} | {int(inside.sum())} | "
                  f"{relative_error(dp[inside], gp[inside]):.2%} | {err / total:.0%} |")  # fmt: skip


if __name__ == "__main__":
    main()
