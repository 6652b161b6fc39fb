"""``results.md`` of a ``hamcheck reproduce`` study: one section per claim of the paper, each
answered from the evaluation runs' ``results.json`` (medians, paired ratios with bootstrap CIs)
and the latency benchmark. Verdicts follow fixed rules stated next to each table (a ratio
"holds" when its whole 95 % CI lies below 1), so the write-up cannot be tuned to look good.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

from hamcheck.evaluate.upgrade import upgrade_record, upgrade_summary_rows
from hamcheck.metrics.catalog import column as _column
from hamcheck.report.table import by_metric
from hamcheck.study import stages as S

#: The paper authors' own runs (reference-setup.md): medians over lengths 50-1000, N = 100;
#: (NMSE_q, NMSE_p, HamRes) unguided -> guided.
PUBLISHED = {
    ("2dof", "sinusoidal"): ((0.0091, 0.0032), (1.05, 0.33), (2.67, 0.032)),
    ("2dof", "gp"): ((0.0113, 0.0033), (1.28, 0.71), (2.53, 0.066)),
    ("2dof", "spline"): ((0.0108, 0.0049), (1.37, 0.93), (2.74, 0.114)),
    ("3dof", "sinusoidal"): ((1.13, 0.455), (0.062, 0.016), (0.034, 0.0033)),
    ("3dof", "gp"): ((1.20, 0.556), (0.059, 0.020), (0.035, 0.0041)),
}
POLICIES = ("sinusoidal", "gp", "spline", "zero")
#: The columns the claim tables discuss, (label, column): labels from the metrics catalog.
STUDY_COLUMNS = ("rmse_q", "rmse_p", "hamres_robust", "hamres_oracle_robust")
METRICS = tuple((_column(name, plugins=False).label, name) for name in STUDY_COLUMNS)
#: The oracle's robust HamRes: the column the verdicts hold guidance to, besides RMSE_q.
ORACLE = "hamres_oracle_robust"
FIGURES = {  # eval run -> the figures results.md shows from it
    S.DPF_SNIS: ("boxplots-sinusoidal.png", "boxplots-gp.png", "latency.png",
                 "trajectories-sinusoidal.png"),
    S.DPF_SNIS_SWEEP: ("snis-sweep.png",),
}  # fmt: skip


#: (generator, guidance, eval run, energy setting) of the guided runs in claim 1's table.
PAPER, LAGGED = "paper's (λ = 1, lag 1)", "lagged (λ = 1e4 for SNIS, lag 100)"
MOMENTUM = "lagged, momentum form (λ = 1e4, lag 100, --energy-form momentum)"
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


class Run:
    """One evaluation run's results.json, with lookups by method / policy / length."""

    def __init__(self, path: Path):
        self.path = path
        self.data = upgrade_record(json.loads(path.read_text()))
        s = {k: upgrade_summary_rows(v) for k, v in self.data["summary"].items()}
        self.by_group = by_metric(s["by_length_group"], ("method", "policy", "length_group"))
        self.by_length = by_metric(s["by_length"], ("method", "policy", "length"))
        self.ratios = by_metric(
            [r for r in s["ratios"] if "length_group" in r],
            ("method", "baseline", "policy", "length_group"),
        )

    def label(self, role: str, candidates: int | None = None) -> str | None:
        for m in self.data["methods"]:
            if m["role"] == role and (candidates is None or m.get("candidates") == candidates):
                return m["label"]
        return None

    def median(self, method: str, policy: str, group: str, metric: str) -> float:
        row = self.by_group.get((method, policy, group, metric))
        return math.nan if row is None else row["median"]

    def at(self, method: str, policy: str, length: int, metric: str) -> float:
        row = self.by_length.get((method, policy, length, metric))
        return math.nan if row is None else row["median"]

    def ratio(self, method: str, baseline: str, policy: str, group: str, metric: str):
        return self.ratios.get((method, baseline, policy, group, metric))


def _g(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.3g}"


def _ratio(r: dict[str, Any] | None) -> str:
    if r is None or not math.isfinite(r.get("ratio", math.nan)):
        return "–"
    return f"{r['ratio']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]"


def _holds(r: dict[str, Any] | None) -> bool | None:
    if r is None or not math.isfinite(r.get("ci_high", math.nan)):
        return None
    return r["ci_high"] < 1.0


