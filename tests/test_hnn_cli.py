"""``hamcheck train hnn``: lazy imports, errors as one line, and an end-to-end run on
simulated 2dof data that writes the checkpoint and the accuracy report, then resumes."""

import json

import pytest

from conftest import run_hamcheck, run_python
from hamcheck.files import data_head_sha256


def test_help_does_not_import_torch():
    code = (
        "import sys\n"
        "from hamcheck.cli.main import main\n"
        "for args in (['--help'], ['train', '--help'], ['train', 'hnn', '--help']):\n"
        "    try:\n"
        "        main(args)\n"
        "    except SystemExit:\n"
        "        pass\n"
        "print('TORCH' if 'torch' in sys.modules else 'NO-TORCH')\n"
    )
    r = run_python(code)
    assert r.returncode == 0, r.stderr
    assert "--preset [cpu|paper|tiny]" in r.stdout
    assert r.stdout.strip().endswith("NO-TORCH")


def test_missing_data_is_one_line_exit_2(tmp_path):
    r = run_hamcheck("train", "hnn", "--data", str(tmp_path / "no.h5"), "--out", "x.pt")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "does not exist" in r.stderr


@pytest.mark.parametrize(("option", "value"), [("--preset", "huge"), ("--kinetic", "cubic")])
def test_a_bad_choice_is_one_line_exit_2(tmp_path, option, value):
    r = run_hamcheck("train", "hnn", "--data", "d.h5", "--out", "x.pt", option, value)
    assert r.returncode == 2 and f"Invalid value for '{option}': '{value}'" in r.stderr
    assert r.stderr.strip().count("\n") == 0, r.stderr
    assert "see 'hamcheck train hnn --help'" in r.stderr


@pytest.mark.slow
def test_train_hnn_end_to_end_and_resume(tmp_path):
    import hamcheck.data as data_mod
    from hamcheck.arms import load

    arm = load("2dof")
    traj = data_mod.simulate(arm, "sinusoidal", n=6, length=60, seed=0)
    data = tmp_path / "train.h5"
    data_mod.save(traj, data)
    out = tmp_path / "hnn.pt"
    args = ["train", "hnn", "--data", str(data), "--out", str(out), "--preset", "tiny"]
    r = run_hamcheck(*args, "--epochs", "2", "--no-progress", "--arm", "2dof")
    assert r.returncode == 0, r.stderr
    # The line ends with the run's throughput: epochs/s, optimiser steps/s, states/s, FLOP/s.
    line = r.stdout.strip().splitlines()[0]
    for part in (" epochs/s, ", " steps/s, ", " states/s, ", " GFLOP/s (", "% of matmul)"):
        assert part in line, line
    report = json.loads((tmp_path / "hnn.accuracy.json").read_text())
    assert report["arm"]["name"] == "2dof" and report["arm"]["sha256"] == arm.sha256
    assert report["epochs"] == 2 and "vector_field_r2" in report
    assert (
        report["data_head"]
        == data_head_sha256(traj)
        == {"n": traj.n, "sha256": report["data_sha256"]}
    )
    assert report["reference"] == "PinocchioHamiltonian"
    assert report["vs_reference"]["rel_err_dH_dq"] > 0
    throughput = report["throughput"]
    assert throughput["epochs"] == 2 and throughput["flop_per_s"] > 0
    from hamcheck.nn.checkpoint import load_checkpoint

    assert load_checkpoint(out).config["training"]["throughput"] == throughput
    r = run_hamcheck(*args, "--epochs", "3", "--resume", "--no-progress", "--arm", "2dof")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "hnn.accuracy.json").read_text())["epochs"] == 3
    r = run_hamcheck(*args, "--resume", "--seed", "4", "--arm", "2dof")
    assert r.returncode == 2 and "seed" in r.stderr
    # the checkpoint serves `hamcheck score` as its Hamiltonian, σ_q, σ_p included
    r = run_hamcheck(
        "score", str(data), "--arm", "2dof", "--hamiltonian", str(out), "--json", "--quiet"
    )
    assert r.returncode == 0, r.stderr
    assert str(out) in r.stdout and "hamres_robust" in r.stdout
