"""A guidance map's record (``guidance-map.json``), its flat table (``guidance-map.csv``),
its figure and its Markdown write-up, built from the map's folder alone."""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import Any

from hamcheck.study.cells import number, ratio_cell, seed_spread, table, two
from hamcheck.study.guidance_map import rule as R
from hamcheck.study.guidance_map.figure import ROWS, file_name, map_figure
from hamcheck.study.guidance_map.measure import MapSpec
from hamcheck.study.guidance_map.points import points as map_points
from hamcheck.study.rules import verdict_sentence

#: The rule is stated for hamcheck eval's SNIS at the paper's M.
RULE_SETTING = ("snis", 4)
#: The folder beside results.md that holds the maps after the first, each a page of its own
#: (the first map's tables fill results.md's section; a second's would take as much again).
MAPS_DIR = "maps"


def build(spec: MapSpec, out: Path, timings: dict[str, float] | None = None,
          command: str | None = None) -> dict[str, Any]:  # fmt: skip
    """The record of the map in ``out``; writes guidance-map.json, .csv and the figure.
    ``timings``: the seconds of the steps made now, added to those an earlier call recorded
    (a map continued after an interruption keeps the time its first part took)."""
    out = Path(out)
    earlier = {}
    if (out / "guidance-map.json").is_file():
        earlier = json.loads((out / "guidance-map.json").read_text(encoding="utf-8")).get(
            "seconds", {}
        )
    accuracy = json.loads((out / "energies.json").read_text(encoding="utf-8"))["energies"]
    pts = map_points(out, spec.cells)
    for p in pts:
        p["verdict"] = R.verdict(p["rmse_q"])
    chosen = R.select(pts, *RULE_SETTING)
    rules = [R.energy_rule(chosen, e.label) for e in spec.energies]
    record: dict[str, Any] = {
        "arm": spec.arm, "seeds": list(spec.seeds), "n_per_seed": spec.n,
        "lengths": list(spec.lengths), "policies": list(spec.policies),
        "models": [_model_record(m) for m in spec.models],
        "date": time.strftime("%Y-%m-%d"),
        "energies": accuracy, "judge": str(spec.judge),
        "command": command,
        "rule_setting": {"setting": RULE_SETTING[0], "m": RULE_SETTING[1]},
        "rules": rules,
        "rule_sentences": [R.rule_sentence(r, accuracy.get(r["energy"])) for r in rules],
        "rule_summary": R.summary_sentence(chosen, spec.energies[0].label),
        "paper_regime": paper_regime(pts, spec.arm),
        "points": pts,
    }  # fmt: skip
    seconds = {**earlier, **(timings or {})}
    if seconds:
        record["seconds"] = seconds
    from hamcheck.evaluate import write_json

    write_json(out / "guidance-map.json", record)
    (out / "guidance-map.csv").write_text(flat_csv(pts), encoding="utf-8")
    generator = spec.models[0].generator
    map_figure(pts, spec.arm, out / file_name(spec.arm, generator), accuracy)
    return record


def _model_record(model: Any) -> dict[str, Any]:
    """A base model as the record gives it: its label, step, and the command and data it was
    trained with (its checkpoint's record; None where the file is gone, as on a rebuild from
    an archive)."""
    record = {"label": model.label, "generator": model.generator, "path": str(model.path),
              "step": model.step, "trained_by": None, "data": None}  # fmt: skip
    if Path(model.path).is_file():
        from hamcheck.nn.checkpoint import load_checkpoint

        config = load_checkpoint(model.path).config
        record["trained_by"] = (config.get("training", {}).get("commands") or [None])[0]
        data = config.get("data") or {}
        record["data"] = {k: data.get(k) for k in ("n", "length", "sha256")}
    return record


def paper_regime(pts: list[dict[str, Any]], arm: str) -> dict[str, Any] | None:
    """Claim 1 (guidance lowers RMSE_q) on the model nearest the paper's unguided NMSE_q (its
    DPF under sinusoidal torques, ``published.toml``)."""
    from hamcheck.study.published import published

    theirs = [m for m in published().of_arm(arm) if m.policy == "sinusoidal"]
    target = theirs[0].unguided["nmse_q"] if theirs else None
    model = None if target is None else R.nearest_model(pts, target)
    if model is None:
        return None
    mine = [p for p in pts if p["model"] == model]
    return {
        "paper_unguided_nmse_q": target,
        "model": model,
        "sentence": verdict_sentence(
            [p["rmse_q"] for p in mine], f"guidance lowers RMSE_q on {model}"
        ),
        "by_setting": {
            f"{s}" + ("" if m is None else f" M {m}"): verdict_sentence(
                [p["rmse_q"] for p in R.select(mine, s, m)], f"{title} lowers RMSE_q on {model}"
            )
            for s, m, title in ROWS
            if R.select(mine, s, m)
        },
    }


