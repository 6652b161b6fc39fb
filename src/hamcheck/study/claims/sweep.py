"""Claim 4: SNIS improves with more candidates M. Each M against M = 1, the same sampler and
noise with nothing to choose, under each energy the study sweeps."""

from __future__ import annotations

from hamcheck.study import stages as S
from hamcheck.study.cells import number, ratio_cell, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.rules import holds, word
from hamcheck.study.runs import Run, StudyRuns, baselines
from hamcheck.study.terms import LAGGED, METRICS, PAPER

#: The M sweeps: eval run and energy setting.
SWEEPS = ((S.DPF_SNIS_SWEEP, PAPER), (S.DPF_SNIS_SWEEP_LAG, LAGGED))


def _sweep_table(run: Run, reference: Run | None = None) -> list[str]:
    base = run.label("unguided")
    policy = run.data["config"]["policies"][0]
    rows = []
    for m in sorted(x["candidates"] for x in run.data["methods"] if x.get("candidates")):
        label = next(x["label"] for x in run.data["methods"] if x.get("candidates") == m)
        cells = [str(m)]
        for _, metric in METRICS:
            med = run.median(label, policy, "all", metric)
            r = run.ratio(label, base, policy, "all", metric) if label != base else None
            cells.append(number(med) + (f" ({ratio_cell(r)})" if r else ""))
        cells.append(number(run.median(label, policy, "all", "seconds")))
        rows.append(cells)
    for label in baselines(reference):  # the same test set: every eval of a study shares it
        cells = [f"{label} (reference)"]
        cells += [number(reference.median(label, policy, "all", metric)) for _, metric in METRICS]
        rows.append([*cells, "–"])
    header = ["M", *(f"{name} (ratio)" for name, _ in METRICS), "s / trajectory"]
    return [*table(header, rows), ""]


def section(runs: StudyRuns) -> list[str]:
    lines = ["### 4. SNIS against the number of candidates M", ""]
    finished = [(run, setting) for name, setting in SWEEPS if (run := runs.load(name))]
    if not finished:
        return [*lines, "No sweep finished.", ""]
    policy = finished[0][0].data["config"]["policies"][0]
    lines += [
        f"DPF, {policy} torques, all lengths; ratios against M = 1 (the same sampler and "
        "noise with nothing to choose); seconds per trajectory from the timed calls.",
        "",
    ]
    base = runs.baseline()
    for run, setting in finished:
        lines += [f"With the {setting} energy:", "", *_sweep_table(run, base)]
    return lines


def verdict(runs: StudyRuns) -> str:
    """Per energy: holds when the RMSE_q ratio to M = 1 holds for every M > 1."""
    parts = []
    for name, setting in SWEEPS:
        run = runs.load(name)
        if run is None:
            continue
        policy, base = run.data["config"]["policies"][0], run.label("unguided")
        ratios = {}
        for m in run.data["methods"]:
            if (m.get("candidates") or 1) > 1:
                ratios[m["candidates"]] = run.ratio(m["label"], base, policy, "all", "rmse_q")
        known = {m: r for m, r in ratios.items() if r is not None}
        if not known:
            continue
        yes = sum(bool(holds(r)) for r in known.values())
        cells = ", ".join(f"M = {m}: {r['ratio']:.2f}" for m, r in sorted(known.items()))
        parts.append(
            f"{setting} energy: **{word(yes, len(known))}**; RMSE_q ratio to M = 1 {cells} "
            f"(CI below 1 for {yes} of {len(known)})"
        )
    return "; ".join(parts) if parts else "no sweep finished"


CLAIM = Claim(
    title="4. SNIS improves with more candidates M",
    verdict=verdict,
    section=section,
)
