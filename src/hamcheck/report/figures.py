"""Figures of an evaluation run (matplotlib, PNG), the paper's figure kinds:

- ``boxplots-<policy>.png``: RMSE_q, RMSE_p, HamRes (HNN) and HamRes (oracle) over lengths, one
  box per method and length (Figures 2, 5-7); unseen lengths are marked with ``*`` and a grey
  background. The panels are the metrics catalog's table columns but NMSE_q (:func:`panels`),
  so a metric plugin's table column gets a panel too. The ``reference`` row (the test set
  itself: each metric's floor) is a hatched box outlined in black, in no method's colour.
- ``<guidance>-sweep.png`` (``snis-sweep.png``): median (and IQR) of each metric against the
  swept option's value (SNIS's candidate number M), one line per policy, the unguided median
  dashed (Figure 3); only for a ``--candidates`` sweep.
- ``latency.png``: latency per trajectory against batch size, from the latency JSON the run's
  config holds (``hamcheck eval --latency``: ``hamcheck bench latency --json`` or
  benchmarks/bench_latency.py), or the ``latency.json`` an earlier run copied into its folder
  (Figure 4).
- ``trajectories-<policy>.png``: q and p of test trajectory 0 per joint, each method against
  the MuJoCo reference (Figures 8-15), from ``samples.npz``, at the longest length; the
  ``reference`` row is that black line. Its title names the trajectory (``0 of N``), rows and
  Δt; coincident lines (``hold``'s and ``constant-velocity``'s p) are drawn wide under narrow.

Every legend names the unguided run ``LABEL (unguided)``, as the table does.

Each is a standalone ``matplotlib.figure.Figure`` (no pyplot, no ``matplotlib.use``), so
drawing them never changes the backend or the open figures of a notebook.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.report import figures_missing, save_figure
from hamcheck.report.table import display_label, with_units

#: Table columns the figures leave out: the paper's figures show RMSE and HamRes only.
NOT_PLOTTED = ("nmse_q",)
COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3", "#8c8c8c")
#: Dash patterns and markers of the trajectory figures' methods (the reference: solid black).
LINESTYLES = ("--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def method_style(i: int) -> dict[str, Any]:
    """The ``i``-th method's line style: a colour, a dash pattern and a marker of its own.
    Their periods (8, 3, 7) are coprime, so no two of the first 168 methods look alike, and
    two methods that share a colour family (the first blue, the fifth purple) differ in dash
    pattern and marker too."""
    return {
        "color": COLORS[i % len(COLORS)],
        "ls": LINESTYLES[i % len(LINESTYLES)],
        "marker": MARKERS[i % len(MARKERS)],
    }


#: The reference row's boxes: the floor every method is read against, in no method's colour.
REFERENCE_BOX = {"facecolor": "white", "edgecolor": "black", "hatch": "////"}
REFERENCE_LABEL = "reference (MuJoCo test set)"

STYLE = {"font.size": 9, "axes.titlesize": 10, "legend.fontsize": 8, "figure.dpi": 110,
         "savefig.dpi": 110}  # fmt: skip


def panels() -> list[tuple[str, str, bool]]:
    """(column, axis label, log scale) per metric panel: the catalog's table columns but
    :data:`NOT_PLOTTED`, labelled with their label and units; HamRes panels are logarithmic."""
    from hamcheck.metrics.catalog import table_columns

    out = []
    for c in table_columns():
        if c.name in NOT_PLOTTED:
            continue
        kind = {True: ", robust", False: ", raw"}.get(c.robust, "")
        out.append((c.name, with_units(f"{c.label}{kind}", c.units), c.robust is not None))
    return out


def subplots(*shape: int, **kw: Any):
    """(figure, axes) like ``pyplot.subplots``, on a Figure that pyplot does not track."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize", None))
    return fig, fig.subplots(*shape, **kw)


def _finite(values: list[Any]) -> np.ndarray:
    a = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    return a[np.isfinite(a)]


