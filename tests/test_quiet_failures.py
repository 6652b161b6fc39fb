"""Quiet failures of the simulator made loud once, and bad numbers refused up front.

MuJoCo's own warnings (an unstable state) are counted into one ``hamcheck: warning:`` line
per command, with no MUJOCO_LOG.TXT in the working folder; an unstable trajectory is NaN from
MuJoCo's reset on, so simulate rejects it and the oracle refuses it. Thresholds, init ranges
and guidance numbers that mean nothing are one line and exit 2 before any work."""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

import hamcheck
from conftest import run_hamcheck, run_main
from hamcheck.errors import InputError
from hamcheck.mujoco_warnings import MujocoWarning, Tally, captured, collected, kind_of

EVAL = ["eval", "--generator", "hold", "--guidance", "snis", "--energy", "pinocchio", "--n", "2",
        "--policies", "zero", "--baselines", "none", "--quiet", "--no-figures"]  # fmt: skip
SIMULATE = ["simulate", "--n", "2", "--length", "5", "--quiet"]
MESSAGE = "Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable. Time = 0.0000."


@pytest.fixture(scope="module", autouse=True)
def _without_shipped_checkpoints(no_shipped_checkpoints):
    """The eval refusals come before any checkpoint is looked for, whatever ships."""


def _one_error(code: int, err: str) -> str:
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("hamcheck: error: "), err
    return lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--max-qvel", "nan"], "max_qvel must be a positive number"),
        (["--max-qacc", "nan"], "max_qacc must be a positive number"),
        (["--max-energy", "nan"], "max_energy must be a positive number"),
        (["--max-energy-growth", "nan"], "max_energy_growth must be a positive number"),
        (["--max-qvel", "-1"], "Invalid value for '--max-qvel'"),
        (["--init-range", "7"], "init_range must be in (0, 2π]"),
        (["--init-range", "nan"], "init_range must be in (0, 2π]"),
        (["--init-range", "inf"], "init_range must be in (0, 2π]"),
    ],
)
def test_simulate_refuses_numbers_that_mean_nothing(capsys, tmp_path, args, message):
    out = tmp_path / "d.h5"
    code, _, err = run_main(capsys, *SIMULATE, *args, "--out", out)
    assert message in _one_error(code, err)
    assert not out.exists()


def test_simulate_takes_inf_as_a_filter_off_and_a_full_turn(capsys, tmp_path):
    out = tmp_path / "d.h5"
    code, _, err = run_main(capsys, *SIMULATE, "--max-qvel", "inf", "--init-range",
                            repr(2 * math.pi), "--out", out)  # fmt: skip
    assert code == 0 and out.exists(), err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--lam", "nan"], "Invalid value for '--lam': 'nan' is not a number"),
        (["--eta", "nan"], "Invalid value for '--eta': 'nan' is not a number"),
        (["--guidance-option", "lam=NaN"], "option 'lam' takes a number, got nan"),
        (["--lam", "inf"], "SNIS lambda must be a finite number >= 0, got inf"),
        (["--lag", "50", "--lengths", "50,100"], "--lag 50 is not shorter than the shortest"),
        (["--guidance-option", "lag=80", "--lengths", "100,60"], "--lag 80 is not shorter"),
    ],
)
def test_eval_refuses_guidance_numbers_that_mean_nothing(capsys, tmp_path, args, message):
    out = tmp_path / "o"
    code, _, err = run_main(capsys, *EVAL, *args, "--out", out)
    assert message in _one_error(code, err)
    assert not out.exists()


def test_eval_lag_cut_lets_a_long_lag_be_cut_on_short_lengths(capsys, tmp_path):
    out = tmp_path / "o"
    args = [a if a != "hold" else "dpf" for a in EVAL]  # hold takes no guidance
    shipped = Path(hamcheck.__file__).parent / "assets" / "2dof" / "dpf.pt"
    code, _, err = run_main(capsys, *args, "--checkpoint", shipped, "--steps", "2",
                            "--no-compare", "--lag", "5",
                            "--lengths", "5,10", "--lag-cut", "--out", out)  # fmt: skip
    assert code == 0, err
    assert (out / "metrics.csv").exists()


def test_the_strategies_refuse_non_finite_numbers():
    from hamcheck.guidance.gradient import GradientGuidance
    from hamcheck.guidance.snis import SNISGuidance

    for bad in (math.nan, math.inf):
        with pytest.raises(InputError, match="finite"):
            SNISGuidance("pinocchio", lam=bad)
        with pytest.raises(InputError, match="finite"):
            SNISGuidance("pinocchio", noise_eta=bad)
        with pytest.raises(InputError, match="finite"):
            GradientGuidance("pinocchio", eta=bad)


