"""Claim 6: diffusion avoids the HNN rollout's accumulated error. The rollout's error against
length, next to DPF + SNIS's."""

from __future__ import annotations

from hamcheck.study.cells import number, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.runs import StudyRuns, baselines
from hamcheck.study.terms import ORACLE, ORACLE_LABEL

ROLLOUT = "hnn-rollout"


def section(runs: StudyRuns) -> list[str]:
    lines = ["### 6. HNN rollout: error against length, and against DPF", ""]
    run = runs.baseline()
    if ROLLOUT not in baselines(run):
        return [*lines, "No HNN-rollout baseline finished.", ""]
    guided = run.label("guided")
    others = [b for b in baselines(run) if b != ROLLOUT]
    rows = []
    for length in run.data["lengths"]:
        rmse = [run.at(x, "sinusoidal", length, "rmse_q") for x in (ROLLOUT, guided, *others)]
        oracle = [run.at(x, "sinusoidal", length, ORACLE) for x in (ROLLOUT, guided)]
        rows.append([str(length), *(number(x) for x in (*rmse, *oracle))])
    lines += ["Sinusoidal torques, median per length.", ""]
    header = ["length", "RMSE_q HNN rollout", "RMSE_q DPF + SNIS",
              *(f"RMSE_q {b} (reference)" for b in others), f"{ORACLE_LABEL} HNN rollout",
              f"{ORACLE_LABEL} DPF + SNIS"]  # fmt: skip
    lines += table(header, rows)
    return [*lines, ""]


def verdict(runs: StudyRuns) -> str:
    """Holds when DPF + SNIS's RMSE_q lies below the rollout's at the longest length; partly
    when it grows less from the shortest length to the longest."""
    run = runs.baseline()
    if ROLLOUT not in baselines(run):
        return "no HNN-rollout baseline finished"
    lengths, guided = run.data["lengths"], run.label("guided")
    first, last = min(lengths), max(lengths)

    def growth(label: str) -> tuple[float, float]:
        end = run.at(label, "sinusoidal", last, "rmse_q")
        return end, end / run.at(label, "sinusoidal", first, "rmse_q")

    (r_end, r_growth), (d_end, d_growth) = growth(ROLLOUT), growth(guided)
    word = "holds" if d_end < r_end else ("holds partly" if d_growth < r_growth else
                                           "does not hold")  # fmt: skip
    return (
        f"**{word}**: from {first} to {last} rows the HNN rollout's RMSE_q grows {r_growth:.3g}x "
        f"to {r_end:.3g}, DPF + SNIS's {d_growth:.3g}x to {d_end:.3g}"
    )


CLAIM = Claim(
    title="6. Diffusion avoids the rollout's accumulated error (DPF + SNIS below it at the "
    "longest length; partly: it grows less)",
    verdict=verdict,
    section=section,
)
