"""report.html: self-contained, true to the run's files, and working in a real browser."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from eval_helpers import Halve, NoisyOracle, ensure_registered
from hamcheck.cli.main import cli
from hamcheck.report import html as report_html

ARGS = ["eval", "--generator", "noisy-oracle", "--guidance", "halve", "--energy", "pinocchio",
        "--n", "3", "--lengths", "20,100", "--policies", "gp,sinusoidal", "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("guidance", "halve", Halve)
    out = tmp_path_factory.mktemp("html") / "run"
    result = CliRunner().invoke(cli, [*ARGS, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, json.loads((out / "results.json").read_text())


def _page(out: Path) -> str:
    return (out / "report.html").read_text(encoding="utf-8")


def _viewer(page: str) -> dict:
    found = re.search(r"<script type='application/json' id='viewer-data'>(.*?)</script>", page)
    return json.loads(found.group(1).replace("<\\/", "</"))


def test_eval_writes_a_page_that_needs_no_network(run):
    out, results = run
    page = _page(out)
    assert not re.search(r"""(src|href)\s*=\s*['"]?(https?:)?//""", page)  # nothing fetched
    images = re.findall(r"<img alt='([^']+)' src='data:image/png;base64,([^']+)'>", page)
    assert [name for name, _ in images] == results["figures"]  # every figure, embedded
    for name, data in images:
        assert base64.b64decode(data) == (out / name).read_bytes()


def test_the_page_records_where_the_run_came_from(run):
    import hamcheck.arms

    out, results = run
    page = _page(out)
    assert results["command"] == "hamcheck " + " ".join([*ARGS, "--out", str(out)])
    assert results["command"] in page
    arm = hamcheck.arms.load("2dof")
    assert results["arm"] == {"name": "2dof", "sha256": arm.sha256, "joints": arm.joint_names}
    assert arm.sha256 in page
    assert results["versions"]["numpy"] in page


def test_the_tables_carry_units_and_name_the_unguided_run(run):
    out, results = run
    page = _page(out)
    assert "<th>RMSE_q (rad)</th>" in page and "<th>RMSE_p (kg·m²/s)</th>" in page
    unguided = [m["label"] for m in results["methods"] if m["role"] == "unguided"]
    assert unguided and all(f"{label} (unguided)</td>" in page for label in unguided)
    ratio = next(r for r in results["summary"]["ratios"]
                 if r.get("length_group") == "seen" and r["metric"] == "rmse_q")  # fmt: skip
    assert f"data-v='{float(ratio['ratio'])!r}'" in page  # the sort key is the value itself


def test_the_viewer_holds_every_kept_trajectory_as_saved(run):
    out, _ = run
    viewer = _viewer(_page(out))
    with np.load(out / "samples.npz") as samples:
        for policy, d in viewer["policies"].items():
            assert d["n"] == samples[f"reference|{policy}|q"].shape[0] == 3  # the run's n
            ref = next(s for s in d["series"] if s["role"] == "reference")
            np.testing.assert_allclose(ref["q"], samples[f"reference|{policy}|q"], rtol=1e-4)
            np.testing.assert_allclose(ref["tau"], samples[f"reference|{policy}|tau"], rtol=1e-4)
            labels = [s["label"] for s in d["series"]]
            assert "hold" in labels and "constant-velocity" in labels


def test_a_long_trajectory_is_drawn_every_kth_row(tmp_path):
    rows = 1000
    t = np.linspace(0, 1, rows)[None, :, None] * np.ones((2, 1, 3))
    np.savez(tmp_path / "samples.npz", **{
        "reference|gp|q": t, "reference|gp|p": 2 * t, "reference|gp|tau": 3 * t,
        "reference|gp|dt": np.array(0.01), "m|gp|q": t + 1, "m|gp|p": t - 1})  # fmt: skip
    results = {"methods": [{"label": "m", "role": "unguided"}], "arm": {"joints": ["a", "b", "c"]}}
    d = report_html.viewer_data(tmp_path / "samples.npz", results)["policies"]["gp"]
    assert d["stride"] == 4 and d["dt"] == pytest.approx(0.04) and d["rows"] == rows
    assert d["joints"] == ["a", "b", "c"]
    assert [s["label"] for s in d["series"]] == ["MuJoCo reference", "m (unguided)"]
    np.testing.assert_allclose(d["series"][1]["q"], (t + 1)[:, ::4], rtol=1e-4)  # 5 digits


def test_no_html_and_report_rebuild(run, tmp_path):
    out, _ = run
    bare = tmp_path / "bare"
    result = CliRunner().invoke(cli, [*ARGS, "--out", str(bare), "--no-html"])
    assert result.exit_code == 0, result.output
    assert not (bare / "report.html").exists()
    result = CliRunner().invoke(cli, ["report", str(bare)])  # none asked for, none there
    assert result.exit_code == 0 and not (bare / "report.html").exists()
    result = CliRunner().invoke(cli, ["report", str(bare), "--html"])
    assert result.exit_code == 0, result.output
    assert "report.html" in result.output and (bare / "report.html").is_file()
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "report.html").write_text("stale")
    result = CliRunner().invoke(cli, ["report", str(copy)])  # one there: kept up to date
    assert result.exit_code == 0, result.output
    assert _page(copy).startswith("<!DOCTYPE html>")
    assert "hamcheck eval --generator noisy-oracle" in _page(copy)  # the command survives


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.slow
def test_the_page_works_in_headless_chromium(run, tmp_path):
    """Rendered by a real browser: no console errors, every image loads, a header click sorts,
    the viewer switches trajectories and hides a line; a screenshot is taken."""
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (apt install chromium; docs/evaluation.md)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    out, _ = run
    flags = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=flags)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto((out / "report.html").as_uri())
        loaded = page.evaluate("Array.from(document.images).map(i => i.complete && i.naturalWidth)")
        assert loaded and all(w > 0 for w in loaded)

        table = page.locator("table.sortable").first
        column = table.locator("thead th", has_text="RMSE_q")
        column.click()
        keys = table.locator("tbody tr td:nth-child(3)").evaluate_all(
            "cells => cells.map(c => c.dataset.v).filter(v => v !== '').map(Number)"
        )
        assert keys == sorted(keys) and len(keys) > 2
        column.click()
        keys = table.locator("tbody tr td:nth-child(3)").evaluate_all(
            "cells => cells.map(c => c.dataset.v).filter(v => v !== '').map(Number)"
        )
        assert keys == sorted(keys, reverse=True)

        viewer = page.locator(".viewer").first
        line = viewer.locator("path[data-label='hold']")
        before = line.get_attribute("d")
        viewer.locator("select[name=trajectory]").select_option("2")
        assert viewer.locator("svg[data-trajectory='2']").count() == 1
        assert line.get_attribute("d") != before
        viewer.locator(".legend button[data-label='hold']").click()
        assert line.count() == 0  # hidden
        viewer.locator("select[name=quantity]").select_option("p")
        assert viewer.locator("path[data-label='constant-velocity']").count() == 1
        shot = tmp_path / "report.png"
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    assert errors == []
    assert shot.stat().st_size > 10_000
