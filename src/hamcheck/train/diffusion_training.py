"""Training of the diffusion generators (Algorithm 1), shared by ``dpf`` and ``transformer``.

Per step: a batch of trajectories, one diffusion step k per trajectory, an ε- or
v-prediction loss on the query states (``DiffusionTraining.prediction``), in the latent of
``DiffusionTraining.representation``. DPF: N_q ~ U(query_fractions · T) first rows as
queries, N_c ~ U{1..N_q-1} first pairs as context, both noised at the same k. Transformer: the first L rows, whole.
AdamW, linear warmup then cosine decay, gradient clipping, EMA weights (what sampling uses),
a tqdm bar on stderr, and atomic checkpoints every ``checkpoint_every`` steps (and on
Ctrl-C) that resume exactly: the batch of step i is a function of (seed, i, rank) only. The
loop, its checkpoints, Ctrl-C and the resume rules are :mod:`hamcheck.train.loop`'s, shared
with the HNN; ``hamcheck train dpf|transformer``'s job is :mod:`hamcheck.train.diffusion_job`.

Under ``torchrun`` (WORLD_SIZE > 1) the model is wrapped in DistributedDataParallel (gloo on
CPU, nccl on CUDA, each rank on its own GPU: ``hamcheck.devices.rank_device``); each rank draws
its own share of the global batch and rank 0 writes. A process group initialised for the run
is taken down when training returns or fails (:mod:`hamcheck.train.distributed`).

Each call records its throughput (``config["training"]["throughput"]``,
:mod:`hamcheck.train.throughput`): optimiser steps/s, trajectories/s, and the FLOP/s of the
steps against a float32 matmul. A DPF step's FLOPs depend on its N_q and N_c; they are counted
after the loop on copies, once per N_q and once more for the cost of a context pair.
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch

from hamcheck.devices import check_rank_device, world_size
from hamcheck.errors import InputError
from hamcheck.files import data_head_sha256, data_sha256
from hamcheck.nn.checkpoint import save_checkpoint
from hamcheck.nn.diffusion_model import DiffusionModel, parameter_count
from hamcheck.train.diffusion_presets import DPFPreset, TransformerPreset
from hamcheck.train.diffusion_setup import fit_prior, new_model, normalisation_record
from hamcheck.train.distributed import process_group
from hamcheck.train.loop import (
    TrainingSpan,
    arm_record,
    check_total,
    resume_from,
    resumed_commands,
    run_units,
    run_versions,
    training_record,
)
from hamcheck.train.loss_log import loss_path, read_loss_csv, write_loss_csv
from hamcheck.train.schedule import warmup_cosine_lr
from hamcheck.train.snapshots import snapshot_path
from hamcheck.train.throughput import StepLog, reference, summarise


@dataclass
class DiffusionTrainResult:
    model: DiffusionModel  # EMA weights, eval mode
    config: dict[str, Any]
    losses: list[float]
    steps: StepLog | None = None  # this call's optimiser steps: seconds, trajectories, FLOPs


def query_counts(fractions: tuple[float, ...], length: int) -> list[int]:
    """The N_q choices for data of ``length`` rows (at least 2: one context, one more)."""
    return sorted({min(length, max(2, round(f * length))) for f in fractions})


def _step_generator(seed: int, step: int, rank: int) -> torch.Generator:
    return torch.Generator().manual_seed((seed * 1_000_003 + step) * 101 + rank)


def _query_sizes(preset: DPFPreset, length: int, gen: torch.Generator) -> tuple[int, int]:
    """A DPF step's (N_q, N_c), the first draws of its generator after the batch."""
    choices = query_counts(preset.query_fractions, length)
    n_q = choices[int(torch.randint(len(choices), (1,), generator=gen))]
    n_c = int(torch.randint(1, n_q, (1,), generator=gen))
    return n_q, n_c


