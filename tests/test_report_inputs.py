"""``hamcheck report``'s bad inputs: each one line and exit code 2, and nothing written."""

from __future__ import annotations

import shutil

import pytest

from conftest import run_main


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, no_shipped_checkpoints):
    from conftest import run_hamcheck

    out = tmp_path_factory.mktemp("report") / "run"
    args = ("--n", "2", "--lengths", "20", "--policies", "sinusoidal", "--no-figures")
    proc = run_hamcheck("eval", "--generator", "hold", *args, "--quiet", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _one_error(capsys, *args):
    code, out, err = run_main(capsys, "report", *map(str, args))
    assert code == 2, (out, err)
    assert err.startswith("hamcheck: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and out == ""
    return err


def test_a_text_file_is_neither_a_run_folder_nor_a_checkpoint(capsys, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("some notes\n")
    err = _one_error(capsys, notes)
    assert f"{notes} is neither a run folder" in err and "nor a checkpoint" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_damaged_pt_file_is_named_a_damaged_checkpoint(capsys, tmp_path):
    bad = tmp_path / "model.pt"
    bad.write_text("not a checkpoint\n")
    assert "is not a readable hamcheck checkpoint" in _one_error(capsys, bad)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"config": ', "config.json is not valid JSON"),
        ("[1, 2]", "config.json is not a hamcheck eval run record: an array, not an object"),
        ("null", "not a hamcheck eval run record: null, not an object"),
        ("{}", "not a hamcheck eval run record: no 'config' object"),
        ('{"config": {}, "methods": 3}', "'methods' is not a list of methods with a label"),
        ('{"config": {}, "methods": [], "lengths": ["20"]}', "'lengths' is not a list of"),
    ],
)
def test_a_corrupt_config_json_is_one_error(capsys, tmp_path, tiny_run, text, message):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    (run / "config.json").write_text(text)
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    assert message in _one_error(capsys, run)
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # nothing rewritten
    (run / "results.json").unlink()  # an interrupted run: config.json is all it has
    assert message in _one_error(capsys, run)


def test_the_tiny_run_itself_reports(capsys, tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    code, out, err = run_main(capsys, "report", str(run), "--no-figures")
    assert code == 0, err
    assert "constant-velocity" in out