#: The runs and median CIs read while writing one results.md (each section reads the same
#: runs): emptied by :func:`write_results` before it starts.
_RUNS: dict[Path, Run] = {}


def _load(out: Path, arm: str, name: str) -> Run | None:
    path = S.eval_dir(out, arm, name) / "results.json"
    if path not in _RUNS and path.is_file():
        _RUNS[path] = Run(path)
    return _RUNS.get(path)


#: The reference rows of every claim table: doing nothing, first-order physics, learned physics.
BASELINES = ("hold", "constant-velocity", "hnn-rollout")
#: The run whose test set every eval of a study shares and which alone adds the HNN rollout.
BASELINE_RUN = S.DPF_SNIS


def _baselines(run: Run | None) -> list[str]:
    """The reference methods a run scored, in :data:`BASELINES` order."""
    if run is None:
        return []
    have = {m["label"] for m in run.data["methods"] if m["role"] == "baseline"}
    return [b for b in BASELINES if b in have]


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _verdict(flags: list[bool | None], what: str) -> str:
    known = [f for f in flags if f is not None]
    if not known:
        return f"**No data** for {what}."
    n_yes = sum(known)
    word = "holds" if n_yes == len(known) else ("does not hold" if n_yes == 0 else "holds partly")
    return f"**{word.capitalize()}**: {what} in {n_yes} of {len(known)} cases (95 % CI below 1)."


# ---------------------------------------------------------------------------- sections


def _guided_cases(out: Path, arm: str):
    """(generator, guidance, energy setting, policy, run, guided label, unguided label) of every
    finished guided run and policy with an all-lengths ratio, in :data:`GUIDED_RUNS` order."""
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = _load(out, arm, name)
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        for policy in POLICIES:
            if run.ratio(g, u, policy, "all", "rmse_q") is not None:
                yield kind, guidance, setting, policy, run, g, u


def guidance_section(out: Path, arm: str) -> list[str]:
    lines = ["### 1. Guidance lowers RMSE against MuJoCo and HamRes", ""]
    lines += [
        "Paired ratio guided / unguided of medians over the same test trajectories and "
        "noise, all lengths, with 95 % bootstrap CIs. The unguided run is the same sampler "
        "with the same noise: DDIM (η = 0) for gradient guidance, SNIS with M = 1 for SNIS "
        "(docs/evaluation.md). Three energies: the paper's settings (λ = 1, eq. 11 as "
        "written); the lagged energy, hamcheck eval's default for SNIS (each row against one "
        'Euler step of 100·Δt, λ = 1e4; docs/diffusion.md, "The energy lag"; gradient '
        "guidance defaults to lag 1 since it was measured here); and the same "
        "with its position half in momentum units, M(q)·Δq/(100·Δt) against p "
        '(docs/diffusion.md, "The energy\'s form").',
        "",
    ]
    rows: list[list[str]] = []
    flags: dict[str, tuple[list[bool | None], list[bool | None]]] = {}
    for kind, guidance, setting, policy, run, g, u in _guided_cases(out, arm):
        ratio = {m: run.ratio(g, u, policy, "all", m) for _, m in METRICS}
        flags_rmse, flags_hr = flags.setdefault(setting, ([], []))
        flags_rmse.append(_holds(ratio["rmse_q"]))
        flags_hr.append(_holds(ratio[ORACLE]))
        rows.append(
            [
                kind,
                guidance,
                setting,
                policy,
                f"{_g(run.median(u, policy, 'all', 'rmse_q'))} → "
                f"{_g(run.median(g, policy, 'all', 'rmse_q'))}",
                *(_ratio(ratio[m]) for _, m in METRICS),
            ]
        )
    if not rows:
        return [*lines, "No guided runs finished.", ""]
    base = _load(out, arm, BASELINE_RUN)
    for policy in POLICIES:
        for label in _baselines(base):
            median = base.median(label, policy, "all", "rmse_q")
            if math.isfinite(median):
                rows.append([label, "–", "reference", policy, _g(median), *("–",) * 4])
    lines += _table(
        [
            "generator",
            "guidance",
            "energy",
            "policy",
            "median RMSE_q unguided → guided",
            *(f"{name} ratio" for name, _ in METRICS),
        ],
        rows,
    )
    lines.append("")
    for setting, (flags_rmse, flags_hr) in flags.items():
        lines += [
            f"With the {setting} energy: "
            + _verdict(flags_rmse, "guidance lowers RMSE_q")
            + " "
            + _verdict(flags_hr, "guidance lowers HamRes under the analytic oracle"),
            "",
        ]
    return lines


