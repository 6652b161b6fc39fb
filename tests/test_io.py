"""HDF5 dataset files: exact round trips, atomic writes, one-line errors for bad files."""

import json
import os

import h5py
import numpy as np
import pytest

import hamcheck
import hamcheck.data
from hamcheck import Trajectories, arms, files
from hamcheck.data import io
from hamcheck.data.policies import sample_policy
from hamcheck.errors import InputError


def _traj(n=4, t=30, d=2, qdot=True, meta=None):
    rng = np.random.default_rng(0)
    shape = (n, t, d)
    return Trajectories(
        q=rng.normal(size=shape),
        p=rng.normal(size=shape) * 1e-7,
        tau=rng.normal(size=shape),
        dt=2e-4,
        qdot=rng.normal(size=shape) if qdot else None,
        meta=meta or {},
    )


def _provenance():
    """The meta the simulator writes (the standard provenance fields of the schema)."""
    arm = arms.load("3dof")
    _, params = sample_policy("spline", 3, 4, 30, 2e-4, 3, arm_name="3dof")
    return {
        "arm": arm.name,
        "arm_xml": arm.xml,
        "arm_sha256": arm.sha256,
        "policy": "spline",
        "params": params,
        "seed": 3,
        "integrator": "RK4",
        "substeps": 1,
        "torque_hold": "zoh",
        "hamcheck_version": hamcheck.__version__,
        "rejected": {"velocity": 2, "energy_growth": 0},
    }


def _assert_same(a, b, where="meta"):
    """Deep equality with the same types; arrays bit-identical with the same dtype and shape."""
    assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), where
    else:
        assert a == b, where


def test_round_trip_is_exact(tmp_path):
    big_xml = arms.load("2dof").xml * 400  # ~ 0.5 MB of MJCF text
    meta = {
        **_provenance(),
        "arm_xml": big_xml,
        "note": "ünïcödé ✓ — τ = M q̈",
        "flags": [True, False, None, 1, 2.5, "x", [1, [2]]],
        "float": 0.1,
        "negative_zero": -0.0,
        "nan": float("nan"),
        "big_int": 2**62 + 1,
        "empty": {},
        "nested": {"a": {"b": np.arange(6, dtype=np.int32).reshape(2, 3), "c": "deep"}},
        "scalar_array": np.array(3.5),
        "empty_array": np.zeros((0, 3)),
        "bool_array": np.array([True, False]),
        "uint8": np.arange(5, dtype=np.uint8),
        "complex": np.array([1 + 2j]),
        "nan_padded": np.array([[1.0, np.nan], [np.nan, np.nan]]),
    }
    tr = _traj(meta=meta)
    path = hamcheck.data.save(tr, tmp_path / "d.h5")
    back = hamcheck.data.load(path)
    for name in ("q", "p", "tau", "qdot"):
        got = getattr(back, name)
        assert got.dtype == np.float64 and got.tobytes() == getattr(tr, name).tobytes()
    assert back.dt == tr.dt
    _assert_same(tr.meta, back.meta)
    assert back.meta["arm_xml"] == big_xml


def test_round_trip_without_qdot_and_numpy_scalars(tmp_path):
    tr = _traj(qdot=False, meta={"seed": np.int64(7), "ratio": np.float64(0.5), "ok": np.bool_(1)})
    back = hamcheck.data.load(hamcheck.data.save(tr, tmp_path / "a" / "b" / "d.h5"))
    assert back.qdot is None
    # numpy scalars come back as the Python scalars they equal
    assert back.meta == {"seed": 7, "ratio": 0.5, "ok": True}
    assert type(back.meta["seed"]) is int and type(back.meta["ok"]) is bool


def test_round_trip_of_empty_batches(tmp_path):
    for n, d_tau in ((0, 2), (3, 0)):  # HDF5 cannot chunk empty datasets: stored contiguous
        z = np.zeros((n, 5, 2))
        tr = Trajectories(q=z, p=z, tau=np.zeros((n, 5, d_tau)), dt=0.1)
        back = hamcheck.data.load(hamcheck.data.save(tr, tmp_path / f"e{n}.h5"))
        assert back.q.shape == (n, 5, 2) and back.tau.shape == (n, 5, d_tau)


def test_schema_on_disk(tmp_path):
    path = hamcheck.data.save(_traj(meta=_provenance()), tmp_path / "d.h5")
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "hamcheck-trajectories"
        assert f.attrs["format_version"] == 1
        assert f.attrs["hamcheck_version"] == hamcheck.__version__
        assert f.attrs["dt"] == 2e-4
        assert json.loads(f.attrs["meta_json"])["rejected"] == {"velocity": 2, "energy_growth": 0}
        assert set(f) == {"q", "p", "tau", "qdot", "meta"}
        assert f["q"].dtype == np.float64 and f["q"].chunks == (1, 30, 2)
        assert f["q"].compression == "gzip" and f["q"].shuffle
        assert f["meta/params/values"].shape == (4, 3, 15)
    hamcheck.data.save(_traj(), tmp_path / "raw.h5", compress=False)
    with h5py.File(tmp_path / "raw.h5", "r") as f:
        assert f["q"].compression is None


