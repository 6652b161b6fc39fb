"""Inputs and requests too large for the machine are refused before any work, in one line.

An HDF5 file's datasets are checked against the bytes the file stores (a chunk never written
reads as the fill value: a few kB can declare terabytes) and what is to be read against the
free memory; simulate, eval and train refuse, with their estimate, a run whose estimated peak
memory exceeds the free memory, unless --no-memory-check; a MemoryError anywhere is one line,
not a traceback; an integer state array is read as float64 with one warning line, in every
reader."""

from __future__ import annotations

import shutil
import time
import types
import warnings

import h5py
import numpy as np
import pytest

from conftest import run_main, with_integer_array
from hamcheck.data import load, memory
from hamcheck.data.io import IntegerArrayWarning
from hamcheck.errors import InputError

EVAL = ["eval", "--generator", "hold", "--energy", "pinocchio", "--policies", "zero",
        "--baselines", "none", "--quiet", "--no-figures"]  # fmt: skip
GB = 10**9


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """eval finds no shipped checkpoint: the runs here do not change with the assets."""


@pytest.fixture
def free(monkeypatch):
    """``free(n)``: the machine has n bytes free, for every check (psutil's answer)."""

    def set_free(n: int) -> None:
        try:
            import psutil
        except ImportError:
            monkeypatch.setattr(memory, "free_memory", lambda: n)
            return
        monkeypatch.setattr(psutil, "virtual_memory", lambda: types.SimpleNamespace(available=n))

    return set_free


def _one_error(code: int, err: str) -> str:
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), err
    return lines[0]


def _sparse(path, n):
    """A hamcheck-looking dataset file whose arrays declare (n, 100000, 2), chunked, never
    written: some kB on disk."""
    with h5py.File(path, "w") as f:
        f.attrs.update(format="hamcheck-trajectories", format_version=1, dt=0.01, meta_json="{}")
        for name in ("q", "p", "tau"):
            f.create_dataset(name, shape=(n, 100_000, 2), dtype="f8", chunks=(1, 1000, 2),
                             compression="gzip")  # fmt: skip
    return path


@pytest.mark.parametrize("n", [2000, 100_000])
@pytest.mark.parametrize("command", ["score", "train", "eval"])
def test_a_sparse_file_declaring_gigabytes_is_one_line(capsys, tmp_path, n, command):
    path = _sparse(tmp_path / "sparse.h5", n)
    assert path.stat().st_size < 200_000
    if command == "score":
        args = ["score", path, "--arm", "2dof", "--quiet"]
    elif command == "train":
        args = ["train", "hnn", "--data", path, "--out", tmp_path / "h.pt", "--no-progress"]
    else:
        args = [*EVAL, "--arm", "2dof", "--n", "2", "--lengths", "5", "--test-set", path]
        args += ["--out", tmp_path / "o"]
    start = time.perf_counter()
    code, _, err = run_main(capsys, *args)
    line = _one_error(code, err)
    assert time.perf_counter() - start < 10
    assert f"dataset 'p' declares shape ({n}, 100000, 2)" in line
    assert "but stores 0 bytes" in line
    assert not (tmp_path / "h.pt").exists() and not (tmp_path / "o").exists()


def test_a_file_with_some_chunks_unwritten_is_refused(tmp_path, data_file):
    path = tmp_path / "holes.h5"
    shutil.copyfile(data_file, path)
    with h5py.File(path, "r+") as f:
        q = f["q"][...]
        del f["q"]
        ds = f.create_dataset("q", shape=q.shape, dtype="f8", chunks=(1, *q.shape[1:]))
        ds[:2] = q[:2]  # four of six trajectories never written
    with pytest.raises(InputError, match=r"dataset 'q' declares .* \(2 of 6 chunks written\)"):
        load(path)


def test_reading_more_than_the_free_memory_is_refused(tmp_path, data_file, free):
    free(1000)
    with pytest.raises(InputError, match=r"reading it needs about .* but 1 kB is free"):
        load(data_file)
    with memory.checks(False):  # --no-memory-check
        assert load(data_file).n == 6


def test_score_refuses_an_npz_beyond_memory_by_what_it_unpacks_to(capsys, tmp_path, free):
    path = tmp_path / "t.npz"
    q = np.zeros((2, 20, 2))
    np.savez_compressed(path, q=q, p=q, tau=q, dt=0.01)
    free(1000)
    code, _, err = run_main(capsys, "score", path, "--arm", "2dof", "--quiet")
    assert "reading it needs about" in _one_error(code, err)
    code, _, err = run_main(capsys, "score", path, "--arm", "2dof", "--quiet",
                            "--no-memory-check")  # fmt: skip
    assert code == 0, err


def test_load_reads_only_the_trajectories_and_rows_asked_for(data_file, free):
    whole = load(data_file)
    part = load(data_file, length=5, n=2)
    assert np.array_equal(part.q, whole.q[:2, :5]) and np.array_equal(part.tau, whole.tau[:2, :5])
    free(10_000)  # the meta arrays (the compiled arm) and a few rows fit, the whole file not
    with pytest.raises(InputError, match=r"q \[6, 40, 2\]"):
        load(data_file)
    assert load(data_file, length=5, n=2).n == 2


def test_simulate_refuses_a_length_beyond_memory_with_its_estimate(capsys, tmp_path, free):
    free(16 * GB)
    out = tmp_path / "d.h5"
    start = time.perf_counter()
    code, _, err = run_main(capsys, "simulate", "--length", "100000000", "--quiet", "--out", out)
    line = _one_error(code, err)
    assert time.perf_counter() - start < 10
    assert "simulate would need about 2.56 TB of memory" in line
    assert "10,000,000,000 rows × 2 dof × 8 arrays" in line
    assert "but 16 GB is free" in line and "--no-memory-check" in line
    assert not out.exists()


