"""The shipped checkpoints: present, small, documented, and accurate against the oracle."""

import functools
import json
from pathlib import Path

import numpy as np
import pytest

import hamcheck.data
from hamcheck.evaluate import shipped_checkpoint
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.oracles import PinocchioHamiltonian
from hamcheck.train.hnn_accuracy import relative_error

ASSETS = Path(__file__).resolve().parents[1] / "src" / "hamcheck" / "assets"


DIFFUSION = ("dpf", "transformer")
#: Arms whose DPF and Transformer ship.
DIFFUSION_ARMS = ("2dof", "3dof")
# The Transformer generates all its 1000 rows for any request: its cases take seconds each.
SHIPPED_DIFFUSION = [
    pytest.param(arm, kind, marks=[pytest.mark.slow] if kind == "transformer" else [])
    for arm in DIFFUSION_ARMS
    for kind in DIFFUSION
]


def test_assets_are_small_and_documented():
    files = [p for p in ASSETS.rglob("*.pt")]
    assert files, "no shipped checkpoints"
    assert sum(p.stat().st_size for p in files) < 30e6
    readme = (ASSETS / "README.md").read_text()
    for path in files:
        rel = path.relative_to(ASSETS).as_posix()
        assert rel in readme, f"{rel} has no reproduction command in assets/README.md"
        if path.stem == "hnn":
            assert path.with_suffix(".accuracy.json").is_file()
        else:  # diffusion models: how they were trained, and how they score in the default eval
            record = json.loads(path.with_suffix(".train.json").read_text())
            assert record["train_command"].startswith(f"hamcheck train {path.stem}")
            assert record["data_sha256"] == load_checkpoint(path).config["data"]["sha256"]
            assert record["data"]["policy"] == "sinusoidal" and record["data"]["seed"] == 0
            losses = np.loadtxt(path.with_suffix(".loss.csv"), delimiter=",", skiprows=1)
            assert losses[-1, 0] == record["steps"] == len(losses)  # every step's loss
        assert path.with_suffix(".loss.png").is_file(), f"{rel} has no training curve"


@functools.cache  # loaded once per module: sampling leaves a generator as it was
def _shipped(kind: str, arm: str):
    from hamcheck import registry

    path = shipped_checkpoint(kind, arm)
    assert path is not None, f"no shipped {kind} for {arm}"
    return registry.get("generators", kind).load(arm, path)


@pytest.mark.parametrize(("arm", "kind"), SHIPPED_DIFFUSION)
def test_shipped_diffusion_models_sample_from_the_given_state(arm, kind):
    """Right shapes, the exact first state, finite, deterministic, and closer to its own
    reference than to another trajectory's: it uses its initial state and torques."""
    from hamcheck.metrics import rmse
    from hamcheck.types import SampleRequest, Trajectories

    gen = _shipped(kind, arm)
    fresh = hamcheck.data.simulate(arm, "sinusoidal", n=8, length=200, seed=4242)
    request = SampleRequest(None, fresh.q[:, 0], fresh.p[:, 0], fresh.tau, fresh.dt, seed=3)
    a, b = gen.sample(request), gen.sample(request)
    assert a.q.shape == fresh.q.shape and a.p.shape == fresh.p.shape
    assert np.array_equal(a.q[:, 0], fresh.q[:, 0]) and np.array_equal(a.p[:, 0], fresh.p[:, 0])
    assert np.isfinite(a.q).all() and np.isfinite(a.p).all()
    assert np.array_equal(a.q, b.q)
    other = np.roll(np.arange(fresh.n), 1)  # each sample scored against another reference
    shuffled = Trajectories(fresh.q[other], fresh.p[other], fresh.tau[other], fresh.dt)
    assert np.median(rmse(a, fresh)["q"]) < np.median(rmse(a, shuffled)["q"])


@pytest.mark.parametrize(("arm", "kind"), SHIPPED_DIFFUSION)
def test_shipped_diffusion_models_follow_their_initial_state(arm, kind):
    """Row 50 regressed on row 0 over 32 fresh trajectories, against MuJoCo's own slope on the
    same trajectories. Over these 10 ms the positions barely move (MuJoCo's q slope is 1.00);
    the momenta move more on 3dof (its p slopes are 0.91-1.01), hence the wider p tolerance.
    The first shipped 2dof (absolute-latent, ε-prediction) models scored 0.64-0.79 (DPF) and
    0.06-0.28 (Transformer): they pulled samples towards typical states
    (scripts/conditioning_check.py, docs/results.md)."""
    from hamcheck.types import SampleRequest

    gen = _shipped(kind, arm)
    fresh = hamcheck.data.simulate(arm, "sinusoidal", n=32, length=51, seed=4343)
    request = SampleRequest(None, fresh.q[:, 0], fresh.p[:, 0], fresh.tau, fresh.dt, seed=5)
    out = gen.sample(request)

    def slopes(q50, p50):
        first = np.concatenate([fresh.q[:, 0], fresh.p[:, 0]], -1)
        row50 = np.concatenate([q50, p50], -1)
        return np.array([np.polyfit(first[:, j], row50[:, j], 1)[0] for j in range(row50.shape[1])])

    model, mujoco = slopes(out.q[:, 50], out.p[:, 50]), slopes(fresh.q[:, 50], fresh.p[:, 50])
    dof = fresh.q.shape[-1]
    assert np.allclose(model[:dof], mujoco[:dof], atol=0.1), (model, mujoco)
    assert np.allclose(model[dof:], mujoco[dof:], atol=0.25), (model, mujoco)


