"""How strongly does a generator's output follow its initial state?

Samples 64 fresh 2dof test trajectories (sinusoidal torques, test seed 1000) of 100 rows from
the shipped checkpoints and regresses row 50 on row 0 per coordinate. Over 10 ms the true
dynamics barely move, so MuJoCo's slope is 1.0: a slope well below 1 means the model pulls
its samples towards typical states instead of continuing from the given one.

    python scripts/conditioning_check.py
"""

import numpy as np
import torch

import hamcheck.data
from hamcheck import registry
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.types import SampleRequest


def slopes(x0: np.ndarray, x: np.ndarray) -> list[float]:
    return [float(np.polyfit(x0[:, j], x[:, j], 1)[0]) for j in range(x0.shape[1])]


def main() -> None:
    torch.manual_seed(0)
    test = hamcheck.data.simulate("2dof", "sinusoidal", n=64, length=100, seed=1000)
    print("row-50-on-row-0 slopes per coordinate (1.0 = follows the initial state)")
    print(f"  mujoco       q {np.round(slopes(test.q[:, 0], test.q[:, 50]), 2)}"
          f"  p {np.round(slopes(test.p[:, 0], test.p[:, 50]), 2)}")  # fmt: skip
    for kind in ("dpf", "transformer"):
        gen = registry.get("generators", kind).load("2dof", shipped_checkpoint(kind, "2dof"))
        request = SampleRequest(None, test.q[:, 0], test.p[:, 0], test.tau, test.dt, seed=7)
        out = gen.sample(request)
        print(f"  {kind:<12} q {np.round(slopes(test.q[:, 0], out.q[:, 50]), 2)}"
              f"  p {np.round(slopes(test.p[:, 0], out.p[:, 50]), 2)}")  # fmt: skip


if __name__ == "__main__":
    main()
