"""The shipped checkpoints: present, small, documented, and accurate against the oracle."""

from pathlib import Path

import numpy as np

import hamcheck.data
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.train.hnn_accuracy import relative_error

ASSETS = Path(__file__).resolve().parents[1] / "src" / "hamcheck" / "assets"


def test_assets_are_small_and_documented():
    files = [p for p in ASSETS.rglob("*.pt")]
    assert files, "no shipped checkpoints"
    assert sum(p.stat().st_size for p in files) < 30e6
    readme = (ASSETS / "README.md").read_text()
    for path in files:
        rel = path.relative_to(ASSETS).as_posix()
        assert rel in readme, f"{rel} has no reproduction command in assets/README.md"
        assert path.with_suffix(".accuracy.json").is_file()


def test_shipped_2dof_hnn_matches_the_oracle_on_fresh_trajectories():
    from hamcheck.nn.hnn import HNNHamiltonian

    path = shipped_checkpoint("hnn", "2dof")
    assert path is not None
    learned = HNNHamiltonian.from_checkpoint(path, arm="2dof")
    # a seed the checkpoint never saw (it was trained on seed 0)
    fresh = hamcheck.data.simulate("2dof", "sinusoidal", n=20, length=1000, seed=4242)
    q, p = fresh.q[:, 1:-1:10], fresh.p[:, 1:-1:10]
    dq, dp = learned.grad(q, p)
    gq, gp = PinocchioHamiltonian("2dof").grad(q, p)
    # measured 3.1 % / 3.0 % on the held-out split; allow for another draw of states
    assert relative_error(np.asarray(dq), gq) < 0.08
    assert relative_error(np.asarray(dp), gp) < 0.08
