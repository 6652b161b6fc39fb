"""``hamcheck bench oracle``: the analytic ∂H on 100 x 1000 states, against a naive loop."""

from __future__ import annotations

import numpy as np

from hamcheck.bench.timing import best_of, machine


def naive_grad(H, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The straightforward way: every state on its own, numpy linear algebra per state."""
    import pinocchio as pin

    model, data = H.model, H.data
    flat_q, flat_p = q.reshape(-1, H.dof), p.reshape(-1, H.dof)
    dh_dq, dh_dp = np.empty_like(flat_q), np.empty_like(flat_p)
    for i in range(flat_q.shape[0]):
        mass = pin.crba(model, data, flat_q[i])
        mass = np.triu(mass) + np.triu(mass, 1).T
        qdot = np.linalg.solve(mass, flat_p[i])
        coriolis = pin.computeCoriolisMatrix(model, data, flat_q[i], qdot)
        gravity = pin.computeGeneralizedGravity(model, data, flat_q[i])
        dh_dq[i] = gravity - coriolis.T @ qdot
        dh_dp[i] = qdot
    return dh_dq.reshape(q.shape), dh_dp.reshape(p.shape)


def run(n: int = 100, length: int = 1000, repeat: int = 3) -> dict:
    from hamcheck.oracles import PinocchioHamiltonian

    results = {"machine": machine(), "states": n * length, "arms": {}}
    for name in ("2dof", "3dof"):
        H = PinocchioHamiltonian(name)
        rng = np.random.default_rng(0)
        q = rng.uniform(-1.2, 1.2, (n, length, H.dof))
        p = rng.uniform(-2, 2, (n, length, H.dof))
        ours = H.grad(q, p)
        reference = naive_grad(H, q, p)
        agree = max(float(np.abs(a - b).max()) for a, b in zip(ours, reference, strict=True))
        batched_s = best_of(lambda H=H, q=q, p=p: H.grad(q, p), repeat)
        naive_s = best_of(lambda H=H, q=q, p=p: naive_grad(H, q, p), 1)
        results["arms"][name] = {
            "states_per_s": n * length / batched_s,
            "batched_us_per_state": batched_s / (n * length) * 1e6,
            "naive_us_per_state": naive_s / (n * length) * 1e6,
            "speedup": naive_s / batched_s,
            "max_abs_difference": agree,
        }
    return results
