"""The ``dpf`` and ``transformer`` generators: protocol, determinism, lengths, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import hamcheck
from diffusion_helpers import oscillator_data, request_from
from hamcheck.errors import InputError
from hamcheck.generators.base import generator_causal, generator_max_length
from hamcheck.generators.dpf import DPF
from hamcheck.generators.transformer import TransformerDiffusion
from hamcheck.nn.checkpoint import load_checkpoint
from hamcheck.train.diffusion_presets import DPF_PRESETS, TRANSFORMER_PRESETS
from hamcheck.train.diffusion_training import train_diffusion
from hamcheck.types import check_answer

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data():
    return oscillator_data()


@pytest.fixture(scope="module")
def dpf_path(tmp_path_factory, data):
    out = tmp_path_factory.mktemp("dpf") / "dpf.pt"
    train_diffusion(data, DPF_PRESETS["tiny"], out, arm="2dof", progress=False)
    return out


@pytest.fixture(scope="module")
def transformer_path(tmp_path_factory, data):
    out = tmp_path_factory.mktemp("tr") / "transformer.pt"
    train_diffusion(data, TRANSFORMER_PRESETS["tiny"], out, arm="2dof", progress=False)
    return out


@pytest.mark.parametrize("length", [40, 25, 7, 2, 90])  # seen, unseen, longer than training
def test_dpf_any_length_starts_at_the_given_state(dpf_path, data, length):
    gen = DPF.load("2dof", dpf_path)
    request = request_from(data, n=3, length=length, seed=5)
    traj = gen.sample(request, None)
    check_answer(request, traj)
    assert traj.q.shape == (3, length, 2) and traj.tau.shape == (3, length, 2)
    assert np.array_equal(traj.q[:, 0], request.q0) and np.array_equal(traj.p[:, 0], request.p0)
    assert np.isfinite(traj.q).all() and traj.dt == request.dt


def test_dpf_deterministic_per_seed(dpf_path, data):
    gen = DPF.load("2dof", dpf_path)
    a = gen.sample(request_from(data, seed=3), "none")
    b = DPF.load("2dof", dpf_path).sample(request_from(data, seed=3), "none")
    c = gen.sample(request_from(data, seed=4), "none")
    assert np.array_equal(a.q, b.q) and np.array_equal(a.p, b.p)
    assert not np.allclose(a.q[:, 1:], c.q[:, 1:])


def test_dpf_sampler_options(dpf_path, data):
    gen = DPF.load("2dof", dpf_path, steps=5, eta=0.5, clip=None, context_ratio=0.25)
    assert len(gen.sampler.timesteps) == 5 and gen.sampler.timesteps[0] == 999
    traj = gen.sample(request_from(data, n=2, length=11), None)
    assert traj.length == 11
    with pytest.raises(InputError, match="unknown dpf options"):
        DPF.load("2dof", dpf_path, m=4)


def test_transformer_generates_whole_and_trims(transformer_path, data):
    gen = TransformerDiffusion.load("2dof", transformer_path)
    for length in (32, 10):
        request = request_from(data, n=2, length=length, seed=1)
        traj = check_answer(request, gen.sample(request, None))
        assert traj.length == length
    again = gen.sample(request_from(data, n=2, length=10, seed=1), None)
    assert np.array_equal(again.q, traj.q)
    with pytest.raises(InputError, match="cannot answer a request of 33"):
        gen.sample(request_from(data, n=2, length=33), None)
    assert generator_max_length(gen) == gen.model.arch.length == 32
    assert not generator_causal(gen)


def test_dpf_declares_any_length_and_not_causal(dpf_path):
    gen = DPF.load("2dof", dpf_path)
    assert generator_max_length(gen) is None and not generator_causal(gen)


def test_checkpoint_carries_config_stats_hash_version(dpf_path):
    ckpt = load_checkpoint(dpf_path, kind="dpf")
    cfg = ckpt.config
    assert cfg["arm"]["name"] == "2dof" and cfg["model"]["network"] == "dpf"
    assert len(cfg["normalisation"]["state_mean"]) == 4 and len(cfg["data"]["sha256"]) == 64
    assert cfg["versions"]["hamcheck"] == hamcheck.__version__
    assert cfg["versions"]["torch"] == torch.__version__
    assert cfg["training"]["step"] == DPF_PRESETS["tiny"].training.steps
    assert any(k.startswith("ema.") for k in ckpt.tensors)


def test_wrong_arm_wrong_kind_and_corrupted_files_are_input_errors(dpf_path, tmp_path):
    with pytest.raises(InputError, match="trained on arm '2dof'"):
        DPF.load("3dof", dpf_path)
    with pytest.raises(InputError, match="expected a 'transformer'"):
        TransformerDiffusion.load("2dof", dpf_path)
    broken = tmp_path / "broken.pt"
    broken.write_bytes(dpf_path.read_bytes()[:300])
    with pytest.raises(InputError, match="corrupted"):
        DPF.load("2dof", broken)
    with pytest.raises(InputError, match="needs a checkpoint"):
        DPF.load("2dof", None)


def test_resume_continues_exactly(tmp_path, data):
    preset = DPF_PRESETS["tiny"]
    straight = train_diffusion(data, preset, tmp_path / "a.pt", steps=8, progress=False)
    first = train_diffusion(
        data, preset, tmp_path / "b.pt", steps=4, progress=False, command="hamcheck train dpf A"
    )
    resumed = train_diffusion(
        data, preset, tmp_path / "b.pt", steps=8, resume=True, progress=False, command="B"
    )
    assert resumed.losses == straight.losses
    # The checkpoint keeps every command that trained it and the summed training time.
    training = resumed.config["training"]
    assert training["commands"] == ["hamcheck train dpf A", "B"]
    assert training["seconds"] >= first.config["training"]["seconds"] > 0
    for (name, a), b in zip(
        straight.model.state_dict().items(), resumed.model.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), name
    with pytest.raises(InputError, match="other data"):
        train_diffusion(
            oscillator_data(seed=9), preset, tmp_path / "b.pt", resume=True, progress=False
        )


def test_training_lowers_the_loss(data):
    result = train_diffusion(data, DPF_PRESETS["tiny"], steps=60, progress=False)
    first, last = np.mean(result.losses[:10]), np.mean(result.losses[-10:])
    assert last < first


@pytest.mark.parametrize("use_transformer", [False, True])
def test_observed_prefix_is_kept_exactly(dpf_path, transformer_path, data, use_transformer):
    gen = (
        TransformerDiffusion.load("2dof", transformer_path)
        if use_transformer
        else DPF.load("2dof", dpf_path)
    )
    request = request_from(data, n=3, length=20, seed=2)
    prefix = (data.q[:3, :6], data.p[:3, :6])
    traj = gen.sample(request, None, prefix=prefix)
    assert np.array_equal(traj.q[:, :6], prefix[0]) and np.array_equal(traj.p[:, :6], prefix[1])
    plain = gen.sample(request, None)
    assert not np.allclose(traj.q[:, 6:], plain.q[:, 6:])  # the prefix conditions the rest
    with pytest.raises(InputError, match="row 0"):
        gen.sample(request, None, prefix=(data.q[:3, 1:7], data.p[:3, 1:7]))


@pytest.mark.parametrize("fast", [True, False])
def test_network_reads_the_initial_state_clean_as_a_step_zero_token(dpf_path, data, fast):
    gen = DPF.load("2dof", dpf_path)
    gen.fast = fast  # the sampler's fast path, or the reference path it is tested against
    seen = []
    hook = gen.model.net.register_forward_pre_hook(lambda mod, args: seen.append(args))
    try:
        request = request_from(data, n=2, length=9)
        gen.sample(request, None)
    finally:
        hook.remove()
    s0 = torch.as_tensor(np.concatenate([request.q0, request.p0], -1), dtype=torch.float32)
    x, steps, _, _, context = seen[0]
    assert len(seen) == 20 and steps[:, 1:].eq(999).all() and steps[:, 0].eq(0).all()
    assert torch.allclose(x[:, 0], gen.model.states.normalise(s0))
    if fast:  # the context pairs as indices of the queries: row 0 (clean, step 0) first
        assert context.dtype == torch.long and context[:, 0].eq(0).all()
        return
    ctx_states, _, ctx_steps = context
    assert torch.equal(ctx_states[:, 0], x[:, 0]) and ctx_steps[:, 0].eq(0).all()


def test_default_clip_keeps_samples_in_the_training_range(dpf_path, data):
    gen = DPF.load("2dof", dpf_path)
    # The clip bounds average velocities since row 0 (rows at the training spacing here),
    # measured from the velocity prior's.
    assert gen.model.representation == "velocity" and gen.model.prior is not None
    traj = gen.sample(request_from(data, n=4, length=30, seed=8), None)

    def velocities(q, p):
        s = np.concatenate([q, p], -1)
        t = np.arange(1, s.shape[1])[None, :, None]
        prior = gen.model.baseline(torch.as_tensor(s[:, 0], dtype=torch.float32)).numpy()
        return ((s[:, 1:] - s[:, :1]) / t - prior[:, None]).reshape(-1, 4)

    moves, train = velocities(traj.q, traj.p), velocities(data.q, data.p)
    assert (moves >= train.min(0) - 1e-4).all() and (moves <= train.max(0) + 1e-4).all()
    unclipped = DPF.load("2dof", dpf_path, clip=None).sample(request_from(data, n=4, seed=8), None)
    wild = velocities(unclipped.q, unclipped.p)
    assert (np.abs(wild) > np.abs(train).max(0)).any()  # what the clip is there for
