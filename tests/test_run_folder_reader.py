"""One reader of run folders (hamcheck.evaluate.run_folder) behind ``hamcheck report``,
``hamcheck merge`` and ``hamcheck eval --resume``: a torn last row is left out the same way
by all three, a row that does not fit config.json and a group whose rows no longer match the
checksum results.json records are one line and exit code 2 for each."""

from __future__ import annotations

import csv
import io
import json
import shutil

import pytest

from conftest import run_hamcheck, run_main
from eval_helpers import csv_rows

# Three causal methods (hold, constant-velocity, reference) x two lengths: 6 groups of 2 rows.
ARGS = ["--generator", "hold", "--n", "2", "--lengths", "20,30", "--policies", "sinusoidal",
        "--quiet", "--no-figures"]  # fmt: skip
ROWS = 12


@pytest.fixture(scope="module")
def finished(tmp_path_factory, no_shipped_checkpoints):
    out = tmp_path_factory.mktemp("reader") / "run"
    proc = run_hamcheck("eval", *ARGS, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture
def run(tmp_path, finished):
    """A copy of the finished run to change."""
    folder = tmp_path / "run"
    shutil.copytree(finished, folder)
    return folder


def interrupted(folder):
    """The folder as a killed writer leaves it: no results.json (written at the end)."""
    (folder / "results.json").unlink()
    return folder


def edit(folder, line, column, value):
    """Set ``column`` of metrics.csv's line ``line`` (1 is the header) as a hand edit would."""
    path = folder / "metrics.csv"
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    rows[line - 1][rows[0].index(column)] = value
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)


def one_error(capsys, *args):
    code, out, err = run_main(capsys, *map(str, args))
    assert code == 2, (out, err)
    assert err.startswith("hamcheck: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def report(capsys, folder):
    return run_main(capsys, "report", str(folder), "--no-figures")


def merge(capsys, folder):
    return run_main(capsys, "merge", str(folder.parent / "merged"), str(folder), "--no-figures")


def resume(capsys, folder):
    return run_main(capsys, "eval", *ARGS, "--out", str(folder), "--resume")


def notes(err):
    return [line for line in err.splitlines() if line.startswith("hamcheck: note: ")]


# ---------------------------------------------------------------------------- a clean folder


def test_a_clean_folder_reports_merges_and_resumes(capsys, run, finished):
    recorded = json.loads((run / "results.json").read_text())["checksums"]
    assert len(recorded) == 6 and all(len(c["sha256"]) == 64 and c["rows"] == 2 for c in recorded)
    code, _, err = report(capsys, run)
    assert code == 0 and err == "", err
    assert json.loads((run / "results.json").read_text())["checksums"] == recorded
    code, _, err = merge(capsys, run)
    assert code == 0 and err == "", err
    merged = run.parent / "merged"
    assert json.loads((merged / "results.json").read_text())["checksums"] == recorded
    assert report(capsys, merged)[0] == 0
    code, _, err = resume(capsys, run)
    assert code == 0, err
    assert csv_rows(run / "metrics.csv") == csv_rows(finished / "metrics.csv")


# ---------------------------------------------------------------------------- a torn last row


def cut(folder, how):
    """metrics.csv's last line cut as a writer stopped mid-row leaves it."""
    path = folder / "metrics.csv"
    text = path.read_bytes()
    assert text.endswith(b"\r\n")
    last = text[:-2]
    if how == "mid-row":
        path.write_bytes(last[:-60])
    elif how == "at the last field":  # "...,2,3" -> "...,2,": as many fields, call_id empty
        path.write_bytes(last.rstrip(b"0123456789"))
    else:  # every field written, not the line end
        path.write_bytes(last)


@pytest.mark.parametrize("how", ["mid-row", "at the last field", "no line end"])
def test_resume_drops_a_torn_last_row_and_computes_its_group_again(capsys, run, finished, how):
    cut(interrupted(run), how)
    code, _, err = resume(capsys, run)
    assert code == 0, err
    rows = csv_rows(run / "metrics.csv", timing=())
    assert len(rows) == ROWS and all(r["call_id"] for r in rows)  # no row kept with a cut field
    assert csv_rows(run / "metrics.csv") == csv_rows(finished / "metrics.csv")


@pytest.mark.parametrize("how", ["mid-row", "at the last field", "no line end"])
def test_report_leaves_a_torn_last_row_out_with_one_note(capsys, run, how):
    cut(interrupted(run), how)
    code, _, err = report(capsys, run)
    assert code == 0, err
    (note,) = notes(err)
    assert f"{run / 'metrics.csv'}:13: the last row is cut short" in note and "left out" in note
    assert "unfinished run: 1 of 6" in err  # its group lost a row: named as missing
    results = json.loads((run / "results.json").read_text())
    assert results["n_rows"] == ROWS - 1 and results["read_notes"] == [note[16:]]


def test_merge_and_report_leave_a_torn_fragment_out_with_one_note(capsys, run):
    with open(run / "metrics.csv", "ab") as f:
        f.write(b"hold+none,hold,none,,2dof,sinus")  # a row begun after the last group
    for command in (merge, report):
        code, _, err = command(capsys, run)
        assert code == 0, err
        (note,) = notes(err)
        assert f"{run / 'metrics.csv'}:14: the last row is cut short" in note
    merged = run.parent / "merged" / "metrics.csv"
    assert len(csv_rows(merged)) == ROWS and not merged.read_bytes().endswith(b"sinus")


def test_merge_refuses_a_shard_whose_last_group_a_cut_made_short(capsys, run):
    cut(run, "mid-row")
    err = one_error(capsys, "merge", run.parent / "merged", run, "--no-figures")
    assert "group (reference, sinusoidal, length 30, seed 0) was changed" in err
    assert not (run.parent / "merged").exists()


# ---------------------------------------------------------------------------- rows vs config


def test_a_row_of_an_unknown_method_is_refused_by_each_reader(capsys, run):
    edit(run, 2, "method", "mystery+none")
    message = (
        f"{run / 'metrics.csv'}:2: method 'mystery+none' is not one of the run's (config.json: "
        "hold+none, constant-velocity, reference)"
    )
    assert message in one_error(capsys, "report", run, "--no-figures")
    assert message in one_error(capsys, "merge", run.parent / "merged", run)
    assert message in one_error(capsys, "eval", *ARGS, "--out", run, "--resume")


def test_a_sample_beyond_the_run_is_refused_by_each_reader(capsys, run):
    edit(interrupted(run), 3, "sample", "99")
    message = "metrics.csv:3: sample 99 is not one of the run's (n 2 in config.json"
    assert message in one_error(capsys, "report", run, "--no-figures")
    assert message in one_error(capsys, "eval", *ARGS, "--out", run, "--resume")
    assert not (run / "results.json").exists()  # nothing written


def test_a_sample_twice_in_its_group_is_refused(capsys, run):
    edit(interrupted(run), 3, "sample", "0")
    err = one_error(capsys, "report", run, "--no-figures")
    assert (
        "metrics.csv:3: sample 0 of group (hold+none, sinusoidal, length 20, seed 0) again" in err
    )


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("policy", "gp", "policy 'gp' is not one of the run's (config.json: sinusoidal)"),
        ("length", "40", "length 40 is not one of the run's (config.json: 20, 30)"),
        ("seed", "7", "seed 7 is not one of the run's (config.json: 0)"),
    ],
)
def test_a_group_key_outside_the_run_is_refused(capsys, run, column, value, message):
    edit(interrupted(run), 5, column, value)
    assert f"metrics.csv:5: {message}" in one_error(capsys, "report", run, "--no-figures")


