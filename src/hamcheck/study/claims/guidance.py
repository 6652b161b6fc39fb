"""The claim that guidance lowers RMSE against MuJoCo and HamRes. Each guided run against its
same-noise unguided run, under each energy the study runs."""

from __future__ import annotations

import math
from collections.abc import Iterator

from hamcheck.study import stages as S
from hamcheck.study.cells import number, span, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.power import RESOLVABLE_WHERE, mdr, median_mdr
from hamcheck.study.rules import holds, resolved_note, unresolved, verdict_sentence, word
from hamcheck.study.runs import Run, StudyRuns, baselines, row_name
from hamcheck.study.terms import LAGGED, METRICS, MOMENTUM, ORACLE, PAPER, POLICIES

#: (generator, guidance, eval run, energy setting) of the guided runs in the claim's table.
GUIDED_RUNS = (
    ("dpf", "gradient", S.DPF_GRADIENT, PAPER),
    ("dpf", "gradient (unit step x 50)", S.DPF_GRADIENT_PRACTICAL, PAPER),
    ("dpf", "snis", S.DPF_SNIS, PAPER),
    ("transformer", "gradient", S.TRANSFORMER_GRADIENT, PAPER),
    ("transformer", "snis", S.TRANSFORMER_SNIS, PAPER),
    ("dpf", "gradient (unit step x 50)", S.DPF_GRADIENT_PRACTICAL_LAG, LAGGED),
    ("dpf", "gradient", S.DPF_GRADIENT_LAG, LAGGED),
    ("dpf", "snis", S.DPF_SNIS_LAG, LAGGED),
    ("transformer", "gradient", S.TRANSFORMER_GRADIENT_LAG, LAGGED),
    ("transformer", "snis", S.TRANSFORMER_SNIS_LAG, LAGGED),
    ("dpf", "snis", S.DPF_SNIS_LAG_MOMENTUM, MOMENTUM),
    ("transformer", "snis", S.TRANSFORMER_SNIS_LAG_MOMENTUM, MOMENTUM),
)

INTRO = (
    "Paired ratio guided / unguided of medians over the same test trajectories and "
    "noise, all lengths of the run, pooled over its test seeds, with 95 % bootstrap CIs and, "
    "beside each, the range of the same ratio over the seeds one by one. The unguided run is the same sampler "
    "with the same noise: DDIM (η = 0) for gradient guidance, SNIS with M = 1 for SNIS "
    "(docs/evaluation.md). Three energies: the paper's settings (λ = 1, eq. 11 as "
    "written); the lagged energy, hamcheck eval's default for SNIS (each row against one "
    'Euler step of 100·Δt, λ = 1e4; docs/diffusion.md, "The energy lag"; gradient '
    "guidance defaults to lag 1 since it was measured here); and the same "
    "with its position half in momentum units, M(q)·Δq/(100·Δt) against p "
    '(docs/diffusion.md, "The energy\'s form").'
)


def _guided_cases(runs: StudyRuns) -> Iterator[tuple[str, str, str, str, Run, str, str]]:
    """(generator, guidance, energy setting, policy, run, guided label, unguided label) of every
    finished guided run and policy with an all-lengths ratio, in :data:`GUIDED_RUNS` order."""
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = runs.load(name)
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        for policy in POLICIES:
            if run.ratio(g, u, policy, "all", "rmse_q") is not None:
                yield kind, guidance, setting, policy, run, g, u


def _reference_rows(base: Run | None) -> list[list[str]]:
    rows = []
    for policy in POLICIES:
        for label in baselines(base):
            if math.isfinite(base.median(label, policy, "all", "rmse_q")):
                median = base.pooled_median(label, policy, "all", "rmse_q")
                rows.append([row_name(label), "–", "–", policy, median, *("–",) * 5])
    return rows


def _mdr_cell(r: dict | None) -> str:
    m = mdr(r)
    return "–" if not math.isfinite(m) else f"{m:.2f}"


