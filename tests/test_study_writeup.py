"""results.md of a study (hamcheck.study.page): the committed write-ups are exactly what the
committed study runs give, claim by claim; the page lists its claims from one place; the paper
authors' figures come from a data file that names each one's source and ships with the
package."""

from __future__ import annotations

import re
import subprocess
import tarfile
import tomllib
from pathlib import Path

import pytest

from conftest import SRC
from hamcheck.study import published as P
from hamcheck.study import stages as S
from hamcheck.study.claims import CLAIMS
from hamcheck.study.page import write_results

ROOT = SRC.parent
#: Each arm's committed study runs: the archive its page was last written from.
STUDY_RUNS = {
    "2dof": ROOT / "docs" / "study-runs" / "cpu-2026-12-22-2dof.tar.xz",
    "3dof": ROOT / "docs" / "study-runs" / "cpu-2026-12-22-3dof.tar.xz",
}
#: The committed guidance maps (hamcheck bench guidance-map's records) by (arm, generator),
#: which the study archives predate: put where the study's guidance-map stages write them.
GUIDANCE_MAPS = {
    (arm, g): path
    for arm in STUDY_RUNS
    for g in S.GUIDANCE_MAP_GENERATORS
    if (path := ROOT / "docs" / "study-runs" / "guidance-map-2026-12-25"
        / f"{S.guidance_map_name(g)}-{arm}.json").is_file()
}  # fmt: skip
PAGES = {"2dof": ROOT / "docs" / "results.md", "3dof": ROOT / "docs" / "results-3dof.md"}
DOCS_MAPS = ROOT / "docs" / "maps"
#: What the page says of the machine that wrote it: the one line not read from the runs.
MACHINE = re.compile(
    r"Machine: (?P<processor>[^,]+), (?P<cpus>\d+) CPUs, Python (?P<python>[^;]+);"
)
FIGURE = re.compile(r"^!\[(?P<arm>\S+) (?P<run>\S+) (?P<fig>\S+)\]\(figures/(?P<file>[^)]+)\)$")


@pytest.fixture(scope="module")
def study_runs(tmp_path_factory):
    """The committed study runs, extracted: each eval's metrics.csv and the results.json that
    `hamcheck report DIR --no-figures` wrote from it (docs/reproduce.md), which the page is
    built from. That results.json is what today's code writes is checked on one run below."""
    root = tmp_path_factory.mktemp("study")
    for arm, archive in STUDY_RUNS.items():
        with tarfile.open(archive) as tar:
            folder = [m for m in tar.getmembers() if m.name.startswith(f"reproduce-cpu-{arm}/")]
            assert folder, f"{archive.name} holds no {arm} study"
            tar.extractall(root / "runs", members=folder, filter="data")
        for (a, g), path in GUIDANCE_MAPS.items():
            if a == arm:
                where = S.guidance_map_dir(root / "runs" / f"reproduce-cpu-{arm}", arm, g)
                where.mkdir(parents=True)
                (where / S.GUIDANCE_MAP_FILE).write_bytes(path.read_bytes())
    return root


def _eval_runs(root: Path) -> list[Path]:
    return sorted((root / "runs").glob("reproduce-cpu-*/*/eval/*/"))


def test_every_committed_eval_run_holds_its_results(study_runs):
    runs = _eval_runs(study_runs)
    assert len(runs) == 2 * len(S.EVAL_RUNS)
    assert all((run / "results.json").is_file() for run in runs)


@pytest.mark.slow
def test_a_committed_results_json_is_what_report_writes_from_its_metrics(study_runs, tmp_path):
    """The smallest committed run, rebuilt from its metrics.csv by today's code: the same
    results.json byte for byte (summaries, bootstrap CIs, checksums) as the committed one read
    in the current format (hamcheck.evaluate.upgrade: its format and its methods' ``sweep``
    are all that may differ), so the pages, built from the committed results.json, are what
    today's code makes of the committed rows."""
    import json
    import shutil

    from hamcheck import evaluate
    from hamcheck.evaluate.upgrade import upgrade_record

    run = min(_eval_runs(study_runs), key=lambda r: (r / "metrics.csv").stat().st_size)
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    (copy / "results.json").unlink()
    evaluate.write_json(copy / "results.json", evaluate.rebuild(copy, figures=False))
    committed = json.loads((run / "results.json").read_text())
    assert committed["format"] == 3 and "candidates" in committed["methods"][0]
    evaluate.write_json(tmp_path / "upgraded.json", upgrade_record(committed))
    assert (copy / "results.json").read_bytes() == (tmp_path / "upgraded.json").read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("arm", sorted(PAGES))