def diffusion_loss(
    model: Any,
    core: DiffusionModel,
    states: torch.Tensor,
    tau: torch.Tensor,
    preset: DPFPreset | TransformerPreset,
    gen: torch.Generator,
    first: torch.Tensor,
    sizes: list[tuple[int, int]] | None = None,
    force_sizes: tuple[int, int] | None = None,
) -> torch.Tensor:
    """ε- or v-prediction loss of one batch of latent states [B, T, S] and torques [B, T, dτ].

    ``first`` [B, S]: the clean row-0 token the network reads (``core.condition``). The step's
    (N_q, N_c) (the Transformer's: (L, 0)) is appended to ``sizes`` if given; ``force_sizes``
    replaces the drawn ones (after the same draws), to count the FLOPs of a step of that shape.
    """
    b, length, s_dim = states.shape
    dev = states.device
    rows = None  # the query rows: the first n_q, or (DPF "random") row 0 + a sorted subset
    if isinstance(preset, DPFPreset):
        n_q, n_c = _query_sizes(preset, length, gen)
        if force_sizes is not None:
            n_q, n_c = force_sizes
        if preset.query_rows == "random":
            later = torch.rand((b, length - 1), generator=gen).argsort(dim=1)[:, : n_q - 1] + 1
            rows = torch.cat([torch.zeros((b, 1), dtype=torch.long), later.sort(1).values], 1)
            rows = rows.to(dev)
    else:
        n_q, n_c = core.arch.length, 0
    if sizes is not None:
        sizes.append((n_q, n_c))
    if rows is None:
        s0, tau_q = states[:, :n_q], tau[:, :n_q]
        pos = core.positions(n_q, core.dt_train, dev).expand(b, -1)
    else:
        s0 = torch.gather(states, 1, rows.unsqueeze(-1).expand(-1, -1, s_dim))
        tau_q = torch.gather(tau, 1, rows.unsqueeze(-1).expand(-1, -1, tau.shape[-1]))
        pos = rows.to(states.dtype)  # training spacing: row i sits at position i
    k = torch.randint(core.schedule.steps, (b,), generator=gen).to(dev)
    eps = torch.randn((b, n_q, s_dim), generator=gen).to(dev, s0.dtype)
    x = core.schedule.add_noise(s0, eps, k).to(s0.dtype)
    steps = k.unsqueeze(1).expand(-1, n_q).clone()  # per-token diffusion steps
    clean = core.clean_observed
    first = first.to(s0.dtype)
    if clean:  # the initial state is observed: a clean token of step 0
        x[:, 0], steps[:, 0] = first, 0
    context = None
    if n_c:
        # The first n_c queries (Algorithm 1), or for random rows, row 0 and n_c - 1 others
        # at random, spread over the trajectory as the sampler's random context subsets are.
        pick = torch.arange(n_c, device=dev).expand(b, -1)
        if rows is not None:
            others = torch.rand((b, n_q - 1), generator=gen).argsort(dim=1)[:, : n_c - 1] + 1
            pick = torch.cat([torch.zeros((b, 1), dtype=torch.long), others], 1).to(dev)

        def gather(a: torch.Tensor) -> torch.Tensor:
            index = pick if a.ndim == 2 else pick.unsqueeze(-1).expand(-1, -1, a.shape[-1])
            return torch.gather(a, 1, index)

        if preset.context_noise == "shared":
            ctx = gather(x)
        else:  # eq. 6: the context gets its own noise draw at the same k
            eps_c = torch.randn((b, n_c, s_dim), generator=gen).to(dev, s0.dtype)
            ctx = core.schedule.add_noise(gather(s0), eps_c, k).to(s0.dtype)
            if clean:
                ctx[:, 0] = first
        context = (ctx, gather(pos), gather(steps))
    pred = model(x, steps, pos, tau_q, context)
    target = core.target(s0, eps, k)
    scored = slice(1, None) if clean and n_q > 1 else slice(None)
    return torch.nn.functional.mse_loss(pred[:, scored], target[:, scored])


def _optimiser_step(
    model: Any,
    core: DiffusionModel,
    ema: DiffusionModel,
    optimizer: torch.optim.Optimizer,
    preset: DPFPreset | TransformerPreset,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    gen: torch.Generator,
    lr: float,
    step: int,
    sizes: list[tuple[int, int]] | None = None,
    force_sizes: tuple[int, int] | None = None,
) -> torch.Tensor:
    """One training step on ``batch`` = (latent states, torques, first tokens): the loss,
    backward, clipping, AdamW and the EMA update. ``model`` is ``core`` or its DDP wrapper."""
    cfg_t = preset.training
    for group in optimizer.param_groups:
        group["lr"] = lr
    states, tau, first = batch
    loss = diffusion_loss(
        model, core, states, tau, preset, gen, first, sizes=sizes, force_sizes=force_sizes
    )
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(core.parameters(), cfg_t.grad_clip)
    optimizer.step()
    _ema_update(ema, core, cfg_t.ema_decay, step)
    return loss