def seen_guided_check(out: Path, arm: str) -> list[str]:
    """The shipped-checkpoint check: DPF guided vs unguided, sinusoidal torques, seen lengths."""
    lines = ["#### Sinusoidal torques at seen lengths (the shipped-checkpoint check)", ""]
    rows = []
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = _load(out, arm, name) if kind == "dpf" else None
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        cells = [f"dpf + {guidance}, {setting} energy"]
        cells.append(_g(run.median(g, "sinusoidal", "seen", "rmse_q")))
        for _, metric in METRICS:
            cells.append(_ratio(run.ratio(g, u, "sinusoidal", "seen", metric)))
        rows.append(cells)
    if not rows:
        return []
    base = _load(out, arm, BASELINE_RUN)
    for label in _baselines(base):
        median = base.median(label, "sinusoidal", "seen", "rmse_q")
        rows.append([f"{label} (reference)", _g(median), *("–",) * len(METRICS)])
    header = ["method", "median RMSE_q", *(f"{name} ratio" for name, _ in METRICS)]
    return lines + _table(header, rows) + [""]


def _unseen_against_neighbours(run: Run):
    """(unseen length, its seen neighbours within ±50 steps, ((median, neighbours' mean) of
    the unguided run, the same of the guided run)), sinusoidal RMSE_q."""
    seen, lengths = set(run.data["seen_lengths"]), run.data["lengths"]
    for length in (x for x in lengths if x not in seen):
        near = [x for x in lengths if x in seen and abs(x - length) <= 50]
        if not near:
            continue
        pairs = []
        for label in (run.label("unguided"), run.label("guided")):
            nb = sum(run.at(label, "sinusoidal", x, "rmse_q") for x in near) / len(near)
            pairs.append((run.at(label, "sinusoidal", length, "rmse_q"), nb))
        yield length, near, tuple(pairs)


def lengths_section(out: Path, arm: str) -> list[str]:
    lines = ["### 2. DPF at lengths it never saw in training", ""]
    run = _load(out, arm, S.DPF_SNIS)
    if run is None:
        return [*lines, "No DPF run finished.", ""]
    lines += [
        "Median RMSE_q (sinusoidal) at each unseen length against the mean of the medians "
        "at its seen neighbours (±50 steps). Ratio near 1: no penalty for an unseen "
        "length.",
        "",
    ]
    rows, ratios = [], {"u": [], "g": []}
    for length, near, (u, g) in _unseen_against_neighbours(run):
        cells = [str(length), ",".join(map(str, near))]
        for key, (at, nb) in (("u", u), ("g", g)):
            ratios[key].append(at / nb)
            cells += [_g(at), _g(nb), f"{at / nb:.2f}"]
        cells += [_g(run.at(b, "sinusoidal", length, "rmse_q")) for b in _baselines(run)]
        rows.append(cells)
    lines += _table(
        [
            "unseen length",
            "seen neighbours",
            "unguided",
            "neighbours",
            "ratio",
            "SNIS",
            "neighbours",
            "ratio",
            *(f"{b} (reference)" for b in _baselines(run)),
        ],
        rows,
    )
    for key, name in (("u", "unguided"), ("g", "SNIS")):
        vals = [v for v in ratios[key] if math.isfinite(v)]
        if vals:
            lines.append(
                f"\n{name}: unseen / seen-neighbour ratio {min(vals):.2f}–{max(vals):.2f}"
                f" (mean {sum(vals) / len(vals):.2f})."
            )
    return [*lines, ""]


def policies_section(out: Path, arm: str) -> list[str]:
    lines = [
        "### 3. Unseen torque policies (gp, spline, zero)",
        "",
        "Median over all lengths; training used sinusoidal torques only.",
        "",
    ]
    runs = [
        (S.DPF_SNIS, "unguided"),
        (S.DPF_SNIS, "guided"),
        (S.TRANSFORMER_SNIS, "unguided"),
        (S.TRANSFORMER_SNIS, "guided"),
        *((BASELINE_RUN, b) for b in BASELINES),
    ]
    rows = []
    for name, role in runs:
        run = _load(out, arm, name)
        if role in BASELINES:
            label = role if role in _baselines(run) else None
        else:
            label = run.label(role) if run else None
        if label is None:
            continue
        for _, metric in METRICS:
            cells = [label, metric]
            cells += [_g(run.median(label, p, "all", metric)) for p in POLICIES]
            rows.append(cells)
    if not rows:
        return [*lines, "No runs finished.", ""]
    return lines + _table(["method", "metric", *POLICIES], rows) + [""]