def flat_csv(pts: list[dict[str, Any]]) -> str:
    """One line per point."""
    head = ["model", "step", "energy", "setting", "m", "policy", "length", "n",
            "unguided_nmse_q", "verdict"]  # fmt: skip
    ratio_cols = [f"{k}_{x}" for k in ("rmse_q", "rmse_p", "hamres_oracle")
                  for x in ("ratio", "ci_low", "ci_high", "mdr")]  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*head, *ratio_cols, "ranking_within", "ranking_spread"])
    for p in pts:
        ranking = p.get("ranking") or {}
        w.writerow([*(p[k] for k in head),
                    *(p[k][x] for k in ("rmse_q", "rmse_p", "hamres_oracle")
                      for x in ("ratio", "ci_low", "ci_high", "mdr")),
                    ranking.get("within"), ranking.get("spread")])  # fmt: skip
    return buf.getvalue()


def section(runs: Any) -> list[str]:
    """results.md's "When guidance pays" of a study (its ``guidance-map`` stage)."""
    lines = ["### When guidance pays", ""]
    records = runs.guidance_maps()
    if not records:
        return [*lines, "The guidance map has not finished (stage guidance-map).", ""]
    first, *others = records
    lines += [*intro(first), "", *markdown(first, heading=False).splitlines()]
    for record in others:
        generator = record["models"][0]["generator"]
        page = f"{MAPS_DIR}/{map_page_name(runs.arm, generator)}"
        lines += ["", f"#### The {generator}", "", *intro(record), "", _rule_line(record), ""]
        if record.get("paper_regime"):
            lines += [_regime_line(record), ""]
        lines += [f"Its tables (unguided error, every ratio with its CI and verdict, the "
                  f"candidates' ranking, the rule per energy): [{page}]({page}).", ""]  # fmt: skip
    return lines


def map_page_name(arm: str, generator: str) -> str:
    """The file name of a map's page of its own in :data:`MAPS_DIR`."""
    from hamcheck.study.stages import guidance_map_name

    return f"{arm}-{guidance_map_name(generator)}.md"


def map_pages(runs: Any) -> dict[str, str]:
    """File name -> Markdown of each map after the first (see :data:`MAPS_DIR`)."""
    pages = {}
    for record in runs.guidance_maps()[1:]:
        generator = record["models"][0]["generator"]
        title = f"# When guidance pays: the {generator} on {runs.arm}"
        body = markdown(record, heading=False)
        pages[map_page_name(runs.arm, generator)] = "\n".join([title, "", *intro(record), "", body])
    return pages


def intro(record: dict[str, Any]) -> list[str]:
    """What the map's points are, read from its record."""
    steps = [m["step"] for m in record["models"]]
    shown = ", ".join("the final model" if s is None else f"step {s}" for s in steps)
    seconds = record.get("seconds") or {}
    took = f" The map took {sum(seconds.values()) / 60:.0f} min of step time" if seconds else ""
    took += f" ({record['date']})." if record.get("date") else "." if took else ""
    first = record["models"][0]
    trained = ""
    if first.get("trained_by"):
        data = first.get("data") or {}
        trained = (
            f" They were trained by `{first['trained_by']}` on {data.get('n')} trajectories of "
            f"{data.get('length')} rows (sha256 {str(data.get('sha256'))[:12]}…)."
        )
    seeds = ", ".join(map(str, record["seeds"]))
    per_cell = record["n_per_seed"] * len(record["seeds"])
    energies = ", ".join(
        f"{k} ({'the exact Pinocchio Hamiltonian' if v['spec'] == 'pinocchio' else '/'.join(Path(v['spec']).parts[-3:])})"
        for k, v in record["energies"].items()
    )
    return [
        f"Guidance's gain over base models of graded error and energies of graded error. Base "
        f"models: one training run's {record['models'][0]['generator']} at {shown} "
        f"(`--save-at`), so they differ only in how long they trained.{trained} Energies: "
        f"{energies}, each with its ∂H error against Pinocchio on the map's own test states. "
        f"Test seeds {seeds}, {per_cell} trajectories per (policy, length) cell; policies "
        f"{', '.join(record['policies'])}. "
        "Each ratio divides by the same model's unguided run with the same noise (SNIS at M = "
        "1; for gradient guidance, DDIM at η = 0), whose NMSE_q is the point's x. A point "
        "*gains* when its 95 % CI lies below 1 (*gains ≥ 20 %* when the ratio is at most "
        "0.8 too), *hurts* when it lies above, shows *no gain* when it holds 1 and the MDR "
        "resolves a 20 % effect, and else *cannot tell at this n*." + took,
        "",
        f"Command: `{record.get('command') or 'hamcheck bench guidance-map'}`",
    ]