@pytest.mark.parametrize("shape", [(5, 30, 2), (3, 70_000, 3)])  # one chunk each; edge chunks
def test_parallel_compression_writes_what_hdf5_writes(tmp_path, shape):
    """The chunks compressed in the thread pool are the bytes HDF5's own shuffle + gzip filters
    make (same zlib level), and read back bit for bit, edge chunks included."""
    data = np.random.default_rng(0).standard_normal(shape).cumsum(axis=1)
    with h5py.File(tmp_path / "ours.h5", "w") as f:
        io._write_compressed(f, "q", data)
    with h5py.File(tmp_path / "hdf5.h5", "w") as f:
        f.create_dataset("q", data=data, chunks=io._chunks(shape), **io._COMPRESSION)
    with h5py.File(tmp_path / "ours.h5", "r") as a, h5py.File(tmp_path / "hdf5.h5", "r") as b:
        assert a["q"].chunks == b["q"].chunks and a["q"].compression == "gzip" and a["q"].shuffle
        assert np.array_equal(a["q"][:], data)
        n_chunks = a["q"].id.get_num_chunks()
        assert n_chunks == b["q"].id.get_num_chunks() > 0
        if shape[1] > 65536 // shape[2]:
            assert n_chunks > shape[0]  # edge chunks were exercised
        for i in range(n_chunks):
            offset = a["q"].id.get_chunk_info(i).chunk_offset
            assert a["q"].id.read_direct_chunk(offset) == b["q"].id.read_direct_chunk(offset)


def test_load_length_reads_a_window(tmp_path):
    tr = _traj()
    path = hamcheck.data.save(tr, tmp_path / "d.h5")
    back = hamcheck.data.load(path, length=7)
    assert back.length == 7 and np.array_equal(back.q, tr.q[:, :7])
    with pytest.raises(InputError, match="asked for 31 steps"):
        hamcheck.data.load(path, length=31)


# --- atomic writes --------------------------------------------------------------------------


@pytest.mark.parametrize("error", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch, error):
    real_write = io._write

    def write_then_fail(f, *args):
        real_write(f, *args)  # the temporary file is full of data when the error strikes
        raise error

    monkeypatch.setattr(io, "_write", write_then_fail)
    with pytest.raises(type(error)):
        hamcheck.data.save(_traj(), tmp_path / "out" / "d.h5")
    assert os.listdir(tmp_path / "out") == []


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = hamcheck.data.save(_traj(n=2), tmp_path / "d.h5")
    before = path.read_bytes()
    monkeypatch.setattr(files, "fsync_file", lambda p: (_ for _ in ()).throw(OSError("no space")))
    with pytest.raises(OSError, match="no space"):
        hamcheck.data.save(_traj(n=3), path)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["d.h5"]


def test_bad_meta_is_rejected_before_writing(tmp_path):
    for meta, match in [
        ({"path": tmp_path}, "meta\\['path'\\]: cannot store PosixPath"),
        ({"arrs": [np.zeros(2)]}, "numpy array inside a list"),
        ({"a": {"b/c": 1}}, "keys must be non-empty strings"),
        ({1: 2}, "keys must be"),
        ({"s": np.array(["x"])}, "dtype <U1"),
    ]:
        with pytest.raises(InputError, match=match):
            hamcheck.data.save(_traj(meta=meta), tmp_path / "d.h5")
    assert os.listdir(tmp_path) == []
    with pytest.raises(InputError, match="is a directory"):
        hamcheck.data.save(_traj(), tmp_path)


# --- reading bad files ----------------------------------------------------------------------


def _valid(tmp_path):
    return hamcheck.data.save(_traj(), tmp_path / "d.h5")


def _edit(path, change):
    with h5py.File(path, "r+") as f:
        change(f)
    return path


def _replace(name, data):
    def change(f):
        del f[name]
        f[name] = data

    return change


def _nan_at_traj_2(f):
    f["p"][2, 5, 1] = np.nan


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


BAD_FILES = {
    "missing": (lambda tp: tp / "nope.h5", "no such file"),
    "text": (lambda tp: (tp / "t.h5").write_text("q,p\n1,2\n") and tp / "t.h5", "not an HDF5"),
    "truncated": (lambda tp: _truncate(_valid(tp)), "truncated or corrupt"),
    "other format": (
        lambda tp: _edit(_valid(tp), lambda f: f.attrs.__delitem__("format")),
        "not a hamcheck trajectories file",
    ),
    "newer version": (
        lambda tp: _edit(_valid(tp), lambda f: f.attrs.__setitem__("format_version", 2)),
        "format_version 2 by a newer hamcheck",
    ),
    "no dt": (lambda tp: _edit(_valid(tp), lambda f: f.attrs.__delitem__("dt")), "missing the dt"),
    "no tau": (
        lambda tp: _edit(_valid(tp), lambda f: f.__delitem__("tau")),
        "missing dataset 'tau'",
    ),
    "2-D q": (lambda tp: _edit(_valid(tp), _replace("q", np.zeros((4, 30)))), "'q' has shape"),
    "p mismatch": (
        lambda tp: _edit(_valid(tp), _replace("p", np.zeros((4, 30, 3)))),
        "p has shape \\(4, 30, 3\\) but q has shape \\(4, 30, 2\\)",
    ),
    "tau mismatch": (lambda tp: _edit(_valid(tp), _replace("tau", np.zeros((4, 9, 2)))), "tau"),
    "strings": (lambda tp: _edit(_valid(tp), _replace("q", np.array([[[b"x"]]]))), "non-numeric"),
    "nan": (lambda tp: _edit(_valid(tp), _nan_at_traj_2), "p has non-finite values in .*\\[2\\]"),
    "bad dt": (lambda tp: _edit(_valid(tp), lambda f: f.attrs.__setitem__("dt", -1.0)), "dt must"),
    "bad json": (
        lambda tp: _edit(_valid(tp), lambda f: f.attrs.__setitem__("meta_json", "{oops")),
        "not valid JSON",
    ),
}


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_files_give_one_line_naming_file_and_problem(tmp_path, case):
    make, match = BAD_FILES[case]
    path = make(tmp_path)
    with pytest.raises(InputError, match=match) as info:
        hamcheck.data.load(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    # no h5py traceback chained under it
    assert info.value.__cause__ is None
    assert info.value.__context__ is None or info.value.__suppress_context__
