"""``results.md`` of a ``hamcheck reproduce`` study: per arm, one verdict line per claim of
the paper, then one section per claim (:mod:`hamcheck.study.claims`), the sections beyond
the claims, the key figures; the stage table ends it. Every number is read from the study's
run folders (:mod:`hamcheck.study.runs`) or, for the paper authors' own figures, from
``published.toml`` (:mod:`hamcheck.study.published`)."""

from __future__ import annotations

import shutil
from pathlib import Path

from hamcheck.files import atomic_write_text
from hamcheck.study import authors_runs, beyond_paper
from hamcheck.study import stages as S
from hamcheck.study.cells import table
from hamcheck.study.claims import CLAIMS, claim_number
from hamcheck.study.guidance_map import report as guidance_map
from hamcheck.study.runs import StudyRuns

#: The sections after the claims', in page order.
SECTIONS = (guidance_map.section, beyond_paper.section, authors_runs.section)
FIGURES = {  # eval run -> the figures results.md shows from it
    S.DPF_SNIS: ("boxplots-sinusoidal.png", "boxplots-gp.png", "latency.png",
                 "trajectories-sinusoidal.png"),
    S.DPF_SNIS_SWEEP: ("snis-sweep.png",),
}  # fmt: skip


def verdicts_section(runs: StudyRuns) -> list[str]:
    """One line per claim, by the rules of the sections below: a ratio with a CI holds when
    its whole 95 % CI lies below 1; ratios without one are held to the stated thresholds."""
    lines = ["### Verdicts, one line per claim", ""]
    lines += [f"- **{claim_number(c)}. {c.title}**: {c.verdict(runs)}." for c in CLAIMS]
    return [*lines, ""]


def _figure_sources(runs: StudyRuns) -> list[tuple[str, Path]]:
    """(source name, file) of every key figure: the eval runs' and the frontier's."""
    from hamcheck.frontier.files import figure_name
    from hamcheck.report.figures import arm_label

    sources = [
        (name, S.eval_dir(runs.out, runs.arm, name) / fig)
        for name, figures in FIGURES.items()
        for fig in figures
    ]
    from hamcheck.study.guidance_map.figure import file_name

    frontier = S.frontier_dir(runs.out, runs.arm) / figure_name(arm_label(runs.arm))
    maps = [
        (S.guidance_map_name(g), S.guidance_map_dir(runs.out, runs.arm, g) / file_name(runs.arm, g))
        for g in S.GUIDANCE_MAP_GENERATORS
    ]
    return [*sources, (S.FRONTIER_DIR, frontier), *maps]


def _figures(runs: StudyRuns, target: Path) -> list[str]:
    """Copy the key figures next to ``target``; their Markdown lines."""
    folder = target.parent / "figures"
    lines = []
    for name, src in _figure_sources(runs):
        if not src.is_file():
            continue
        folder.mkdir(parents=True, exist_ok=True)
        dst = folder / f"{runs.arm}-{name}-{src.name}"
        shutil.copyfile(src, dst)
        lines.append(f"![{runs.arm} {name} {src.name}](figures/{dst.name})")
    return [*lines, ""] if lines else []


def pooling_section(runs: StudyRuns) -> list[str]:
    """What each table pools: per finished eval run, its test seeds, its trajectories per
    (policy, length) cell, its lengths and policies."""
    rows = []
    for name, run in runs.finished():
        seeds = run.seeds
        cell = f"{run.n} x {len(seeds)} = {run.n * len(seeds)}"
        rows.append(
            [name, ", ".join(map(str, seeds)), cell, ", ".join(map(str, run.data["lengths"])),
             ", ".join(run.data["config"]["policies"])]
        )  # fmt: skip
    if not rows:
        return []
    header = ["eval run", "test seeds", "trajectories per (policy, length) cell", "lengths",
              "policies"]  # fmt: skip
    one = [name for name, run in runs.finished() if len(run.seeds) == 1]
    note = (
        "Every table pools its run's test seeds; beside each pooled value, its range over the "
        "seeds one by one."
    )
    if one:
        note += (
            f" {len(one)} of these runs have a single test seed: their values are one test "
            "set's, marked \"1 seed\", not the model's."
        )
    return ["### What each table pools", "", *table(header, rows), "", note, ""]


def arm_part(out: Path, arm: str, target: Path) -> list[str]:
    """One arm's part: what its tables pool, its verdicts, sections and figures."""
    runs = StudyRuns(out, arm)
    lines = [f"## {arm}", "", *pooling_section(runs), *verdicts_section(runs)]
    for claim in CLAIMS:
        lines += [f"### {claim_number(claim)}. {claim.heading}", "", *claim.section(runs)]
    for section in SECTIONS:
        lines += section(runs)
    for name, text in guidance_map.map_pages(runs).items():  # beside the page, linked from it
        folder = target.parent / guidance_map.MAPS_DIR
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(folder / name, text)
    return lines + _figures(runs, target)


def stage_times(out: Path, arms: list[str]) -> list[str]:
    from hamcheck.study.reproduce import records

    recs = {k: v for k, v in records(out).items() if k.split("-", 1)[0] in arms}
    if not recs:
        return []
    ordered = sorted(recs.values(), key=lambda v: v["finished"])  # the order they ran in
    rows = [[v["stage"], f"{v['seconds'] / 60:.1f}", f"`{v['command']}`"] for v in ordered]
    total = sum(v["seconds"] for v in ordered) / 60
    return [
        "## Stages, commands and times",
        "",
        *table(["stage", "minutes", "command"], rows),
        "",
        f"Total {total:.0f} min of stage time.",
        "",
    ]


def _header(out: Path, preset: str) -> list[str]:
    from hamcheck.bench.timing import machine

    m = machine()
    lines = [
        f"# Reproduction study ({preset} preset)",
        "",
        f"Written by `hamcheck reproduce --preset {preset}` from the runs in `{out}`. "
        f"Machine: {m['processor']}, {m['cpus']} CPUs, Python {m['python']}; "
        "no GPU unless the eval configs say so. Every number is a median over test trajectories, "
        'pooled over each run\'s test seeds (per arm, "What each table pools" gives the seeds '
        "and trajectories per cell of every run), with its range over the seeds beside it in the "
        "claim tables; "
        "ratios are paired guided / unguided medians with 95 % bootstrap CIs and their minimum "
        "detectable ratio (MDR). A claim that does not hold at this scale is reported as not "
        'holding, and one whose n could not have resolved a 20 % effect as "cannot tell at '
        'this n".',
        "",
    ]
    notes = out / "NOTES.md"  # what the person running the study wants on record, verbatim
    if notes.is_file():
        lines += ["## Notes on this run", "", notes.read_text().strip(), ""]
    return lines


def write_results(out: Path, preset: str, arms: list[str], target: Path) -> None:
    """Write ``target`` from the study folder ``out`` (and copy its figures next to it)."""
    lines = _header(out, preset)
    for arm in arms:
        lines += arm_part(out, arm, target)
    lines += stage_times(out, arms)
    atomic_write_text(target, "\n".join(lines) + "\n")
