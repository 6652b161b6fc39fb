"""``hamcheck score`` notes integer arrays: one ``hamcheck: warning:`` line naming them, and
the scores as for the same values in float64."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import run_main, with_integer_array
from hamcheck.scoring import IntegerArrayWarning, read_trajectories


def _npz(path, dtype_q, dtype_tau):
    q = np.zeros((2, 20, 2), dtype=dtype_q)
    np.savez(path, q=q, p=q.copy(), tau=np.zeros((2, 20, 2), dtype=dtype_tau), dt=0.01)
    return path


def _warning_lines(err):
    return [line for line in err.splitlines() if line.startswith("hamcheck: warning:")]


def test_integer_arrays_in_an_npz_are_one_warning_line(capsys, tmp_path):
    path = _npz(tmp_path / "ints.npz", np.int64, np.int32)
    code, out, err = run_main(capsys, "score", str(path), "--arm", "2dof", "--quiet")
    assert code == 0, err
    lines = _warning_lines(err)
    assert lines == [
        f"hamcheck: warning: {path}: q (int64), p (int64), tau (int32) are integer arrays, "
        "read as float64; if the values were rounded, the scores measure the rounding "
        "(save float arrays)"
    ]
    floats = _npz(tmp_path / "floats.npz", np.float64, np.float64)
    code, out_f, err_f = run_main(capsys, "score", str(floats), "--arm", "2dof", "--quiet")
    assert code == 0 and _warning_lines(err_f) == [], err_f
    assert out_f == out  # the same scores


def test_one_integer_array_in_an_hdf5_dataset_is_named(tmp_path, data_file):
    path = with_integer_array(data_file, tmp_path / "tau-int.h5", "tau", 100, np.int16)
    with pytest.warns(IntegerArrayWarning, match=r"tau \(int16\) is an integer array"):
        traj = read_trajectories(path, "2dof")
    assert traj.tau.dtype == np.float64
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegerArrayWarning)
        read_trajectories(data_file, "2dof")  # float64 throughout: nothing to note
