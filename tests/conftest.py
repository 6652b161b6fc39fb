"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# The suite sees hamcheck's built-ins only, in this process and in the commands it starts: a
# plugin installed in the environment (a metric adds its columns to every table and file)
# would change what the tests compare. Tests of discovery turn it on for the distributions
# they make (``plugin_roots``, or HAMCHECK_DISABLE_PLUGINS="" in a command's environment).
os.environ["HAMCHECK_DISABLE_PLUGINS"] = "1"


def run_hamcheck(*args: str, env: dict | None = None, cwd: str | Path | None = None, timeout=600):
    """Run ``python -m hamcheck ARGS`` from this checkout's sources; returns CompletedProcess."""
    full_env = {**os.environ, "PYTHONPATH": str(SRC), **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "hamcheck", *args],
        capture_output=True,
        text=True,
        env=full_env,
        cwd=cwd,
        timeout=timeout,
    )


def run_python(code: str, env: dict | None = None, timeout=300):
    """Run a Python snippet in a fresh interpreter with this checkout's sources on the path."""
    full_env = {**os.environ, "PYTHONPATH": str(SRC), **(env or {})}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full_env, timeout=timeout
    )


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``hamcheck ARGS`` in this process through the real entry point (its error
    handling included); returns (exit code, stdout, stderr). Faster than a subprocess and
    lets a test monkeypatch the run."""
    from hamcheck.cli.main import main

    capsys.readouterr()
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def plugin_roots(monkeypatch):
    """``add(root)``: entry-point discovery in this process on, seeing the distributions under
    the roots added (put on sys.path) and nothing installed in the environment."""
    from importlib.metadata import distributions

    import hamcheck.registry

    roots: list[str] = []

    def only_roots(group=None):
        found = [ep for d in distributions(path=roots) for ep in d.entry_points]
        return [ep for ep in found if group is None or ep.group == group]

    monkeypatch.delenv("HAMCHECK_DISABLE_PLUGINS", raising=False)
    monkeypatch.setattr(hamcheck.registry, "entry_points", only_roots)

    def add(root):
        roots.append(str(root))
        monkeypatch.syspath_prepend(str(root))
        return root

    return add


@pytest.fixture
def cli():
    return run_hamcheck


@pytest.fixture
def one_torch_thread():
    """torch at one thread for the test: tiny models on a shared 2-core machine would only
    stall on oversubscription."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def no_shipped_checkpoints(tmp_path_factory):
    """Point the shipped-checkpoint lookup at an empty folder (in-process and subprocesses), so
    pipeline tests do not change with what src/hamcheck/assets holds."""
    old = os.environ.get("HAMCHECK_ASSETS")
    os.environ["HAMCHECK_ASSETS"] = str(tmp_path_factory.mktemp("no-assets"))
    yield
    if old is None:
        os.environ.pop("HAMCHECK_ASSETS", None)
    else:
        os.environ["HAMCHECK_ASSETS"] = old


@pytest.fixture(scope="session")
def data_file(tmp_path_factory):
    """Six short 2dof trajectories in an HDF5 file: input for the tiny CLI runs."""
    import hamcheck.data

    path = tmp_path_factory.mktemp("data") / "train.h5"
    hamcheck.data.save(hamcheck.data.simulate("2dof", "sinusoidal", n=6, length=40, seed=0), path)
    return path


def with_integer_array(data_file: Path, out: Path, name: str, scale: float, dtype) -> Path:
    """A copy of the HDF5 dataset ``data_file`` at ``out`` whose array ``name`` is rounded to
    integers of ``dtype`` after multiplying by ``scale``: a file that an integer-writing tool
    might have made."""
    import shutil

    import h5py
    import numpy as np

    shutil.copyfile(data_file, out)
    with h5py.File(out, "r+") as f:
        values = np.rint(f[name][...] * scale).astype(dtype)
        del f[name]
        f.create_dataset(name, data=values)
    return out