#: The M sweeps (claim 4): eval run and energy setting.
SWEEPS = ((S.DPF_SNIS_SWEEP, PAPER), (S.DPF_SNIS_SWEEP_LAG, LAGGED))


def sweep_section(out: Path, arm: str) -> list[str]:
    lines = ["### 4. SNIS against the number of candidates M", ""]
    finished = [(run, setting) for name, setting in SWEEPS if (run := _load(out, arm, name))]
    if not finished:
        return [*lines, "No sweep finished.", ""]
    policy = finished[0][0].data["config"]["policies"][0]
    lines += [
        f"DPF, {policy} torques, all lengths; ratios against M = 1 (the same sampler and "
        "noise with nothing to choose); seconds per trajectory from the timed calls.",
        "",
    ]
    base = _load(out, arm, BASELINE_RUN)
    for run, setting in finished:
        lines += [f"With the {setting} energy:", "", *_sweep_table(run, base)]
    return lines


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
            cells.append(_g(med) + (f" ({_ratio(r)})" if r else ""))
        cells.append(_g(run.median(label, policy, "all", "seconds")))
        rows.append(cells)
    for label in _baselines(reference):  # the same test set: every eval of a study shares it
        cells = [f"{label} (reference)"]
        cells += [_g(reference.median(label, policy, "all", metric)) for _, metric in METRICS]
        rows.append([*cells, "–"])
    header = ["M", *(f"{name} (ratio)" for name, _ in METRICS), "s / trajectory"]
    return [*_table(header, rows), ""]


def _throughput(row: dict[str, Any]) -> str:
    """trajectories/s, GFLOP/s and % of the matmul reference of one latency cell."""
    cell = f"{row['trajectories_per_s']:.3g}/s" if "trajectories_per_s" in row else "–"
    if row.get("flop_per_s") is not None:
        cell += f", {row['flop_per_s'] / 1e9:.3g} GFLOP/s ({100 * row['fraction_of_matmul']:.2g} %)"
    return cell


def latency_section(out: Path, arm: str) -> list[str]:
    lines = ["### 5. Latency per trajectory: DPF + SNIS against HNN rollout", ""]
    path = S.latency_path(out, arm)
    if not path.is_file():
        return [*lines, "No latency benchmark finished.", ""]
    data = json.loads(path.read_text())
    index = {(r["method"], r["length"], r["batch"]): r for r in data["rows"]}
    cpus = data.get("machine", {}).get("cpus", "?")
    lines += [
        f"`hamcheck bench latency` ({data['preset']} architectures, {data['ddim_steps']} "
        f"DDIM steps, SNIS M = {data['snis_m']}, torch threads: {data['torch_threads']}); "
        "ms per trajectory; ratio < 1: DPF + SNIS is faster. **The paper measured latency on "
        f"a GPU; this benchmark ran on {cpus} CPU cores ({data.get('device', 'cpu')})**, where "
        "the HNN rollout's small sequential steps cost relatively less than a GPU's kernel "
        "launches would make them, so the two need not agree.",
        "",
    ]
    reference = data.get("matmul_reference")
    if reference:
        lines += [
            f"Throughput is trajectories per second, and FLOP/s counted by "
            f"{data.get('flop_counter') or 'no counter'} against a dense "
            f"{reference['n']}x{reference['n']} {reference.get('dtype', 'float32')} torch "
            f"matmul measured in the same run at {reference['threads']} threads: "
            f"{reference['flop_per_s'] / 1e9:.3g} GFLOP/s, the machine's practical limit. "
            "Elementwise ops are not counted, so the percentages are lower bounds.",
            "",
        ]
    rows, faster = [], []
    for c in data["snis_vs_rollout"]:
        key = (c["length"], c["batch"])
        snis, rollout = index[("dpf-snis", *key)], index[("hnn-rollout", *key)]
        rows.append(
            [
                str(c["length"]),
                str(c["batch"]),
                _g(snis["ms_per_trajectory"]),
                _g(rollout["ms_per_trajectory"]),
                f"{c['ratio']:.2f}",
                _throughput(snis),
                _throughput(rollout),
            ]
        )
        faster.append(c["faster"])
    header = ["length", "batch", "DPF + SNIS ms", "HNN rollout ms", "ratio",
              "DPF + SNIS throughput", "HNN rollout throughput"]  # fmt: skip
    lines += _table(header, rows)
    lines += ["", f"DPF + SNIS faster in {sum(faster)} of {len(faster)} (length, batch) cells.", ""]
    return lines


