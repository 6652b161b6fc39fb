"""How strongly does a generator's output follow its initial state?

Samples 64 fresh test trajectories of 100 rows (2dof unless ``--arm``; sinusoidal torques, test
seed 1000) from the shipped checkpoints and regresses row 50 on row 0 per coordinate. Over 10 ms the true
dynamics barely move, so MuJoCo's slope is 1.0: a slope well below 1 means the model pulls
its samples towards typical states instead of continuing from the given one. It also prints
the median RMSE_q over the 100 rows against MuJoCo, beside holding the first state still, and
whether the motion depends on the initial state at all: the cosine between the displacements
sampled from (q0, p0) and from (q0, -p0), and from q0 + 0.5 rad, beside MuJoCo's own.

    python scripts/conditioning_check.py [--arm 2dof|3dof] [--dpf CKPT] [--transformer CKPT]
"""

import argparse

import numpy as np
import torch

import hamcheck.data
from hamcheck import registry
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.metrics import rmse
from hamcheck.oracles import MujocoOracle
from hamcheck.types import SampleRequest, Trajectories


def slopes(x0: np.ndarray, x: np.ndarray) -> list[float]:
    return [float(np.polyfit(x0[:, j], x[:, j], 1)[0]) for j in range(x0.shape[1])]


def median_rmse_q(pred: Trajectories, ref: Trajectories) -> float:
    return float(np.median(rmse(pred, ref)["q"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default="2dof")
    for kind in ("dpf", "transformer"):
        parser.add_argument(f"--{kind}", help=f"{kind} checkpoint (default: the shipped one)")
    args = parser.parse_args()
    torch.manual_seed(0)
    test = hamcheck.data.simulate(args.arm, "sinusoidal", n=64, length=100, seed=1000)
    print("row-50-on-row-0 slopes per coordinate (1.0 = follows the initial state)")
    print(f"  mujoco       q {np.round(slopes(test.q[:, 0], test.q[:, 50]), 2)}"
          f"  p {np.round(slopes(test.p[:, 0], test.p[:, 50]), 2)}")  # fmt: skip
    held = Trajectories(*(np.repeat(x[:, :1], test.length, axis=1) for x in (test.q, test.p)),
                        test.tau, test.dt)  # fmt: skip
    print(f"  hold-still   median RMSE_q {median_rmse_q(held, test):.4f}")
    sensitivity = {}
    for kind in ("dpf", "transformer"):
        checkpoint = getattr(args, kind) or shipped_checkpoint(kind, args.arm)
        gen = registry.get("generators", kind).load(args.arm, checkpoint)
        request = SampleRequest(None, test.q[:, 0], test.p[:, 0], test.tau, test.dt, seed=7)
        out = gen.sample(request)
        print(f"  {kind:<12} q {np.round(slopes(test.q[:, 0], out.q[:, 50]), 2)}"
              f"  p {np.round(slopes(test.p[:, 0], out.p[:, 50]), 2)}"
              f"  median RMSE_q {median_rmse_q(out, test):.4f}")  # fmt: skip
        sensitivity[kind] = displacement_checks(lambda q0, p0, g=gen: g.sample(
            SampleRequest(None, q0, p0, test.tau, test.dt, seed=7)), test)  # fmt: skip
    oracle = MujocoOracle(args.arm)
    sensitivity["mujoco"] = displacement_checks(
        lambda q0, p0: oracle.rollout(q0, p0, test.tau, test.dt), test
    )
    print("\nmedian cosine between the displacements q_99 - q_0 of two runs with the same noise")
    print("(MuJoCo: what the physics gives; 1.00 for both = the input is ignored)")
    for who, (flip, shift) in sensitivity.items():
        print(f"  {who:<12} (q0, p0) vs (q0, -p0) {flip:+.2f}   q0 vs q0 + 0.5 rad {shift:+.2f}")


def displacement_checks(run, test: Trajectories) -> tuple[float, float]:
    """Median cosines of the displacement over the window: from (q0, p0) against (q0, -p0),
    and against (q0 + 0.5 rad, p0)."""
    q0, p0 = test.q[:, 0], test.p[:, 0]
    base = run(q0, p0)
    moved = {"flip": run(q0, -p0), "shift": run(q0 + 0.5, p0)}
    a = base.q[:, -1] - base.q[:, 0]
    out = []
    for other in moved.values():
        b = other.q[:, -1] - other.q[:, 0]
        cos = (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
        out.append(float(np.median(cos)))
    return out[0], out[1]


if __name__ == "__main__":
    main()
