"""One writer per output: a second run on an output that a running command writes stops at
its start with one line naming the first; a lock or temporary file a killed run left is
taken over or removed by the next run, with a note; SIGTERM ends a run as Ctrl-C does."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

import hamcheck.data
from conftest import SRC, run_main
from hamcheck import outlock
from hamcheck.cli.terminate import Terminated, terminate_as_interrupt

HOST = socket.gethostname()
SINCE = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d"


def _start(*args: str, cwd) -> subprocess.Popen:
    """``python -m hamcheck ARGS`` from this checkout's sources, running."""
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.Popen(
        [sys.executable, "-m", "hamcheck", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _simulate(seed: int, n: int, out: str, cwd) -> subprocess.Popen:
    return _start("simulate", "--n", str(n), "--length", "1000", "--seed", str(seed), "--quiet",
                  "--out", out, cwd=cwd)  # fmt: skip


def _wait_for(found, proc: subprocess.Popen, timeout: float = 60.0):
    """Poll until ``found()`` is true or ``proc`` ends; what ``found`` last returned."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        result = found()
        if result:
            return result
        time.sleep(0.005)
    return found()


def _temporaries(folder, name="s.h5"):
    return [p for p in folder.iterdir() if p.name.startswith(f".{name}.") and ".tmp" in p.name]


def _write_lock(out, pid: int, host: str, command: str) -> None:
    """A lock file as a run that is gone left it (no process holds its flock)."""
    holder = {"pid": pid, "host": host, "since": "2026-01-02 03:04:05", "command": command}
    outlock.lock_path(out).write_text(json.dumps(holder))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_two_writers_of_one_file_one_wins_and_the_other_names_it(tmp_path):
    first = _simulate(1, 400, "s.h5", tmp_path)
    # The second starts once the first has begun its work (its lock is there, or at most
    # 1.5 s on, mid-simulation), so the two overlap: the case one writer per output is about.
    _wait_for(lambda: (tmp_path / ".s.h5.lock").exists(), first, timeout=1.5)
    second = _simulate(2, 200, "s.h5", tmp_path)
    runs = {1: first, 2: second}
    results = {seed: (p.wait(timeout=120), *p.communicate()) for seed, p in runs.items()}
    winners = [seed for seed, (code, _, _) in results.items() if code == 0]
    assert len(winners) == 1, results
    (winner,) = winners
    (loser,) = set(runs) - {winner}
    code, out, err = results[loser]
    assert code == 2 and out == "", results[loser]
    assert re.fullmatch(
        rf"hamcheck: error: s\.h5 is being written by pid {runs[winner].pid} on "
        rf"{re.escape(HOST)} since {SINCE} \(hamcheck simulate\); wait for it or pick another "
        r"--out\n",
        err,
    ), err
    assert "wrote s.h5" in results[winner][1]
    assert hamcheck.data.load(tmp_path / "s.h5").meta["seed"] == winner
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]  # no lock, no temporary


def test_a_stale_lock_of_a_dead_process_is_taken_over_with_a_note(capsys, tmp_path):
    out = tmp_path / "s.h5"
    pid = _dead_pid()
    _write_lock(out, pid, HOST, "hamcheck simulate")
    code, _, err = run_main(capsys, "simulate", "--n", "2", "--length", "10", "--quiet",
                            "--out", out)  # fmt: skip
    assert code == 0, err
    assert err == (
        f"hamcheck: note: took over the lock of {out} left by pid {pid} on {HOST} since "
        "2026-01-02 03:04:05 (hamcheck simulate), which is no longer running\n"
    )
    assert hamcheck.data.load(out).n == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]


def test_a_lock_of_another_host_is_never_taken_over(capsys, tmp_path):
    out = tmp_path / "s.h5"
    _write_lock(out, 7, "elsewhere", "hamcheck eval")
    code, stdout, err = run_main(capsys, "simulate", "--n", "2", "--length", "10", "--quiet",
                                 "--out", out)  # fmt: skip
    assert code == 2 and stdout == ""
    assert err == (
        f"hamcheck: error: {out} is being written by pid 7 on elsewhere since 2026-01-02 "
        f"03:04:05 (hamcheck eval); wait for it or pick another --out (once that run is gone, "
        f"remove {outlock.lock_path(out)})\n"
    )
    assert not out.exists() and outlock.lock_path(out).exists()


def _refused(capsys, args, out, option="--out"):
    code, stdout, err = run_main(capsys, *args)
    assert code == 2 and stdout == "", err
    tail = "wait for it" + (f" or pick another {option}" if option else "")
    assert re.fullmatch(
        rf"hamcheck: error: {re.escape(str(out))} is being written by pid {os.getpid()} on "
        rf"{re.escape(HOST)} since {SINCE} \(pytest\); {tail}\n",
        err,
    ), err


@pytest.mark.parametrize("name", ["simulate", "score", "train hnn", "train dpf", "eval", "merge",
                                  "report", "hnn-scales"])  # fmt: skip
def test_every_writer_refuses_an_output_another_run_writes(capsys, data_file, tmp_path, name):
    """Each command takes its output's lock before any work (held here, as a running writer
    would)."""
    folder = tmp_path / "run"
    out, option = tmp_path / "x.out", "--out"
    tiny = ["--preset", "tiny", "--no-progress"]  # runs without a lock are short too
    args = {
        "simulate": ["simulate", "--n", "2", "--length", "10", "--quiet", "--out", out],
        "score": ["score", data_file, "--arm", "2dof", "--quiet", "--out", out],
        "train hnn": ["train", "hnn", "--data", data_file, "--out", out, *tiny, "--epochs", "1",
                      "--no-oracle"],
        "train dpf": ["train", "dpf", "--data", data_file, "--out", out, *tiny, "--steps", "1",
                      "--velocity-prior-steps", "0"],
        "eval": ["eval", "--generator", "hold", "--n", "1", "--lengths", "10", "--policies",
                 "sinusoidal", "--hnn", "none", "--no-figures", "--quiet", "--out", folder,
                 "--overwrite"],
        "merge": ["merge", folder, tmp_path / "shard1", tmp_path / "shard2"],
        "report": ["report", folder],
        "hnn-scales": ["train", "hnn-scales", out, "--data", data_file],
    }[name]  # fmt: skip
    if name in ("eval", "merge", "report"):
        out = folder
        folder.mkdir()
        option = {"merge": "OUT", "report": None}.get(name, "--out")
    if name == "hnn-scales":
        out.write_bytes(b"a checkpoint")
        option = None
    with outlock.hold(out, "pytest"):
        _refused(capsys, [str(a) for a in args], out, option)


def test_sigterm_ends_a_run_as_ctrl_c_does(tmp_path):
    run = _simulate(0, 2000, "s.h5", tmp_path)
    started = _wait_for(lambda: (tmp_path / ".s.h5.lock").exists(), run)
    time.sleep(0.5)  # into the simulation
    run.send_signal(signal.SIGTERM)
    code = run.wait(timeout=60)
    _, err = run.communicate()
    assert started
    assert code == 130, err
    assert err.splitlines()[-1] == "hamcheck: interrupted", err
    assert list(tmp_path.iterdir()) == []  # no data, no temporary file, no lock


def test_sigterm_while_the_file_is_written_removes_the_temporary_file(tmp_path):
    run = _simulate(0, 200, "s.h5", tmp_path)
    writing = _wait_for(lambda: _temporaries(tmp_path), run)
    run.send_signal(signal.SIGTERM)
    code = run.wait(timeout=60)
    _, err = run.communicate()
    assert writing, "the run ended before its temporary file was seen"
    assert code == 130, err
    assert list(tmp_path.iterdir()) == []


def _spin():
    """Python bytecode for a pending signal's handler to run in."""
    for _ in range(100_000):
        pass


def test_an_interrupt_dropped_in_a_finalizer_is_raised_again():
    """Python drops an exception a ``__del__`` raises (it prints it); a SIGTERM whose handler
    ran there still ends the command."""

    finished = []

    class Finalized:
        def __del__(self):
            signal.raise_signal(signal.SIGTERM)
            _spin()  # the handler runs here, inside __del__, and its exception is dropped
            finished.append(True)

    with pytest.raises(Terminated), terminate_as_interrupt() as terminated:
        Finalized()
        time.sleep(5)  # the interrupt, raised again, ends it at once
    assert terminated() and not finished


def test_a_second_sigterm_does_not_cut_the_first_one_s_cleanup_short():
    cleaned = False
    with pytest.raises(Terminated), terminate_as_interrupt():
        try:
            signal.raise_signal(signal.SIGTERM)
            _spin()
        finally:
            signal.raise_signal(signal.SIGTERM)
            _spin()
            cleaned = True
    assert cleaned
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # given back as it was


def test_a_killed_writer_s_lock_and_temporary_file_are_cleaned_by_the_next_run(capsys, tmp_path):
    run = _simulate(0, 200, "s.h5", tmp_path)
    writing = _wait_for(lambda: _temporaries(tmp_path), run)
    run.kill()  # SIGKILL: nothing of the run's own cleanup runs
    run.wait(timeout=60)
    run.communicate()
    assert writing, "the run ended before its temporary file was seen"
    (temporary,) = writing
    assert temporary.exists() and outlock.lock_path(tmp_path / "s.h5").exists()
    other = tmp_path / f".t.h5.{run.pid}.0123456789ab.tmp"  # another output's: not this run's
    other.write_bytes(b"")
    code, _, err = run_main(capsys, "simulate", "--n", "2", "--length", "10", "--quiet",
                            "--out", tmp_path / "s.h5")  # fmt: skip
    assert code == 0, err
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert lines[0].startswith(f"hamcheck: note: took over the lock of {tmp_path / 's.h5'} left "
                               f"by pid {run.pid} on {HOST} since ")  # fmt: skip
    assert lines[1] == (
        f"hamcheck: note: removed {temporary}, left by pid {run.pid}, which is no longer running"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [other.name, "s.h5"]
    assert hamcheck.data.load(tmp_path / "s.h5").n == 2
