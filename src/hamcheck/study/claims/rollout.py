"""The claim that diffusion avoids the HNN rollout's accumulated error. The rollout's error against
length, next to DPF + SNIS's."""

from __future__ import annotations

from hamcheck.study.cells import table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.runs import FLOOR, Run, StudyRuns, baselines, row_name
from hamcheck.study.terms import ORACLE, ORACLE_LABEL

ROLLOUT = "hnn-rollout"


def _at(run: Run, label: str, length: int, metric: str) -> str:
    return run.pooled_at(label, "sinusoidal", length, metric)


def section(runs: StudyRuns) -> list[str]:
    run = runs.baseline()
    if ROLLOUT not in baselines(run):
        return ["No HNN-rollout baseline finished.", ""]
    guided = run.label("guided")
    others = [b for b in baselines(run) if b != ROLLOUT]
    floor = [FLOOR] if FLOOR in others else []
    rows = []
    for length in run.data["lengths"]:
        rmse = [_at(run, x, length, "rmse_q") for x in (ROLLOUT, guided, *others)]
        oracle = [_at(run, x, length, ORACLE) for x in (ROLLOUT, guided, *floor)]
        rows.append([str(length), *rmse, *oracle])
    lines = [
        "Sinusoidal torques, median per length, pooled over the run's test seeds, with its "
        "range over the seeds one by one.",
        "",
    ]
    header = ["length", "RMSE_q HNN rollout", "RMSE_q DPF + SNIS",
              *(f"RMSE_q {row_name(b)}" for b in others), f"{ORACLE_LABEL} HNN rollout",
              f"{ORACLE_LABEL} DPF + SNIS", *(f"{ORACLE_LABEL} {row_name(b)}" for b in floor)]  # fmt: skip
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
    title="Diffusion avoids the rollout's accumulated error (DPF + SNIS below it at the "
    "longest length; partly: it grows less)",
    heading="HNN rollout: error against length, and against DPF",
    verdict=verdict,
    section=section,
)
