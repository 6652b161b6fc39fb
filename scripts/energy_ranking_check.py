"""Does the lagged guidance energy rank a generator's samples by their error against MuJoCo?

Draws 3 samples (seeds 0-2) for each of 32 fresh sinusoidal test trajectories of 300 rows
from the shipped DPF and Transformer, scores each by its lag-100 energy under the shipped HNN
and by RMSE_q against MuJoCo, and prints the Spearman correlation of the two (pooled, and
within each request: is the lower-energy seed the more accurate one?) and how much the
samples of one request differ (median over requests of std/median RMSE_q). SNIS can only gain
where the energy ranks candidates well *and* the candidates differ. It also prints the share
of the energy that its position residual makes up, how well that part alone ranks, how well
the ``momentum`` form of the energy ranks (hamcheck.guidance.energy), and two facts about the
samples: the cosine between a sample's displacement (row 1 to the last) and MuJoCo's, and
RMSE_q of holding the first state still.

    python scripts/energy_ranking_check.py [--lag 100] [--arm 3dof]
"""

import argparse

import numpy as np
import torch

import hamcheck.data
from hamcheck import registry
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.guidance.energy import one_step_predictions
from hamcheck.guidance.ranking import rank_samples
from hamcheck.guidance.sources import resolve_energy
from hamcheck.metrics import rmse
from hamcheck.metrics.ranking import candidate_ranking
from hamcheck.types import SampleRequest, Trajectories


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lag", type=int, default=100)
    parser.add_argument("--arm", default="2dof")
    args = parser.parse_args()
    torch.set_num_threads(1)
    arm = args.arm
    test = hamcheck.data.simulate(arm, "sinusoidal", n=32, length=300, seed=1234)
    source = resolve_energy(str(shipped_checkpoint("hnn", arm)))

    def as_t(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, dtype=torch.float32)

    request = SampleRequest(None, test.q[:, 0], test.p[:, 0], test.tau, test.dt, seed=0)
    for kind in ("dpf", "transformer"):
        gen = registry.get("generators", kind).load(arm, shipped_checkpoint(kind, arm))
        # The library's measure (hamcheck.guidance.ranking): 3 samples, request seeds 0-2.
        ranked = rank_samples(gen, request, test, {"hnn": source}, candidates=3, lag=args.lag)
        ranked = ranked["hnn"]
        q_parts, momentum, cosines = [], [], []
        for out in ranked.samples:
            q, p, tau = as_t(out.q), as_t(out.p), as_t(out.tau)
            q_pred, _ = one_step_predictions(q, p, tau, out.dt, source.hamiltonian, args.lag)
            q_part = (q[:, q.shape[1] - q_pred.shape[1] :] - q_pred).square().sum((-1, -2))
            e_m = source.energy(q, p, tau, out.dt, lag=args.lag, form="momentum")
            momentum.append(e_m.detach().numpy())
            moved, truth = out.q[:, -1] - out.q[:, 1], test.q[:, -1] - test.q[:, 1]
            cosines.append(
                (moved * truth).sum(-1)
                / (np.linalg.norm(moved, axis=-1) * np.linalg.norm(truth, axis=-1))
            )
            q_parts.append(q_part.detach().numpy())
        e, r, ranking = ranked.energies, ranked.errors, ranked.ranking  # [seeds, requests]
        eq = np.stack(q_parts)
        print(f"{kind:<12} median RMSE_q {np.median(r):.4f}  Spearman(E, RMSE_q) pooled "
              f"{ranking.pooled:.2f}, within a request {ranking.within:.2f}  "
              f"spread of RMSE_q over seeds {ranking.spread:.2f}")  # fmt: skip
        within_q = candidate_ranking(eq, r).within
        print(f"{'':<12} position residual: {np.median(eq / e):.1%} of E (median); alone, "
              f"Spearman with RMSE_q within a request {within_q:.2f}")  # fmt: skip
        within_m = candidate_ranking(np.stack(momentum), r).within
        print(f"{'':<12} momentum form: Spearman with RMSE_q within a request {within_m:.2f}; "
              f"displacement cosine with MuJoCo's (median) {np.median(cosines):.2f}")  # fmt: skip
    held = Trajectories(*(np.repeat(x[:, :1], test.length, axis=1) for x in (test.q, test.p)),
                        test.tau, test.dt)  # fmt: skip
    print(f"holding the first state still: median RMSE_q {np.median(rmse(held, test)['q']):.4f}")


if __name__ == "__main__":
    main()
