"""results.md of a study over several test seeds (hamcheck.study): the tables pool the seeds
and show each seed's value beside the pooled one, computed from the run's rows as an
independent numpy median; the MDR column is ratio / CI upper end; the floor row (the MuJoCo
reference) sits beside the baselines; the page says what each table pools; claim 5 reads the
quality-cost frontier where the study has one."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hamcheck.evaluate import summarize
from hamcheck.evaluate.results import COLUMNS
from hamcheck.frontier.matched import matched_error
from hamcheck.study import stages as S
from hamcheck.study.claims import guidance, latency
from hamcheck.study.claims.frontier import frontier_lines, frontier_verdict
from hamcheck.study.page import write_results
from hamcheck.study.runs import StudyRuns

METHODS = [
    {"label": "dpf+snis(M=1)", "generator": "dpf", "guidance": "snis", "role": "unguided",
     "sweep": 1, "guidance_options": {}},
    {"label": "dpf+snis", "generator": "dpf", "guidance": "snis", "role": "guided",
     "sweep": 4, "guidance_options": {"lam": 1.0, "lag": 1}},
    {"label": "hold", "generator": "hold", "guidance": "none", "role": "baseline",
     "sweep": None, "guidance_options": {}},
    {"label": "reference", "generator": "reference", "guidance": "none", "role": "reference",
     "sweep": None, "guidance_options": {}},
]  # fmt: skip
LENGTHS, N = (50, 100), 6


def _rows(seeds: list[int]) -> list[dict]:
    """Per seed a different error scale and guidance effect, so the seeds disagree."""
    rng = np.random.default_rng(0)
    rows = []
    for seed in seeds:
        scale, effect = 1e-3 * (1 + seed), 0.6 + 0.1 * seed
        for length in LENGTHS:
            base = scale * rng.lognormal(0.0, 0.5, size=N)
            values = {
                "dpf+snis(M=1)": base,
                "dpf+snis": effect * base * rng.lognormal(0.0, 0.1, size=N),
                "hold": 10 * base,
                "reference": np.zeros(N),
            }
            for m in METHODS:
                for sample, v in enumerate(values[m["label"]]):
                    rows.append({
                        "method": m["label"], "generator": m["generator"],
                        "guidance": m["guidance"], "sweep": m["sweep"], "arm": "2dof",
                        "policy": "sinusoidal", "length": length, "seen": int(length == 100),
                        "seed": seed, "sample": sample, "rmse_q": float(v),
                        "hamres_oracle_robust": float(v) / 2,
                    })  # fmt: skip
    return rows


def _study(tmp_path: Path, seeds: list[int]) -> tuple[Path, list[dict]]:
    """A study folder whose dpf-snis run pools ``seeds``."""
    out = tmp_path / "study"
    run = S.eval_dir(out, "2dof", S.DPF_SNIS)
    run.mkdir(parents=True)
    rows = _rows(seeds)
    with open(run / "metrics.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({c: "" if row.get(c) is None else row.get(c, "") for c in COLUMNS})
    record = {
        "config": {"n": N, "seed": seeds[0], "seeds": seeds, "policies": ["sinusoidal"],
                   "guidance": "snis"},
        "methods": METHODS, "lengths": list(LENGTHS), "seen_lengths": [100],
        "summary": summarize(rows, METHODS),
    }  # fmt: skip
    (run / "results.json").write_text(json.dumps(record), encoding="utf-8")
    return out, rows


def _numpy_ratio(rows: list[dict], seed: int) -> float:
    """median(guided) / median(unguided) over one seed's rows, all lengths."""

    def values(method: str) -> list[float]:
        return [r["rmse_q"] for r in rows if r["seed"] == seed and r["method"] == method]

    return float(np.median(values("dpf+snis")) / np.median(values("dpf+snis(M=1)")))


def test_each_seed_is_summarised_from_its_own_rows(tmp_path):
    out, rows = _study(tmp_path, [1, 2, 3])
    run = StudyRuns(out, "2dof").load(S.DPF_SNIS)
    per_seed = run.seed_ratios("dpf+snis", "dpf+snis(M=1)", "sinusoidal", "all", "rmse_q")
    expected = [_numpy_ratio(rows, s) for s in (1, 2, 3)]
    assert per_seed == pytest.approx(expected)
    assert len({round(v, 3) for v in per_seed}) == 3  # the seeds disagree, visibly
    at = run.seed_at("hold", "sinusoidal", 50, "rmse_q")
    for seed, value in zip((1, 2, 3), at, strict=True):
        mine = [r["rmse_q"] for r in rows if (r["seed"], r["method"], r["length"]) ==
                (seed, "hold", 50)]  # fmt: skip
        assert value == pytest.approx(float(np.median(mine)))


