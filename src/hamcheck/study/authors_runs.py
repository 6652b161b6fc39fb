"""The section of ``results.md`` next to the paper authors' published runs: their medians
(``published.toml``) above ours, each of ours with its 95 % bootstrap CI, in hamcheck's
definitions and in the authors'."""

from __future__ import annotations

import math

from hamcheck.metrics.catalog import column
from hamcheck.study import stages as S
from hamcheck.study.cells import table
from hamcheck.study.published import Published, PublishedMedians, published
from hamcheck.study.runs import Run, StudyRuns, baselines, row_name

#: (generator, row, eval run, role) of the table next to the paper authors' runs. The energy
#: of each guided row is read from its run's config.
ROWS = (
    ("dpf", "unguided (SNIS, M = 1)", S.DPF_SNIS, "unguided"),
    ("dpf", "SNIS", S.DPF_SNIS, "guided"),
    ("dpf", "SNIS", S.DPF_SNIS_LAG, "guided"),
    ("dpf", "unguided (DDIM)", S.DPF_GRADIENT, "unguided"),
    ("dpf", "gradient", S.DPF_GRADIENT, "guided"),
    ("dpf", "gradient", S.DPF_GRADIENT_LAG, "guided"),
    ("transformer", "unguided (SNIS, M = 1)", S.TRANSFORMER_SNIS, "unguided"),
    ("transformer", "SNIS", S.TRANSFORMER_SNIS, "guided"),
    ("transformer", "SNIS", S.TRANSFORMER_SNIS_LAG, "guided"),
    ("transformer", "unguided (DDIM)", S.TRANSFORMER_GRADIENT, "unguided"),
    ("transformer", "gradient", S.TRANSFORMER_GRADIENT, "guided"),
    ("transformer", "gradient", S.TRANSFORMER_GRADIENT_LAG, "guided"),
)
#: The table's columns: hamcheck's definitions beside the paper authors' (docs/metrics.md).
COLUMNS = (
    "nmse_q", "nmse_q_authors", "nmse_p", "nmse_p_authors", "hamres_robust", "hamres_authors",
)  # fmt: skip
#: The column of each published metric: the authors' definitions.
AUTHORS_COLUMN = {
    "nmse_q": "nmse_q_authors",
    "nmse_p": "nmse_p_authors",
    "hamres": "hamres_authors",
}
LABELS = tuple(column(name, plugins=False).label for name in COLUMNS)


def _median_ci(run: Run, method: str, policy: str, metric: str) -> str:
    """Median over all lengths of one method and policy with its 95 % bootstrap CI."""
    st = run.median_cis(COLUMNS).get((method, policy, metric))
    if st is None or not math.isfinite(st.get("median", math.nan)):
        return "–"
    return f"{st['median']:.3g} [{st['median_ci_low']:.3g}, {st['median_ci_high']:.3g}]"


def _energy(run: Run, label: str) -> str:
    """Method ``label``'s energy settings, as it was built (its recorded options)."""
    [built] = [m["guidance_options"] for m in run.data["methods"] if m["label"] == label]
    if run.data["config"].get("guidance") == "gradient":
        return f"lag {built.get('lag')}"
    return f"λ {built.get('lam'):g}, lag {built.get('lag')}"


def _intro(theirs: Published) -> str:
    shortest, longest = theirs.lengths
    return (
        f"Theirs: DPF at the paper's size after ~{theirs.gpu_hours:g} GPU-hours, N = "
        f"{theirs.n}, medians over lengths {shortest}-{longest}, with their definitions "
        "(reference-setup.md): NMSE over the variance of the *generated* trajectory, HamRes as "
        "MSE(r_q)/Var(q̇) + MSE(r_p)/Var(ṗ) under their HNN with its training data's variances. "
        "Ours: medians over each run's lengths and test seeds, pooled, with 95 % bootstrap CIs, "
        "in both definitions: "
        "hamcheck's NMSE divides by the MuJoCo reference's variance (which noise in a sample "
        "cannot lower) and its HamRes (HNN) is the robust Appendix C form; the `authors'` "
        "columns recompute the paper authors' definitions on the same samples, with our HNN "
        "and its σ_q, σ_p (docs/metrics.md). So a gap in the `authors'` columns is the models', "
        "and a gap between a column and its `authors'` twin is the definitions'. Energy: the "
        "paper's λ 1, lag 1 next to the lagged energy (λ 1e4, lag 100, hamcheck eval's SNIS "
        "default)."
    )


def _theirs(row: str, energy: str, values: dict[str, float]) -> list[str]:
    """The authors' row: their value in the authors' column of each metric, else a dash."""
    by_column = {AUTHORS_COLUMN[m]: str(v) for m, v in values.items()}
    return [row, energy, *(by_column.get(c, "–") for c in COLUMNS)]


def _policy_table(runs: StudyRuns, base: Run, theirs: PublishedMedians) -> list[str]:
    policy = theirs.policy
    rows = [
        _theirs("paper authors' DPF, unguided", "–", theirs.unguided),
        _theirs("paper authors' DPF, guided", "paper's", theirs.guided),
    ]
    for kind, what, name, role in ROWS:
        run = runs.load(name)
        label = run.label(role) if run else None
        if label is None:
            continue
        energy = _energy(run, label) if role == "guided" else "–"
        rows.append(
            [f"{kind}, {what}", energy, *(_median_ci(run, label, policy, m) for m in COLUMNS)]
        )
    for label in baselines(base):
        cells = [_median_ci(base, label, policy, m) for m in COLUMNS]
        rows.append([row_name(label), "–", *cells])
    return [f"**{policy}**", "", *table(["method", "energy", *LABELS], rows), ""]


def section(runs: StudyRuns) -> list[str]:
    theirs = published()
    of_arm = theirs.of_arm(runs.arm)
    base = runs.baseline()
    if base is None or not of_arm:
        return []
    lines = ["### Next to the paper authors' published runs", "", _intro(theirs), ""]
    for medians in of_arm:
        lines += _policy_table(runs, base, medians)
    return lines
