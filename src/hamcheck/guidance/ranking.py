"""Whether a guidance energy could help a generator: M unguided samples per request, each
scored by the energy and by its error against the reference.

Self-normalised importance sampling keeps, per request, the candidate its energy weights most
(:mod:`hamcheck.guidance.snis`). That can lower the error only where the candidates' errors
differ and the energy orders them as the errors do. :func:`rank_samples` draws M whole
samples of one request (request seeds ``seed, seed + 1, …``) as the stand-in for SNIS's
candidates and hands the energies and errors to
:func:`hamcheck.metrics.ranking.candidate_ranking`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.metrics import rmse
from hamcheck.metrics.ranking import CandidateRanking, candidate_ranking
from hamcheck.types import SampleRequest, Trajectories


@dataclass(frozen=True)
class RankedSamples:
    """M samples of R requests: ``energies`` and ``errors`` (RMSE_q against the reference)
    both [M, R], and the samples themselves, one :class:`~hamcheck.types.Trajectories` per
    candidate."""

    energies: np.ndarray
    errors: np.ndarray
    samples: list[Trajectories]

    @property
    def ranking(self) -> CandidateRanking:
        return candidate_ranking(self.energies, self.errors)


def rank_samples(
    generator: Any,
    request: SampleRequest,
    reference: Trajectories,
    energies: dict[str, Any],
    *,
    candidates: int = 4,
    lag: int = 100,
    form: str = "state",
) -> dict[str, RankedSamples]:
    """Per energy source of ``energies`` (name -> a source of
    :func:`hamcheck.guidance.sources.resolve_energy`), the ranking of ``candidates`` unguided
    samples of ``request`` from ``generator``. The samples are drawn once and scored by
    every energy, so the sources are compared on the same candidates."""
    import torch

    from hamcheck.guidance.sources import resolve_energy

    if candidates < 2:
        raise InputError(f"a ranking needs at least 2 candidates, got {candidates}")
    if not energies:
        raise InputError("rank_samples needs at least one energy")
    sources = {name: resolve_energy(spec, request.arm) for name, spec in energies.items()}
    samples = [
        generator.sample(
            SampleRequest(
                request.arm, request.q0, request.p0, request.tau, request.dt, seed=request.seed + j
            )
        )
        for j in range(candidates)
    ]
    errors = np.stack([rmse(s, reference)["q"] for s in samples])

    def as_t(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, dtype=torch.float32)

    out = {}
    for name, source in sources.items():
        with torch.no_grad():
            e = [
                source.energy(as_t(s.q), as_t(s.p), as_t(s.tau), s.dt, lag=lag, form=form)
                .detach()
                .double()
                .numpy()
                for s in samples
            ]
        out[name] = RankedSamples(np.stack(e), errors, samples)
    return out