def _unstable_batch() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Six 2dof starts: 1 and 4 far too fast (MuJoCo stops them at once), 2 driven by a torque
    that overflows from row 10 on; the rest tame."""
    rng = np.random.default_rng(0)
    q0, qdot0 = rng.uniform(-1, 1, (2, 6, 2))
    tau = 0.1 * rng.normal(size=(6, 30, 2))
    qdot0[[1, 4]] = 1e6
    tau[2, 10:] = 1e30
    return q0, qdot0, tau


@pytest.mark.parametrize("substeps", [1, 3])
def test_an_unstable_trajectory_is_nan_from_the_reset_and_the_rest_are_untouched(
    capfd, monkeypatch, tmp_path, substeps
):
    from hamcheck.arms import load
    from hamcheck.data.rollout import rollout

    arm = load("2dof")
    monkeypatch.chdir(tmp_path)
    q0, qdot0, tau = _unstable_batch()
    with pytest.warns(MujocoWarning, match=r"warned 3 times .*QACC: 3.*3 simulated traj"):
        qpos, qvel = rollout(arm, q0, qdot0, tau, 2e-4, substeps=substeps, nthread=2)
    bad = np.isnan(qpos).any(axis=2)
    assert bad.sum(axis=1).tolist() == [0, 29, 20, 0, 29, 0]  # row 0 is the given state
    assert np.flatnonzero(bad[2])[0] == 10 and np.array_equal(np.isnan(qvel), np.isnan(qpos))
    tame = [0, 3, 5]
    alone = rollout(arm, q0[tame], qdot0[tame], tau[tame], 2e-4, substeps=substeps)
    assert np.array_equal(alone[0], qpos[tame]) and np.array_equal(alone[1], qvel[tame])
    assert "WARNING" not in capfd.readouterr().err  # MuJoCo printed nothing itself
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_the_mujoco_oracle_refuses_an_unstable_reference():
    from hamcheck.oracles import MujocoOracle

    q0, qdot0, tau = _unstable_batch()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MujocoWarning)
        with pytest.raises(InputError, match=r"unstable on trajectories \[1, 2, 4\]"):
            MujocoOracle("2dof").rollout(q0, np.zeros_like(q0), tau, 2e-4, qdot0=qdot0)


def _step_once(**state: float) -> None:
    """One mj_step of a fresh 2dof MjData (MuJoCo warns once per MjData) with ``state`` set."""
    import mujoco

    from hamcheck.arms import load

    model = load("2dof").model
    data = mujoco.MjData(model)
    for name, value in state.items():
        getattr(data, name)[:] = value
    mujoco.mj_step(model, data)


def test_a_scope_counts_into_the_enclosing_one_and_restores_the_handler(capfd):
    import mujoco

    before = mujoco.get_mju_user_warning()
    with collected() as outer:
        with captured():
            assert mujoco.get_mju_user_warning() is not before
            for _ in range(3):
                _step_once(qfrc_applied=1e30)
        with warnings.catch_warnings():
            warnings.simplefilter("error", MujocoWarning)  # enclosed: no Python warning
            with captured() as inner:
                _step_once(qvel=1e11)
    assert inner.count == 1 and outer.count == 4
    assert mujoco.get_mju_user_warning() is before
    assert outer.summary() == (
        "MuJoCo warned 4 times (Nan, Inf or huge value in QACC: 3; Nan, Inf or huge value in "
        "QVEL: 1)"
    )
    assert "WARNING" not in capfd.readouterr().err
    assert kind_of(MESSAGE) == "Nan, Inf or huge value in QACC"
    assert "trajectory went unstable" in Tally(stopped=1).summary()


def _manipulator() -> str:
    dm_control = pytest.importorskip("dm_control")
    return str(Path(dm_control.__file__).parent / "suite" / "manipulator.xml")


def test_an_unstable_simulate_says_so_in_one_line_and_leaves_no_log_file(tmp_path):
    # dm_control's manipulator goes unstable at this step in most draws; every filter is off,
    # so only MuJoCo's instability rejects a draw.
    import re

    from hamcheck.data import load

    arm, out = _manipulator(), tmp_path / "m.h5"
    off = [x for f in ("--max-qvel", "--max-qacc", "--max-energy", "--max-energy-growth")
           for x in (f, "inf")]  # fmt: skip
    proc = run_hamcheck(*SIMULATE, "--arm", arm, *off, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    ours = [x for x in lines if x.startswith("hamcheck: warning: MuJoCo")]
    assert len(ours) == 1, proc.stderr[-2000:]
    found = re.match(r"hamcheck: warning: MuJoCo warned (\d+) times \(Nan, Inf or huge", ours[0])
    assert found, ours[0]
    count = int(found.group(1))
    assert f": {count} simulated trajectories went unstable, and none is kept" in ours[0]
    assert not any("WARNING" in x for x in lines), proc.stderr[-2000:]
    assert load(out).meta["rejected"]["non_finite"] == count > 0
    assert os.listdir(tmp_path) == [out.name]  # no MUJOCO_LOG.TXT