def test_the_committed_page_is_what_the_committed_runs_write(study_runs, arm, monkeypatch):
    committed = PAGES[arm].read_text(encoding="utf-8")
    # The archive leaves out the figures (docs/figures holds them): stand-ins where the page
    # shows one, so that the page's figure lines are written from the run folders too.
    figures = [m for line in committed.splitlines() if (m := FIGURE.match(line))]
    assert figures
    out = Path(f"runs/reproduce-cpu-{arm}")
    for m in figures:
        run = m["run"]
        named = {S.FRONTIER_DIR: S.frontier_dir(out, arm)} | {
            S.guidance_map_name(g): S.guidance_map_dir(out, arm, g)
            for g in S.GUIDANCE_MAP_GENERATORS
        }
        folder = named.get(run) or S.eval_dir(out, arm, run)
        (study_runs / folder / m["fig"]).write_bytes(b"")
    machine = MACHINE.search(committed).groupdict()
    monkeypatch.setattr("hamcheck.bench.timing.machine", lambda: machine)
    monkeypatch.chdir(study_runs)  # the page names its study folder as the command was given
    target = study_runs / f"pages-{arm}" / PAGES[arm].name
    target.parent.mkdir()
    write_results(Path(f"runs/reproduce-cpu-{arm}"), "cpu", [arm], target)
    written = target.read_text(encoding="utf-8")
    assert _sections(written) == _sections(committed)  # names the claim that differs
    assert target.read_bytes() == PAGES[arm].read_bytes()
    assert sorted(p.name for p in (target.parent / "figures").iterdir()) == sorted(
        m["file"] for m in figures
    )
    maps = sorted((target.parent / "maps").glob(f"{arm}-*.md"))  # the maps after the first
    assert [p.name for p in maps] == sorted(p.name for p in DOCS_MAPS.glob(f"{arm}-*.md"))
    for page in maps:
        assert page.read_bytes() == (DOCS_MAPS / page.name).read_bytes(), page.name


def _sections(page: str) -> dict[str, str]:
    """Heading -> text of each ``###`` section of a page."""
    parts = re.split(r"^(### .*)$", page, flags=re.MULTILINE)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_the_page_lists_every_claim_from_one_list(tmp_path):
    """A study with nothing run yet: one verdict line per claim, in the list's order, and one
    numbered section per claim, each saying that nothing finished."""
    target = tmp_path / "results.md"
    write_results(tmp_path / "study", "cpu", ["2dof"], target)
    text = target.read_text(encoding="utf-8")
    verdicts = text.split("### Verdicts, one line per claim\n\n")[1].split("\n\n")[0]
    titles = [re.match(r"- \*\*(.+?)\*\*: ", line)[1] for line in verdicts.splitlines()]
    assert titles == [f"{i}. {claim.title}" for i, claim in enumerate(CLAIMS, start=1)]
    assert all("finished" in line for line in verdicts.splitlines())
    numbered = re.findall(r"^### (\d)\. ", text, flags=re.MULTILINE)
    assert numbered == [str(i) for i in range(1, len(CLAIMS) + 1)]
    assert "published runs" not in text  # nothing of ours to set beside theirs


def test_a_claim_is_numbered_by_its_place_in_the_list(tmp_path, monkeypatch):
    """The claims list in another order: the verdicts and sections follow it, numbered by it."""
    from hamcheck.study import claims, page

    moved = (*CLAIMS[1:], CLAIMS[0])
    monkeypatch.setattr(claims, "CLAIMS", moved)
    monkeypatch.setattr(page, "CLAIMS", moved)
    target = tmp_path / "results.md"
    write_results(tmp_path / "study", "cpu", ["2dof"], target)
    text = target.read_text(encoding="utf-8")
    verdicts = re.findall(r"^- \*\*(\d)\. (.+?)\*\*: ", text, flags=re.MULTILINE)
    assert verdicts == [(str(i), c.title) for i, c in enumerate(moved, start=1)]
    headings = re.findall(r"^### (\d)\. (.+)$", text, flags=re.MULTILINE)
    assert headings == [(str(i), c.heading) for i, c in enumerate(moved, start=1)]
    assert claims.claim_number(CLAIMS[0]) == len(CLAIMS)


def test_every_published_figure_names_its_source():
    theirs = P.published()
    assert theirs.gpu_hours > 0 and theirs.n > 0 and theirs.lengths[0] < theirs.lengths[1]
    assert {m.arm for m in theirs.medians} == {"2dof", "3dof"}
    raw = tomllib.loads(P.PATH.read_text(encoding="utf-8"))
    for entry in (raw["training"], raw["evaluation"], *_rows(raw)):
        assert entry["source"].strip() and entry["note"].strip()
    for m in theirs.medians:
        assert set(m.unguided) == set(m.guided) == set(P.METRICS)


def _rows(raw: dict) -> list[dict]:
    return [row for policies in raw["medians"].values() for row in policies.values()]


def test_a_published_figure_without_its_source_is_refused(tmp_path, monkeypatch):
    text = P.PATH.read_text(encoding="utf-8")
    head, tail = text.split("[medians.3dof.gp]")
    cut = head + "[medians.3dof.gp]" + re.sub(r"^source = .*\n", "", tail, count=1, flags=re.M)
    assert len(cut) < len(text)
    (tmp_path / "published.toml").write_text(cut, encoding="utf-8")
    monkeypatch.setattr(P, "PATH", tmp_path / "published.toml")
    P.published.cache_clear()
    try:
        with pytest.raises(ValueError, match=r"\[medians\.3dof\.gp\] lacks source"):
            P.published()
    finally:
        P.published.cache_clear()


def test_the_published_figures_ship_with_the_package():
    """The wheel takes every file under its package folder that git does not ignore."""
    wheel = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["hatch"]["build"]
    folders = [ROOT / p for p in wheel["targets"]["wheel"]["packages"]]
    assert any(P.PATH.is_relative_to(folder) for folder in folders)
    try:
        ignored = subprocess.run(["git", "check-ignore", "-q", str(P.PATH)], cwd=ROOT).returncode
    except FileNotFoundError:
        pytest.skip("no git")
    assert ignored == 1  # 1: not ignored (128: not a git checkout)
