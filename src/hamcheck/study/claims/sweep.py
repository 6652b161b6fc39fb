"""The claim that SNIS improves with more candidates M. Each M against M = 1, the same sampler and
noise with nothing to choose, under each energy the study sweeps."""

from __future__ import annotations

import math

from hamcheck.study import stages as S
from hamcheck.study.cells import number, table
from hamcheck.study.claims import guidance
from hamcheck.study.claims.claim import Claim
from hamcheck.study.power import RESOLVABLE_WHERE, mdr, median_mdr
from hamcheck.study.rules import holds, resolved_note, unresolved, word
from hamcheck.study.runs import Run, StudyRuns, baselines, row_name
from hamcheck.study.terms import LAGGED, METRICS, PAPER

#: The M sweeps: eval run and energy setting.
SWEEPS = ((S.DPF_SNIS_SWEEP, PAPER), (S.DPF_SNIS_SWEEP_LAG, LAGGED))


def _swept(run: Run) -> list[tuple[int, str]]:
    """(M, method label) of every point of the sweep, M = 1 first."""
    points = [(m["sweep"], m["label"]) for m in run.data["methods"] if m.get("sweep")]
    return sorted(points)


def _ratios(run: Run) -> dict[int, dict | None]:
    """M -> the RMSE_q ratio to M = 1, for every M > 1."""
    policy, base = run.data["config"]["policies"][0], run.label("unguided")
    return {m: run.ratio(label, base, policy, "all", "rmse_q") for m, label in _swept(run) if m > 1}


def _sweep_table(run: Run, reference: Run | None = None) -> list[str]:
    base = run.label("unguided")
    policy = run.data["config"]["policies"][0]
    rows = []
    for m, label in _swept(run):
        cells = [str(m)]
        for _, metric in METRICS:
            r = run.ratio(label, base, policy, "all", metric) if label != base else None
            ratio = run.pooled_ratio(label, base, policy, "all", metric) if r else "–"
            cells += [run.pooled_median(label, policy, "all", metric), ratio]
        mdr_q = mdr(run.ratio(label, base, policy, "all", "rmse_q")) if label != base else math.nan
        cells += [number(mdr_q), number(run.median(label, policy, "all", "seconds"))]
        rows.append(cells)
    for label in baselines(reference):  # the same test set: every eval of a study shares it
        cells = [row_name(label)]
        for _, metric in METRICS:
            cells += [reference.pooled_median(label, policy, "all", metric), "–"]
        rows.append([*cells, "–", "–"])
    header = ["M"]
    for name, _ in METRICS:
        header += [f"{name} median", f"{name} ratio"]
    header += ["MDR (RMSE_q)", "s / trajectory"]
    ratios = list(_ratios(run).values())
    note = (
        f"Median MDR of the RMSE_q ratios (M > 1): {number(median_mdr(ratios))}; "
        f"{RESOLVABLE_WHERE}."
    )
    return [*table(header, rows), "", note, ""]


def section(runs: StudyRuns) -> list[str]:
    # Here, not at the top: the package imports this module to build the list claim_number() reads.
    from hamcheck.study.claims import claim_number

    finished = [(run, setting) for name, setting in SWEEPS if (run := runs.load(name))]
    if not finished:
        return ["No sweep finished.", ""]
    policy = finished[0][0].data["config"]["policies"][0]
    lines = [
        f"DPF, {policy} torques, all lengths of the run, pooled over its test seeds; ratios "
        "against M = 1 (the same sampler and noise with nothing to choose) with 95 % bootstrap "
        "CIs, each median and ratio with its range over the seeds one by one; MDR as in "
        f"claim {claim_number(guidance.CLAIM)}; seconds per trajectory from the timed calls.",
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
        known = {m: r for m, r in _ratios(run).items() if r is not None}
        if not known:
            continue
        yes = sum(bool(holds(r)) for r in known.values())
        blind = unresolved(list(known.values()))
        cells = ", ".join(f"M = {m}: {r['ratio']:.2f}" for m, r in sorted(known.items()))
        parts.append(
            f"{setting} energy: **{word(yes, len(known), blind)}**; RMSE_q ratio to M = 1 "
            f"{cells} (CI below 1 for {yes} of {len(known)}; "
            f"{resolved_note(list(known.values()))})"
        )
    return "; ".join(parts) if parts else "no sweep finished"


CLAIM = Claim(
    title="SNIS improves with more candidates M",
    heading="SNIS against the number of candidates M",
    verdict=verdict,
    section=section,
)
