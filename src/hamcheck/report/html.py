"""``report.html``: one self-contained page of an evaluation run, for a person in a browser.

Built from the run's files alone (``results.json``'s summary and provenance, the figures'
PNGs, ``samples.npz``), like the table and the figures, so ``hamcheck report RUN --html``
rebuilds it without recomputing anything. Everything is inside the one file: the figures as
``data:`` URIs, the trajectories as JSON, the script and the style inline; it loads nothing
from the network. It holds:

- the summary tables (median [p25, p75] per method, with units), one per policy and length
  group, sortable by any column, and the guided/unguided ratios with their 95 % CIs;
- every figure of the run;
- per policy, a trajectory viewer (``report_page.js``): any kept test trajectory, any joint,
  q, p or τ, with MuJoCo's reference, each method and the baselines, each in a dash pattern
  and width of its own so that coincident lines (hold and constant velocity share p) stay
  visible;
- the provenance: versions, machine, the arm and its hash, seeds, checkpoints, the command
  line, notes.
"""

from __future__ import annotations

import base64
import html
import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.files import atomic_path
from hamcheck.report.table import display_label, shown_columns

#: At most this many points per drawn series: a 1000-row trajectory is drawn one row in 4,
#: which keeps a default run's page a few MB; the viewer says the stride.
MAX_POINTS = 250
#: Significant digits of the viewer's numbers (float32 holds about 7; a line plot needs 4).
DIGITS = 5
REPORT_NAME = "report.html"
#: The MuJoCo test trajectory's line, named as in the trajectory figures.
REFERENCE_LINE = "MuJoCo reference"


def write_report(run_dir: str | Path, results: dict[str, Any]) -> Path:
    """Write ``RUN/report.html`` atomically from ``results`` (``results.json``'s content) and
    the run folder's figures and samples; returns its path."""
    out = Path(run_dir)
    page = render(out, results)
    path = out / REPORT_NAME
    with atomic_path(path, suffix=".html") as tmp:
        Path(tmp).write_text(page, encoding="utf-8")
    return path


def render(out: Path, results: dict[str, Any]) -> str:
    """The page's HTML text."""
    cfg = results.get("config", {})
    title = f"hamcheck eval: {cfg.get('generator')} + {cfg.get('guidance')} on {cfg.get('arm')}"
    viewer = viewer_data(out / "samples.npz", results)
    sections = [
        ("Summary", _summary_section(results)),
        ("Figures", _figures_section(out, results)),
        ("Trajectories", _viewer_section(viewer)),
        ("Provenance", _provenance_section(results)),
    ]
    nav = " · ".join(f'<a href="#{name.lower()}">{name}</a>' for name, _ in sections)
    body = "\n".join(
        f'<section id="{name.lower()}"><h2>{name}</h2>\n{content}</section>'
        for name, content in sections
    )
    data = json.dumps(viewer, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_e(title)}</title><style>{_asset('report_page.css')}</style></head>\n"
        f"<body><h1>{_e(title)}</h1>\n<p class='sub'>{_e(_subtitle(results))}</p>\n"
        f"<nav>{nav}</nav>\n{body}\n"
        f"<script type='application/json' id='viewer-data'>{data}</script>\n"
        f"<script>{_asset('report_page.js')}</script></body></html>\n"
    )


def _asset(name: str) -> str:
    return resources.files("hamcheck.report").joinpath(name).read_text(encoding="utf-8")


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _subtitle(results: dict[str, Any]) -> str:
    cfg = results.get("config", {})
    seeds = cfg.get("seeds") or [cfg.get("seed")]
    parts = [
        f"n = {cfg.get('n')} trajectories per policy, length and seed",
        f"test seeds {', '.join(map(str, seeds))}",
        f"lengths {', '.join(map(str, results.get('lengths', [])))} rows",
        f"{results.get('n_rows')} rows in metrics.csv",
    ]
    if results.get("wall_seconds") is not None:
        parts.append(f"{results['wall_seconds']:.0f} s")
    return "; ".join(parts)


# --- the summary tables ---------------------------------------------------------------------


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def _num(x: Any) -> str:
    return f"{x:.3g}" if _finite(x) else "–"


def _sort_key(x: Any) -> str:
    return repr(float(x)) if _finite(x) else ""


