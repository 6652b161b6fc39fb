"""The compact stdout table of ``hamcheck eval`` / ``hamcheck report``.

Per policy and length group (seen / unseen lengths): one line per method with the median and
interquartile range [p25, p75] of the metrics catalog's table columns (``table=True``: NMSE_q,
RMSE_q, RMSE_p, HamRes (HNN), HamRes (oracle), then those of metric plugins; a column that no
method has a value for, such as HamRes (HNN) in a run without an HNN, is left out), then one line
per guided method with the paired guided/unguided ratio of medians and its bootstrap 95% CI
(below 1: guidance lowered the metric).

A header carries its column's units from the catalog (``RMSE_q (rad)``; none for a
dimensionless one, as the figures' axis labels), and the unguided comparison's rows read
``LABEL (unguided)`` (:func:`display_label`), here and in every figure legend; metrics.csv and
results.json keep the plain label.
"""

from __future__ import annotations

import math
from typing import Any

#: What the unguided comparison's label gets in tables and legends (the HTML report's too):
#: ``dpf+snis(M=1)`` alone reads like one more SNIS setting, not the run ratios divide by.
UNGUIDED_TAG = " (unguided)"


def table_metrics() -> list[tuple[str, str]]:
    """(label, column) of the table's columns: the catalog's ``table_columns()``."""
    from hamcheck.metrics.catalog import table_columns

    return [(c.label, c.name) for c in table_columns()]


def with_units(label: str, units: str) -> str:
    """``RMSE_q (rad)``; a dimensionless column (units "1") as its label alone, since "(1)"
    reads as a footnote. The table's headers and the figures' axis labels both use it."""
    return label if units == "1" else f"{label} ({units})"


def headers() -> dict[str, str]:
    """Column name -> the table's header for it: its label with its catalog units."""
    from hamcheck.metrics.catalog import table_columns

    return {c.name: with_units(c.label, c.units) for c in table_columns()}


def display_label(label: str, methods: list[dict[str, Any]]) -> str:
    """How tables and legends name a method: the unguided comparison tagged ``(unguided)``,
    every other label as it is (the data files keep the plain label either way)."""
    unguided = any(m.get("label") == label and m.get("role") == "unguided" for m in methods)
    return label + UNGUIDED_TAG if unguided else label


def by_metric(rows: list[dict[str, Any]], key: tuple[str, ...]) -> dict[tuple, dict[str, Any]]:
    """Rows keyed by ``key`` fields and the metric (the last row of a key wins)."""
    return {(*(r[k] for k in key), r["metric"]): r for r in rows}


def _num(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.3g}"


def _cell(row: dict[str, Any] | None) -> str:
    if row is None or row.get("median") is None:
        return "-"
    return f"{_num(row['median'])} [{_num(row.get('p25'))}, {_num(row.get('p75'))}]"


def _ratio_cell(row: dict[str, Any] | None) -> str:
    if row is None or row.get("ratio") is None:
        return "-"
    return f"{_num(row['ratio'])} [{_num(row.get('ci_low'))}, {_num(row.get('ci_high'))}]"


def format_table(results: dict[str, Any]) -> str:
    """The table as text (no trailing newline)."""
    summary = results.get("summary", {})
    methods = [m["label"] for m in results.get("methods", [])]
    cfg = results.get("config", {})
    where = ("method", "policy", "length_group")
    stats = by_metric(summary.get("by_length_group", []), where)
    ratios = by_metric([r for r in summary.get("ratios", []) if "length_group" in r], where)
    columns = shown_columns(summary.get("by_length_group", []))
    ratio_methods = list(
        dict.fromkeys((r["method"], r["baseline"]) for r in summary.get("ratios", []))
    )
    seen = set(results.get("seen_lengths", []))
    lengths = results.get("lengths", [])
    policies = list(dict.fromkeys(k[1] for k in stats))
    head = (
        f"hamcheck eval: {cfg.get('generator')} + {cfg.get('guidance')} on {cfg.get('arm')}, "
        f"n={cfg.get('n')} per length; median [p25, p75]; ratio = guided/unguided median "
        f"[95% bootstrap CI]"
    )
    lines = [head]
    guided = [m for m in results.get("methods", []) if m.get("role") == "guided"]
    for m in guided:  # the settings, since hamcheck eval's SNIS defaults are not the paper's
        options = {k: v for k, v in m.get("guidance_options", {}).items() if k != "energy"}
        if options:
            listed = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in options.items())  # fmt: skip
            lines.append(f"{m['label']}: {listed}")
    lines += _unguided_lines(results.get("methods", []))
    pooled = results.get("incomplete", {}).get("pooled_lengths")
    if pooled is not None:
        lines.append("unfinished run: seen/unseen rows pool only the lengths every method with "
                     "rows finished (hamcheck report's warning names the missing groups)")  # fmt: skip
    header = ["method", *(h for h, _ in columns)]
    display = {m: display_label(m, results.get("methods", [])) for m in methods}
    for policy in policies:
        for group in ("seen", "unseen"):
            shown = lengths if pooled is None else pooled.get(policy, [])
            group_lengths = [x for x in shown if (x in seen) == (group == "seen")]
            if not any((m, policy, group, "rmse_q") in stats for m in methods):
                continue
            body = []
            for m in methods:
                if (m, policy, group, "rmse_q") not in stats:
                    continue
                cells = [_cell(stats.get((m, policy, group, k))) for _, k in columns]
                body.append([display[m], *cells])
            for num, den in ratio_methods:
                if (num, policy, group, "rmse_q") not in ratios:
                    continue
                body.append([f"ratio {display.get(num, num)} / {display.get(den, den)}",
                             *(_ratio_cell(ratios.get((num, policy, group, k))) for _, k in columns)])  # fmt: skip
            widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
            lines.append("")
            lines.append(f"{policy}, {group} lengths {', '.join(map(str, group_lengths))}")
            for r in [header, *body]:
                lines.append(
                    "  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                )
    if not any(line.startswith("  method") for line in lines):
        lines.append("(no finished groups)")
    return "\n".join(lines)


def shown_columns(stats: Any) -> list[tuple[str, str]]:
    """(header with units, column) of the table's columns some method has a median for in
    ``stats`` (summary rows): a run without an HNN judge has no HamRes (HNN), so its table
    leaves that column out rather than show a column of dashes. report.html shows the same."""
    valued = {r["metric"] for r in stats if _num(r.get("median")) != "-"}
    return [(header, name) for name, header in headers().items() if name in valued]


def _unguided_lines(methods: list[dict[str, Any]]) -> list[str]:
    """What the ratios' 'unguided' run is: its label alone (e.g. ``dpf+snis(M=1)``) does not
    say. One with a sweep value is the strategy itself at its neutral value (its declared
    :class:`~hamcheck.sampling.guidance.Sweep`)."""
    guided = [m for m in methods if m.get("role") in ("guided", "sweep")]
    out = []
    for m in methods:
        if m.get("role") != "unguided" or not guided:
            continue
        if m.get("sweep") is not None:
            what = (
                "the same sampler and noise, the strategy at its sweep's neutral value: its "
                "noise without guidance"
            )
        else:
            what = "the same generator and noise without guidance"
        out.append(f"unguided = {m['label']}: {what}")
    return out