def step_flops(
    core: DiffusionModel,
    preset: DPFPreset | TransformerPreset,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    sizes: tuple[int, int] | None = None,
) -> int:
    """Counted FLOPs of one training step on ``batch`` (forward, backward, clipping, AdamW,
    EMA; elementwise ops uncounted), a DPF step with ``sizes`` = (N_q, N_c). Runs on copies of
    ``core``, a fresh optimizer and its own generator: the training's model, optimizer, EMA
    and random streams are left as they were."""
    from hamcheck.flops import count_flops

    cfg_t = preset.training
    twin = copy.deepcopy(core).train()
    twin_ema = copy.deepcopy(twin).requires_grad_(False)
    optimizer = torch.optim.AdamW(twin.parameters(), lr=cfg_t.lr, weight_decay=cfg_t.weight_decay)
    gen = _step_generator(0, 0, 0)
    with torch.random.fork_rng(devices=[]):
        return count_flops(
            lambda: _optimiser_step(
                twin, twin, twin_ema, optimizer, preset, batch, gen, cfg_t.lr, 0,
                force_sizes=sizes,
            )
        )  # fmt: skip


def steps_flops(
    core: DiffusionModel,
    preset: DPFPreset | TransformerPreset,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    sizes: list[tuple[int, int]],
) -> list[int]:
    """Counted FLOPs of each of the steps whose (N_q, N_c) are ``sizes``, all of ``batch``'s
    size. A step's count is the same for every step of one shape. The DPF's N_c context pairs
    enter only the context embedding and the latents' cross-attention, each linear in N_c:
    one count per N_q at N_c = 1, and one at N_c = 2 for the cost of a further pair (the sum
    over a run equals counting every step, tests/test_train_throughput.py)."""
    if not sizes:
        return []
    if not isinstance(preset, DPFPreset):
        return [step_flops(core, preset, batch)] * len(sizes)
    by_q = {n_q: step_flops(core, preset, batch, (n_q, 1)) for n_q in sorted({s[0] for s in sizes})}
    per_pair = 0
    if any(n_c > 1 for _, n_c in sizes):
        n_q = max(n_q for n_q, n_c in sizes if n_c > 1)
        per_pair = step_flops(core, preset, batch, (n_q, 2)) - by_q[n_q]
    return [by_q[n_q] + per_pair * (n_c - 1) for n_q, n_c in sizes]


def _comparable(preset_dict: dict[str, Any]) -> dict[str, Any]:
    """A preset without the knobs a resumed run may change (its length, checkpointing)."""
    out = json.loads(json.dumps(preset_dict))  # tuples -> lists, as read back from a file
    out["training"].pop("steps", None)
    out["training"].pop("checkpoint_every", None)
    return out


def train_diffusion(
    traj: Any,
    preset: DPFPreset | TransformerPreset,
    out: str | Path | None = None,
    *,
    seed: int = 0,
    steps: int | None = None,
    batch_size: int | None = None,
    velocity_prior_steps: int | None = None,
    device: str = "cpu",
    resume: bool = False,
    arm: Any = None,
    progress: bool = True,
    command: str | None = None,
    on_step: Any = None,
    flops: bool = True,
    matmul_reference: bool = True,
    save_at: tuple[int, ...] = (),
) -> DiffusionTrainResult:
    """Train a ``preset.kind`` model on ``traj`` (Trajectories); write ``out`` if given.

    The checkpoint records the data hash, every command that trained it (the first one and
    each ``--resume``) and the accumulated training wall time. ``on_step(step, ema)``, if
    given, is called after every optimiser step with the EMA model (learning curves).

    ``steps``, ``batch_size`` and ``velocity_prior_steps`` replace the preset's. ``save_at``:
    the steps before the last whose state is also written beside ``out``
    (:mod:`hamcheck.train.snapshots`).

    ``training.throughput`` in the config is this call's (:mod:`hamcheck.train.throughput`):
    ``flops`` counts the steps' FLOPs after the loop, ``matmul_reference`` times the float32
    matmul they are compared with (rank 0 only); neither changes the training.

    Under torchrun each rank trains on :func:`hamcheck.devices.rank_device`'s device (``cuda``
    becomes ``cuda:LOCAL_RANK``); rank 0 writes, so the checkpoint records rank 0's device."""
    changes = {k: v for k, v in {"steps": steps, "batch_size": batch_size}.items() if v}
    if velocity_prior_steps is not None:  # 0 is a choice: no prior
        changes["velocity_prior_steps"] = velocity_prior_steps
    if changes:
        preset = replace(preset, training=replace(preset.training, **changes))
    cfg_t = preset.training
    device = check_rank_device(device)  # under torchrun: this rank's own GPU, cuda:LOCAL_RANK
    world = world_size(os.environ)
    if cfg_t.batch_size % world:
        raise InputError(f"batch size {cfg_t.batch_size} does not split over {world} processes")
    if traj.tau.shape[2] < 1 or traj.length < 2:
        raise InputError("diffusion training needs trajectories of at least 2 rows with torques")
    if isinstance(preset, TransformerPreset) and traj.length < preset.length:
        raise InputError(
            f"the {preset.name} transformer trains on {preset.length} rows; the data has "
            f"only {traj.length} (simulate longer trajectories or pick another preset)"
        )
    if save_at and out is None:
        raise InputError("--save-at writes checkpoints beside --out; give --out")
    if any(not 1 <= s < cfg_t.steps for s in save_at):
        raise InputError(f"save_at {tuple(save_at)}: each step must lie in 1 .. {cfg_t.steps - 1}")
    with process_group(device) as (rank, world):
        return _train(
            traj, preset, out, rank, world, torch.device(device), seed=seed, steps=steps,
            resume=resume, arm=arm, progress=progress, command=command, on_step=on_step,
            flops=flops, matmul_reference=matmul_reference, save_at=tuple(sorted(save_at)),
        )  # fmt: skip