def _values(rows: list[dict[str, Any]], metric: str, method: str, policy: str) -> np.ndarray:
    """The finite ``metric`` values of one method and policy."""
    return _finite([r.get(metric) for r in rows if r["method"] == method and r["policy"] == policy])


def _method_labels(results: dict[str, Any], rows: list[dict[str, Any]]) -> list[str]:
    labels = [m["label"] for m in results.get("methods", [])]
    present = list(dict.fromkeys(r["method"] for r in rows))
    return [m for m in labels if m in present] + [m for m in present if m not in labels]


def write_all(out: str | Path, rows: list[dict[str, Any]], results: dict[str, Any]) -> list[str]:
    """Every figure the run has data for; returns the file names written (none where
    matplotlib is not installed: one note line names the extra)."""
    out = Path(out)
    written: list[str] = []
    if not rows:
        return written
    missing = figures_missing()
    if missing is not None:
        import sys

        print(f"hamcheck: note: no figures: they need {missing}", file=sys.stderr)
        return written
    import matplotlib

    with matplotlib.rc_context(STYLE):  # the style of these figures only
        methods = _method_labels(results, rows)
        box_methods = [m for m in methods if not _is_sweep(m, results)] or methods
        for policy in dict.fromkeys(r["policy"] for r in rows):
            name = f"boxplots-{policy}.png"
            boxplots(rows, policy, box_methods, results, out / name)
            written.append(name)
        strategy = _swept_strategy(results)
        if strategy is not None and any(_is_sweep(m, results) for m in methods):
            name = f"{strategy}-sweep.png"
            sweep_figure(rows, results, strategy, out / name)
            written.append(name)
        timings = _latency_data(out, results)
        if timings is not None:
            latency(timings, out / "latency.png")
            written.append("latency.png")
        samples_file = out / "samples.npz"
        if samples_file.is_file():
            with np.load(samples_file) as data:
                samples = {k: data[k] for k in data.files}
            for policy in dict.fromkeys(
                k.split("|")[1] for k in samples if k.startswith("reference|")
            ):
                name = f"trajectories-{policy}.png"
                trajectories(samples, policy, methods, results, out / name, rows=rows)
                written.append(name)
    return written


def _is_sweep(label: str, results: dict[str, Any]) -> bool:
    return _has_role(label, "sweep", results)


def _is_reference(label: str, results: dict[str, Any]) -> bool:
    return _has_role(label, "reference", results)


def _has_role(label: str, role: str, results: dict[str, Any]) -> bool:
    return any(m["label"] == label and m["role"] == role for m in results.get("methods", []))


def arm_label(arm: Any) -> str:
    """The arm as a title names it: a shipped arm's name, a user arm's file name without
    folder or suffix (``/models/ur5e.xml``: ``ur5e``), as hamcheck names an arm it loads."""
    text = "?" if arm is None else str(arm)
    if "/" in text or "\\" in text or text.lower().endswith((".xml", ".mjb")):
        return Path(text).stem or text
    return text


def _title(results: dict[str, Any], what: str) -> str:
    cfg = results.get("config", {})
    return f"{what} — {arm_label(cfg.get('arm'))}, n={cfg.get('n', '?')} per length"


