"""The floor of the port-Hamiltonian residual on MuJoCo's own data, per arm and per f_arm.

Simulates ``--n`` trajectories of ``--length`` rows of each arm under gp torques (seed 0,
rk4, dt 2e-4 s, linear hold), then scores the simulator's own rows under the Pinocchio oracle
with f_arm made of more and more of MuJoCo's force terms: none (H = T + V alone), passive
(damping, springs), passive + actuator, passive + actuator + constraint (limits, friction
loss, contacts; what hamcheck uses). Robust HamRes uses the data's own residual scales
(std of q̇ and ṗ, :func:`hamcheck.metrics.residual_scales`); medians over the trajectories.
The dm_control arms need ``pip install dm_control`` (found in the installed package).

    python scripts/port_hamiltonian_floor.py [--arms 2dof,acrobot,jaco] [--n 8] [--length 200]
"""

from __future__ import annotations

import argparse
import warnings
from importlib import resources

import numpy as np

#: dm_control models by short name (path inside the installed dm_control package).
DM_CONTROL = {
    "acrobot": "suite/acrobot.xml",
    "jaco": "third_party/kinova/jaco_arm.xml",
}
TERMS = {
    "none": (),
    "passive": ("qfrc_passive",),
    "passive+actuator": ("qfrc_passive", "qfrc_actuator"),
    "passive+actuator+constraint": ("qfrc_passive", "qfrc_actuator", "qfrc_constraint"),
}


def arm_path(name: str) -> str:
    if name not in DM_CONTROL:
        return name
    try:
        return str(resources.files("dm_control") / DM_CONTROL[name])
    except ModuleNotFoundError:
        raise SystemExit(f"{name} is a dm_control model: pip install dm_control") from None


def forces_of(model, traj, terms) -> np.ndarray:
    import mujoco

    data = mujoco.MjData(model)
    flat = [x.reshape(-1, model.nv) for x in (traj.q, traj.qdot, traj.tau)]
    out = np.zeros_like(flat[0])
    for i in range(out.shape[0]):
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = (x[i] for x in flat)
        mujoco.mj_forward(model, data)
        for term in terms:
            out[i] += getattr(data, term)
    return out.reshape(traj.q.shape)


def main() -> None:
    from hamcheck import Trajectories
    from hamcheck.arms import load
    from hamcheck.data import simulate
    from hamcheck.data.rollout import configured_model
    from hamcheck.metrics import hamres, hamres_robust, power_residual, residual_scales
    from hamcheck.oracles import PinocchioHamiltonian

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", default="2dof,acrobot,jaco")
    parser.add_argument("--n", type=int, default=8)
    parser.add_argument("--length", type=int, default=200)
    args = parser.parse_args()
    print("| arm | f_arm | robust HamRes(oracle) | raw HamRes(oracle) | power residual |")
    print("|---|---|---|---|---|")
    for name in args.arms.split(","):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arm = load(arm_path(name))
            traj = simulate(arm, "gp", args.n, args.length, seed=0)
            scales = residual_scales(traj)
        model = configured_model(arm, traj.dt)
        oracle = PinocchioHamiltonian(arm)
        for label, terms in TERMS.items():
            f_arm = forces_of(model, traj, terms)
            judged = Trajectories(traj.q, traj.p, traj.tau, traj.dt, f_arm=f_arm)
            robust = hamres_robust(judged, oracle, scale_q=scales["q"], scale_p=scales["p"])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                power = power_residual(judged, oracle)
            print(
                f"| {name} | {label} | {np.median(robust):.2g} | "
                f"{np.median(hamres(judged, oracle)):.2g} | {np.nanmedian(power):.2g} |"
            )


if __name__ == "__main__":
    main()
