"""Claim 2: DPF at lengths it never saw in training. Each unseen length's median RMSE_q
against its seen neighbours'; a ratio of medians has no CI, so it is held to a stated
threshold."""

from __future__ import annotations

import math
from collections.abc import Iterator

from hamcheck.study import stages as S
from hamcheck.study.cells import number, span, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.rules import word
from hamcheck.study.runs import Run, StudyRuns, baselines

#: The largest unseen / seen-neighbour ratio that counts as no penalty.
LENGTH_PENALTY = 1.5
#: How far a seen length may lie from an unseen one to be its neighbour, in steps.
NEIGHBOURHOOD = 50


def _unseen_against_neighbours(run: Run) -> Iterator[tuple[int, list[int], tuple]]:
    """(unseen length, its seen neighbours within :data:`NEIGHBOURHOOD`, ((median, neighbours' mean) of
    the unguided run, the same of the guided run)), sinusoidal RMSE_q."""
    seen, lengths = set(run.data["seen_lengths"]), run.data["lengths"]
    for length in (x for x in lengths if x not in seen):
        near = [x for x in lengths if x in seen and abs(x - length) <= NEIGHBOURHOOD]
        if not near:
            continue
        pairs = []
        for label in (run.label("unguided"), run.label("guided")):
            nb = sum(run.at(label, "sinusoidal", x, "rmse_q") for x in near) / len(near)
            pairs.append((run.at(label, "sinusoidal", length, "rmse_q"), nb))
        yield length, near, tuple(pairs)


def section(runs: StudyRuns) -> list[str]:
    lines = ["### 2. DPF at lengths it never saw in training", ""]
    run = runs.load(S.DPF_SNIS)
    if run is None:
        return [*lines, "No DPF run finished.", ""]
    lines += [
        "Median RMSE_q (sinusoidal) at each unseen length against the mean of the medians "
        f"at its seen neighbours (±{NEIGHBOURHOOD} steps). Ratio near 1: no penalty for an unseen "
        "length.",
        "",
    ]
    rows, ratios = [], {"u": [], "g": []}
    for length, near, (u, g) in _unseen_against_neighbours(run):
        cells = [str(length), ",".join(map(str, near))]
        for key, (at, nb) in (("u", u), ("g", g)):
            ratios[key].append(at / nb)
            cells += [number(at), number(nb), f"{at / nb:.2f}"]
        cells += [number(run.at(b, "sinusoidal", length, "rmse_q")) for b in baselines(run)]
        rows.append(cells)
    header = ["unseen length", "seen neighbours", "unguided", "neighbours", "ratio", "SNIS",
              "neighbours", "ratio", *(f"{b} (reference)" for b in baselines(run))]  # fmt: skip
    lines += table(header, rows)
    for key, name in (("u", "unguided"), ("g", "SNIS")):
        vals = [v for v in ratios[key] if math.isfinite(v)]
        if vals:
            lines.append(
                f"\n{name}: unseen / seen-neighbour ratio {min(vals):.2f}–{max(vals):.2f}"
                f" (mean {sum(vals) / len(vals):.2f})."
            )
    return [*lines, ""]


def verdict(runs: StudyRuns) -> str:
    """Holds when every (length, guidance) ratio is within :data:`LENGTH_PENALTY`."""
    run = runs.load(S.DPF_SNIS)
    if run is None:
        return "no DPF run finished"
    ratios = [at / nb for _, _, pairs in _unseen_against_neighbours(run) for at, nb in pairs]
    ok = sum(r <= LENGTH_PENALTY for r in ratios if math.isfinite(r))
    return (
        f"**{word(ok, len(ratios))}**: unseen / seen-neighbour RMSE_q ratio {span(ratios)}, "
        f"within {LENGTH_PENALTY}x in {ok} of {len(ratios)} (length, guidance) cases"
    )


CLAIM = Claim(
    title=f"2. No penalty at unseen lengths (ratio ≤ {LENGTH_PENALTY})",
    verdict=verdict,
    section=section,
)
