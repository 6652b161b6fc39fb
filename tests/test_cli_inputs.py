"""The CLI's inputs: list options given explicitly empty, ``eval --help``, and a missing
optional dependency."""

from __future__ import annotations

import textwrap
import tomllib
from pathlib import Path

import pytest

from conftest import run_hamcheck, run_python
from hamcheck.errors import InputError
from hamcheck.parsing import parse_int_list, parse_name_list

ROOT = Path(__file__).resolve().parents[1]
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
        (["bench", "train", "--kinds", ""], "--kinds is empty (''): give names"),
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
    assert parse_int_list("50:200:50", "--lengths") == (50, 100, 150, 200)
    with pytest.raises(InputError, match="--lengths must be integers"):
        parse_int_list("a,b", "--lengths")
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


def _without(module: str, argv: list[str]) -> str:
    return textwrap.dedent(f"""
        import sys
        sys.modules[{module!r}] = None  # as if it were not installed
        from hamcheck.cli.main import main
        main({argv!r})
    """)


def test_guidance_none_needs_no_torch(tmp_path):
    argv = [*EVAL, "--guidance", "none", "--n", "2", "--lengths", "20", "--policies", "zero",
            "--baselines", "none", "--quiet", "--no-figures", "--out", str(tmp_path / "o")]  # fmt: skip
    proc = run_python(_without("torch", argv))
    assert proc.returncode == 0, proc.stderr
    assert "hold+none" in proc.stdout


@pytest.mark.parametrize("what", ["generator", "hnn"])
def test_a_missing_torch_is_one_line_naming_the_extra(tmp_path, what):
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "torch" in extras["optional-dependencies"]  # the extra the message names exists
    fake = tmp_path / "hnn.pt"
    fake.write_bytes(b"")
    args = ["--generator", "dpf"] if what == "generator" else [*EVAL[1:], "--hnn", str(fake)]
    proc = run_python(_without("torch", ["eval", *args, "--out", str(tmp_path / "o")]))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), proc.stderr
    assert "torch, which is not installed: pip install 'hamcheck[torch]'" in lines[0]
    assert not (tmp_path / "o").exists()