def rollout_section(out: Path, arm: str) -> list[str]:
    lines = ["### 6. HNN rollout: error against length, and against DPF", ""]
    run = _load(out, arm, BASELINE_RUN)
    label = "hnn-rollout" if "hnn-rollout" in _baselines(run) else None
    if label is None:
        return [*lines, "No HNN-rollout baseline finished.", ""]
    guided = run.label("guided")
    others = [b for b in _baselines(run) if b != label]
    rows = []
    for length in run.data["lengths"]:
        rows.append(
            [
                str(length),
                _g(run.at(label, "sinusoidal", length, "rmse_q")),
                _g(run.at(guided, "sinusoidal", length, "rmse_q")),
                *(_g(run.at(b, "sinusoidal", length, "rmse_q")) for b in others),
                _g(run.at(label, "sinusoidal", length, ORACLE)),
                _g(run.at(guided, "sinusoidal", length, ORACLE)),
            ]
        )
    lines += ["Sinusoidal torques, median per length.", ""]
    lines += _table(
        [
            "length",
            "RMSE_q HNN rollout",
            "RMSE_q DPF + SNIS",
            *(f"RMSE_q {b} (reference)" for b in others),
            f"{_column(ORACLE, plugins=False).label} HNN rollout",
            f"{_column(ORACLE, plugins=False).label} DPF + SNIS",
        ],
        rows,
    )
    return [*lines, ""]


def extras_section(out: Path, arm: str) -> list[str]:
    lines = ["### Beyond the paper", ""]
    run, pin = _load(out, arm, S.DPF_SNIS), _load(out, arm, S.DPF_SNIS_PINOCCHIO)
    if run is not None:
        lines += [
            "**Energy drift under zero torque** (|H(T) − H(0)| / H(0) under Pinocchio, median "
            "over lengths; MuJoCo RK4 ground truth drifts ~1e-14):",
            "",
        ]
        rows = []
        for label in (run.label("unguided"), run.label("guided"), *_baselines(run)):
            if label:
                rows.append([label, _g(run.median(label, "zero", "all", "energy_drift"))])
        lines += [*_table(["method", "energy drift (zero torque)"], rows), ""]
    if pin is not None:
        lines += [
            "**SNIS with the analytic (Pinocchio) energy** instead of the HNN: ratio to the "
            "same-noise M = 1 run, all lengths.",
            "",
        ]
        g, u = pin.label("guided"), pin.label("unguided")
        rows = []
        for policy in POLICIES:
            rows.append([policy, *(_ratio(pin.ratio(g, u, policy, "all", m)) for _, m in METRICS)])
        lines += [*_table(["policy", *(f"{n} ratio" for n, _ in METRICS)], rows), ""]
    return lines