def _summary_section(results: dict[str, Any]) -> str:
    summary = results.get("summary", {})
    listed = results.get("methods", [])
    methods = {m["label"]: m for m in listed}
    columns = shown_columns(summary.get("by_length_group", []))  # the stdout table's
    stats = {
        (r["method"], r["policy"], r["length_group"], r["metric"]): r
        for r in summary.get("by_length_group", [])
    }
    ratios = {
        (r["method"], r["baseline"], r["policy"], r["length_group"], r["metric"]): r
        for r in summary.get("ratios", [])
        if "length_group" in r
    }
    seen = set(results.get("seen_lengths", []))
    lengths = results.get("lengths", [])
    policies = list(dict.fromkeys(k[1] for k in stats))
    parts = [
        "<p>Median [p25, p75] over the test trajectories; click a header to sort. The "
        "<code>reference</code> row is the MuJoCo test trajectory itself (each metric's "
        "floor); <code>hold</code> and <code>constant-velocity</code> are untrained "
        "baselines. A ratio is the guided over the unguided median on the same test "
        "trajectories, with its paired bootstrap 95 % CI (below 1: guidance lowered the "
        "metric).</p>"
    ]
    for policy in policies:
        for group in ("seen", "unseen"):
            rows = [m for m in methods if (m, policy, group, "rmse_q") in stats]
            if not rows:
                continue
            group_lengths = [x for x in lengths if (x in seen) == (group == "seen")]
            caption = f"{policy}, {group} lengths {', '.join(map(str, group_lengths))}"
            body = []
            for label in rows:
                shown = _e(display_label(label, listed))
                cells = [f"<td data-v='{shown}'>{shown}</td>"]
                for _, name in columns:
                    r = stats.get((label, policy, group, name), {})
                    cells.append(
                        f"<td data-v='{_sort_key(r.get('median'))}'>{_num(r.get('median'))} "
                        f"<span class='iqr'>[{_num(r.get('p25'))}, {_num(r.get('p75'))}]"
                        "</span></td>"
                    )
                body.append(f"<tr class='role-{_e(methods[label].get('role'))}'>"
                            f"{''.join(cells)}</tr>")  # fmt: skip
            parts.append(_table(caption, ["method", *(h for h, _ in columns)], body))
            ratio_rows = []
            for num, den, pol, grp, metric in ratios:
                if (pol, grp, metric) != (policy, group, "rmse_q"):
                    continue
                den_shown = display_label(den, listed)
                cells = [f"<td data-v='{_e(num)}'>{_e(num)} / {_e(den_shown)}</td>"]
                for _, name in columns:
                    r = ratios.get((num, den, policy, group, name), {})
                    below = _finite(r.get("ci_high")) and r["ci_high"] < 1
                    cells.append(
                        f"<td data-v='{_sort_key(r.get('ratio'))}'"
                        f"{' class=below' if below else ''}>{_num(r.get('ratio'))} "
                        f"<span class='iqr'>[{_num(r.get('ci_low'))}, {_num(r.get('ci_high'))}]"
                        "</span></td>"
                    )
                ratio_rows.append(f"<tr>{''.join(cells)}</tr>")
            if ratio_rows:
                headers = ["guided / unguided", *(h for h, _ in columns)]
                parts.append(_table(f"{caption}: ratios [95 % CI]", headers, ratio_rows))
    return "\n".join(parts) or "<p>No finished groups.</p>"


def _table(caption: str, headers: list[str], rows: list[str]) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in headers)
    return (
        f"<table class='sortable'><caption>{_e(caption)}</caption><thead><tr>{head}</tr>"
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )


# --- figures --------------------------------------------------------------------------------


def _figures_section(out: Path, results: dict[str, Any]) -> str:
    names = results.get("figures") or sorted(p.name for p in out.glob("*.png"))
    parts = []
    for name in names:
        path = out / name
        if not path.is_file():
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{_e(name)}</figcaption></figure>"
        )
    return "\n".join(parts) or "<p>No figures in this run folder.</p>"


# --- the trajectory viewer ------------------------------------------------------------------