def test_the_claim_table_shows_the_spread_the_mdr_and_the_floor(tmp_path):
    out, rows = _study(tmp_path, [1, 2, 3])
    runs = StudyRuns(out, "2dof")
    text = "\n".join(guidance.section(runs))
    [line] = [x for x in text.splitlines() if x.startswith("| dpf | snis | paper's")]
    expected = [_numpy_ratio(rows, s) for s in (1, 2, 3)]
    assert f"; per seed {min(expected):.2f}–{max(expected):.2f} |" in line
    pooled = runs.load(S.DPF_SNIS).ratio("dpf+snis", "dpf+snis(M=1)", "sinusoidal", "all",
                                         "rmse_q")  # fmt: skip
    assert line.endswith(f"| {pooled['ratio'] / pooled['ci_high']:.2f} |")
    assert "| reference (floor: MuJoCo itself) | – | – | sinusoidal | 0; per seed 0–0 |" in text
    assert "| hold (baseline) |" in text
    assert "Median MDR over the 1 cases" in text


def test_a_one_seed_run_says_so_instead_of_a_spread(tmp_path):
    out, _ = _study(tmp_path, [1])
    text = "\n".join(guidance.section(StudyRuns(out, "2dof")))
    [line] = [x for x in text.splitlines() if x.startswith("| dpf | snis | paper's")]
    assert "; 1 seed |" in line and "per seed" not in line


def test_the_page_says_what_each_table_pools(tmp_path):
    out, _ = _study(tmp_path, [1, 2, 3])
    target = tmp_path / "docs" / "results.md"
    target.parent.mkdir()
    write_results(out, "cpu", ["2dof"], target)
    text = target.read_text(encoding="utf-8")
    assert "### What each table pools" in text
    assert f"| {S.DPF_SNIS} | 1, 2, 3 | {N} x 3 = {3 * N} | 50, 100 | sinusoidal |" in text
    assert "single test seed" not in text


def _frontier() -> dict:
    """Points of two families at two batches: SNIS cheapest within the band at M = 1."""
    points = []
    for batch, cheaper in ((1, 1.0), (64, 0.1)):
        for method, family, rmse, seconds in (
            ("dpf+snis(steps=5,M=1)", "dpf+snis", 1.2e-3, 0.05),
            ("dpf+snis(steps=20,M=8)", "dpf+snis", 1.0e-3, 0.9),
            ("dpf+snis(steps=5,M=8)", "dpf+snis", 3.0e-3, 0.01),  # outside the band
            ("hnn-rollout(leapfrog)", "hnn-rollout", 1.1e-3, 0.004),
        ):
            settings = {"steps": 5, "candidates": 1} if "snis" in method else {}
            points.append({
                "method": method, "family": family, "batch": batch, "settings": settings,
                "rmse_q": rmse, "hamres_oracle_robust": rmse * 10,
                "seconds_per_trajectory": seconds * (1 if family == "dpf+snis" else cheaper),
                "fraction_of_matmul": 0.25,
            })  # fmt: skip
    return {"policy": "sinusoidal", "length": 100, "seeds": [1, 2, 3], "n_per_seed": 16,
            "repeat": 3, "device": "cpu", "torch_threads": 2, "batches": [1, 64],
            "points": points}  # fmt: skip


def test_claim_5_places_snis_against_the_rollout_at_matched_error():
    data = _frontier()
    lines = frontier_lines(data)
    table = [x for x in lines if x.startswith("| 1 | dpf+snis") or x.startswith("| 64 | dpf+snis")]
    # Independently: the band is 1.5x the lowest RMSE_q (1.0e-3); SNIS's cheapest inside it
    # is steps=5, M=1 at 0.05 s.
    assert all("dpf+snis(steps=5,M=1) | 0.05 | 0.0012 | 0.012 | 25 % |" in x for x in table)
    assert len(table) == 2
    verdict = frontier_verdict(data)
    assert f"batch 1: DPF + SNIS 0.05 s/trajectory (dpf+snis(steps=5,M=1)), HNN rollout " \
           f"0.004 s/trajectory (hnn-rollout(leapfrog)), DPF + SNIS {0.05 / 0.004:.3g}x" in verdict  # fmt: skip
    assert f"DPF + SNIS {0.05 / 0.0004:.3g}x the rollout's time" in verdict
    assert frontier_lines({**data, "matched": matched_error(data["points"])}) == lines
    assert frontier_verdict(None) == ""


def test_claim_5_shows_the_frontier_and_its_figure(tmp_path):
    out = tmp_path / "study"
    folder = S.frontier_dir(out, "2dof")
    folder.mkdir(parents=True)
    (folder / S.FRONTIER_FILE).write_text(json.dumps(_frontier()), encoding="utf-8")
    (folder / "frontier-2dof.png").write_bytes(b"png")
    runs = StudyRuns(out, "2dof")
    assert "#### Quality against cost at matched error" in latency.section(runs)
    target = tmp_path / "docs" / "results.md"
    target.parent.mkdir()
    write_results(out, "cpu", ["2dof"], target)
    text = target.read_text(encoding="utf-8")
    assert "![2dof frontier frontier-2dof.png](figures/2dof-frontier-frontier-2dof.png)" in text
    assert (target.parent / "figures" / "2dof-frontier-frontier-2dof.png").read_bytes() == b"png"
