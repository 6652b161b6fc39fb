"""``hamcheck eval --launcher dask``: the shards of a run on a real local Dask cluster (a
scheduler and two worker processes), merged, against the same run in one process.

The generator is the shipped DPF with SNIS guidance, so the workers load torch checkpoints
and the HNN (for the energy, HamRes and the hnn-rollout baseline) as a cluster's would.
"""

from __future__ import annotations

import json
import os

import pytest

from conftest import run_hamcheck
from eval_helpers import csv_rows, summary_without_timing
from hamcheck.errors import InputError

pytestmark = pytest.mark.slow

RUN = ["eval", "--generator", "dpf", "--guidance", "snis", "--n", "2", "--lengths", "20,30",
       "--policies", "sinusoidal,zero", "--seeds", "0,1", "--steps", "2", "--quiet"]  # fmt: skip
ONE_THREAD = {"OMP_NUM_THREADS": "1"}  # as the local cluster's workers run


def _rows(path):
    return csv_rows(path, timing=("seconds", "call_seconds"))


def _summary(folder):
    return summary_without_timing(json.loads((folder / "results.json").read_text()))


def _table(stdout):
    return [line for line in stdout.splitlines() if line.strip() and " s)" not in line]


@pytest.fixture(scope="module")
def latency(tmp_path_factory):
    """Timings for latency.png: the config carries them to the shards and the merge."""
    path = tmp_path_factory.mktemp("latency") / "latency.json"
    path.write_text(
        json.dumps({"rows": [{"batch": b, "ms_per_trajectory": 1 / b} for b in (1, 2)]})
    )
    return ["--latency", str(path)]


@pytest.fixture(scope="module")
def whole(tmp_path_factory, latency):
    out = tmp_path_factory.mktemp("whole")
    result = run_hamcheck(*RUN, *latency, "--out", str(out), env=ONE_THREAD)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


@pytest.fixture(scope="module")
def launched(tmp_path_factory, latency):
    out = tmp_path_factory.mktemp("cluster") / "run"
    result = run_hamcheck(*RUN, *latency, "--launcher", "dask", "--shards", "3", "--workers", "2",
                          "--out", str(out))  # fmt: skip
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_the_merged_cluster_run_equals_the_single_process_run(whole, launched):
    (full, full_out), (out, out_text) = whole, launched
    assert _rows(out / "metrics.csv") == _rows(full / "metrics.csv")
    assert _summary(out) == _summary(full)
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["1-of-3", "2-of-3", "3-of-3"]
    assert {p.name for p in full.glob("*.png")} == {p.name for p in out.glob("*.png")}
    assert (out / "latency.png").is_file()
    table = [line for line in _table(out_text) if not line.startswith("wrote ")]
    assert table == [line for line in _table(full_out) if not line.startswith("wrote ")]


def test_resume_runs_only_the_unfinished_shards(launched, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(launched[0], out)
    kept = {p: p.stat().st_mtime_ns for p in (out / "shards").glob("[13]-of-3/metrics.csv")}
    (out / "shards" / "2-of-3" / "results.json").unlink()  # shard 2 died before the end
    (out / "results.json").unlink()
    result = run_hamcheck(*RUN, "--launcher", "dask", "--shards", "3", "--workers", "1",
                          "--out", str(out))  # fmt: skip
    assert result.returncode == 2 and "--resume" in result.stderr, result.stderr
    result = run_hamcheck(*RUN, "--launcher", "dask", "--shards", "3", "--workers", "1",
                          "--resume", "--out", str(out))  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # shards 1 and 3 were not run again
    assert (out / "shards" / "2-of-3" / "results.json").is_file()
    assert _rows(out / "metrics.csv") == _rows(launched[0] / "metrics.csv")


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_folder(tmp_path):
    out = tmp_path / "run"
    result = run_hamcheck(*RUN, "--launcher", "dask", "--shards", "2", "--scheduler",
                          "tcp://not-an-address", "--out", str(out))  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "cannot reach a Dask scheduler" in result.stderr
    assert not out.exists()


def test_a_missing_scheduler_file_is_one_line_and_leaves_no_folder(tmp_path):
    out = tmp_path / "run"
    missing = tmp_path / "nosuchfile.json"
    result = run_hamcheck(*RUN, "--launcher", "dask", "--shards", "2", "--scheduler",
                          str(missing), "--out", str(out))  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert f"--scheduler {missing}: the scheduler file does not exist" in result.stderr
    assert not out.exists()
    result = run_hamcheck(*RUN, "--launcher", "dask", "--shards", "2", "--scheduler",
                          str(tmp_path), "--out", str(out))  # fmt: skip
    assert result.returncode == 2 and "is a directory, not a scheduler file" in result.stderr
    assert not out.exists()


def test_a_shard_that_fails_on_its_worker_is_named(tmp_path):
    from hamcheck import evaluate
    from hamcheck.evaluate import cluster

    config = evaluate.EvalConfig(generator="hnn-rollout", n=2, lengths=(20,), policies=("zero",),
                                 baselines=(), figures=False, progress=False)  # fmt: skip
    client = cluster.connect(workers=1)
    try:
        # Not Dask's MALLOC_TRIM_THRESHOLD_ (it slows torch on CPU): whatever this process has.
        here = os.environ.get("MALLOC_TRIM_THRESHOLD_")
        assert set(client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_").values()) == {here}
        results = cluster.run_sharded(config, tmp_path / "ok", 2, client=client)
        assert results["n_rows"] == 2 and len(results["merged_from"]) == 2
        # The worker's machine lacks the shipped HNN this machine found (no shared files).
        client.run(lambda: os.environ.update(HAMCHECK_ASSETS=str(tmp_path)))
        with pytest.raises(InputError, match=r"^shard 1/1: "):
            cluster.run_sharded(config, tmp_path / "bad", 1, client=client)
        assert client.status == "running"  # the caller's client stays open
    finally:
        client.close()
        client.cluster.close()