# ---------------------------------------------------------------------------- checksums


def test_an_edited_value_is_named_by_each_reader(capsys, run):
    edit(run, 6, "rmse_q", "0.001")  # line 6: constant-velocity, length 20, sample 0
    message = (
        "metrics.csv: group (constant-velocity, sinusoidal, length 20, seed 0) was changed after "
        "the run wrote it: its 2 rows differ from the 2 results.json records (sha256)"
    )
    before = (run / "results.json").read_bytes()
    assert message in one_error(capsys, "report", run, "--no-figures")
    assert (run / "results.json").read_bytes() == before  # not rewritten
    assert message in one_error(capsys, "merge", run.parent / "merged", run)
    assert message in one_error(capsys, "eval", *ARGS, "--out", run, "--resume")


def test_rows_removed_or_added_by_hand_are_named(capsys, run):
    path = run / "metrics.csv"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:-2]))  # reference length 30 gone
    err = one_error(capsys, "report", run, "--no-figures")
    assert "group (reference, sinusoidal, length 30, seed 0) was changed" in err
    assert "results.json records 2 rows of it, metrics.csv has none" in err


def test_a_folder_without_checksums_is_read_and_then_gets_them(capsys, run):
    """A run folder written before checksums existed has nothing to verify; the results.json
    that report writes for it records the checksums of what it read."""
    results = json.loads((run / "results.json").read_text())
    del results["checksums"]
    (run / "results.json").write_text(json.dumps(results))
    edit(run, 6, "rmse_q", "0.001")
    code, _, err = report(capsys, run)
    assert code == 0, err
    assert len(json.loads((run / "results.json").read_text())["checksums"]) == 6
    edit(run, 6, "rmse_q", "0.002")
    assert "(constant-velocity, sinusoidal, length 20, seed 0) was changed" in one_error(
        capsys, "report", run, "--no-figures"
    )


def test_line_ends_change_no_checksum(capsys, run):
    path = run / "metrics.csv"
    path.write_bytes(path.read_bytes().replace(b"\r\n", b"\n"))
    code, _, err = report(capsys, run)
    assert code == 0 and err == "", err


def test_the_table_keeps_each_row_as_written(finished):
    from hamcheck.evaluate.results import read_table

    table = read_table(finished / "metrics.csv")
    text = (finished / "metrics.csv").read_text()
    assert table.texts == text.splitlines()[1:] and table.torn is None
    assert table.lines == list(range(2, ROWS + 2))
    assert [dict(r) for r in csv.DictReader(io.StringIO(text))] == table.cells
