"""``hamcheck eval`` with numpy generators and no guidance needs no torch: in a subprocess
where ``import torch`` fails, the shipped HNN's columns are left out of metrics.csv and
results.json with one note line, and ``hamcheck report`` rebuilds such a run; ``--hnn none``
leaves them out on purpose, torch or not."""

from __future__ import annotations

import csv
import json

from conftest import SRC, run_hamcheck

# The columns the HNN judges, as docs/metrics.md lists them: NaN without an HNN.
HNN_COLUMNS = ("hamres", "hamres_robust", "hamres_authors")

ASSETS = SRC / "hamcheck" / "assets"
BLOCKER = """
import sys


class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _NoTorch())
"""
TINY = ("--n", "2", "--lengths", "20", "--policies", "sinusoidal", "--quiet", "--no-figures")


def _eval(tmp_path, *args, no_torch):
    env = {"HAMCHECK_ASSETS": str(ASSETS)}
    if no_torch:
        blocker = tmp_path / "blocker"
        blocker.mkdir()
        (blocker / "sitecustomize.py").write_text(BLOCKER)
        env["PYTHONPATH"] = f"{blocker}:{SRC}"
    out = tmp_path / "run"
    proc = run_hamcheck("eval", *args, *TINY, "--out", str(out), env=env)
    return proc, out


def _rows(out):
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def test_the_blocker_blocks_torch(tmp_path):
    proc, _ = _eval(tmp_path, "--generator", "dpf", no_torch=True)
    assert proc.returncode == 2, proc.stderr
    assert "torch, which is not installed" in proc.stderr


