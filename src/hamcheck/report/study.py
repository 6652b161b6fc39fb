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
METRICS = (
    ("RMSE_q", "rmse_q"),
    ("RMSE_p", "rmse_p"),
    ("HamRes (HNN)", "hamres_robust"),
    ("HamRes (oracle)", "hamres_oracle"),
)
FIGURES = {  # eval run -> the figures results.md shows from it
    "dpf-snis": ("boxplots-sinusoidal.png", "boxplots-gp.png", "latency.png",
                 "trajectories-sinusoidal.png"),
    "dpf-snis-sweep": ("snis-sweep.png",),
}  # fmt: skip


#: (generator, guidance, eval run, energy setting) of the guided runs in claim 1's table.
PAPER, LAGGED = "paper's (λ = 1, lag 1)", "lagged (λ = 1e4 for SNIS, lag 100)"
MOMENTUM = "lagged, momentum form (λ = 1e4, lag 100, --energy-form momentum)"
GUIDED_RUNS = (
    ("dpf", "gradient", "dpf-gradient", PAPER),
    ("dpf", "gradient (unit step x 50)", "dpf-gradient-practical", PAPER),
    ("dpf", "snis", "dpf-snis", PAPER),
    ("transformer", "gradient", "transformer-gradient", PAPER),
    ("transformer", "snis", "transformer-snis", PAPER),
    ("dpf", "gradient (unit step x 50)", "dpf-gradient-practical-lag", LAGGED),
    ("dpf", "snis", "dpf-snis-lag", LAGGED),
    ("transformer", "snis", "transformer-snis-lag", LAGGED),
    ("dpf", "snis", "dpf-snis-lag-momentum", MOMENTUM),
    ("transformer", "snis", "transformer-snis-lag-momentum", MOMENTUM),
)


class Run:
    """One evaluation run's results.json, with lookups by method / policy / length."""

    def __init__(self, path: Path):
        self.path = path
        self.data = json.loads(path.read_text())
        s = self.data["summary"]
        self.by_group = {
            (r["method"], r["policy"], r["length_group"], r["metric"]): r
            for r in s["by_length_group"]
        }
        self.by_length = {
            (r["method"], r["policy"], r["length"], r["metric"]): r for r in s["by_length"]
        }
        self.ratios = {
            (r["method"], r["baseline"], r["policy"], r.get("length_group"), r["metric"]): r
            for r in s["ratios"]
            if "length_group" in r
        }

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


def _load(out: Path, arm: str, name: str) -> Run | None:
    path = out / arm / "eval" / name / "results.json"
    return Run(path) if path.is_file() else None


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


