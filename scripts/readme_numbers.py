"""The README's generated blocks, each between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``:
every number the README quotes from a run, computed from the recorded data, never typed.

- ``sample``: an excerpt (the header and the first sinusoidal group) of what ``hamcheck report``
  prints for a committed study run (the 2dof study's ``dpf-snis-lag``: the first command's
  SNIS settings), run here on the run folder extracted from its archive;
- ``results``: per arm, the shipped generators against the reference rows (sinusoidal torques,
  the lengths every listed run has, the study's test seeds pooled, with the range of the
  per-seed medians: the study's own summary definitions), the guidance verdict (claim 1's
  runs, as docs/results.md counts them, and the committed guidance map), the paper authors'
  published NMSE_q (``hamcheck/study/published.toml``) beside ours in their definition, and
  the machine and dates the runs record.

Sources: ``docs/study-runs/cpu-2026-12-22-ARM.tar.xz`` (extracted into a temporary folder)
and ``docs/study-runs/guidance-map-2026-12-25/guidance-map-ARM.json``.
``tests/test_readme.py`` holds README.md to what this script writes, so a change of the table
format, of a summary definition or of the committed runs is one command:

    python scripts/readme_numbers.py            # exit 1 and a diff if README.md is stale
    python scripts/readme_numbers.py --write    # rewrite the blocks in README.md
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
RUNS = ROOT / "docs" / "study-runs"
ARMS = ("2dof", "3dof")
ARCHIVES = {arm: RUNS / f"cpu-2026-12-22-{arm}.tar.xz" for arm in ARMS}
MAPS = {arm: RUNS / "guidance-map-2026-12-25" / f"guidance-map-{arm}.json" for arm in ARMS}
POLICY = "sinusoidal"
#: The run whose ``hamcheck report`` table the README samples.
SAMPLE = ("2dof", "dpf-snis-lag")
#: (README row, eval run, method: a role of the run's generator or a reference method's label).
#: The first row's run is the table's: its test set is the one the other rows are checked against.
ROWS = (
    ("DPF", "dpf-snis-lag", "unguided"),
    ("Transformer", "transformer-snis", "unguided"),
    ("HNN rollout", "dpf-snis", "hnn-rollout"),  # the only run with it (lengths up to 1000)
    ("hold", "dpf-snis-lag", "hold"),
    ("constant velocity", "dpf-snis-lag", "constant-velocity"),
    ("reference (the MuJoCo test set)", "dpf-snis-lag", "reference"),
)
#: The run whose lengths match the paper authors' (50-1000): NMSE_q in their definition.
AUTHORS_RUN = "dpf-snis"
#: A run's test set, told by what it does not change: the held initial state's errors.
FINGERPRINT = ("hold", ("rmse_q", "rmse_p"))
COLUMNS = (
    ("NMSE_q", "nmse_q"),
    ("RMSE_q (rad)", "rmse_q"),
    ("HamRes (oracle)", "hamres_oracle_robust"),
)
#: Claim 1's energies that the verdict line names, as the README words them.
ENERGIES = {"paper's (λ = 1, lag 1)": "the paper's energy", "lagged (λ = 1e4 for SNIS, lag 100)":
            "the lagged one (eval's SNIS default)"}  # fmt: skip
PAGES = {"2dof": "docs/results.md", "3dof": "docs/results-3dof.md"}


def num(x: float) -> str:
    """Two significant digits, a short exponent: ``4.4e-4``, ``0.021``, ``3.9``, ``0``."""
    if x == 0:
        return "0"
    text = f"{x:.2g}"
    return re.sub(r"e([+-])0*(\d)", lambda m: f"e{'' if m[1] == '+' else '-'}{m[2]}", text)


def extract(tmp: Path) -> dict[str, Path]:
    """Each arm's study folder, extracted from its archive into ``tmp``."""
    out = {}
    for arm, archive in ARCHIVES.items():
        with tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
        out[arm] = tmp / f"reproduce-cpu-{arm}"
    return out


