"""``hamcheck eval`` / ``hamcheck report`` end to end in subprocesses, with the example plugin
pip-installed (offline, no build isolation) into a temporary target on PYTHONPATH."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import SRC, run_hamcheck
from eval_helpers import EXAMPLE

PLUGIN = "quadratic-extrapolation"
LAG_ZERO = ["--energy", "pinocchio", "--guidance-option", "lag=0"]


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """PYTHONPATH with the example plugin installed by pip into a temporary target."""
    root = tmp_path_factory.mktemp("plugin")
    source = root / "src"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    target = root / "target"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--disable-pip-version-check",
            "--quiet",
            "--target",
            str(target),
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PIP_NO_INPUT": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    return {"PYTHONPATH": os.pathsep.join([str(SRC), str(target)]), "HAMCHECK_DISABLE_PLUGINS": ""}


@pytest.fixture(scope="module")
def plugin_run(plugin_env, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "results"
    proc = run_hamcheck("eval", "--generator", PLUGIN, "--guidance", "none", "--n", "4",
                        "--lengths", "100", "--out", str(out), env=plugin_env)  # fmt: skip
    return proc, out


def test_plugin_eval_end_to_end(plugin_run):
    proc, out = plugin_run
    assert proc.returncode == 0, proc.stderr
    assert "quadratic-extrapolation+none" in proc.stdout
    for policy in ("sinusoidal", "gp", "spline", "zero"):
        assert f"{policy}, seen lengths 100" in proc.stdout
        assert (out / f"boxplots-{policy}.png").stat().st_size > 10_000
        assert (out / f"trajectories-{policy}.png").is_file()
    results = json.loads((out / "results.json").read_text())
    assert results["n_rows"] == 4 * 4 * 4  # the plugin, hold, constant-velocity, reference
    assert results["plugins"][f"generators:{PLUGIN}"] == "hamcheck-plugin-example==0.2.0"
    assert "generate+score" in proc.stderr  # progress bars go to stderr


def test_reference_baselines_are_on_by_default(plugin_run):
    proc, out = plugin_run
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["baselines"] == ["hold", "constant-velocity", "reference"]
    roles = {m["label"]: m["role"] for m in results["methods"]}
    assert roles == {f"{PLUGIN}+none": "guided", "hold": "baseline",
                     "constant-velocity": "baseline", "reference": "reference"}  # fmt: skip
    assert results["causal"] == {PLUGIN: True, "hold": True, "constant-velocity": True,
                                 "reference": True}  # fmt: skip
    table = proc.stdout.splitlines()
    for label in ("hold", "constant-velocity", "reference"):
        assert sum(line.split()[:1] == [label] for line in table) == 4  # one row per policy
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    methods = [row["method"] for row in rows]
    assert methods.count("hold") == methods.count("constant-velocity") == 4 * 4
    assert methods.count("reference") == 4 * 4
    assert {row["rmse_q"] for row in rows if row["method"] == "reference"} == {"0.0"}
    with np.load(out / "samples.npz") as samples:  # the trajectory figures draw them too
        assert "hold|zero|q" in samples.files and "constant-velocity|zero|q" in samples.files
    summary = {r["method"] for r in results["summary"]["by_length_group"]}
    assert "reference" in summary


def test_plugins_lists_the_example_origin(plugin_env):
    proc = run_hamcheck("plugins", "--json", env=plugin_env)
    assert proc.returncode == 0, proc.stderr
    entries = {e["name"]: e for e in json.loads(proc.stdout)["entries"]}
    assert entries[PLUGIN]["origin"] == "hamcheck-plugin-example==0.2.0"
    table = run_hamcheck("plugins", env=plugin_env).stdout
    assert "hamcheck-plugin-example==0.2.0" in table


def test_report_rebuilds_the_table(plugin_run, plugin_env):
    proc, out = plugin_run
    before = json.loads((out / "results.json").read_text())
    (out / "boxplots-zero.png").unlink()
    rep = run_hamcheck("report", str(out), env=plugin_env)
    assert rep.returncode == 0, rep.stderr
    table = proc.stdout.rsplit("\n\nwrote ", 1)[0]
    assert rep.stdout.rsplit("\n\n", 1)[0] == table
    assert (out / "boxplots-zero.png").is_file()
    after = json.loads((out / "results.json").read_text())
    assert after["summary"] == before["summary"] and after["wall_seconds"] == before["wall_seconds"]


def test_json_output_and_no_baselines(plugin_env, tmp_path):
    proc = run_hamcheck("eval", "--generator", PLUGIN, "--n", "2", "--lengths", "30",
                        "--policies", "zero", "--out", str(tmp_path / "o"), "--no-figures",
                        "--quiet", "--json", "--baselines", "none", env=plugin_env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["n_rows"] == 2 and data["summary"]["by_length"]
    assert [m["label"] for m in data["methods"]] == [f"{PLUGIN}+none"]
    assert data["config"]["baselines"] == []
    assert proc.stderr == ""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--generator", "quadratic-extrapolaton"], "did you mean 'quadratic-extrapolation'?"),
        (["--generator", PLUGIN, "--guidance", "snsi"], "unknown guidance 'snsi'"),
        (["--generator", PLUGIN, "--policies", "sinusoidl"], "did you mean 'sinusoidal'?"),
        (["--generator", PLUGIN, "--n", "0"], "--n must be a positive"),
        (["--generator", PLUGIN, "--lengths", "10,x"], "--lengths must be integers"),
        (["--generator", PLUGIN, "--checkpoint", "missing.pt"], "no such file"),
        (["--generator", PLUGIN, "--option", "colour=red"], "no option(s) colour"),
        (
            ["--generator", PLUGIN, "--baselines", "hold,constant-velocty"],
            "unknown baseline 'constant-velocty' in --baselines; did you mean 'constant-velocity'?",
        ),
        (["--generator", PLUGIN, "--guidance", "snis", *LAG_ZERO], "energy lag must be"),
        (["--generator", PLUGIN, "--guidance", "snis", *LAG_ZERO[:2], "--lag", "0"], "energy lag"),
        (["--generator", PLUGIN, "--guidance", "none", "--lag", "5"], "takes no --lag"),
        (
            ["--generator", PLUGIN, "--guidance", "none", "--energy-form", "momentum"],
            "takes no --energy-form",
        ),
        (
            ["--generator", PLUGIN, "--guidance", "snis", "--energy-form", "speed"],
            "Invalid value for '--energy-form'",
        ),
    ],
)
def test_bad_input_one_line_exit_2(plugin_env, tmp_path, args, message):
    out = tmp_path / "out"
    proc = run_hamcheck("eval", *args, "--out", str(out), env=plugin_env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), proc.stderr
    assert message in lines[0]
    assert not out.exists()  # nothing half-written


def test_unwritable_out_and_bad_report_dir(plugin_env, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = run_hamcheck(
        "eval", "--generator", PLUGIN, "--out", str(blocker / "sub"), env=plugin_env
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "not writable" in proc.stderr
    proc = run_hamcheck("report", str(tmp_path / "nothing"))
    assert proc.returncode == 2 and "no such run directory" in proc.stderr


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """These tests pin down the pipeline itself, whatever checkpoints ship."""