def _train(
    traj: Any,
    preset: DPFPreset | TransformerPreset,
    out: str | Path | None,
    rank: int,
    world: int,
    dev: torch.device,
    *,
    seed: int,
    steps: int | None,
    resume: bool,
    arm: Any,
    progress: bool,
    command: str | None,
    on_step: Callable[[int, DiffusionModel], None] | None,
    flops: bool,
    matmul_reference: bool,
    save_at: tuple[int, ...],
) -> DiffusionTrainResult:
    """The training of :func:`train_diffusion`, as rank ``rank`` of ``world`` on ``dev``: the
    steps through :func:`hamcheck.train.loop.run_units` (its checkpoints, Ctrl-C and resume
    rules)."""
    cfg_t = preset.training
    data_hash = data_sha256(traj)
    core = new_model(preset, traj, seed)
    q, p, tau = (torch.as_tensor(x, dtype=torch.float32) for x in (traj.q, traj.p, traj.tau))
    prior_fit = None  # what the velocity prior's fit measured (a resumed run loads its prior)
    if core.prior is not None and not resume:
        prior_fit = fit_prior(core, traj, seed, cfg_t.velocity_prior_steps, progress and rank == 0)
    elif core.prior is not None:  # resumed: the checkpoint's prior, frozen as when it was fitted
        core.prior.requires_grad_(False)
    core.fit_normalisation(q, p, tau)
    core = core.to(dev)
    ema = copy.deepcopy(core).requires_grad_(False)
    optimizer = torch.optim.AdamW(core.parameters(), lr=cfg_t.lr, weight_decay=cfg_t.weight_decay)
    start, losses, curve = 0, [], []  # curve: (step, loss, lr) of every step, for the CSV
    seconds, clock = 0.0, time.perf_counter()
    if prior_fit is not None:  # the training's wall time includes fitting its prior
        seconds = prior_fit["seconds"]
    log, sizes, throughput = StepLog(), [], None  # this call's steps and their (N_q, N_c)
    ckpt = None
    if resume:
        ckpt = resume_from(
            out, preset.kind, arm, data_hash=data_hash, preset=_comparable(preset.to_dict()),
            saved_preset=_comparable, seed=seed,
        )  # fmt: skip
        core.load_state_dict({k[6:]: v for k, v in ckpt.tensors.items() if k.startswith("model.")})
        ema.load_state_dict({k[4:]: v for k, v in ckpt.tensors.items() if k.startswith("ema.")})
        optimizer.load_state_dict(ckpt.optimizer)
        tr = ckpt.config["training"]
        start = int(tr["step"])
        given = f"--steps {steps}" if steps else f"the {preset.name} preset's {cfg_t.steps} steps"
        check_total(out, "step", start, cfg_t.steps, given)
        prior_fit = tr.get("velocity_prior")
        losses = list(tr.get("losses", []))
        seconds = float(tr.get("seconds", 0.0))
        curve = [row for row in read_loss_csv(loss_path(out)) if row[0] <= start]
    commands = resumed_commands(ckpt, command)

    def config(step: int) -> dict[str, Any]:
        training = training_record(
            seed=seed, step=step, seconds=seconds + time.perf_counter() - clock,
            commands=commands,
        ) | {
            "world_size": world, "losses": losses[-100:], "torch_threads": torch.get_num_threads(),
            "device": str(dev),
        }  # fmt: skip
        if throughput is not None:
            training["throughput"] = throughput
        if prior_fit is not None:
            training["velocity_prior"] = prior_fit
        if save_at:
            training["snapshots"] = [snapshot_path(out, s).name for s in save_at]
        return {
            "arm": arm_record(arm, traj.dof),
            "model": core.config(),
            "preset": preset.to_dict(),
            "parameters": parameter_count(core.net),
            "normalisation": normalisation_record(core),
            "data": {
                "sha256": data_hash,
                "head": data_head_sha256(traj),
                "n": traj.n,
                "length": traj.length,
                "dt": traj.dt,
            },
            "training": training,
            "versions": run_versions(),
        }

    def save(step: int, path: str | Path | None = None) -> None:
        """The checkpoint of the state after ``step`` at ``path`` (default ``out``)."""
        if out is None or rank != 0:
            return
        path = out if path is None else path
        tensors = {f"model.{k}": v for k, v in core.state_dict().items()}
        tensors.update({f"ema.{k}": v for k, v in ema.state_dict().items()})
        save_checkpoint(path, preset.kind, config(step), tensors, optimizer.state_dict())
        write_loss_csv(loss_path(path), curve)

    def after(done: int) -> None:
        if done in save_at:  # a snapshot: the whole checkpoint of this step, beside ``out``
            save(done, snapshot_path(out, done))
        if on_step is not None:
            on_step(done, ema)

    model: Any = core
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        model = DistributedDataParallel(
            core, device_ids=[dev.index] if dev.type == "cuda" else None
        )
    physical = torch.cat([q, p], -1)
    states = core.encode(physical, physical[:, 0]).to(dev)
    firsts = core.condition(physical[:, 0]).to(dev)
    tau_n = core.torques.normalise(tau).to(dev)
    local_batch = cfg_t.batch_size // world

    def run(step: int) -> dict[str, str]:
        t_step = time.perf_counter()
        gen = _step_generator(seed, step, rank)
        idx = torch.randint(traj.n, (local_batch,), generator=gen).to(dev)
        lr = warmup_cosine_lr(step, cfg_t.steps, cfg_t.lr, cfg_t.min_lr, cfg_t.warmup)
        batch = (states[idx], tau_n[idx], firsts[idx])
        loss = _optimiser_step(model, core, ema, optimizer, preset, batch, gen, lr, step, sizes)
        losses.append(float(loss.detach()))  # waits for the step (on a GPU too)
        log.add(time.perf_counter() - t_step, local_batch)
        curve.append((step + 1, losses[-1], lr))
        return {"loss": f"{losses[-1]:.4f}", "lr": f"{lr:.1e}"}

    core.train()
    done = run_units(
        TrainingSpan("step", start, cfg_t.steps, cfg_t.steps, cfg_t.checkpoint_every), run, save,
        out=out, resumed=resume, desc=f"train {preset.kind}", progress=progress,
        after=after,
        rank=rank, world=world,
    )  # fmt: skip
    if flops and rank == 0:
        rows = torch.arange(local_batch, device=dev) % traj.n
        log.flops = steps_flops(core, preset, (states[rows], tau_n[rows], firsts[rows]), sizes)
    ref = reference(str(dev)) if matmul_reference and log.flops else None
    throughput = {**summarise(log, ref), "world_size": world, "device": str(dev)}
    save(done)
    return DiffusionTrainResult(model=ema.eval(), config=config(done), losses=losses, steps=log)


@torch.no_grad()
def _ema_update(ema: DiffusionModel, model: DiffusionModel, decay: float, step: int) -> None:
    # Warm-up of the decay (1+n)/(10+n): early averages do not remember the random init.
    d = min(decay, (1 + step) / (10 + step))
    for e, p in zip(ema.parameters(), model.parameters(), strict=True):
        if p.requires_grad:  # a frozen part (the velocity prior) is its own average
            e.lerp_(p, 1 - d)
    for e, b in zip(ema.buffers(), model.buffers(), strict=True):
        e.copy_(b)
