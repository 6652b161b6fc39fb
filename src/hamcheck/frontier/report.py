"""The quality-cost frontier of ``hamcheck bench frontier``: its figure and its stdout table,
drawn from ``frontier.json`` alone.

``frontier-<arm>.png``: two log-log panels, median RMSE_q and median robust oracle HamRes
against seconds per trajectory; one marker and colour per method family, filled at the first
batch size and hollow at the second (half-filled beyond), the matched-error band dashed on
the RMSE_q panel (:mod:`hamcheck.frontier.matched`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hamcheck.report import save_figure
from hamcheck.report.figures import COLORS, MARKERS, STYLE, arm_label, subplots

#: Fill styles of the batch sizes, in order: filled, hollow, then half-filled.
BATCH_FILLS = ("full", "none", "left", "bottom", "right", "top")
PANELS = (
    ("rmse_q", "median RMSE_q (rad)"),
    ("hamres_oracle_robust", "median HamRes(oracle), robust"),
)


def _positive(x: Any) -> bool:
    return x is not None and math.isfinite(float(x)) and float(x) > 0


def frontier_figure(results: dict[str, Any], path: str | Path) -> None:
    """Both panels of the frontier in ``results`` (frontier.json) into ``path``."""
    import matplotlib
    from matplotlib.lines import Line2D

    points = results.get("points", [])
    families = list(dict.fromkeys(p["family"] for p in points))
    batches = sorted({p["batch"] for p in points})
    fill = {b: BATCH_FILLS[min(i, len(BATCH_FILLS) - 1)] for i, b in enumerate(batches)}
    with matplotlib.rc_context(STYLE):
        fig, axes = subplots(1, 2, figsize=(11.0, 4.6), squeeze=False)
        for ax, (metric, label) in zip(axes[0], PANELS, strict=True):
            for i, family in enumerate(families):
                color, marker = COLORS[i % len(COLORS)], MARKERS[i % len(MARKERS)]
                for batch in batches:
                    mine = [
                        p
                        for p in points
                        if p["family"] == family
                        and p["batch"] == batch
                        and _positive(p.get(metric))
                        and _positive(p["seconds_per_trajectory"])
                    ]
                    if not mine:
                        continue
                    ax.plot(
                        [p["seconds_per_trajectory"] for p in mine],
                        [p[metric] for p in mine],
                        ls="none",
                        marker=marker,
                        ms=6,
                        color=color,
                        markeredgecolor=color,
                        fillstyle=fill[batch],
                        markerfacecoloralt="white",
                    )
            band = results.get("matched", {}).get("band")
            if metric == "rmse_q" and _positive(band):
                factor = results["matched"]["factor"]
                ax.axhline(
                    band, color="0.3", ls="--", lw=1, label=f"matched error: {factor:g}x the lowest"
                )
                ax.legend(frameon=False, loc="best")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("seconds per trajectory (best of repeats)")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, which="both")
        handles = [
            Line2D(
                [],
                [],
                ls="none",
                marker=MARKERS[i % len(MARKERS)],
                ms=6,
                color=COLORS[i % len(COLORS)],
                label=f,
            )
            for i, f in enumerate(families)
        ]
        handles += [
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                ms=6,
                color="black",
                fillstyle=fill[b],
                markerfacecoloralt="white",
                label=f"batch {b}",
            )
            for b in batches
        ]
        fig.legend(handles=handles, loc="center right", frameon=False, fontsize=7)
        n = results.get("n_per_seed", "?") * max(1, len(results.get("seeds", [])))
        fig.suptitle(
            f"Quality against cost — {arm_label(results.get('arm'))}, {results.get('policy')} "
            f"torques, {results.get('length')} rows, n={n} (seeds {_seeds(results)})"
        )
        fig.tight_layout(rect=(0, 0, 0.84, 0.95))
        save_figure(fig, path)


def _seeds(results: dict[str, Any]) -> str:
    return ", ".join(str(s) for s in results.get("seeds", [])) or "?"


def _num(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.3g}"


def _cell_seconds(p: dict[str, Any]) -> str:
    return (
        f"{_num(p['seconds_per_trajectory'])} [{_num(p.get('seconds_per_trajectory_median'))}, "
        f"{_num(p.get('seconds_per_trajectory_max'))}]"
    )


def _cell_flops(p: dict[str, Any]) -> str:
    if p.get("flop_per_s") is None:
        return "-"
    share = p.get("fraction_of_matmul")
    of = f" ({share:.2%})" if share is not None else ""
    return f"{p['flop_per_s'] / 1e9:.3g}{of}"


def format_frontier(results: dict[str, Any]) -> str:
    """The table (one line per point) and the matched-error lines, as text."""
    header = [
        "method",
        "batch",
        "s/traj [median, max]",
        "RMSE_q",
        "HamRes(oracle)",
        "GFLOP/s (of matmul)",
        "n",
    ]
    body = [
        [
            p["method"],
            str(p["batch"]),
            _cell_seconds(p),
            _num(p.get("rmse_q")),
            _num(p.get("hamres_oracle_robust")),
            _cell_flops(p),
            str(p.get("n", "-")),
        ]
        for p in results.get("points", [])
    ]
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    lines = [
        f"hamcheck bench frontier: {results.get('arm')}, {results.get('policy')} torques, "
        f"{results.get('length')} rows, seeds {_seeds(results)}, n {results.get('n_per_seed')} "
        f"per seed, {results.get('device')}; s/traj: best of {results.get('repeat')} calls "
        "[median, slowest]",
    ]
    ref = results.get("matmul_reference")
    if ref:
        lines.append(
            f"matmul n={ref['n']} threads={ref['threads']}: {ref['flop_per_s'] / 1e9:.2f} GFLOP/s"
        )
    lines.append("")
    for row in [header, *body]:
        lines.append(
            "  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        )
    lines += ["", *matched_lines(results.get("matched", {}))]
    lines += [f"note: {note}" for note in results.get("notes", [])]
    return "\n".join(lines)


def matched_lines(matched: dict[str, Any]) -> list[str]:
    """One line per (batch, family): where it reaches matched error and who does it cheaper."""
    if not matched or matched.get("best") is None:
        return ["matched error: no point has an RMSE_q"]
    best = matched["best"]
    lines = [
        f"{matched['rule']} (lowest: {best['method']}, {_num(best['rmse_q'])}; band "
        f"{_num(matched['band'])})"
    ]
    for batch, entries in matched["by_batch"].items():
        for e in entries:
            cheaper = ", ".join(_cheaper(c) for c in e["cheaper"])
            if e["matched"] is None:
                what = f"reaches no matched error (lowest RMSE_q {_num(e['best_rmse_q'])})"
                who = f"; at matched error: {cheaper}" if cheaper else ""
            else:
                m = e["matched"]
                what = f"matched at {_num(m['seconds_per_trajectory'])} s/traj by {m['method']}"
                who = f"; cheaper at matched error: {cheaper}" if cheaper else "; none cheaper"
            lines.append(f"batch {batch}: {e['family']} {what}{who}")
    return lines


def _cheaper(c: dict[str, Any]) -> str:
    """``family (its method, seconds, how many times less)``; the method only where it is not
    the family's one point."""
    parts = [] if c["method"] == c["family"] else [c["method"]]
    parts.append(f"{_num(c['seconds_per_trajectory'])} s")
    if c.get("times_less") is not None:
        parts.append(f"{c['times_less']:.3g}x less")
    return f"{c['family']} ({', '.join(parts)})"
