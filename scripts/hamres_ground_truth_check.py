"""Robust HamRes of exact MuJoCo ground truth, under an HNN and under the Pinocchio oracle.

Simulates 20 fresh 2dof trajectories of 1000 rows per torque policy (sinusoidal, gp, zero;
``--seed``, the same for every policy) and prints the median ``hamres_robust`` (σ = 1 step,
δ = 1, floor 1e-3) of: the ground truth scored with the HNN, the ground truth scored with the
Pinocchio oracle, and the ground truth with N(0, 1e-3²) noise added to q (``--noise-seed``)
scored with the HNN (settings: ``hamcheck.scoring.ROBUST``). All three use the HNN
checkpoint's residual scales, loaded as ``hamcheck score --hamiltonian`` loads them (an
old-definition checkpoint falls back to the arm reference scales, with a warning); the
scales and their source are printed. This is the table of docs/hnn.md, "Residual scales
σ_q, σ_p (for robust HamRes)".

    python scripts/hamres_ground_truth_check.py [--hnn CKPT] [--seed 2025] [--noise-seed 0]
"""

import argparse

import numpy as np

import hamcheck.data
from hamcheck.arms import load as load_arm
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.metrics import hamres_robust
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.scoring import ROBUST, load_hnn_hamiltonian, robust_scales
from hamcheck.types import Trajectories

ARM = "2dof"
POLICIES = ("sinusoidal", "gp", "zero")
N, LENGTH = 20, 1000
NOISE_STD = 1e-3


def fmt(x: float) -> str:
    if 1e-2 <= abs(x) < 1e3:
        return f"{x:#.3g}"
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hnn", help="HNN checkpoint (default: the shipped 2dof one)")
    parser.add_argument("--seed", type=int, default=2025, help="simulation seed (every policy)")
    parser.add_argument("--noise-seed", type=int, default=0, help="seed of the noise on q")
    args = parser.parse_args()
    arm = load_arm(ARM)
    checkpoint = args.hnn or shipped_checkpoint("hnn", ARM)
    choice = load_hnn_hamiltonian(checkpoint, arm)
    scales = robust_scales(arm, choice)
    robust = {"scale_q": scales["q"], "scale_p": scales["p"], **ROBUST}
    oracle = PinocchioHamiltonian(arm)
    rng = np.random.default_rng(args.noise_seed)
    print(f"HNN {checkpoint} (residual_scales: {choice.info['checkpoint_scales']})")
    print(
        f"sigma_q {np.round(scales['q'], 4).tolist()}  sigma_p {np.round(scales['p'], 4).tolist()}"
    )
    where = f" ({checkpoint})" if scales["from"] == "checkpoint" else ""
    print(f"scales from: {scales['from']}{where}")
    print(f"  {scales['definition']}")
    for note in scales["notes"]:
        print(f"note: {note}")
    print(f"{N} trajectories x {LENGTH} rows per policy, simulation seed {args.seed}, "
          f"noise N(0, {NOISE_STD:g}^2) on q with rng seed {args.noise_seed}; "
          f"hamres_robust {ROBUST}, medians\n")  # fmt: skip
    print(
        "| policy | ground truth (HNN) | ground truth (Pinocchio) | q + N(0, 1e-3²) noise (HNN) |"
    )
    print("|---|---|---|---|")
    for policy in POLICIES:
        gt = hamcheck.data.simulate(arm, policy, n=N, length=LENGTH, seed=args.seed)
        noisy = Trajectories(gt.q + rng.normal(0.0, NOISE_STD, gt.q.shape), gt.p, gt.tau, gt.dt)
        row = [
            hamres_robust(gt, choice.hamiltonian, **robust),
            hamres_robust(gt, oracle, **robust),
            hamres_robust(noisy, choice.hamiltonian, **robust),
        ]
        print(f"| {policy} | " + " | ".join(fmt(float(np.median(v))) for v in row) + " |")


if __name__ == "__main__":
    main()
