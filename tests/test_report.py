"""Figures and imports of the report layer."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from conftest import run_python
from eval_helpers import Halve, NoisyOracle, ensure_registered
from hamcheck import evaluate


def test_help_imports_nothing_heavy():
    code = (
        "import sys\n"
        "from hamcheck.cli.main import main\n"
        "for args in (['eval', '--help'], ['report', '--help']):\n"
        "    try:\n"
        "        main(args)\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = [m for m in ('torch', 'mujoco', 'pinocchio', 'matplotlib', 'jax') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert "--candidates" in proc.stdout and "RUN_DIR" in proc.stdout
    assert "HEAVY []" in proc.stdout


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    """A tiny run with figures: guided + unguided NoisyOracle, and fake latency timings."""
    ensure_registered("generators", "noisy-oracle", NoisyOracle)
    ensure_registered("guidance", "halve", Halve)
    out = tmp_path_factory.mktemp("figs")
    cfg = evaluate.EvalConfig(generator="noisy-oracle", guidance="halve", energy="pinocchio",
                              n=3, lengths=(20, 100), policies=("gp",), progress=False,
                              latency=LATENCY)  # fmt: skip
    return out, evaluate.run(evaluate.Plan(cfg), out)


LATENCY = {"benchmark": "fake", "device_name": "test",
           "rows": [{"batch": b, "ms_per_trajectory": 10 / b} for b in (1, 4, 16)]}  # fmt: skip


def test_figures_written_and_rebuilt(sweep_run):
    out, results = sweep_run
    assert results["figures"] == ["boxplots-gp.png", "latency.png", "trajectories-gp.png"]
    assert results["config"]["latency"] == LATENCY  # recorded with the run, no side file
    assert not (out / "latency.json").exists()
    for name in results["figures"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        (out / name).unlink()
    rebuilt = evaluate.rebuild(out)
    assert rebuilt["figures"] == results["figures"]
    assert all((out / name).is_file() for name in results["figures"])


def test_a_folder_written_before_keeps_its_copied_latency_file(sweep_run, tmp_path):
    """Before the config held the timings, eval copied them to DIR/latency.json: such a
    folder's report still draws them."""
    import shutil

    out = tmp_path / "old"
    shutil.copytree(sweep_run[0], out)
    for name in ("config.json", "results.json"):
        record = json.loads((out / name).read_text())
        del record["config"]["latency"]
        (out / name).write_text(json.dumps(record))
    (out / "latency.png").unlink()
    assert "latency.png" not in evaluate.rebuild(out)["figures"]
    (out / "latency.json").write_text(json.dumps(LATENCY))
    assert "latency.png" in evaluate.rebuild(out)["figures"]
    assert (out / "latency.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_snis_sweep_figure(tmp_path):
    from hamcheck.report import figures

    rows = []
    methods = [{"label": "g+none", "role": "unguided", "guidance": "none", "sweep": None}]
    for m in (1, 2, 4):
        methods.append({"label": f"g+snis(M={m})", "role": "sweep", "guidance": "snis", "sweep": m})
    for label, scale in [("g+none", 1.0)] + [(f"g+snis(M={m})", 1 / m) for m in (1, 2, 4)]:
        for i in range(4):
            rows.append({"method": label, "policy": "gp", "length": 50, "seen": 0, "sample": i,
                         "rmse_q": scale * (i + 1), "rmse_p": scale, "hamres_robust": None,
                         "hamres_oracle_robust": scale * 10})  # fmt: skip
    written = figures.write_all(tmp_path, rows, {"methods": methods, "config": {"arm": "2dof"}})
    assert "snis-sweep.png" in written and "boxplots-gp.png" in written
    assert (tmp_path / "snis-sweep.png").stat().st_size > 5000


def test_latency_series_formats():
    from hamcheck.report.figures import _latency_series

    bench = {"rows": [{"method": m, "length": t, "batch": b, "ms_per_trajectory": 1.0 * b}
                      for m in ("dpf-snis", "hnn-rollout") for t in (100, 1000) for b in (4, 1)]}  # fmt: skip
    series = _latency_series(bench)
    assert [s[0] for s in series] == ["dpf-snis (T=100)", "dpf-snis (T=1000)",
                                      "hnn-rollout (T=100)", "hnn-rollout (T=1000)"]  # fmt: skip
    assert series[0][1] == [1.0, 4.0]
    script = {"benchmark": "hnn-rollout latency", "rows": [{"batch": 1, "ms_per_trajectory": 2}]}
    assert _latency_series([script]) == [("hnn-rollout latency", [1.0], [2.0])]


def test_figures_leave_the_backend_and_pyplot_alone(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        import matplotlib
        matplotlib.use("svg")  # a notebook user's choice
        from hamcheck import evaluate
        cfg = evaluate.EvalConfig(generator="hold", n=2, lengths=(20,), policies=("zero",),
                                  baselines=("constant-velocity",), progress=False)
        results = evaluate.run(evaluate.Plan(cfg), {str(tmp_path)!r})
        print("FIGURES", results["figures"])
        print("BACKEND", matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
    """)
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert "FIGURES ['boxplots-zero.png', 'trajectories-zero.png']" in proc.stdout
    assert "BACKEND svg False" in proc.stdout


def test_the_trajectory_figure_names_its_length(tmp_path, monkeypatch):
    from hamcheck import evaluate
    from hamcheck.report import figures

    titles = {}
    real = figures.save_figure
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: titles.setdefault(
        Path(path).name, fig.get_suptitle()) and real(fig, path))  # fmt: skip
    cfg = evaluate.EvalConfig(generator="hold", n=2, lengths=(20, 30), policies=("zero",),
                              baselines=(), progress=False)  # fmt: skip
    evaluate.run(evaluate.Plan(cfg), tmp_path)
    # The longest length, in rows at the arms' Δt and as the span the time axis shows.
    assert "30 rows at Δt 0.2 ms (0–5.8 ms)" in titles["trajectories-zero.png"]
    assert "test trajectory 0 of 2," in titles["trajectories-zero.png"]


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """These tests pin down the pipeline itself, whatever checkpoints ship."""
