"""The points of a guidance map, read back from its folder: one per (model, energy, setting,
guided method, policy, length), each with the unguided NMSE_q it starts from, the guided /
unguided ratios of RMSE_q, RMSE_p and oracle HamRes with their 95 % CIs, MDRs and per-seed
values, and the candidates' ranking under that energy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hamcheck.study.guidance_map.grid import Cell
from hamcheck.study.power import mdr
from hamcheck.study.runs import Run

#: The ratios of each point: (metric column, short name).
RATIOS = (("rmse_q", "rmse_q"), ("rmse_p", "rmse_p"), ("hamres_oracle_robust", "hamres_oracle"))


def guided_methods(run: Run) -> list[tuple[str, int | None]]:
    """(label, M) of the run's guided methods: SNIS's sweep points above M = 1, else the one
    guided method."""
    out = [(m["label"], m.get("sweep")) for m in run.data["methods"] if m["role"] == "sweep"]
    return out or [(run.label("guided"), None)]


def points(out: Path, cells: list[Cell]) -> list[dict[str, Any]]:
    """Every point of the finished runs among ``cells`` in ``out``, in grid order."""
    rankings = _rankings(out)
    result = []
    for cell in cells:
        path = Path(out) / "runs" / cell.name / "results.json"
        if not path.is_file():
            continue
        run = Run(path)
        unguided = run.label("unguided")
        for label, m in guided_methods(run):
            for policy in run.data["config"]["policies"]:
                for length in run.data["lengths"]:
                    point = {
                        "model": cell.model.label, "generator": cell.model.generator,
                        "step": cell.model.step, "energy": cell.energy.label,
                        "setting": cell.setting.name, "method": label, "m": m,
                        "policy": policy, "length": length, "seeds": run.seeds,
                        "n": run.n * len(run.seeds),
                        "unguided_nmse_q": run.at(unguided, policy, length, "nmse_q"),
                        "unguided_nmse_q_per_seed": run.seed_at(unguided, policy, length, "nmse_q"),
                    }  # fmt: skip
                    for column, short in RATIOS:
                        r = run.ratio_at(label, unguided, policy, length, column) or {}
                        point[short] = {
                            "ratio": r.get("ratio"), "ci_low": r.get("ci_low"),
                            "ci_high": r.get("ci_high"), "mdr": mdr(r or None),
                            "per_seed": run.seed_ratios_at(label, unguided, policy, length, column),
                        }  # fmt: skip
                    key = (cell.model.label, cell.energy.label, policy, length)
                    point["ranking"] = rankings.get(key)
                    result.append(point)
    return result


def _rankings(out: Path) -> dict[tuple[str, str, str, int], dict[str, Any]]:
    found = {}
    for path in sorted((Path(out) / "ranking").glob("*.json")):
        record = json.loads(path.read_text(encoding="utf-8"))
        for row in record["rows"]:
            key = (record["model"], row["energy"], row["policy"], row["length"])
            found[key] = {
                k: row[k] for k in ("within", "spread", "within_per_seed", "spread_per_seed")
            }
    return found