#: (generator, row, eval run, role) of the table next to the paper authors' runs. The energy
#: of each guided row is read from its run's config.
PUBLISHED_ROWS = (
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
#: (column, metric): hamcheck's definitions beside the paper authors' (docs/metrics.md).
PUBLISHED_COLUMNS = (
    "nmse_q", "nmse_q_authors", "nmse_p", "nmse_p_authors", "hamres_robust", "hamres_authors",
)  # fmt: skip
PUBLISHED_METRICS = tuple((_column(name, plugins=False).label, name) for name in PUBLISHED_COLUMNS)
_MEDIANS: dict[Path, dict[tuple[str, str, str], dict[str, Any]]] = {}


def _median_ci(run: Run, method: str, policy: str, metric: str) -> str:
    """Median over all lengths of one method and policy with its 95 % bootstrap CI, from the
    run's metrics.csv (results.json holds quartiles, not the median's CI)."""
    if run.path not in _MEDIANS:
        from hamcheck.evaluate import read_metrics
        from hamcheck.metrics.aggregate import GroupedSummary

        summary = GroupedSummary()
        wanted = [m for _, m in PUBLISHED_METRICS]
        for row in read_metrics(run.path.parent / "metrics.csv"):
            values = {m: math.nan if row.get(m) is None else row[m] for m in wanted}
            summary.add((row["method"], row["policy"]), values)
        _MEDIANS[run.path] = {
            (*g, m): summary.stats(g, m) for g in summary.groups() for m in summary.metrics()
        }
    st = _MEDIANS[run.path].get((method, policy, metric))
    if st is None or not math.isfinite(st.get("median", math.nan)):
        return "–"
    return f"{st['median']:.3g} [{st['median_ci_low']:.3g}, {st['median_ci_high']:.3g}]"


def _energy(run: Run, label: str) -> str:
    """Method ``label``'s energy settings, as it was built (its recorded options)."""
    [built] = [m["guidance_options"] for m in run.data["methods"] if m["label"] == label]
    if run.data["config"].get("guidance") == "gradient":
        return f"lag {built.get('lag')}"
    return f"λ {built.get('lam'):g}, lag {built.get('lag')}"


def published_section(out: Path, arm: str) -> list[str]:
    keys = [k for k in PUBLISHED if k[0] == arm]
    base = _load(out, arm, BASELINE_RUN)
    if base is None or not keys:
        return []
    lines = [
        "### Next to the paper authors' published runs",
        "",
        "Theirs: DPF at the paper's size after ~24.5 GPU-hours, N = 100, medians over "
        "lengths 50-1000, with their definitions (reference-setup.md): NMSE over the variance "
        "of the *generated* trajectory, HamRes as MSE(r_q)/Var(q̇) + MSE(r_p)/Var(ṗ) under "
        "their HNN with its training data's variances. Ours: medians over this study's lengths "
        "with 95 % bootstrap CIs, in both definitions: hamcheck's NMSE divides by the "
        "MuJoCo reference's variance (which noise in a sample cannot lower) and its HamRes "
        "(HNN) is the robust Appendix C form; the `authors'` columns recompute the paper "
        "authors' definitions on the same samples, with our HNN and its σ_q, σ_p (docs/"
        "metrics.md). So a gap in the `authors'` columns is the models', and a gap between a "
        "column and its `authors'` twin is the definitions'. Energy: the paper's λ 1, lag 1 "
        "next to the lagged energy (λ 1e4, lag 100, hamcheck eval's SNIS default).",
        "",
    ]
    header = ["method", "energy", *(name for name, _ in PUBLISHED_METRICS)]
    for _, policy in keys:
        (nq_u, nq_g), (np_u, np_g), (hr_u, hr_g) = PUBLISHED[(arm, policy)]
        rows = [
            ["paper authors' DPF, unguided", "–", "–", str(nq_u), "–", str(np_u), "–", str(hr_u)],
            ["paper authors' DPF, guided", "paper's", "–", str(nq_g), "–", str(np_g), "–",
             str(hr_g)],
        ]  # fmt: skip
        for kind, what, name, role in PUBLISHED_ROWS:
            run = _load(out, arm, name)
            label = run.label(role) if run else None
            if label is None:
                continue
            energy = _energy(run, label) if role == "guided" else "–"
            cells = [_median_ci(run, label, policy, m) for _, m in PUBLISHED_METRICS]
            rows.append([f"{kind}, {what}", energy, *cells])
        for label in _baselines(base):
            cells = [_median_ci(base, label, policy, m) for _, m in PUBLISHED_METRICS]
            rows.append([f"{label} (reference)", "–", *cells])
        lines += [f"**{policy}**", "", *_table(header, rows), ""]
    return lines


# ---------------------------------------------------------------------------- verdicts


def _word(n_yes: int, n: int) -> str:
    return "holds" if n_yes == n else ("does not hold" if n_yes == 0 else "holds partly")


def _span(values: list[float]) -> str:
    vals = [v for v in values if math.isfinite(v)]
    return "–" if not vals else f"{min(vals):.2f}–{max(vals):.2f}"


def _claim_guidance(out: Path, arm: str) -> str:
    parts = []
    by_setting: dict[str, list[tuple[dict | None, dict | None]]] = {}
    for _, _, setting, policy, run, g, u in _guided_cases(out, arm):
        pair = (run.ratio(g, u, policy, "all", m) for m in ("rmse_q", ORACLE))
        by_setting.setdefault(setting, []).append(tuple(pair))
    for setting, pairs in by_setting.items():
        n = len(pairs)
        q_yes = sum(bool(_holds(q)) for q, _ in pairs)
        h_yes = sum(bool(_holds(h)) for _, h in pairs)
        both = sum(bool(_holds(q)) and bool(_holds(h)) for q, h in pairs)
        word = "holds" if both == n else ("does not hold" if q_yes + h_yes == 0 else "holds partly")
        parts.append(
            f"{setting} energy: **{word}**; RMSE_q ratio {_span([q['ratio'] for q, _ in pairs])}"
            f" with its CI below 1 in {q_yes} of {n} (generator, guidance, policy) cases, "
            f"oracle HamRes in {h_yes} of {n}"
        )
    return "; ".join(parts) if parts else "no guided run finished"


def _claim_lengths(out: Path, arm: str) -> str:
    run = _load(out, arm, BASELINE_RUN)
    if run is None:
        return "no DPF run finished"
    ratios = [at / nb for _, _, pairs in _unseen_against_neighbours(run) for at, nb in pairs]
    ok = sum(r <= LENGTH_PENALTY for r in ratios if math.isfinite(r))
    return (
        f"**{_word(ok, len(ratios))}**: unseen / seen-neighbour RMSE_q ratio {_span(ratios)}, "
        f"within {LENGTH_PENALTY}x in {ok} of {len(ratios)} (length, guidance) cases"
    )


def _claim_policies(out: Path, arm: str) -> str:
    run = _load(out, arm, BASELINE_RUN)
    if run is None:
        return "no DPF run finished"
    label = run.label("guided")
    home = run.median(label, "sinusoidal", "all", "rmse_q")
    ratios = [run.median(label, p, "all", "rmse_q") / home for p in POLICIES[1:]]
    ratios = [r for r in ratios if math.isfinite(r)]
    ok = sum(r <= POLICY_PENALTY for r in ratios)
    line = (
        f"**{_word(ok, len(ratios))}**: DPF + SNIS median RMSE_q under gp, spline, zero is "
        f"{_span(ratios)}x its sinusoidal one (within {POLICY_PENALTY}x in {ok} of "
        f"{len(ratios)})"
    )
    if "hold" in _baselines(run):
        unseen = POLICIES[1:]
        beats = sum(
            run.median(label, p, "all", "rmse_q") < run.median("hold", p, "all", "rmse_q")
            for p in unseen
        )
        line += f"; below holding still's under {beats} of {len(unseen)}"
    return line


def _claim_sweep(out: Path, arm: str) -> str:
    parts = []
    for name, setting in SWEEPS:
        run = _load(out, arm, name)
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
        yes = sum(bool(_holds(r)) for r in known.values())
        cells = ", ".join(f"M = {m}: {r['ratio']:.2f}" for m, r in sorted(known.items()))
        parts.append(
            f"{setting} energy: **{_word(yes, len(known))}**; RMSE_q ratio to M = 1 {cells} "
            f"(CI below 1 for {yes} of {len(known)})"
        )
    return "; ".join(parts) if parts else "no sweep finished"


def _claim_latency(out: Path, arm: str) -> str:
    path = S.latency_path(out, arm)
    if not path.is_file():
        return "no latency benchmark finished"
    cells = json.loads(path.read_text())["snis_vs_rollout"]
    smallest = min(c["batch"] for c in cells)
    small = [c for c in cells if c["batch"] == smallest]
    yes = sum(bool(c["faster"]) for c in small)
    ratios = ", ".join(f"{c['ratio']:.2f} at {c['length']} rows" for c in small)
    return (
        f"**{_word(yes, len(small))}** on this CPU: DPF + SNIS / HNN rollout time at batch "
        f"{smallest}: {ratios} (the paper measured a GPU)"
    )


def _claim_rollout(out: Path, arm: str) -> str:
    run = _load(out, arm, BASELINE_RUN)
    if run is None or "hnn-rollout" not in _baselines(run):
        return "no HNN-rollout baseline finished"
    lengths, guided = run.data["lengths"], run.label("guided")
    first, last = min(lengths), max(lengths)

    def growth(label: str) -> tuple[float, float]:
        end = run.at(label, "sinusoidal", last, "rmse_q")
        return end, end / run.at(label, "sinusoidal", first, "rmse_q")

    (r_end, r_growth), (d_end, d_growth) = growth("hnn-rollout"), growth(guided)
    word = "holds" if d_end < r_end else ("holds partly" if d_growth < r_growth else
                                           "does not hold")  # fmt: skip
    return (
        f"**{word}**: from {first} to {last} rows the HNN rollout's RMSE_q grows {r_growth:.3g}x "
        f"to {r_end:.3g}, DPF + SNIS's {d_growth:.3g}x to {d_end:.3g}"
    )


#: Stated thresholds of the verdicts whose numbers have no CI (ratios of medians).
LENGTH_PENALTY, POLICY_PENALTY = 1.5, 2.0
CLAIMS = (
    ("1. Guidance lowers RMSE against MuJoCo and HamRes", _claim_guidance),
    (f"2. No penalty at unseen lengths (ratio ≤ {LENGTH_PENALTY})", _claim_lengths),
    (f"3. Unseen torque policies as good as the training one (≤ {POLICY_PENALTY}x)",
     _claim_policies),
    ("4. SNIS improves with more candidates M", _claim_sweep),
    ("5. DPF + SNIS faster than HNN rollout at small batch", _claim_latency),
    ("6. Diffusion avoids the rollout's accumulated error (DPF + SNIS below it at the "
     "longest length; partly: it grows less)", _claim_rollout),
)  # fmt: skip


def verdicts_section(out: Path, arm: str) -> list[str]:
    """One line per claim, by the rules of the sections below: a ratio with a CI holds when
    its whole 95 % CI lies below 1; ratios without one are held to the stated thresholds."""
    lines = ["### Verdicts, one line per claim", ""]
    lines += [f"- **{title}**: {judge(out, arm)}." for title, judge in CLAIMS]
    return [*lines, ""]


def _figures(out: Path, arm: str, target: Path) -> list[str]:
    folder = target.parent / "figures"
    lines = []
    for name, figures in FIGURES.items():
        src_dir = S.eval_dir(out, arm, name)
        for fig in figures:
            src = src_dir / fig
            if not src.is_file():
                continue
            folder.mkdir(parents=True, exist_ok=True)
            dst = folder / f"{arm}-{name}-{fig}"
            shutil.copyfile(src, dst)
            lines.append(f"![{arm} {name} {fig}](figures/{dst.name})")
    return [*lines, ""] if lines else []


def stage_times(out: Path, arms: list[str]) -> list[str]:
    from hamcheck.study.reproduce import records

    recs = {k: v for k, v in records(out).items() if k.split("-", 1)[0] in arms}
    if not recs:
        return []
    ordered = sorted(recs.values(), key=lambda v: v["finished"])  # the order they ran in
    rows = [[v["stage"], f"{v['seconds'] / 60:.1f}", f"`{v['command']}`"] for v in ordered]
    total = sum(v["seconds"] for v in ordered) / 60
    return [
        "## Stages, commands and times",
        "",
        *_table(["stage", "minutes", "command"], rows),
        "",
        f"Total {total:.0f} min of stage time.",
        "",
    ]


def write_results(out: Path, preset: str, arms: list[str], target: Path) -> None:
    from hamcheck.bench.timing import machine

    _RUNS.clear()
    _MEDIANS.clear()
    m = machine()
    lines = [
        f"# Reproduction study ({preset} preset)",
        "",
        f"Written by `hamcheck reproduce --preset {preset}` from the runs in `{out}`. "
        f"Machine: {m['processor']}, {m['cpus']} CPUs, Python {m['python']}; "
        "no GPU unless the eval configs say so. Every number is a median over test trajectories; "
        "ratios are paired guided / unguided medians with 95 % bootstrap CIs. A claim that "
        "does not hold at this scale is reported as not holding.",
        "",
    ]
    notes = out / "NOTES.md"  # what the person running the study wants on record, verbatim
    if notes.is_file():
        lines += ["## Notes on this run", "", notes.read_text().strip(), ""]
    for arm in arms:
        lines += [f"## {arm}", ""]
        for section in (
            verdicts_section,
            guidance_section,
            seen_guided_check,
            lengths_section,
            policies_section,
            sweep_section,
            latency_section,
            rollout_section,
            extras_section,
            published_section,
        ):
            lines += section(out, arm)
        lines += _figures(out, arm, target)
    lines += stage_times(out, arms)
    from hamcheck.files import atomic_write_text

    atomic_write_text(target, "\n".join(lines) + "\n")
