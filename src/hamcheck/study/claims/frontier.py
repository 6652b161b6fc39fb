"""The latency claim on the quality-cost frontier (``hamcheck bench frontier``, frontier.json): per
batch and method family, its cheapest point at matched error (:mod:`hamcheck.frontier.matched`),
and where DPF + SNIS sits there against the HNN rollout."""

from __future__ import annotations

from typing import Any

from hamcheck.study.cells import number, table

SNIS, ROLLOUT = "dpf+snis", "hnn-rollout"


def _matched(data: dict[str, Any]) -> dict[str, Any]:
    """The matched-error outcome the command recorded (else the rule applied to the points)."""
    if data.get("matched"):
        return data["matched"]
    from hamcheck.frontier.matched import matched_error

    return matched_error(data["points"])


def _share(point: dict[str, Any] | None) -> str:
    share = None if point is None else point.get("fraction_of_matmul")
    return "–" if share is None else f"{100 * share:.2g} %"


def _setting(data: dict[str, Any]) -> str:
    steps = sorted({p["settings"]["steps"] for p in data["points"] if "steps" in p["settings"]})
    m = sorted({p["settings"]["candidates"] for p in data["points"] if "candidates" in p["settings"]})  # fmt: skip
    return (
        f"`hamcheck bench frontier` on the study's checkpoints: {data['policy']} torques, "
        f"{data['length']} rows, test seeds {', '.join(map(str, data['seeds']))} pooled "
        f"({data['n_per_seed']} trajectories each), DDIM steps {', '.join(map(str, steps))}, "
        f"SNIS at hamcheck eval's defaults with M = {', '.join(map(str, m))}, the HNN rollout "
        f"with each integrator; seconds per trajectory: the best of {data['repeat']} timed "
        f"calls at each batch, on {data['device']} at {data['torch_threads']} torch threads. "
        f"{_capital(_matched(data)['rule'])}."
    )


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def frontier_lines(data: dict[str, Any] | None) -> list[str]:
    """The frontier's table (per batch and family: its matched point) and the matched-error
    lines; a line saying there is none before the frontier ran."""
    from hamcheck.frontier.report import matched_lines

    heading = "#### Quality against cost at matched error"
    if data is None:
        return [heading, "", "No quality-cost frontier finished.", ""]
    matched = _matched(data)
    points = {(p["method"], p["batch"]): p for p in data["points"]}
    rows = []
    for batch, entries in matched["by_batch"].items():
        for e in entries:
            m = e["matched"]
            if m is None:
                lowest = f"lowest {number(e['best_rmse_q'])}"
                rows.append([batch, e["family"], "none at matched error", "–", lowest, "–", "–"])
                continue
            point = points.get((m["method"], int(batch)))
            hamres = None if point is None else point.get("hamres_oracle_robust")
            rows.append(
                [batch, e["family"], m["method"], number(m["seconds_per_trajectory"]),
                 number(m["rmse_q"]), number(hamres), _share(point)]
            )  # fmt: skip
    header = ["batch", "family", "matched point", "s / trajectory", "RMSE_q",
              "HamRes (oracle)", "FLOP share of matmul"]  # fmt: skip
    lines = [heading, "", _setting(data), "", *table(header, rows), ""]
    return lines + [f"- {line}" for line in matched_lines(matched)] + [""]


def _where(entry: dict[str, Any] | None) -> str:
    if entry is None:
        return "not on the frontier"
    if entry["matched"] is None:
        return f"no matched error (lowest RMSE_q {number(entry['best_rmse_q'])})"
    m = entry["matched"]
    return f"{number(m['seconds_per_trajectory'])} s/trajectory ({m['method']})"


def frontier_verdict(data: dict[str, Any] | None) -> str:
    """Where DPF + SNIS sits at matched error against the HNN rollout at each batch; "" without
    a frontier."""
    if data is None:
        return ""
    parts = []
    for batch, entries in _matched(data)["by_batch"].items():
        by_family = {e["family"]: e for e in entries}
        snis, rollout = by_family.get(SNIS), by_family.get(ROLLOUT)
        text = f"batch {batch}: DPF + SNIS {_where(snis)}, HNN rollout {_where(rollout)}"
        if snis and rollout and snis["matched"] and rollout["matched"]:
            ours, theirs = (e["matched"]["seconds_per_trajectory"] for e in (snis, rollout))
            if theirs > 0:
                text += f", DPF + SNIS {ours / theirs:.3g}x the rollout's time"
        parts.append(text)
    return "at matched error on the frontier, " + "; ".join(parts)
