"""``pip install hamcheck`` without extras: the numpy metrics and the data files work; every
command that needs the simulator, the oracle or the figures says which extra to install, in
one line and exit code 2. A subprocess whose ``sitecustomize`` makes ``import mujoco``,
``import pinocchio`` and ``import matplotlib`` fail stands in for that install."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import SRC, run_hamcheck, run_python

ROOT = Path(__file__).resolve().parents[1]
SIM = ("mujoco", "pinocchio")
FIGURES = ("matplotlib",)
BLOCKER = """
import sys

BLOCKED = {blocked!r}


class _NotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, _NotInstalled())
"""
TINY = ("--n", "2", "--lengths", "20", "--policies", "gp", "--quiet", "--baselines", "none")


def _env(tmp_path: Path, blocked: tuple[str, ...]) -> dict[str, str]:
    folder = tmp_path / f"without-{'-'.join(blocked)}"
    folder.mkdir(exist_ok=True)
    (folder / "sitecustomize.py").write_text(BLOCKER.format(blocked=set(blocked)))
    return {"PYTHONPATH": f"{folder}:{SRC}"}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A dataset simulated here (with the simulator), the same as an .npz, an HNN copy."""
    import hamcheck.data

    d = tmp_path_factory.mktemp("light")
    traj = hamcheck.data.simulate("2dof", "gp", n=2, length=30, seed=0)
    hamcheck.data.save(traj, d / "d.h5")
    np.savez(d / "d.npz", q=traj.q, p=traj.p, tau=traj.tau, dt=traj.dt)
    shutil.copy(SRC / "hamcheck" / "assets" / "2dof" / "hnn.pt", d / "hnn.pt")
    return d


def test_the_blocker_blocks(tmp_path):
    code = "import importlib\nfor m in ('mujoco', 'pinocchio', 'matplotlib'):\n"
    code += "    try:\n        importlib.import_module(m)\n    except ImportError:\n"
    code += "        print('blocked', m)\n"
    res = run_python(code, env=_env(tmp_path, SIM + FIGURES))
    assert res.stdout.split() == ["blocked", "mujoco", "blocked", "pinocchio", "blocked",
                                  "matplotlib"], res.stderr  # fmt: skip


def test_metrics_and_data_files_work_without_the_simulator(tmp_path, files):
    code = f"""
import numpy as np
import hamcheck.metrics as M
from hamcheck.data import load, save

traj = load({str(files / "d.h5")!r})
save(traj, {str(tmp_path / "copy.h5")!r})
again = load({str(tmp_path / "copy.h5")!r})
assert np.array_equal(again.q, traj.q) and again.meta["arm"] == "2dof"
H = M.QuadraticHamiltonian(np.eye(2), np.eye(2))
values = [M.hamres(traj, H), M.hamres_robust(traj, H), M.power_residual(traj, H),
          M.rmse(traj, again)["q"], M.nmse(traj, again)["p"]]
print(" ".join(repr(float(v[0])) for v in values))
"""
    res = run_python(code, env=_env(tmp_path, SIM + FIGURES))
    assert res.returncode == 0, res.stderr
    got = [float(x) for x in res.stdout.split()]
    # the same numbers as here, where everything is installed
    import hamcheck.metrics as M
    from hamcheck.data import load

    traj = load(files / "d.h5")
    h = M.QuadraticHamiltonian(np.eye(2), np.eye(2))
    want = [M.hamres(traj, h)[0], M.hamres_robust(traj, h)[0], M.power_residual(traj, h)[0]]
    np.testing.assert_allclose(got[:3], want, rtol=1e-12)
    assert got[3:] == [0.0, 0.0]


def _one_line(res, extra: str) -> str:
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stdout[-500:] + res.stderr
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), res.stderr
    assert f"which is not installed: pip install 'hamcheck[{extra}]'" in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("name", "args"),
    [
        ("simulate", ["simulate", "--arm", "2dof", "--policy", "gp", "--n", "2", "--out", "{out}"]),
        ("score", ["score", "{files}/d.h5", "--out", "{out}"]),
        ("score", ["score", "{files}/d.npz", "--arm", "2dof", "--out", "{out}"]),
        ("eval", ["eval", "--generator", "hold", *TINY, "--out", "{out}"]),
        ("bench oracle", ["bench", "oracle"]),
    ],
)
def test_a_command_that_needs_the_simulator_names_its_extra(tmp_path, files, name, args):
    out = tmp_path / "out"
    argv = [a.format(out=out, files=files) for a in args]
    line = _one_line(run_hamcheck(*argv, env=_env(tmp_path, SIM)), "sim")
    assert line.startswith(f"hamcheck: error: {name} needs ")
    assert not out.exists()


def test_without_pinocchio_alone_the_message_names_it(tmp_path, files):
    res = run_hamcheck("score", str(files / "d.h5"), "--quiet", env=_env(tmp_path, ("pinocchio",)))
    assert "score needs pinocchio, which" in _one_line(res, "sim")


def test_a_training_curve_needs_the_figures_extra(tmp_path, files):
    res = run_hamcheck("report", str(files / "hnn.pt"), env=_env(tmp_path, FIGURES))
    assert "report needs matplotlib" in _one_line(res, "figures")
    assert not (files / "hnn.loss.png").exists()


def test_eval_and_report_leave_the_figures_out_with_one_note(tmp_path):
    env = {**_env(tmp_path, FIGURES), "HAMCHECK_ASSETS": str(tmp_path / "no-assets")}
    out = tmp_path / "run"
    res = run_hamcheck("eval", "--generator", "hold", *TINY, "--out", str(out), env=env)
    assert res.returncode == 0, res.stderr
    note = "hamcheck: note: no figures: they need matplotlib, which is not installed: "
    note += "pip install 'hamcheck[figures]'"
    assert res.stderr.strip().splitlines() == [note]
    assert (out / "metrics.csv").is_file() and not list(out.glob("*.png"))
    assert "figures: none" in res.stdout
    again = run_hamcheck("report", str(out), env=env)
    assert again.returncode == 0, again.stderr
    assert again.stderr.strip().splitlines() == [note]
    assert "HamRes(oracle)" in again.stdout and not list(out.glob("*.png"))


def test_the_extras_the_messages_name_install_those_packages():
    from hamcheck.errors import EXTRAS

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]

    def names(requirements):
        return {r.split(">")[0].split("=")[0].split("[")[0].strip() for r in requirements}

    assert set(EXTRAS.values()) <= set(extras)
    assert {"mujoco", "pin"} <= names(extras[EXTRAS["mujoco"]])  # pin is pinocchio's wheel
    assert EXTRAS["pinocchio"] == EXTRAS["mujoco"]
    assert "matplotlib" in names(extras[EXTRAS["matplotlib"]])
    heavy = {"mujoco", "pin", "matplotlib", "torch", "jax", "distributed"}
    assert not heavy & names(project["dependencies"])  # the base install is the light one
    bundled = extras["all"][0]
    assert all(extra in bundled for extra in set(EXTRAS.values()))
    dev = next(r for r in extras["dev"] if r.startswith("hamcheck["))  # the tests use every extra
    assert set(dev[len("hamcheck[") : -1].split(",")) == {"all", "robots"}