def boxplots(rows, policy, methods, results, path) -> None:
    """Figures 2, 5-7: a box per (method, length) for each metric panel."""
    rows = [r for r in rows if r["policy"] == policy]
    lengths = sorted({r["length"] for r in rows})
    seen = {r["length"]: bool(r["seen"]) for r in rows}
    shown = [p for p in panels() if any(_finite([r.get(p[0])]).size for r in rows)]
    fig, axes = subplots(len(shown), 1, figsize=(max(6.5, 0.9 * len(lengths) * max(1, len(methods)) ** 0.5 + 3), 2.3 * len(shown)), squeeze=False)  # fmt: skip
    width = 0.8 / max(1, len(methods))
    # Colours by method, the reference skipped: a run with it colours the others as without.
    coloured = [m for m in methods if not _is_reference(m, results)]
    for ax, (metric, label, log) in zip(axes[:, 0], shown, strict=True):
        log = log or _wide(rows, metric)
        for j, x in enumerate(lengths):
            if not seen[x]:
                ax.axvspan(j - 0.5, j + 0.5, color="0.93", zorder=0)
        for i, method in enumerate(methods):
            data, pos = [], []
            for j, x in enumerate(lengths):
                v = _finite(
                    [r.get(metric) for r in rows if r["method"] == method and r["length"] == x]
                )
                if log:
                    v = v[v > 0]
                if v.size:
                    data.append(v)
                    pos.append(j - 0.4 + width * (i + 0.5))
            if not data:
                continue
            if method in coloured:
                color = COLORS[coloured.index(method) % len(COLORS)]
                box = {"facecolor": color, "alpha": 0.75, "edgecolor": color}
            else:
                color, box = "black", REFERENCE_BOX
            ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True,
                       showfliers=True, flierprops={"markersize": 2, "markeredgecolor": color},
                       boxprops=box, medianprops={"color": "black"},
                       whiskerprops={"color": color}, capprops={"color": color})  # fmt: skip
            name = _legend_label(method, results)
            if method in coloured:
                ax.plot([], [], color=color, lw=6, alpha=0.75, label=name)
            else:
                ax.fill_between([], [], label=name, **REFERENCE_BOX)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xticks(range(len(lengths)))
        ax.set_xticklabels([f"{x}" if seen[x] else f"{x}*" for x in lengths])
        ax.set_xlim(-0.5, len(lengths) - 0.5)
        ax.grid(axis="y", alpha=0.3)
    axes[-1, 0].set_xlabel("trajectory length (rows; * = unseen in training, grey)")
    # From every panel: a log panel has no box for a zero (the reference's RMSE).
    legend: dict[str, Any] = {}
    for ax in axes[:, 0]:
        for handle, name in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(name, handle)
    labels = [_legend_label(m, results) for m in methods if _legend_label(m, results) in legend]
    handles = [legend[name] for name in labels]
    top = 1 - 0.55 / fig.get_figheight()
    fig.legend(handles, labels, loc="upper center", ncol=min(5, len(labels)), frameon=False,
               bbox_to_anchor=(0.5, top))  # fmt: skip
    fig.suptitle(_title(results, f"{policy} torques"))
    fig.tight_layout(rect=(0, 0, 1, top - 0.08 / fig.get_figheight()))
    save_figure(fig, path)


def _legend_label(method: str, results: dict[str, Any]) -> str:
    """A method as legends name it: as the table does, the reference as the test set."""
    if _is_reference(method, results):
        return REFERENCE_LABEL
    return display_label(method, results.get("methods", []))


def _wide(rows: list[dict[str, Any]], metric: str, decades: float = 1.7) -> bool:
    """True when the positive values span more than ``decades`` decades: use a log axis."""
    v = _finite([r.get(metric) for r in rows])
    v = v[v > 0]
    return v.size > 1 and np.log10(v.max() / v.min()) > decades


def _sweep_m(label: str, results: dict[str, Any]) -> int | None:
    for m in results.get("methods", []):
        if m["label"] == label:
            return m.get("sweep")
    return None


def _swept_strategy(results: dict[str, Any]) -> str | None:
    """The guidance a run sweeps (its sweep methods'), or None."""
    swept = [m.get("guidance") for m in results.get("methods", []) if m["role"] == "sweep"]
    return swept[0] if swept and swept[0] else None


