"""The files of ``hamcheck bench frontier``: frontier.json, frontier.csv and the figure, and
the check that ``--out`` holds none of them already."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError

#: Columns of frontier.csv: one row per point.
CSV_COLUMNS = (
    "method",
    "family",
    "generator",
    "guidance",
    "settings",
    "batch",
    "seconds_per_trajectory",
    "seconds_per_trajectory_median",
    "seconds_per_trajectory_max",
    "flops",
    "flop_per_s",
    "fraction_of_matmul",
    "rmse_q",
    "hamres_oracle_robust",
    "n",
    "source",
)
OUTPUTS = ("frontier.json", "frontier.csv")


def frontier_record(
    frontier: Any, points: list[dict], scales: dict, reference: Any
) -> dict[str, Any]:
    """frontier.json: the points with what they were measured on (test sets, scales,
    checkpoints, the matmul reference of the FLOP shares, machine and versions)."""
    from hamcheck.files import file_sha256, machine, versions
    from hamcheck.flops import FLOP_COUNTER

    return {
        "benchmark": "quality-cost frontier",
        "arm": frontier.arm.name,
        "policy": frontier.policy,
        "seeds": [s.seed for s in frontier.sets],
        "test_seeds": [s.test_seed for s in frontier.sets],
        "request_seeds": [s.request_seed for s in frontier.sets],
        "n_per_seed": frontier.n,
        "length": frontier.length,
        "batches": list(frontier.batches),
        "repeat": frontier.repeat,
        "device": frontier.device,
        "torch_threads": frontier.threads,
        "robust_scales": scales,
        "checkpoints": {
            k: {"path": str(v), "sha256": file_sha256(v)}
            for k, v in frontier.checkpoints.items()
            if v is not None
        },
        "flop_counter": FLOP_COUNTER if frontier.flops else None,
        "matmul_reference": reference,
        "machine": machine(),
        "versions": versions(),
        "points": points,
    }


def figure_name(arm_label: str) -> str:
    return f"frontier-{arm_label}.png"


def check_out(out: Path, arm_label: str, overwrite: bool) -> None:
    """Refuse an ``--out`` that holds a frontier already, unless ``overwrite``."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    there = [n for n in (*OUTPUTS, figure_name(arm_label)) if (out / n).exists()]
    if there and not overwrite:
        raise InputError(
            f"--out {out} already holds {', '.join(there)}: pass --overwrite to replace them, "
            "or choose another --out"
        )


def settings_text(settings: dict[str, Any]) -> str:
    """``{"steps": 5, "candidates": 4}`` -> ``steps=5 M=4``."""
    names = {"candidates": "M"}
    return " ".join(f"{names.get(k, k)}={v}" for k, v in settings.items())


def write(out: Path, results: dict[str, Any]) -> list[str]:
    """frontier.json, frontier.csv and the figure into ``out``; the names written."""
    from hamcheck.files import atomic_path, atomic_write_json
    from hamcheck.frontier.report import frontier_figure
    from hamcheck.report.figures import arm_label

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "frontier.json", results)
    with atomic_path(out / "frontier.csv", suffix=".csv") as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
            writer.writeheader()
            for point in results["points"]:
                row = {**point, "settings": settings_text(point["settings"])}
                writer.writerow({k: "" if row.get(k) is None else row[k] for k in CSV_COLUMNS})
    name = figure_name(arm_label(results["arm"]))
    frontier_figure(results, out / name)
    return [*OUTPUTS, name]
