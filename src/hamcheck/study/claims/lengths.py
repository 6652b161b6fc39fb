"""The claim of the DPF at lengths it never saw in training. Each unseen length's median RMSE_q
against its seen neighbours'; a ratio of medians has no CI, so it is held to a stated
threshold."""

from __future__ import annotations

import math
from collections.abc import Iterator

from hamcheck.study import stages as S
from hamcheck.study.cells import number, span, table, two, with_seeds
from hamcheck.study.claims.claim import Claim
from hamcheck.study.rules import word
from hamcheck.study.runs import Run, StudyRuns, Summary, baselines, row_name

#: The largest unseen / seen-neighbour ratio that counts as no penalty.
LENGTH_PENALTY = 1.5
#: How far a seen length may lie from an unseen one to be its neighbour, in steps.
NEIGHBOURHOOD = 50


def _neighbours(run: Run) -> Iterator[tuple[int, list[int]]]:
    """(unseen length, its seen neighbours within :data:`NEIGHBOURHOOD`) of the run."""
    seen, lengths = set(run.data["seen_lengths"]), run.data["lengths"]
    for length in (x for x in lengths if x not in seen):
        near = [x for x in lengths if x in seen and abs(x - length) <= NEIGHBOURHOOD]
        if near:
            yield length, near


def _against(s: Summary, label: str, length: int, near: list[int]) -> tuple[float, float]:
    """(median RMSE_q at ``length``, the mean of the medians at ``near``), sinusoidal."""
    nb = sum(s.at(label, "sinusoidal", x, "rmse_q") for x in near) / len(near)
    return s.at(label, "sinusoidal", length, "rmse_q"), nb


def _cases(run: Run) -> Iterator[tuple[int, list[int], str, float, float]]:
    """(unseen length, neighbours, label, median, neighbours' mean) of the unguided run, then
    the guided one, at each unseen length."""
    for length, near in _neighbours(run):
        for label in (run.label("unguided"), run.label("guided")):
            yield length, near, label, *_against(run, label, length, near)


def _seed_ratios(run: Run, label: str, length: int, near: list[int]) -> list[float]:
    def ratio(s: Summary) -> float:
        at, nb = _against(s, label, length, near)
        return at / nb

    return run.across_seeds(ratio)


def _at(run: Run, label: str, length: int) -> str:
    return run.pooled_at(label, "sinusoidal", length, "rmse_q")


def section(runs: StudyRuns) -> list[str]:
    run = runs.load(S.DPF_SNIS)
    if run is None:
        return ["No DPF run finished.", ""]
    lines = [
        "Median RMSE_q (sinusoidal, pooled over the run's test seeds) at each unseen length "
        f"against the mean of the medians at its seen neighbours (±{NEIGHBOURHOOD} steps), "
        "each with its range over the seeds one by one. Ratio near 1: no penalty for an "
        "unseen length.",
        "",
    ]
    rows, ratios = {}, {"u": [], "g": []}
    for length, near, label, at, nb in _cases(run):
        key = "u" if label == run.label("unguided") else "g"
        ratios[key].append(at / nb)
        cells = rows.setdefault(length, [str(length), ",".join(map(str, near))])
        per_seed = _seed_ratios(run, label, length, near)
        cells += [_at(run, label, length), number(nb), with_seeds(two(at / nb), per_seed, two)]
    for length, cells in rows.items():
        cells += [_at(run, b, length) for b in baselines(run)]
    header = ["unseen length", "seen neighbours", "unguided", "neighbours", "ratio", "SNIS",
              "neighbours", "ratio", *(row_name(b) for b in baselines(run))]  # fmt: skip
    lines += table(header, list(rows.values()))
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
    ratios = [at / nb for _, _, _, at, nb in _cases(run)]
    ok = sum(r <= LENGTH_PENALTY for r in ratios if math.isfinite(r))
    return (
        f"**{word(ok, len(ratios))}**: unseen / seen-neighbour RMSE_q ratio {span(ratios)}, "
        f"within {LENGTH_PENALTY}x in {ok} of {len(ratios)} (length, guidance) cases"
    )


CLAIM = Claim(
    title=f"No penalty at unseen lengths (ratio ≤ {LENGTH_PENALTY})",
    heading="DPF at lengths it never saw in training",
    verdict=verdict,
    section=section,
)