def test_hold_without_torch_leaves_the_hnn_columns_out(tmp_path):
    assert (ASSETS / "2dof" / "hnn.pt").is_file() or (ASSETS / "hnn-2dof.pt").is_file()
    proc, out = _eval(tmp_path, "--generator", "hold", "--guidance", "none", no_torch=True)
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("hamcheck: note:")]
    assert len(notes) == 1 and "torch is not installed" in notes[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert "HamRes(HNN)" not in proc.stdout
    assert "HamRes(oracle)" in proc.stdout and "constant-velocity" in proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["hamiltonians"]["hamres"] is None
    labels = [m["label"] for m in results["methods"]]
    assert labels == ["hold+none", "constant-velocity", "reference"]
    assert "reference" in proc.stdout.split()
    rows = _rows(out)
    assert len(rows) == 6
    for row in rows:  # the columns the HNN judges are left out, the oracle's are there
        assert not set(HNN_COLUMNS) & row.keys(), sorted(row)
        assert float(row["hamres_oracle_robust"]) > 0 and float(row["rmse_q"]) >= 0
    assert {row["rmse_q"] for row in rows if row["method"] == "reference"} == {"0.0"}
    summarized = {r["metric"] for r in results["summary"]["by_length"]}
    assert "hamres_oracle_robust" in summarized and not set(HNN_COLUMNS) & summarized


def test_report_rebuilds_a_run_without_the_hnn_columns(tmp_path):
    proc, out = _eval(tmp_path, "--generator", "hold", "--guidance", "none", no_torch=True)
    assert proc.returncode == 0, proc.stderr
    before = json.loads((out / "results.json").read_text())["summary"]
    report = run_hamcheck("report", str(out), "--no-figures")
    assert report.returncode == 0, report.stderr
    assert "HamRes(oracle)" in report.stdout and "HamRes(HNN)" not in report.stdout
    after = json.loads((out / "results.json").read_text())["summary"]
    assert after["by_length"] == before["by_length"]  # the same rows, nothing made up
    assert not {r["metric"] for r in after["by_length"]} & set(HNN_COLUMNS)


def test_the_hnn_columns_are_the_ones_the_judged_hamiltonian_fills():
    """Computed by the catalog with and without a judged Hamiltonian: exactly these columns
    are NaN without one, and finite with one."""
    import numpy as np

    from hamcheck import Trajectories
    from hamcheck.evaluate import results
    from hamcheck.metrics import QuadraticHamiltonian
    from hamcheck.metrics.catalog import MetricInputs, compute

    rng = np.random.default_rng(0)
    q, p = rng.normal(size=(2, 3, 30, 2))
    traj = Trajectories(q, p, np.zeros_like(q), 0.01)
    ref = Trajectories(q + 0.1, p - 0.1, np.zeros_like(q), 0.01)
    h = QuadraticHamiltonian(np.eye(2), np.diag([2.0, 3.0]))
    ones = np.ones(2)
    judged = compute(MetricInputs(traj, ref, h, h, ones, ones), "eval")
    bare = compute(MetricInputs(traj, ref, h, None, ones, ones), "eval")
    assert all(np.isfinite(v).all() for v in judged.values())
    nan_without = {k for k, v in bare.items() if np.isnan(v).all()}
    assert nan_without == set(HNN_COLUMNS) == set(results.HNN_COLUMNS)


def test_hnn_none_leaves_the_judge_out_on_purpose(tmp_path):
    proc, out = _eval(tmp_path, "--generator", "constant-velocity", "--hnn", "none", no_torch=False)
    assert proc.returncode == 0, proc.stderr
    assert "hamcheck: note:" not in proc.stderr
    assert "HamRes(HNN)" not in proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["hamiltonians"]["hamres"] is None
    assert "hnn-rollout" not in [m["label"] for m in results["methods"]]
    assert not set(HNN_COLUMNS) & _rows(out)[0].keys()


def test_hnn_none_refuses_the_hnn_rollout_generator(tmp_path):
    proc, out = _eval(tmp_path, "--generator", "hnn-rollout", "--hnn", "none", no_torch=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "--hnn none" in proc.stderr
    assert not out.exists()


def test_the_dask_launcher_without_torch_says_it_once(tmp_path):
    launch = ("--launcher", "dask", "--shards", "1", "--workers", "1")
    proc, out = _eval(tmp_path, "--generator", "hold", *launch, no_torch=True)
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if line.startswith("hamcheck: note:")]
    assert len(notes) == 1 and "torch is not installed" in notes[0], proc.stderr
    assert "HamRes(HNN)" not in proc.stdout and "HamRes(oracle)" in proc.stdout
    assert json.loads((out / "results.json").read_text())["hamiltonians"]["hamres"] is None
    assert not set(HNN_COLUMNS) & _rows(out)[0].keys()  # the merged file as the shards'


def test_the_table_keeps_a_column_any_method_has_a_value_for():
    from hamcheck.report.table import format_table

    def row(method, metric, median):
        return {"method": method, "policy": "gp", "length_group": "seen", "metric": metric,
                "median": median, "p25": median, "p75": median}  # fmt: skip

    rows = [row(m, "rmse_q", 0.5) for m in ("a", "b")]
    rows += [row("a", "hamres_robust", float("nan")), row("b", "hamres_robust", 0.25)]
    results = {
        "config": {"generator": "a", "guidance": "none", "arm": "2dof", "n": 2},
        "methods": [{"label": "a", "role": "unguided"}, {"label": "b", "role": "baseline"}],
        "lengths": [20], "seen_lengths": [20],
        "summary": {"by_length_group": rows, "by_length": [], "ratios": []},
    }  # fmt: skip
    header = next(
        ln for ln in format_table(results).splitlines() if ln.strip().startswith("method")
    )
    assert header.split() == ["method", "RMSE_q", "(rad)", "HamRes(HNN)"]  # RMSE_q's units
    rows[-1]["median"] = None  # no method has a value: the column goes
    header = next(
        ln for ln in format_table(results).splitlines() if ln.strip().startswith("method")
    )
    assert header.split() == ["method", "RMSE_q", "(rad)"]