def _ratios_table(runs: StudyRuns) -> list[str]:
    """The claim's table and one verdict sentence per energy; [] without a guided run."""
    rows: list[list[str]] = []
    cases: dict[str, tuple[list, list]] = {}
    for kind, guidance, setting, policy, run, g, u in _guided_cases(runs):
        ratio = {m: run.ratio(g, u, policy, "all", m) for _, m in METRICS}
        rmse, hamres = cases.setdefault(setting, ([], []))
        rmse.append(ratio["rmse_q"])
        hamres.append(ratio[ORACLE])
        medians = (number(run.median(x, policy, "all", "rmse_q")) for x in (u, g))
        rows.append(
            [kind, guidance, setting, policy, " → ".join(medians),
             *(run.pooled_ratio(g, u, policy, "all", m) for _, m in METRICS),
             _mdr_cell(ratio["rmse_q"])]
        )  # fmt: skip
    if not rows:
        return []
    rows += _reference_rows(runs.baseline())
    header = ["generator", "guidance", "energy", "policy", "median RMSE_q unguided → guided",
              *(f"{name} ratio" for name, _ in METRICS), "MDR (RMSE_q)"]  # fmt: skip
    every = [r for rmse, _ in cases.values() for r in rmse]
    lines = [*table(header, rows), "", _mdr_line(every), ""]
    for setting, (rmse, hamres) in cases.items():
        lines += [
            f"With the {setting} energy: "
            + verdict_sentence(rmse, "guidance lowers RMSE_q")
            + " "
            + verdict_sentence(hamres, "guidance lowers HamRes under the analytic oracle"),
            "",
        ]
    return lines


def _mdr_line(ratios: list[dict | None]) -> str:
    m = median_mdr(ratios)
    return (
        f"MDR: the minimum detectable ratio of RMSE_q at this n, ratio / CI upper end: a true "
        f'ratio below it would have put the CI below 1 (docs/reproduce.md, "Power"). Median '
        f"MDR over the {len(ratios)} cases: {number(m)}; {RESOLVABLE_WHERE}."
    )


def _seen_check(runs: StudyRuns) -> list[str]:
    """The shipped-checkpoint check: DPF guided vs unguided, sinusoidal torques, seen lengths."""
    rows = []
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = runs.load(name) if kind == "dpf" else None
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        cells = [f"dpf + {guidance}, {setting} energy"]
        cells.append(run.pooled_median(g, "sinusoidal", "seen", "rmse_q"))
        for _, metric in METRICS:
            cells.append(run.pooled_ratio(g, u, "sinusoidal", "seen", metric))
        rows.append(cells)
    if not rows:
        return []
    base = runs.baseline()
    for label in baselines(base):
        median = base.pooled_median(label, "sinusoidal", "seen", "rmse_q")
        rows.append([row_name(label), median, *("–",) * len(METRICS)])
    header = ["method", "median RMSE_q", *(f"{name} ratio" for name, _ in METRICS)]
    heading = "#### Sinusoidal torques at seen lengths (the shipped-checkpoint check)"
    return [heading, "", *table(header, rows), ""]


def section(runs: StudyRuns) -> list[str]:
    lines = [INTRO, ""]
    ratios = _ratios_table(runs)
    if not ratios:
        lines += ["No guided runs finished.", ""]
    return lines + ratios + _seen_check(runs)


def verdict(runs: StudyRuns) -> str:
    """Per energy: holds when RMSE_q and oracle HamRes both hold in every case, not when
    neither does in any (and every case resolves a 20 % effect in both; else cannot tell)."""
    parts = []
    by_setting: dict[str, list[tuple[dict | None, dict | None]]] = {}
    for _, _, setting, policy, run, g, u in _guided_cases(runs):
        pair = (run.ratio(g, u, policy, "all", m) for m in ("rmse_q", ORACLE))
        by_setting.setdefault(setting, []).append(tuple(pair))
    for setting, pairs in by_setting.items():
        n = len(pairs)
        q_yes = sum(bool(holds(q)) for q, _ in pairs)
        h_yes = sum(bool(holds(h)) for _, h in pairs)
        both = sum(bool(holds(q)) and bool(holds(h)) for q, h in pairs)
        blind = sum(bool(unresolved([q, h])) for q, h in pairs)
        if both == n:
            verdict = "holds"
        else:
            verdict = "holds partly" if q_yes + h_yes else word(0, n, blind)
        rmse, hamres = [q for q, _ in pairs], [h for _, h in pairs]
        parts.append(
            f"{setting} energy: **{verdict}**; RMSE_q ratio {span([q['ratio'] for q in rmse])}"
            f" with its CI below 1 in {q_yes} of {n} (generator, guidance, policy) cases "
            f"({resolved_note(rmse)}), oracle HamRes in {h_yes} of {n} "
            f"({resolved_note(hamres)})"
        )
    return "; ".join(parts) if parts else "no guided run finished"


CLAIM = Claim(
    title="Guidance lowers RMSE against MuJoCo and HamRes",
    heading="Guidance lowers RMSE against MuJoCo and HamRes",
    verdict=verdict,
    section=section,
)
