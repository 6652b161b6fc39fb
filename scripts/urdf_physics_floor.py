"""The physics floor on real robots: MuJoCo's own data of URDF arms, judged by both oracles.

For each robot, simulates ``--n`` trajectories of ``--length`` rows (``--policy``, seed 0,
rk4, dt 2e-4 s, linear hold, the default filters) and scores the simulator's own rows twice:
with the Pinocchio oracle built by Pinocchio's own URDF parser (what a URDF arm uses) and with
the one built from MuJoCo's compile (what an MJCF arm uses). Both include the arm's own force
f_arm (damping, friction loss, limits). Prints a markdown table: median robust HamRes (oracle)
and power residual over the trajectories, with their largest value, and the two-parser
agreement that loading the arm checked.

    python scripts/urdf_physics_floor.py [--robots panda,ur5,so101,kinova,double_pendulum]
        [--policy tracking] [--n 8] [--length 200]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

COLUMNS = ("hamres_oracle_robust", "power_residual")


def floor(name: str, policy: str, n: int, length: int) -> dict:
    from hamcheck import arms
    from hamcheck.arms.pinocchio_urdf import check_parsers
    from hamcheck.data import simulate
    from hamcheck.scoring.scorer import score

    arm = arms.load(f"example-robot-data:{name}")
    traj = simulate(arm, policy, n=n, length=length, seed=0)
    out = {"robot": name, "dof": arm.dof, "agreement": check_parsers(arm)}
    out["kept"] = f"{traj.n}/{traj.meta['drawn']}"
    for parser in ("pinocchio-urdf", "mujoco-compile"):
        result = score(traj, arm, oracle_parser=parser)
        out[parser] = {c: np.asarray(result.values[c], dtype=float) for c in COLUMNS}
    return out


def table(rows: list[dict]) -> list[str]:
    lines = [
        "| robot | DoF | kept/drawn | parsers agree (M, g, C) | robust HamRes, Pinocchio URDF | "
        "robust HamRes, from MuJoCo's compile | power residual, Pinocchio URDF | power "
        "residual, from MuJoCo's compile |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        agree = ", ".join(f"{r['agreement'][q]:.0e}" for q in ("M", "g", "C"))
        cells = []
        for column in COLUMNS:
            for parser in ("pinocchio-urdf", "mujoco-compile"):
                values = r[parser][column]
                cells.append(f"{np.median(values):.2e} (max {values.max():.1e})")
        lines.append(
            f"| {r['robot']} | {r['dof']} | {r['kept']} | {agree} | " + " | ".join(cells) + " |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", default="panda,ur5,so101,kinova,double_pendulum")
    parser.add_argument("--policy", default="tracking")
    parser.add_argument("--n", type=int, default=8)
    parser.add_argument("--length", type=int, default=200)
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # f_arm notes and scale floors: the table says it all
        rows = [floor(name, args.policy, args.n, args.length) for name in args.robots.split(",")]
    print("\n".join(table(rows)))


if __name__ == "__main__":
    main()