@pytest.mark.parametrize(("arm", "kind"), SHIPPED_DIFFUSION)
def test_shipped_diffusion_models_beat_holding_still_and_follow_p0(arm, kind):
    """On 16 fresh trajectories of 250 rows, against holding the first state still (which
    scores about 4 against near-linear motion): median NMSE_q below it, and on 3dof median
    NMSE_p ten times below it too (tests/test_asset_targets.py holds the models to their
    accuracy targets).
    And the motion depends on the initial momentum the way MuJoCo's does: the cosine between
    the displacements q_T - q0 sampled from (q0, p0) and from (q0, -p0) with the same noise
    is closer to MuJoCo's own (-1.00 on 2dof, -0.20 on 3dof) than to the 1.00 of a model
    that ignores p0. The diffusion models shipped before the velocity latent and
    initial-state conditioning scored NMSE_q 8-18 on 2dof and a cosine of 1.00."""
    from hamcheck.metrics import nmse
    from hamcheck.oracles import MujocoOracle
    from hamcheck.types import SampleRequest, Trajectories

    gen = _shipped(kind, arm)
    fresh = hamcheck.data.simulate(arm, "sinusoidal", n=16, length=250, seed=4545)
    q0, p0 = fresh.q[:, 0], fresh.p[:, 0]
    out = gen.sample(SampleRequest(None, q0, p0, fresh.tau, fresh.dt, seed=9))
    flipped = gen.sample(SampleRequest(None, q0, -p0, fresh.tau, fresh.dt, seed=9))
    held = Trajectories(*(np.repeat(x[:, :1], fresh.length, 1) for x in (fresh.q, fresh.p)),
                        fresh.tau, fresh.dt)  # fmt: skip
    model, hold = nmse(out, fresh), nmse(held, fresh)
    assert np.median(model["q"]) < np.median(hold["q"]), np.median(model["q"])
    if arm == "3dof":
        assert np.median(model["p"]) < 0.1 * np.median(hold["p"]), np.median(model["p"])

    def cosine(a, b):
        a, b = a.q[:, -1] - q0, b.q[:, -1] - q0
        return np.median(
            (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
        )

    oracle = MujocoOracle(arm)
    mujoco = cosine(fresh, oracle.rollout(q0, -p0, fresh.tau, fresh.dt))
    assert cosine(out, flipped) < (1 + mujoco) / 2, (cosine(out, flipped), mujoco)


#: Each shipped model's documented training set (hamcheck simulate ARM --policy sinusoidal
#: --n N --length 1000 --seed 0 --momenta mujoco; src/hamcheck/assets/README.md).
TRAINING_SETS = {"2dof/dpf": ("2dof", 2000), "2dof/transformer": ("2dof", 2000),
                 "3dof/dpf": ("3dof", 2000), "3dof/transformer": ("3dof", 2000),
                 "3dof/hnn": ("3dof", 4000), "2dof/hnn": ("2dof", 400)}  # fmt: skip


def _record(model: str) -> dict:
    suffix = ".accuracy.json" if model.endswith("hnn") else ".train.json"
    return json.loads((ASSETS / f"{model}{suffix}").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("model", sorted(TRAINING_SETS))
def test_shipped_checkpoints_were_trained_on_the_documented_data(model):
    """Re-simulate the head of each documented training set (its first 50 trajectories, from
    the rounds the whole set starts with): its hash is the one the training record keeps,
    beside the whole set's, which the checkpoint records. (The heads of the shipped models'
    sets were recorded from the whole sets, re-simulated to the checkpoints' hashes.)"""
    arm, n = TRAINING_SETS[model]
    record = _record(model)
    assert record["data_sha256"] == load_checkpoint(ASSETS / f"{model}.pt").config["data"]["sha256"]
    assert record["data_head"]["n"] == 50
    assert _head_sha256(arm, n, record["data_head"]["n"]) == record["data_head"]["sha256"]


@functools.cache  # the DPF and the Transformer of an arm share their training set
def _head_sha256(arm: str, n: int, k: int) -> str:
    from hamcheck.files import data_sha256

    head = hamcheck.data.simulate(arm, "sinusoidal", n, 1000, seed=0, momenta="mujoco", head=k)
    return data_sha256(head)


#: The shipped HNNs and bounds on their relative gradient errors (∂H/∂q, ∂H/∂p) on fresh
#: trajectories, above what was measured: 2dof 3.1 % / 3.0 % held out; 3dof 1.3 % / 3.7 % held
#: out and 0.8 % / 1.6 % on these states (the 3dof HNN before it, without the trig features
#: and on half the data: 1.8 % / 4.8 %). The paper's MLP kinetic energy scores 32 % on 3dof.
SHIPPED_HNN = [("2dof", 0.08, 0.08), ("3dof", 0.03, 0.04)]


@pytest.mark.parametrize(("arm", "max_dq", "max_dp"), SHIPPED_HNN)
def test_shipped_hnn_matches_the_oracle_on_fresh_trajectories(arm, max_dq, max_dp):
    from hamcheck.nn.hnn import HNNHamiltonian

    path = shipped_checkpoint("hnn", arm)
    assert path is not None
    learned = HNNHamiltonian.from_checkpoint(path, arm=arm)
    # a seed the checkpoint never saw (it was trained on seed 0)
    fresh = hamcheck.data.simulate(arm, "sinusoidal", n=20, length=1000, seed=4242)
    q, p = fresh.q[:, 1:-1:10], fresh.p[:, 1:-1:10]
    dq, dp = learned.grad(q, p)
    gq, gp = PinocchioHamiltonian(arm).grad(q, p)
    assert relative_error(np.asarray(dq), gq) < max_dq
    assert relative_error(np.asarray(dp), gp) < max_dp
