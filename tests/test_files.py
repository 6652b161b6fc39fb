"""hamcheck.files: atomic writes, hashes, strict JSON and versions."""

import hashlib
import json
import math
import os
import platform
from pathlib import Path

import numpy as np
import pytest

from hamcheck import files
from hamcheck.errors import InputError

# --- atomic writes --------------------------------------------------------------------------


@pytest.mark.parametrize("error", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_an_exception_in_the_block_leaves_the_target_and_no_temporary_file(tmp_path, error):
    target = tmp_path / "out.txt"
    target.write_bytes(b"old")
    with pytest.raises(type(error)):
        with files.atomic_path(target) as tmp:
            tmp.write_bytes(b"new, half written")
            assert tmp.parent == tmp_path and tmp != target
            raise error
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["out.txt"]


def test_an_exception_before_the_temporary_file_exists_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with files.atomic_path(tmp_path / "new.bin"):
            raise RuntimeError("before any write")
    assert os.listdir(tmp_path) == []


def test_a_failed_fsync_keeps_the_old_file(tmp_path, monkeypatch):
    target = files.atomic_write_text(tmp_path / "a.txt", "old")
    monkeypatch.setattr(files, "fsync_file", lambda p: (_ for _ in ()).throw(OSError("no space")))
    with pytest.raises(OSError, match="no space"):
        files.atomic_write_text(target, "new")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]


def test_a_clean_exit_replaces_the_target(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    assert files.atomic_write_bytes(target, b"\x00new") == target
    assert target.read_bytes() == b"\x00new" and os.listdir(tmp_path) == ["a.bin"]


def test_temporary_names_are_unique_hidden_and_beside_the_target(tmp_path):
    target = tmp_path / "data.h5"
    names = {files.temporary_name(target) for _ in range(200)}
    assert len(names) == 200
    for name in names:
        assert name.parent == tmp_path and name.name.startswith(".data.h5.")
        assert name.name.endswith(".tmp") and name != target
    assert files.temporary_name(target, ".npz").name.endswith(".tmp.npz")


def test_nested_writers_of_one_target_get_their_own_temporary_files(tmp_path):
    target = tmp_path / "t.txt"
    with files.atomic_path(target) as first, files.atomic_path(target) as second:
        assert first != second
        first.write_text("one")
        second.write_text("two")
    assert target.read_text() == "one"  # the outer block exits last
    assert os.listdir(tmp_path) == ["t.txt"]


def test_the_written_file_is_fsynced_before_the_rename(tmp_path, monkeypatch):
    target = tmp_path / "f.json"
    synced = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        synced.append(fd)
        return real_fsync(fd)

    def replace(src, dst):
        assert synced, "renamed before fsync"
        return real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    files.atomic_write_json(target, {"a": 1})
    assert len(synced) == 1 and json.loads(target.read_text()) == {"a": 1}


def test_text_is_utf8_with_the_newlines_given(tmp_path):
    target = files.atomic_write_text(tmp_path / "t.csv", "a,β\r\nb,γ\n")
    assert target.read_bytes() == "a,β\r\nb,γ\n".encode()


def test_ordinary_permissions(tmp_path):
    mask = os.umask(0)
    os.umask(mask)
    target = files.atomic_write_bytes(tmp_path / "p.bin", b"x")
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_targets_are_checked(tmp_path):
    with pytest.raises(InputError, match="is a directory"):
        files.atomic_write_text(tmp_path, "x")
    with pytest.raises(InputError, match="does not exist"):
        files.atomic_write_text(tmp_path / "missing" / "x.txt", "x")
    assert not (tmp_path / "missing").exists()
    made = files.atomic_write_text(tmp_path / "a" / "b" / "x.txt", "x", make_parents=True)
    assert made.read_text() == "x"


# --- JSON -----------------------------------------------------------------------------------


def test_json_sanitises_what_json_cannot_hold():
    data = {
        "nan": math.nan,
        "inf": math.inf,
        "-inf": -math.inf,
        "np_nan": np.float64("nan"),
        "np_float": np.float32(0.5),
        "np_int": np.int64(7),
        "np_bool": np.bool_(True),
        "tuple": (1, (2.0, math.inf)),
        "path": Path("/a/b.h5"),
        3: "int key",
        "plain": [1, "x", None, 1.5],
    }
    out = files.jsonable(data)
    assert out == {
        "nan": None,
        "inf": None,
        "-inf": None,
        "np_nan": None,
        "np_float": 0.5,
        "np_int": 7,
        "np_bool": True,
        "tuple": [1, [2.0, None]],
        "path": "/a/b.h5",
        "3": "int key",
        "plain": [1, "x", None, 1.5],
    }
    assert type(out["np_float"]) is float and type(out["np_int"]) is int
    assert type(out["np_bool"]) is bool
    text = files.json_text(data)
    assert text.endswith("}\n") and "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == out


def test_atomic_write_json_is_strict(tmp_path):
    target = files.atomic_write_json(tmp_path / "r.json", {"x": math.nan, "y": (1, 2)})
    assert target.read_text() == '{\n  "x": null,\n  "y": [\n    1,\n    2\n  ]\n}\n'


# --- hashes ---------------------------------------------------------------------------------


def test_file_sha256_matches_hashlib(tmp_path):
    data = b"hamcheck\x00\xff" * 1000
    path = tmp_path / "blob"
    path.write_bytes(data)
    assert files.file_sha256(path) == hashlib.sha256(data).hexdigest()
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    assert files.file_sha256(empty) == hashlib.sha256(b"").hexdigest()


def test_file_sha256_of_a_file_over_one_block(tmp_path):
    data = bytes(range(256)) * ((1 << 20) // 256 + 3)  # a little over 1 MiB: two blocks
    path = tmp_path / "big"
    path.write_bytes(data)
    assert files.file_sha256(path) == hashlib.sha256(data).hexdigest()


def test_the_checkpoint_module_reexports_file_sha256():
    from hamcheck.nn import checkpoint

    assert checkpoint.file_sha256 is files.file_sha256


# --- provenance -----------------------------------------------------------------------------


def test_versions_name_hamcheck_and_python():
    import hamcheck

    v = files.versions()
    assert v["hamcheck"] == hamcheck.__version__ == files.hamcheck_version()
    assert v["python"] == platform.python_version()
    assert v["numpy"] == np.__version__
    assert "no-such-distribution-xyz" not in files.versions(("no-such-distribution-xyz",))


def test_machine():
    m = files.machine()
    assert m["cpus"] == os.cpu_count() and m["python"] == platform.python_version()
    assert m["processor"] and m["platform"]
    json.dumps(m)


def test_bench_timing_reexports_machine():
    from hamcheck.bench import timing

    assert timing.machine is files.machine
