"""The claim that DPF + SNIS is faster than the HNN rollout at small batch, from ``hamcheck bench
latency`` (ms per trajectory, with the throughput against a same-run matmul) and, where the
study ran it, where each method sits at matched error on ``hamcheck bench frontier``'s
quality-cost frontier (:mod:`hamcheck.study.claims.frontier`)."""

from __future__ import annotations

from typing import Any

from hamcheck.study.cells import number, table
from hamcheck.study.claims.claim import Claim
from hamcheck.study.claims.frontier import frontier_lines, frontier_verdict
from hamcheck.study.rules import word
from hamcheck.study.runs import StudyRuns


def _throughput(row: dict[str, Any]) -> str:
    """trajectories/s, GFLOP/s and % of the matmul reference of one latency cell."""
    cell = f"{row['trajectories_per_s']:.3g}/s" if "trajectories_per_s" in row else "–"
    if row.get("flop_per_s") is not None:
        cell += f", {row['flop_per_s'] / 1e9:.3g} GFLOP/s ({100 * row['fraction_of_matmul']:.2g} %)"
    return cell


def _setting(data: dict[str, Any]) -> list[str]:
    """What the benchmark ran, and on what: the paper measured a GPU."""
    cpus = data.get("machine", {}).get("cpus", "?")
    lines = [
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
    return lines


def section(runs: StudyRuns) -> list[str]:
    data = runs.latency()
    if data is None:
        return ["No latency benchmark finished.", "", *frontier_lines(runs.frontier())]
    index = {(r["method"], r["length"], r["batch"]): r for r in data["rows"]}
    lines = _setting(data)
    rows, faster = [], []
    for c in data["snis_vs_rollout"]:
        key = (c["length"], c["batch"])
        snis, rollout = index[("dpf-snis", *key)], index[("hnn-rollout", *key)]
        rows.append(
            [str(c["length"]), str(c["batch"]), number(snis["ms_per_trajectory"]),
             number(rollout["ms_per_trajectory"]), f"{c['ratio']:.2f}", _throughput(snis),
             _throughput(rollout)]
        )  # fmt: skip
        faster.append(c["faster"])
    header = ["length", "batch", "DPF + SNIS ms", "HNN rollout ms", "ratio",
              "DPF + SNIS throughput", "HNN rollout throughput"]  # fmt: skip
    lines += table(header, rows)
    lines += ["", f"DPF + SNIS faster in {sum(faster)} of {len(faster)} (length, batch) cells.", ""]
    return lines + frontier_lines(runs.frontier())


def verdict(runs: StudyRuns) -> str:
    """Holds when DPF + SNIS is faster at every length of the smallest batch."""
    data = runs.latency()
    if data is None:
        return "no latency benchmark finished"
    cells = data["snis_vs_rollout"]
    smallest = min(c["batch"] for c in cells)
    small = [c for c in cells if c["batch"] == smallest]
    yes = sum(bool(c["faster"]) for c in small)
    ratios = ", ".join(f"{c['ratio']:.2f} at {c['length']} rows" for c in small)
    line = (
        f"**{word(yes, len(small))}** on this CPU: DPF + SNIS / HNN rollout time at batch "
        f"{smallest}: {ratios} (the paper measured a GPU)"
    )
    at_matched = frontier_verdict(runs.frontier())
    return f"{line}; {at_matched}" if at_matched else line


CLAIM = Claim(
    title="DPF + SNIS faster than HNN rollout at small batch",
    heading="Latency per trajectory: DPF + SNIS against HNN rollout",
    verdict=verdict,
    section=section,
)