def guidance_section(out: Path, arm: str) -> list[str]:
    lines = ["### 1. Guidance lowers RMSE against MuJoCo and HamRes", ""]
    lines += [
        "Paired ratio guided / unguided of medians over the same test trajectories and "
        "noise, all lengths, with 95 % bootstrap CIs. The unguided run is the same sampler "
        "with the same noise: DDIM (η = 0) for gradient guidance, SNIS with M = 1 for SNIS "
        "(docs/evaluation.md). Three energies: the paper's settings (λ = 1, eq. 11 as "
        "written); the lagged energy that hamcheck eval uses by default (each row against one "
        'Euler step of 100·Δt, λ = 1e4; docs/diffusion.md, "The energy lag"); and the same '
        "with its position half in momentum units, M(q)·Δq/(100·Δt) against p "
        '(docs/diffusion.md, "The energy\'s form").',
        "",
    ]
    rows: list[list[str]] = []
    flags: dict[str, tuple[list[bool | None], list[bool | None]]] = {}
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = _load(out, arm, name)
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        flags_rmse, flags_hr = flags.setdefault(setting, ([], []))
        for policy in POLICIES:
            r_q = run.ratio(g, u, policy, "all", "rmse_q")
            r_p = run.ratio(g, u, policy, "all", "rmse_p")
            r_h = run.ratio(g, u, policy, "all", "hamres_robust")
            r_o = run.ratio(g, u, policy, "all", "hamres_oracle")
            if r_q is None:
                continue
            flags_rmse.append(_holds(r_q))
            flags_hr.append(_holds(r_o))
            rows.append(
                [
                    kind,
                    guidance,
                    setting,
                    policy,
                    f"{_g(run.median(u, policy, 'all', 'rmse_q'))} → "
                    f"{_g(run.median(g, policy, 'all', 'rmse_q'))}",
                    _ratio(r_q),
                    _ratio(r_p),
                    _ratio(r_h),
                    _ratio(r_o),
                ]
            )
    if not rows:
        return [*lines, "No guided runs finished.", ""]
    lines += _table(
        [
            "generator",
            "guidance",
            "energy",
            "policy",
            "median RMSE_q unguided → guided",
            "RMSE_q ratio",
            "RMSE_p ratio",
            "HamRes (HNN) ratio",
            "HamRes (oracle) ratio",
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
    """Issue 6's acceptance check: sinusoidal torques, seen lengths, DPF."""
    lines = ["#### Sinusoidal torques at seen lengths (the shipped-checkpoint check)", ""]
    rows = []
    for kind, guidance, name, setting in GUIDED_RUNS:
        run = _load(out, arm, name) if kind == "dpf" else None
        if run is None:
            continue
        g, u = run.label("guided"), run.label("unguided")
        cells = [f"dpf + {guidance}, {setting} energy"]
        for _, metric in METRICS:
            cells.append(_ratio(run.ratio(g, u, "sinusoidal", "seen", metric)))
        rows.append(cells)
    if not rows:
        return []
    return lines + _table(["method", *(f"{name} ratio" for name, _ in METRICS)], rows) + [""]


def lengths_section(out: Path, arm: str) -> list[str]:
    lines = ["### 2. DPF at lengths it never saw in training", ""]
    run = _load(out, arm, "dpf-snis")
    if run is None:
        return [*lines, "No DPF run finished.", ""]
    seen = set(run.data["seen_lengths"])
    lengths = run.data["lengths"]
    unseen = [length for length in lengths if length not in seen]
    lines += [
        "Median RMSE_q (sinusoidal) at each unseen length against the mean of the medians "
        "at its seen neighbours (±50 steps). Ratio near 1: no penalty for an unseen "
        "length.",
        "",
    ]
    rows, ratios = [], {"u": [], "g": []}
    for length in unseen:
        near = [x for x in lengths if x in seen and abs(x - length) <= 50]
        if not near:
            continue
        cells = [str(length), ",".join(map(str, near))]
        for key, label in (("u", run.label("unguided")), ("g", run.label("guided"))):
            at = run.at(label, "sinusoidal", length, "rmse_q")
            nb = sum(run.at(label, "sinusoidal", x, "rmse_q") for x in near) / len(near)
            ratios[key].append(at / nb)
            cells += [_g(at), _g(nb), f"{at / nb:.2f}"]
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
        ("dpf-snis", "unguided"),
        ("dpf-snis", "guided"),
        ("transformer-snis", "unguided"),
        ("transformer-snis", "guided"),
        ("dpf-snis", "baseline"),
    ]
    rows = []
    for name, role in runs:
        run = _load(out, arm, name)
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
SWEEPS = (("dpf-snis-sweep", PAPER), ("dpf-snis-sweep-lag", LAGGED))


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
    for run, setting in finished:
        lines += [f"With the {setting} energy:", "", *_sweep_table(run)]
    return lines


def _sweep_table(run: Run) -> list[str]:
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
    header = ["M", *(f"{name} (ratio)" for name, _ in METRICS), "s / trajectory"]
    return [*_table(header, rows), ""]


def latency_section(out: Path, arm: str) -> list[str]:
    lines = ["### 5. Latency per trajectory: DPF + SNIS against HNN rollout", ""]
    path = out / arm / "latency.json"
    if not path.is_file():
        return [*lines, "No latency benchmark finished.", ""]
    data = json.loads(path.read_text())
    index = {(r["method"], r["length"], r["batch"]): r["ms_per_trajectory"] for r in data["rows"]}
    lines += [
        f"`hamcheck bench latency` ({data['preset']} architectures, {data['ddim_steps']} "
        f"DDIM steps, SNIS M = {data['snis_m']}, torch threads: {data['torch_threads']}); "
        "ms per trajectory; ratio < 1: DPF + SNIS is faster.",
        "",
    ]
    rows, faster = [], []
    for c in data["snis_vs_rollout"]:
        key = (c["length"], c["batch"])
        rows.append(
            [
                str(c["length"]),
                str(c["batch"]),
                _g(index[("dpf-snis", *key)]),
                _g(index[("hnn-rollout", *key)]),
                f"{c['ratio']:.2f}",
            ]
        )
        faster.append(c["faster"])
    lines += _table(["length", "batch", "DPF + SNIS", "HNN rollout", "ratio"], rows)
    lines += ["", f"DPF + SNIS faster in {sum(faster)} of {len(faster)} (length, batch) cells.", ""]
    return lines


def rollout_section(out: Path, arm: str) -> list[str]:
    lines = ["### 6. HNN rollout: error against length, and against DPF", ""]
    run = _load(out, arm, "dpf-snis")
    label = run.label("baseline") if run else None
    if label is None:
        return [*lines, "No HNN-rollout baseline finished.", ""]
    guided = run.label("guided")
    rows = []
    for length in run.data["lengths"]:
        rows.append(
            [
                str(length),
                _g(run.at(label, "sinusoidal", length, "rmse_q")),
                _g(run.at(guided, "sinusoidal", length, "rmse_q")),
                _g(run.at(label, "sinusoidal", length, "hamres_oracle")),
                _g(run.at(guided, "sinusoidal", length, "hamres_oracle")),
            ]
        )
    lines += ["Sinusoidal torques, median per length.", ""]
    lines += _table(
        [
            "length",
            "RMSE_q HNN rollout",
            "RMSE_q DPF + SNIS",
            "HamRes (oracle) HNN rollout",
            "HamRes (oracle) DPF + SNIS",
        ],
        rows,
    )
    return [*lines, ""]


def extras_section(out: Path, arm: str) -> list[str]:
    lines = ["### Beyond the paper", ""]
    run, pin = _load(out, arm, "dpf-snis"), _load(out, arm, "dpf-snis-pinocchio")
    if run is not None:
        lines += [
            "**Energy drift under zero torque** (|H(T) − H(0)| / H(0) under Pinocchio, median "
            "over lengths; MuJoCo RK4 ground truth drifts ~1e-14):",
            "",
        ]
        rows = []
        for role in ("unguided", "guided", "baseline"):
            label = run.label(role)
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


def published_section(out: Path, arm: str) -> list[str]:
    run = _load(out, arm, "dpf-snis")
    keys = [k for k in PUBLISHED if k[0] == arm]
    if run is None or not keys:
        return []
    u, g = run.label("unguided"), run.label("guided")
    lines = [
        "### Next to the paper authors' published runs",
        "",
        "Theirs: DPF at the paper's size after ~24.5 GPU-hours, N = 100, medians over "
        "lengths 50-1000, HamRes under their HNN (reference-setup.md). Ours: the same "
        "medians from the runs above (unguided = SNIS M = 1), HamRes (HNN) under our HNN.",
        "",
    ]
    rows = []
    for _, policy in keys:
        pub = PUBLISHED[(arm, policy)]
        ours = [
            (run.median(u, policy, "all", m), run.median(g, policy, "all", m))
            for m in ("nmse_q", "nmse_p", "hamres_robust")
        ]
        rows.append(
            [policy, *(f"{a} → {b}" for a, b in pub), *(f"{_g(a)} → {_g(b)}" for a, b in ours)]
        )
    lines += _table(
        [
            "policy",
            "paper NMSE_q",
            "paper NMSE_p",
            "paper HamRes",
            "ours NMSE_q",
            "ours NMSE_p",
            "ours HamRes (HNN)",
        ],
        rows,
    )
    return [*lines, ""]


def _figures(out: Path, arm: str, target: Path) -> list[str]:
    folder = target.parent / "figures"
    lines = []
    for name, figures in FIGURES.items():
        src_dir = out / arm / "eval" / name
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
    from hamcheck.reproduce import records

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
    from hamcheck.scoring import atomic_write_text

    atomic_write_text(target, "\n".join(lines) + "\n")