def test_simulate_goes_on_with_no_memory_check(capsys, tmp_path, free):
    free(1000)  # an ordinary request is refused ...
    out = tmp_path / "d.h5"
    args = ["simulate", "--n", "2", "--length", "5", "--quiet", "--out", out]
    code, _, err = run_main(capsys, *args)
    assert "simulate would need about 2.56 kB" in _one_error(code, err)
    assert not out.exists()
    code, _, err = run_main(capsys, *args, "--no-memory-check")  # ... and goes on when asked
    assert code == 0, err
    with memory.checks(False):  # the 1 kB still stands
        assert load(out).n == 2


def test_eval_refuses_n_beyond_memory_with_its_estimate(capsys, tmp_path, free):
    free(4 * GB)  # one test set of 100000 x 500 rows of 2 dof: 0.8 GB an array
    out = tmp_path / "o"
    start = time.perf_counter()
    code, _, err = run_main(capsys, *EVAL, "--n", "100000", "--out", out)
    line = _one_error(code, err)
    assert time.perf_counter() - start < 20
    assert "eval would need about 10.4 GB" in line and "but 4 GB is free" in line
    assert "50,000,000 rows × 2 dof × 5 arrays" in line
    assert not out.exists()


def test_eval_goes_on_with_no_memory_check(capsys, tmp_path, free):
    free(1000)
    out = tmp_path / "o"
    args = [*EVAL, "--n", "2", "--lengths", "5,10", "--out", out]
    code, _, err = run_main(capsys, *args)
    assert "eval would need about" in _one_error(code, err)
    code, _, err = run_main(capsys, *args, "--no-memory-check")
    assert code == 0, err
    assert (out / "metrics.csv").exists()


def test_train_refuses_data_beyond_memory_with_its_estimate(capsys, tmp_path, data_file, free):
    free(1000)
    code, _, err = run_main(capsys, "train", "hnn", "--data", data_file, "--out",
                            tmp_path / "h.pt", "--no-progress")  # fmt: skip
    line = _one_error(code, err)
    assert "train hnn would need about" in line and "240 rows × 2 dof × 13 arrays" in line
    assert not (tmp_path / "h.pt").exists()


def test_a_memory_error_inside_a_command_is_one_line(capsys, tmp_path, monkeypatch):
    import hamcheck.data.simulation

    def huge(*args, **kwargs):
        return np.empty((10**9, 10**9))  # numpy's _ArrayMemoryError, a MemoryError

    monkeypatch.setattr(hamcheck.data.simulation, "simulate", huge)
    out = tmp_path / "d.h5"
    code, _, err = run_main(capsys, "simulate", "--n", "2", "--length", "5", "--quiet",
                            "--out", out)  # fmt: skip
    line = _one_error(code, err)
    assert line.startswith("hamcheck: error: out of memory (Unable to allocate")
    assert "run where more memory is free" in line
    assert not out.exists()


def _int_q(tmp_path, data_file):
    path = with_integer_array(data_file, tmp_path / "q-int.h5", "q", 1000, np.int64)
    with h5py.File(path, "r") as f:
        return path, f["q"][...]


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("hamcheck: warning:")]


def test_load_reads_an_int64_q_as_float64_with_one_warning(tmp_path, data_file):
    path, q = _int_q(tmp_path, data_file)
    with pytest.warns(IntegerArrayWarning, match=r"q \(int64\) is an integer array, read as"):
        traj = load(path)
    assert traj.q.dtype == np.float64 and np.array_equal(traj.q, q)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegerArrayWarning)
        load(data_file)


def test_score_notes_an_int64_q_in_one_line(capsys, tmp_path, data_file):
    path, _ = _int_q(tmp_path, data_file)
    code, _, err = run_main(capsys, "score", path, "--quiet")
    assert code == 0, err
    assert _warnings(err) == [
        f"hamcheck: warning: {path}: q (int64) is an integer array, read as float64; if the "
        "values were rounded, the scores measure the rounding (save float arrays)"
    ]


def test_train_notes_an_int64_q_in_one_line(capsys, tmp_path, data_file, monkeypatch):
    import hamcheck.train.hnn_job

    seen = {}

    def stop(traj, *args, **kwargs):
        seen["dtype"] = traj.q.dtype
        raise InputError("stopped before training")

    monkeypatch.setattr(hamcheck.train.hnn_job, "train_and_report", stop)
    path, _ = _int_q(tmp_path, data_file)
    code, _, err = run_main(capsys, "train", "hnn", "--data", path, "--out", tmp_path / "h.pt",
                            "--no-progress")  # fmt: skip
    assert code == 2 and seen["dtype"] == np.float64, err
    assert _warnings(err) == [
        f"hamcheck: warning: {path}: q (int64) is an integer array, read as float64; if the "
        "values were rounded, the results measure the rounding (save float arrays)"
    ]


def test_eval_test_set_notes_an_int64_q_in_one_line(capsys, tmp_path, data_file):
    path, _ = _int_q(tmp_path, data_file)
    out = tmp_path / "o"
    code, _, err = run_main(capsys, "eval", "--generator", "hold", "--energy", "pinocchio",
                            "--baselines", "none", "--quiet", "--no-figures", "--n", "2",
                            "--lengths", "5,10", "--test-set", path, "--out", out)  # fmt: skip
    assert code == 0, err
    assert _warnings(err) == [
        f"hamcheck: warning: {path}: q (int64) is an integer array, read as float64; if the "
        "values were rounded, the results measure the rounding (save float arrays)"
    ]