def start_sample(study: Path, tmp: Path) -> subprocess.Popen:
    """Start ``hamcheck report`` on a copy of the sampled run (it rewrites results.json)."""
    arm, name = SAMPLE
    from hamcheck.study import stages as S

    run = tmp / "sample" / name
    shutil.copytree(S.eval_dir(study, arm, name), run)
    # This checkout's hamcheck, with its built-ins only: an installed metric plugin would add
    # its columns to the table (tests/conftest.py runs the suite so too).
    path = os.pathsep.join(filter(None, [str(ROOT / "src"), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": path, "HAMCHECK_DISABLE_PLUGINS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "hamcheck", "report", str(run), "--no-figures"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def sample_block(report: subprocess.Popen) -> list[str]:
    """What the report printed: its header and its first sinusoidal group."""
    arm, name = SAMPLE
    stdout, stderr = report.communicate()
    if report.returncode != 0:
        raise RuntimeError(f"hamcheck report failed ({report.returncode}):\n{stderr}")
    blocks = stdout.strip("\n").split("\n\n")
    group = next(b for b in blocks[1:] if b.startswith(f"{POLICY},"))
    shown = f"runs/reproduce-cpu-{arm}/{arm}/eval/{name}"
    return [
        "```console",
        f"$ mkdir -p runs && tar xJf docs/study-runs/{ARCHIVES[arm].name} -C runs",
        f"$ hamcheck report {shown} --no-figures",
        blocks[0],
        "",
        group,
        "… (the run's other groups of lengths and policies)",
        "```",
    ]


def _medians(run, label: str, lengths: list[int], rows: list[dict]) -> dict[str, tuple]:
    """metric -> (pooled median, [per-seed medians]) of ``label`` under :data:`POLICY` at
    ``lengths``, by the summary hamcheck eval uses (its point values: one bootstrap resample)."""
    from hamcheck.metrics.aggregate import GroupedSummary

    summary = GroupedSummary(n_boot=1, seed=0)
    for r in rows:
        if r["method"] == label and r["policy"] == POLICY and r["length"] in lengths:
            values = {m: math.nan if r.get(m) is None else r[m] for _, m in COLUMNS}
            summary.add("pooled", values)
            summary.add(r.get("seed"), values)
    return {
        m: (
            summary.stats("pooled", m)["median"],
            [summary.stats(s, m)["median"] for s in run.seeds],
        )
        for _, m in COLUMNS
    }


def _cell(pooled: float, seeds: list[float]) -> str:
    return f"{num(pooled)} ({num(min(seeds))}–{num(max(seeds))})"


def _finished(study: Path, arm: str, names: set[str]) -> set[str]:
    """The days the eval runs ``names`` finished on, from the study's stage markers."""
    markers = (study / ".done" / f"{arm}-eval-{name}.json" for name in names)
    return {json.loads(m.read_text(encoding="utf-8"))["finished"][:10] for m in markers}


def _guidance_line(runs, arm: str) -> str:
    """Claim 1's cases per energy (RMSE_q and oracle HamRes, CI below 1) and the guidance
    map's points where SNIS lowered RMSE_q by 20 % or more."""
    from hamcheck.study.claims.guidance import GUIDED_RUNS
    from hamcheck.study.guidance_map import report as map_report
    from hamcheck.study.guidance_map import rule as R
    from hamcheck.study.rules import holds
    from hamcheck.study.terms import ORACLE, POLICIES

    parts = []
    for setting, words in ENERGIES.items():
        q, h = [], []
        for _, _, name, energy in GUIDED_RUNS:
            run = runs.load(name)
            if energy != setting or run is None:
                continue
            g, u = run.label("guided"), run.label("unguided")
            for policy in POLICIES:
                if (r := run.ratio(g, u, policy, "all", "rmse_q")) is not None:
                    q.append(r)
                    h.append(run.ratio(g, u, policy, "all", ORACLE))
        ratios = [r["ratio"] for r in q]
        parts.append(
            f"{words}, RMSE_q ratio {min(ratios):.2f}–{max(ratios):.2f}, its CI below 1 in "
            f"{sum(bool(holds(r)) for r in q)} of {len(q)} cases, oracle HamRes's in "
            f"{sum(bool(holds(r)) for r in h)} of {len(h)}"
        )
    record = json.loads(MAPS[arm].read_text(encoding="utf-8"))
    chosen = R.select(record["points"], *map_report.RULE_SETTING)
    gains = sum(R.verdict(p["rmse_q"]) == R.GAINS_20 for p in chosen)
    return (
        f"**Guidance on {arm}** (guided / unguided, same noise; every generator, guidance and "
        f"policy of [claim 1]({PAGES[arm]})): {'; '.join(parts)}. Over the guidance map's "
        f"{len(record['models'])} checkpoints and {len(record['energies'])} energies SNIS lowers "
        f"RMSE_q by 20 % or more at {gains} of {len(chosen)} points."
    )


def _test_set(rows: list[dict], lengths: list[int]) -> dict[tuple, tuple]:
    """(length, seed, sample) -> :data:`FINGERPRINT` of a run's :data:`POLICY` test set."""
    method, metrics = FINGERPRINT
    return {(r["length"], r.get("seed"), r["sample"]): tuple(r[m] for m in metrics) for r in rows
            if r["method"] == method and r["policy"] == POLICY and r["length"] in lengths}  # fmt: skip


def _other_test_sets(runs, lengths: list[int], rows_of: dict[str, list]) -> list[str]:
    """A sentence per row whose run drew another test set than the table's first row's."""
    first = ROWS[0][1]
    mine = _test_set(rows_of[first], lengths)
    notes = []
    for shown, name, _ in ROWS:
        theirs = _test_set(rows_of[name], lengths)
        seeds = sorted({k[1] for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k)})
        if seeds:
            notes.append(
                f"On {runs.arm} the {shown} row's run (lengths up to "
                f"{max(runs.load(name).data['lengths'])}) drew another test set than the others' "
                f"(up to {max(runs.load(first).data['lengths'])}) on test seed "
                f"{', '.join(map(str, seeds))}."
            )
    return notes


def arm_table(runs, lengths: list[int]) -> tuple[list[str], list[str]]:
    """One arm's table (:data:`ROWS` by :data:`COLUMNS`, pooled and per seed), and a note per
    row whose test set is not the first row's."""
    from hamcheck.evaluate import read_metrics

    used = {run for _, run, _ in ROWS}
    rows_of = {n: read_metrics(runs.load(n).path.parent / "metrics.csv") for n in used}
    table = [f"| {runs.arm}, {POLICY} torques | " + " | ".join(c for c, _ in COLUMNS) + " |",
             "|---" * (len(COLUMNS) + 1) + "|"]  # fmt: skip
    for shown, name, method in ROWS:
        run = runs.load(name)
        label = run.label(method) if method in ("guided", "unguided") else method
        cells = _medians(run, label, lengths, rows_of[name])
        table.append(f"| {shown} | " + " | ".join(_cell(*cells[m]) for _, m in COLUMNS) + " |")
    return table, _other_test_sets(runs, lengths, rows_of)


def results_block(studies: dict[str, Path]) -> list[str]:
    """Both arms' tables and guidance lines, the paper's figures, and where they come from."""
    from hamcheck.study import published as P
    from hamcheck.study.runs import StudyRuns

    runs = {arm: StudyRuns(studies[arm], arm) for arm in ARMS}
    used = {run for _, run, _ in ROWS}
    base = {arm: r.load(AUTHORS_RUN) for arm, r in runs.items()}
    lengths = sorted(set.intersection(*(set(r.load(n).data["lengths"]) for r in runs.values()
                                        for n in used)))  # fmt: skip
    every = [r.load(n) for r in runs.values() for n in used | {AUTHORS_RUN}]
    seeds, ns = {tuple(run.seeds) for run in every}, {run.n for run in every}
    assert len(seeds) == 1 and len(ns) == 1, "the arms' studies differ in test seeds or n"
    lines, notes = [], []
    for arm in ARMS:
        table, other = arm_table(runs[arm], lengths)
        lines += [*table, "", _guidance_line(runs[arm], arm), ""]
        notes += other
    described = (
        f"The tables: {POLICY} torques, lengths {', '.join(map(str, lengths))}, test seeds "
        f"{', '.join(map(str, seeds.pop()))} ({ns.pop()} trajectories per seed and length); the "
        "median over the pooled trajectories, in brackets the range of the per-seed medians."
    )
    described = " ".join([described, *notes])
    theirs, ours = [], []
    for arm in ARMS:
        t = next(m for m in P.published().medians if m.arm == arm and m.policy == POLICY)
        theirs.append(f"{t.unguided['nmse_q']:g} → {t.guided['nmse_q']:g} ({arm})")
        b = base[arm]
        ours.append(num(b.median(b.label("unguided"), POLICY, "all", "nmse_q_authors")))
    low, high = P.published().lengths
    first, last = (
        {b.data["lengths"][0] for b in base.values()},
        {b.data["lengths"][-1] for b in base.values()},
    )
    paper = (
        f"The paper authors' DPF publishes NMSE_q unguided → guided {' and '.join(theirs)} in "
        f"their definition (over the generated trajectory's variance, lengths {low}–{high}); in "
        f"that definition ours scores {' and '.join(ours)} unguided over lengths "
        f"{min(first)}–{max(last)}."
    )
    machines = {json.dumps(run.data["machine"], sort_keys=True) for run in every}
    assert len(machines) == 1, "the arms' studies ran on different machines: say so per arm"
    machine = base[ARMS[0]].data["machine"]
    days = ", ".join(sorted(set().union(*(_finished(studies[a], a, used) for a in ARMS))))
    maps = ", ".join(
        sorted({json.loads(MAPS[arm].read_text(encoding="utf-8"))["date"] for arm in ARMS})
    )
    archives = ", ".join(f"`docs/study-runs/{ARCHIVES[arm].name}`" for arm in ARMS)
    where = (
        f"Measured on the {machine['cpus']}-core {machine['processor']} CPU machine (Python "
        f"{machine['python']}): the study's runs finished {days} ({archives}), the guidance "
        f"maps {maps} (`docs/study-runs/{MAPS[ARMS[0]].parent.name}/`)."
    )
    return [*lines, f"{described} {paper} {where}"]


def blocks() -> dict[str, list[str]]:
    """Every generated block's lines, by marker name (the report runs beside the tables)."""
    with tempfile.TemporaryDirectory() as tmp:
        studies = extract(Path(tmp))
        report = start_sample(studies[SAMPLE[0]], Path(tmp))
        try:
            results = results_block(studies)
        except BaseException:
            report.kill()
            report.communicate()
            raise
        return {"sample": sample_block(report), "results": results}


def render(text: str, generated: dict[str, list[str]]) -> str:
    """``text`` with each marked block replaced by its generated lines."""
    for name, lines in generated.items():
        pattern = re.compile(
            rf"(<!-- {re.escape(name)}:begin -->\n).*?(<!-- {re.escape(name)}:end -->)", re.S
        )
        if not pattern.search(text):
            raise SystemExit(
                f"README.md has no <!-- {name}:begin --> ... <!-- {name}:end --> block"
            )
        body = "\n".join(lines) + "\n"
        text = pattern.sub(lambda m, body=body: m[1] + body + m[2], text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="rewrite README.md's blocks")
    args = parser.parse_args(argv)
    current = README.read_text(encoding="utf-8")
    expected = render(current, blocks())
    if args.write:
        if expected != current:
            README.write_text(expected, encoding="utf-8")
        print(f"README.md: {'rewritten' if expected != current else 'already current'}")
        return 0
    if expected == current:
        print("README.md: current")
        return 0
    diff = difflib.unified_diff(current.splitlines(), expected.splitlines(), "README.md",
                                "what scripts/readme_numbers.py writes", lineterm="")  # fmt: skip
    print("\n".join(diff))
    return 1


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))  # this checkout's hamcheck, as the report's process
    sys.exit(main())