def _axis_and_title(strategy: str) -> tuple[str, str]:
    """The sweep figure's x label and title: the strategy's declared ``Sweep`` where it can
    be imported, else its name."""
    from hamcheck import registry
    from hamcheck.errors import RegistryError
    from hamcheck.sampling.guidance import declared_sweep

    try:
        sweep = declared_sweep(registry.get("guidance", strategy))
    except RegistryError:  # a plugin's run reported without the plugin
        sweep = None
    if sweep is None:
        return f"{strategy} sweep value", f"{strategy} sweep"
    return sweep.axis, sweep.title


def sweep_figure(rows, results, strategy, path) -> None:
    """Figure 3: metric medians (IQR band) against the swept value (SNIS's candidates M)."""
    # The neutral value is the sweep's first point even when it is the unguided comparison.
    sweep = [
        m
        for m in results.get("methods", [])
        if m["role"] == "sweep" or (m["role"] == "unguided" and m.get("sweep"))
    ]
    unguided = [m["label"] for m in results.get("methods", []) if m["role"] == "unguided"]
    axis, title = _axis_and_title(strategy)
    ms = sorted(m["sweep"] for m in sweep)
    label_of = {m["sweep"]: m["label"] for m in sweep}
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    shown = [p for p in panels() if any(_finite([r.get(p[0])]).size for r in rows)]
    fig, axes = subplots(1, len(shown), figsize=(3.2 * len(shown), 3.0), squeeze=False)
    for ax, (metric, label, log) in zip(axes[0], shown, strict=True):
        for i, policy in enumerate(policies):
            color = COLORS[i % len(COLORS)]
            med, lo, hi, xs = [], [], [], []
            for m in ms:
                v = _values(rows, metric, label_of[m], policy)
                if v.size:
                    xs.append(m)
                    q25, q50, q75 = np.quantile(v, [0.25, 0.5, 0.75])
                    med.append(q50), lo.append(q25), hi.append(q75)
            if xs:
                ax.plot(xs, med, "o-", color=color, label=policy)
                ax.fill_between(xs, lo, hi, color=color, alpha=0.15)
            if unguided:
                v = _values(rows, metric, unguided[0], policy)
                if v.size:
                    ax.axhline(np.median(v), color=color, ls="--", lw=1)
        ax.set_xscale("log", base=2)
        ax.set_xticks(ms)
        ax.set_xticklabels([str(m) for m in ms])
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(axis)
        ax.set_title(label)
        ax.grid(alpha=0.3)
    if unguided:  # the dashed lines: the unguided run's medians, named as the table names it
        axes[0, 0].plot([], [], "--", color="0.4", lw=1, label=_legend_label(unguided[0], results))
    axes[0, 0].legend(frameon=False, title="policy")
    fig.suptitle(_title(results, f"{title} (median, IQR band, all lengths)"))
    fig.tight_layout()
    save_figure(fig, path)


def _latency_data(out: Path, results: dict[str, Any]) -> Any:
    """The run's latency JSON: its config's, else the copy a run folder written before the
    config held it keeps as ``latency.json``; None: no latency figure."""
    config = results.get("config")
    timings = config.get("latency") if isinstance(config, dict) else None
    if timings is None and (out / "latency.json").is_file():
        timings = json.loads((out / "latency.json").read_text())
    return timings


def _latency_series(data: Any) -> list[tuple[str, list[float], list[float]]]:
    """Series (label, batch sizes, ms per trajectory) from a latency JSON.

    Accepted: ``hamcheck bench latency --json`` (rows with ``method``, ``length``, ``batch``,
    ``ms_per_trajectory``: one series per method and length), benchmarks/bench_latency.py's
    output (rows with ``batch``; the series is named by ``label`` or ``benchmark``), a list of
    such dicts, or ``{"series": [...]}``.
    """
    if isinstance(data, dict) and "series" in data:
        data = data["series"]
    if isinstance(data, dict):
        data = [data]
    out: list[tuple[str, list[float], list[float]]] = []
    for i, s in enumerate(data or []):
        if not isinstance(s, dict):
            continue
        name = s.get("label") or s.get("benchmark") or f"series {i + 1}"
        groups: dict[str, list[tuple[float, float]]] = {}
        lengths = {r.get("length") for r in s.get("rows", []) if isinstance(r, dict)}
        for r in s.get("rows", []):
            if not isinstance(r, dict) or "batch" not in r:
                continue
            label = str(r.get("method") or name)
            if len(lengths) > 1 and r.get("length") is not None:
                label += f" (T={r['length']})"
            groups.setdefault(label, []).append(
                (float(r["batch"]), float(r.get("ms_per_trajectory", math.nan)))
            )
        for label, points in groups.items():
            points.sort()
            out.append((label, [x for x, _ in points], [y for _, y in points]))
    return out


