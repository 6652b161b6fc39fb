"""An output file (``--out`` of simulate, score, train): an existing one is replaced only on
request, and a folder that cannot be written is one line and exit 2 before any work."""

from __future__ import annotations

import os
import subprocess

import pytest

import hamcheck.data
from conftest import run_main
from hamcheck.study import reproduce as rp

SENTINEL = b"an earlier run's file, to be kept byte for byte\n"


def _command(name, data, out):
    tiny = ["--preset", "tiny", "--no-progress"]
    return {
        "simulate": ["simulate", "--n", "2", "--length", "10", "--quiet", "--out", out],
        "score": ["score", data, "--arm", "2dof", "--quiet", "--out", out],
        "train dpf": ["train", "dpf", "--data", data, "--out", out, *tiny, "--steps", "2"],
        "train transformer": ["train", "transformer", "--data", data, "--out", out, *tiny,
                              "--steps", "2"],
        "train hnn": ["train", "hnn", "--data", data, "--out", out, *tiny, "--epochs", "1",
                      "--no-oracle"],
    }[name]  # fmt: skip


COMMANDS = ["simulate", "score", "train dpf", "train transformer", "train hnn"]


def _one_error_line(code, out, err):
    assert code == 2, err
    assert err.startswith("hamcheck: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and "Errno" not in err and ".tmp" not in err and out == ""


@pytest.mark.parametrize("name", COMMANDS)
def test_an_existing_out_is_refused_and_left_untouched(capsys, data_file, tmp_path, name):
    out = tmp_path / ("x.csv" if name == "score" else "x.h5" if name == "simulate" else "x.pt")
    out.write_bytes(SENTINEL)
    code, stdout, err = run_main(capsys, *_command(name, data_file, out))
    _one_error_line(code, stdout, err)
    flags = "--resume to continue it or --overwrite" if name.startswith("train") else "--overwrite"
    assert f"--out {out} already exists; pass {flags} to replace it" in err
    assert out.read_bytes() == SENTINEL
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no side files either


@pytest.mark.parametrize("name", COMMANDS)
def test_overwrite_replaces_an_existing_out(capsys, data_file, tmp_path, name):
    out = tmp_path / ("x.csv" if name == "score" else "x.h5" if name == "simulate" else "x.pt")
    out.write_bytes(SENTINEL)
    code, _, err = run_main(capsys, *_command(name, data_file, out), "--overwrite")
    assert code == 0, err
    assert out.read_bytes() != SENTINEL
    if name == "simulate":
        assert hamcheck.data.load(out).n == 2


def test_resume_and_overwrite_together_are_refused(capsys, data_file, tmp_path):
    out = tmp_path / "x.pt"
    out.write_bytes(SENTINEL)
    args = _command("train dpf", data_file, out)
    _one_error_line(*run_main(capsys, *args, "--resume", "--overwrite"))
    assert out.read_bytes() == SENTINEL


@pytest.mark.parametrize("name", COMMANDS)
def test_an_out_under_a_regular_file_is_one_line(capsys, data_file, tmp_path, name):
    blocker = tmp_path / "somefile"
    blocker.write_bytes(SENTINEL)
    out = blocker / "x.out"
    code, stdout, err = run_main(capsys, *_command(name, data_file, out))
    _one_error_line(code, stdout, err)
    assert f"--out {out}: {blocker} is not writable: Not a directory" in err
    assert blocker.read_bytes() == SENTINEL


@pytest.mark.parametrize("name", COMMANDS)
def test_an_unwritable_folder_is_one_line_before_any_work(
    capsys, monkeypatch, data_file, tmp_path, name
):
    folder = tmp_path / "ro"
    folder.mkdir()
    real_access = os.access
    # Tests run as root here, for whom chmod does not make a folder unwritable.
    monkeypatch.setattr(
        os, "access", lambda p, mode: False if str(p) == str(folder) else real_access(p, mode)
    )
    out = folder / "x.out"
    code, stdout, err = run_main(capsys, *_command(name, data_file, out))
    _one_error_line(code, stdout, err)
    assert err == f"hamcheck: error: --out {out}: {folder} is not writable: Permission denied\n"
    assert list(folder.iterdir()) == []


def test_reproduce_reruns_an_unmarked_output_with_the_right_flag(tmp_path, monkeypatch):
    """A stage whose output exists without its marker (interrupted before the marker was
    written) reruns over it: training with --resume, simulate with --overwrite."""
    seen = []
    monkeypatch.setattr(
        rp.subprocess,
        "run",
        lambda argv, **kw: seen.append(argv) or subprocess.CompletedProcess(argv, 0),
    )
    plan = {s.name: s for s in rp.stages("tiny", "2dof", tmp_path, only_train=True)}
    for name in ("simulate", "train-dpf", "train-hnn"):
        rp.run_stage(tmp_path, plan[name], None, echo=lambda s: None)  # outputs absent
    assert not any("--resume" in a or "--overwrite" in a for a in seen)
    seen.clear()
    for name in ("simulate", "train-dpf", "train-hnn"):
        rp.marker(tmp_path, plan[name]).unlink()
        plan[name].output.parent.mkdir(parents=True, exist_ok=True)
        plan[name].output.write_bytes(SENTINEL)
        rp.run_stage(tmp_path, plan[name], None, echo=lambda s: None)
    flags = [[a for a in argv if a in ("--resume", "--overwrite")] for argv in seen]
    assert flags == [["--overwrite"], ["--resume"], ["--resume"]]
