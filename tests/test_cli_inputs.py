"""The CLI's inputs: list options given explicitly empty, and ``eval --help``."""

from __future__ import annotations

import pytest

from conftest import run_hamcheck
from hamcheck.errors import InputError
from hamcheck.parsing import parse_int_list, parse_name_list

EVAL = ["eval", "--generator", "hold"]


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """These tests pin down the CLI itself, whatever checkpoints ship."""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([*EVAL, "--lengths", ""], "--lengths is empty (''): give integers separated by commas"),
        ([*EVAL, "--lengths", "100:50:10"], "--lengths '100:50:10' gives no values"),
        ([*EVAL, "--lengths", " , "], "--lengths must be integers"),
        ([*EVAL, "--seen-lengths", ""], "--seen-lengths is empty"),
        ([*EVAL, "--seen-lengths", "300:200:100"], "--seen-lengths '300:200:100' gives no"),
        ([*EVAL, "--candidates", ""], "--candidates is empty (''): give integers"),
        ([*EVAL, "--policies", ""], "--policies is empty (''): give names separated by commas"),
        ([*EVAL, "--policies", "gp,,zero"], "--policies has an empty name in 'gp,,zero'"),
        ([*EVAL, "--baselines", ""], "--baselines is empty (''): give names"),
        (["bench", "latency", "--batches", ""], "--batches is empty (''): give integers"),
        (["bench", "latency", "--lengths", "9:1:1"], "--lengths '9:1:1' gives no values"),
        (["bench", "latency", "--methods", ""], "--methods is empty (''): give names"),
    ],
)
def test_an_explicitly_empty_list_is_an_error_not_the_defaults(tmp_path, args, message):
    out = tmp_path / "out"
    extra = ["--out", str(out)] if args[0] == "eval" else []
    proc = run_hamcheck(*args, *extra)
    assert proc.returncode == 2, proc.stdout[-500:] + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), proc.stderr
    assert message in lines[0]
    assert not out.exists()


def test_list_parsers():
    assert parse_int_list(None, "--lengths") is None  # absent: the caller's default
    assert parse_int_list("50, 100", "--lengths") == (50, 100)
    assert parse_int_list("1:5:2,9", "--lengths") == (1, 3, 5, 9)
    for text in ("", "  ", "5:1:1"):
        with pytest.raises(InputError, match="--lengths"):
            parse_int_list(text, "--lengths")
    assert parse_name_list(None, "--policies", "gp") is None
    assert parse_name_list(" gp , zero", "--policies", "gp") == ("gp", "zero")
    with pytest.raises(InputError, match="is empty"):
        parse_name_list(",", "--policies", "gp")


def test_eval_help_describes_every_list_option():
    proc = run_hamcheck("eval", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "--policies TEXT Torque policies of the test sets, comma list" in text
    assert "--resume" in text and "--overwrite" in text