def latency(data, path) -> None:
    """Figure 4: per-trajectory latency against batch size (log-log)."""
    from matplotlib.ticker import NullLocator

    series = _latency_series(data)
    fig, ax = subplots(figsize=(6.0, 4.0))
    for i, (label, xs, ys) in enumerate(series):
        ax.plot(xs, ys, marker="o", color=COLORS[i % len(COLORS)], label=label,
                ls=("-", "--", ":", "-.")[(i // len(COLORS)) % 4])  # fmt: skip
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    batches = sorted({x for _, xs, _ in series for x in xs})
    if batches:
        ax.set_xticks(batches)
        ax.set_xticklabels([f"{x:g}" for x in batches])
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("batch size (trajectories per call)")
    ax.set_ylabel("latency per trajectory (ms)")
    ax.grid(alpha=0.3, which="both")
    if series:
        ax.legend(frameon=False, fontsize=7, ncol=1 + len(series) // 7)
    first = data[0] if isinstance(data, list) and data else data
    device = first.get("device_name") or first.get("device") if isinstance(first, dict) else None
    ax.set_title(f"Latency per trajectory vs batch size{f' ({device})' if device else ''}")
    fig.tight_layout()
    save_figure(fig, path)


#: Trajectory line widths: a method's, the reference's, and what a line under a coincident one
#: adds per line above it, so that it shows on both sides of them.
METHOD_LW, REFERENCE_LW, UNDER_LW = 1.3, 2.2, 1.5
#: Two series closer than this fraction of their panel's y range everywhere draw as one line.
COINCIDE = 0.005


def coincident(series: list[np.ndarray], tol: float = COINCIDE) -> list[list[int]]:
    """Groups of two or more indices (in draw order) of ``series`` that coincide: each within
    ``tol`` of the panel's y range of the group's first, at every row (NaN never does)."""
    values = np.concatenate([np.ravel(y) for y in series]) if series else np.zeros(0)
    values = values[np.isfinite(values)]
    limit = tol * float(np.ptp(values)) if values.size else 0.0
    groups: list[list[int]] = []
    for i, y in enumerate(series):
        home = next((g for g in groups if np.max(np.abs(y - series[g[0]])) <= limit), [])
        if not home:  # a group of its own
            groups.append(home)
        home.append(i)
    return [g for g in groups if len(g) > 1]


def _overlap_note(overlaps: dict[tuple[str, ...], dict[str, list[int]]], dof: int):
    """The legend's note on coincident lines (``hold = constant-velocity in p of every
    joint``), None without any: a line hidden under another would read as left out."""
    parts = []
    for names, where in overlaps.items():
        joints = {k: "every joint" if len(js) == dof else f"joint {', '.join(map(str, js))}"
                  for k, js in where.items()}  # fmt: skip
        parts.append(
            f"{' = '.join(names)} in " + "; ".join(f"{k} of {w}" for k, w in joints.items())
        )
    return "coincident, drawn wide under narrow: " + "; ".join(parts) if parts else None


def _which(rows: list[dict[str, Any]] | None, policy: str, index: int, results: dict) -> str:
    """``test trajectory 0 of 16``: samples.npz keeps the first seed's (named where the run
    has several), and every seed's test set numbers its n trajectories from 0 (the rows')."""
    cfg = results.get("config", {})
    seeds = cfg.get("seeds") or [cfg.get("seed")]
    n = len({r.get("sample") for r in rows or () if r["policy"] == policy}) or cfg.get("n")
    seed = f" (seed {seeds[0]})" if len(seeds) > 1 else ""
    return f"test trajectory {index} of {n or '?'}{seed}"


def trajectories(samples, policy, methods, results, path, index: int = 0, rows=None) -> None:
    """Figures 8-15: one test trajectory's q and p per joint, methods against MuJoCo; ``rows``
    (metrics.csv's) count the test set for the title (without them: the config's ``n``)."""
    from hamcheck.metrics.catalog import column

    ref_q = samples[f"reference|{policy}|q"][index]
    ref_p = samples[f"reference|{policy}|p"][index]
    dt = float(samples[f"reference|{policy}|dt"])
    t = np.arange(ref_q.shape[0]) * dt * 1e3
    dof = ref_q.shape[1]
    fig, axes = subplots(dof, 2, figsize=(9.0, 1.9 * dof + 0.9), squeeze=False, sharex=True)
    # Not the reference row: it is the black line.
    shown = [m for m in methods if f"{m}|{policy}|q" in samples and not _is_sweep(m, results)
             and not _is_reference(m, results)]  # fmt: skip
    names = ["MuJoCo reference", *(_legend_label(m, results) for m in shown)]
    # Markers sparse enough to leave the lines readable, each method's at rows of its own:
    # two coincident lines still show both markers (the same rows would stack them).
    every = max(1, len(t) // 8, len(shown))
    overlaps: dict[tuple[str, ...], dict[str, list[int]]] = {}
    for j in range(dof):
        for col, (ref, key) in enumerate(((ref_q, "q"), (ref_p, "p"))):
            ax = axes[j, col]
            series = [ref[:, j], *(samples[f"{m}|{policy}|{key}"][index][:, j] for m in shown)]
            widths = [REFERENCE_LW] + [METHOD_LW] * len(shown)
            for group in coincident(series):
                for rank, k in enumerate(group):  # the first drawn the widest, beneath
                    under = UNDER_LW * (len(group) - 1 - rank)
                    widths[k] = max(widths[k] if k == 0 else 0.0, METHOD_LW + under)
                where = overlaps.setdefault(tuple(names[k] for k in group), {})
                where.setdefault(key, []).append(j + 1)
            ax.plot(t, series[0], color="black", lw=widths[0], label=names[0], zorder=2)
            for i in range(len(shown)):
                ax.plot(t, series[i + 1], lw=widths[i + 1], markersize=3.5, zorder=3 + i,
                        markevery=(i * every // len(shown), every), label=names[i + 1],
                        **method_style(i))  # fmt: skip
            ax.set_ylabel(f"${key}_{j + 1}$")
            ax.set_xlim(t[0], t[-1])  # no margin: the axis ends at the last row
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (ms)")
    axes[0, 0].set_title(f"position q ({column('rmse_q').units})")
    axes[0, 1].set_title(f"momentum p ({column('rmse_p').units})")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    note = _overlap_note(overlaps, dof)
    ncol = min(4, len(labels))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False, title=note,
               title_fontsize=STYLE["legend.fontsize"])  # fmt: skip
    # Rows and Δt, so "500 rows" reads against the axis's 0-99.8 ms (row k at k·Δt).
    span = f"{ref_q.shape[0]} rows at Δt {dt * 1e3:.3g} ms (0–{t[-1]:.4g} ms)"
    arm = arm_label(results.get("config", {}).get("arm"))
    fig.suptitle(f"{policy} torques, {_which(rows, policy, index, results)}, {span} — {arm}")
    legend_rows = -(-len(labels) // ncol) + (note is not None)
    fig.tight_layout(rect=(0, (0.25 + 0.2 * legend_rows) / fig.get_figheight(), 1, 1))
    save_figure(fig, path)