def viewer_data(samples_file: Path, results: dict[str, Any]) -> dict[str, Any]:
    """What the viewer draws: per policy, the kept test trajectories of each method and of
    the MuJoCo reference (q, p and the reference's τ), every ``stride``-th row."""
    if not samples_file.is_file():
        return {"policies": {}}
    with np.load(samples_file) as data:
        samples = {k: data[k] for k in data.files}
    methods = results.get("methods", [])
    joints = (results.get("arm") or {}).get("joints")
    policies: dict[str, Any] = {}
    for policy in dict.fromkeys(k.split("|")[1] for k in samples if k.startswith("reference|")):
        ref_q = samples[f"reference|{policy}|q"]
        rows = ref_q.shape[1]
        stride = max(1, math.ceil(rows / MAX_POINTS))
        series = [{"label": REFERENCE_LINE, "role": "reference",
                   "q": _rounded(ref_q, stride), "p": _rounded(samples[f"reference|{policy}|p"], stride),
                   "tau": _rounded(samples[f"reference|{policy}|tau"], stride)}]  # fmt: skip
        for m in methods:
            key = f"{m['label']}|{policy}"
            if m.get("role") == "reference" or f"{key}|q" not in samples:
                continue
            series.append({"label": display_label(m["label"], methods), "role": m.get("role"),
                           "q": _rounded(samples[f"{key}|q"], stride),
                           "p": _rounded(samples[f"{key}|p"], stride)})  # fmt: skip
        dof = ref_q.shape[2]
        policies[policy] = {
            "dt": float(samples[f"reference|{policy}|dt"]) * stride,
            "rows": rows,
            "stride": stride,
            "n": int(ref_q.shape[0]),
            "joints": list(joints) if joints and len(joints) == dof else [f"joint {j}" for j in range(dof)],
            "series": series,
        }  # fmt: skip
    return {"policies": policies}


def _rounded(a: np.ndarray, stride: int) -> list:
    """[N, T/stride, d] as nested lists of DIGITS significant digits (the page's JSON)."""
    picked = np.asarray(a, dtype=np.float64)[:, ::stride, :]
    picked = np.where(np.isfinite(picked), picked, 0.0)  # JSON has no NaN; a NaN row draws 0
    return [[[float(f"{v:.{DIGITS}g}") for v in row] for row in traj] for traj in picked]


def _viewer_section(viewer: dict[str, Any]) -> str:
    if not viewer["policies"]:
        return "<p>No samples.npz in this run folder: nothing to draw.</p>"
    parts = [
        "<p>The kept test trajectories of the run's first test seed, at its longest length. "
        "Pick a trajectory, a joint and a quantity; click a legend entry to hide or show "
        "its line. Each line has a dash pattern and width of its own, so lines that "
        "coincide (hold and constant velocity keep the same p) both stay visible.</p>"
    ]
    for policy, d in viewer["policies"].items():
        note = f"; one row in {d['stride']} drawn" if d["stride"] > 1 else ""
        parts.append(
            f"<div class='viewer' data-policy='{_e(policy)}'><h3>{_e(policy)}</h3>"
            f"<p class='sub'>{d['n']} trajectories of {d['rows']} rows{_e(note)}</p>"
            "<div class='controls'></div><div class='plot'></div><div class='legend'></div>"
            "</div>"
        )
    return "\n".join(parts)


# --- provenance -----------------------------------------------------------------------------


def _provenance_section(results: dict[str, Any]) -> str:
    cfg = results.get("config", {})
    arm = results.get("arm") or {}
    items: list[tuple[str, Any]] = [
        ("command", results.get("command") or "not recorded (a run of hamcheck's Python API)"),
        ("arm", arm.get("name", cfg.get("arm"))),
        ("arm sha256", arm.get("sha256", "not recorded")),
        ("arm joints", ", ".join(arm.get("joints", [])) or "not recorded"),
        ("generator", cfg.get("generator")),
        ("guidance", cfg.get("guidance")),
        ("policies", ", ".join(cfg.get("policies") or [])),
        ("test seeds", json.dumps(results.get("seeds", {}).get("test"))),
        ("seed rule", results.get("seeds", {}).get("rule")),
    ]
    for kind, ck in (results.get("checkpoints") or {}).items():
        items.append((f"{kind} checkpoint", f"{ck.get('path')} (sha256 {ck.get('sha256')})"))
    for name, value in (results.get("versions") or {}).items():
        items.append((f"version: {name}", value))
    for name, value in (results.get("machine") or {}).items():
        items.append((f"machine: {name}", value))
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in items)
    notes = results.get("notes", []) + results.get("read_notes", [])
    note_list = "".join(f"<li>{_e(n)}</li>" for n in notes) or "<li>none</li>"
    config = _e(json.dumps(cfg, indent=1))
    return (
        f"<table class='provenance'>{rows}</table><h3>Notes</h3><ul>{note_list}</ul>"
        f"<details><summary>The whole configuration (config.json)</summary>"
        f"<pre>{config}</pre></details>"
    )
