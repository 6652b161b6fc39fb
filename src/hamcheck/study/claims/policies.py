"""The claim of unseen torque policies (gp, spline, zero) as good as the training one
(sinusoidal). A ratio of medians has no CI, so it is held to a stated threshold."""

from __future__ import annotations

import math

from hamcheck.study import stages as S
from hamcheck.study.cells import span, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.rules import word
from hamcheck.study.runs import BASELINE_RUN, BASELINES, FLOOR, StudyRuns, baselines, row_name
from hamcheck.study.terms import METRICS, POLICIES

#: The largest unseen-policy / sinusoidal RMSE_q ratio that counts as as good.
POLICY_PENALTY = 2.0
#: The reference methods of the table: the baselines and the floor, scored in one run.
REFERENCES = (*BASELINES, FLOOR)
#: (eval run, role or reference method) of the table's rows.
ROWS = (
    (S.DPF_SNIS, "unguided"),
    (S.DPF_SNIS, "guided"),
    (S.TRANSFORMER_SNIS, "unguided"),
    (S.TRANSFORMER_SNIS, "guided"),
    *((BASELINE_RUN, b) for b in REFERENCES),
)


def section(runs: StudyRuns) -> list[str]:
    lines = [
        "Median over all lengths, pooled over the run's test seeds, with its range over the "
        "seeds one by one; training used sinusoidal torques only.",
        "",
    ]
    rows = []
    for name, role in ROWS:
        run = runs.load(name)
        if role in REFERENCES:
            label = role if role in baselines(run) else None
        else:
            label = run.label(role) if run else None
        if label is None:
            continue
        name = row_name(label) if role in REFERENCES else label
        for _, metric in METRICS:
            cells = [name, metric]
            for p in POLICIES:
                cells.append(run.pooled_median(label, p, "all", metric))
            rows.append(cells)
    if not rows:
        return [*lines, "No runs finished.", ""]
    return lines + table(["method", "metric", *POLICIES], rows) + [""]


def verdict(runs: StudyRuns) -> str:
    """Holds when DPF + SNIS's median RMSE_q under every unseen policy is within
    :data:`POLICY_PENALTY` times its sinusoidal one."""
    run = runs.load(S.DPF_SNIS)
    if run is None:
        return "no DPF run finished"
    label = run.label("guided")
    home = run.median(label, "sinusoidal", "all", "rmse_q")
    unseen = POLICIES[1:]
    ratios = [run.median(label, p, "all", "rmse_q") / home for p in unseen]
    ratios = [r for r in ratios if math.isfinite(r)]
    ok = sum(r <= POLICY_PENALTY for r in ratios)
    line = (
        f"**{word(ok, len(ratios))}**: DPF + SNIS median RMSE_q under gp, spline, zero is "
        f"{span(ratios)}x its sinusoidal one (within {POLICY_PENALTY}x in {ok} of "
        f"{len(ratios)})"
    )
    if "hold" in baselines(run):
        beats = sum(
            run.median(label, p, "all", "rmse_q") < run.median("hold", p, "all", "rmse_q")
            for p in unseen
        )
        line += f"; below holding still's under {beats} of {len(unseen)}"
    return line


CLAIM = Claim(
    title=f"Unseen torque policies as good as the training one (≤ {POLICY_PENALTY}x)",
    heading="Unseen torque policies (gp, spline, zero)",
    verdict=verdict,
    section=section,
)