def markdown(record: dict[str, Any], heading: bool = True) -> str:
    """The map as Markdown: energies, the base models' unguided error, one ratio table per
    guided method, the candidates' ranking, the rule and claim 1 in the paper's regime."""
    pts = record["points"]
    lines = [f"### {record['arm']}", ""] if heading else []
    lines += table(["energy", "∂H/∂q off", "∂H/∂p off", "trained by"],
                   [[k, f"{v['dH_dq']:.1%}", f"{v['dH_dp']:.1%}",
                     f"`{v['trained_by']}`" if v.get("trained_by") else "–"]
                    for k, v in record["energies"].items()])  # fmt: skip
    cases = [(pol, length) for pol in record["policies"] for length in record["lengths"]]
    lines += ["", "Unguided NMSE_q of each base model (SNIS's M = 1 run under the first energy; "
              "median over all seeds, and the range of the seeds' medians):", ""]  # fmt: skip
    first = record["energies"] and next(iter(record["energies"]))
    rows = []
    for model in record["models"]:
        mine = {(p["policy"], p["length"]): p for p in R.select(pts, "snis", 4)
                if p["model"] == model["label"] and p["energy"] == first}  # fmt: skip
        rows.append([model["label"]] + [
            "–" if c not in mine else
            f"{number(mine[c]['unguided_nmse_q'])}; {seed_spread(mine[c]['unguided_nmse_q_per_seed'])}"
            for c in cases
        ])  # fmt: skip
    lines += table(["model", *(f"{p}, {n} rows" for p, n in cases)], rows)
    for setting, m, title in ROWS:
        chosen = R.select(pts, setting, m)
        if not chosen:
            continue
        lines += ["", f"RMSE_q ratio guided / unguided, {title} [95 % CI]; per seed; verdict:", ""]
        rows = []
        for model in record["models"]:
            for energy in record["energies"]:
                mine = {(p["policy"], p["length"]): p for p in chosen
                        if p["model"] == model["label"] and p["energy"] == energy}  # fmt: skip
                if mine:
                    rows.append([model["label"], energy] + [_cell(mine.get(c)) for c in cases])
        lines += table(["model", "energy", *(f"{p}, {n} rows" for p, n in cases)], rows)
    lines += ["", "What SNIS needs in order to gain (4 unguided samples per request, lag 100): "
              "Spearman(energy, RMSE_q) within a request; spread of RMSE_q over the samples "
              "(std / median):", ""]  # fmt: skip
    rows = []
    for model in record["models"]:
        for energy in record["energies"]:
            mine = {(p["policy"], p["length"]): p.get("ranking") for p in R.select(pts, "snis", 4)
                    if p["model"] == model["label"] and p["energy"] == energy}  # fmt: skip
            if mine:
                rows.append([model["label"], energy] + [
                    "–" if not mine.get(c) else f"{two(mine[c]['within'])}; {two(mine[c]['spread'])}"
                    for c in cases
                ])  # fmt: skip
    lines += table(["model", "energy", *(f"{p}, {n} rows" for p, n in cases)], rows)
    lines += ["", _rule_line(record), ""]
    lines += [f"- {s}" for s in record["rule_sentences"]]
    regime = record.get("paper_regime")
    if regime:
        lines += ["", _regime_line(record), ""]
        lines += [f"- {k}: {v}" for k, v in regime["by_setting"].items()]
    return "\n".join(lines) + "\n"


def _rule_line(record: dict[str, Any]) -> str:
    return f"**Rule** (SNIS M 4, hamcheck eval's λ and lag). {record['rule_summary']}"


def _regime_line(record: dict[str, Any]) -> str:
    """Claim 1's verdict on the checkpoint nearest the paper's unguided error."""
    regime = record["paper_regime"]
    return (
        f"Claim 1 on {regime['model']}, the checkpoint nearest the paper's unguided NMSE_q "
        f"{regime['paper_unguided_nmse_q']:g}: {regime['sentence']}"
    )


def _cell(p: dict[str, Any] | None) -> str:
    if p is None:
        return "–"
    r = p["rmse_q"]
    return f"{ratio_cell(r)}; {seed_spread(r['per_seed'], two)}; {p['verdict']}"
