"""HNN training (paper eq. 10, Appendix A): fit ∂H/∂p to q̇ and ∂H/∂q to τ − ṗ.

Targets come from 3-point central differences along each trajectory (interior steps only).
AdamW with a per-step cosine schedule down to ``min_lr``, gradient-norm clipping, a held-out
split by *trajectory* (neighbouring states of one trajectory are near-duplicates, so a split
by state would leak), a tqdm bar on stderr, and checkpoints written atomically every
``checkpoint_every`` epochs (and on Ctrl-C) that resume bit-identically: the shuffling order
of epoch e is a function of (seed, e) and the learning rate a function of the step, so nothing
but the weights, the optimizer state and the step counter needs saving. The loop, its
checkpoints, Ctrl-C and the resume rules are :mod:`hamcheck.train.loop`'s, shared with the
diffusion models.

Each call also records its throughput (``config["training"]["throughput"]``,
:mod:`hamcheck.train.throughput`): epochs/s, optimiser steps/s, states/s, and the FLOP/s of
the steps, counted after the loop on a copy of the model, against a float32 matmul.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hamcheck.errors import InputError
from hamcheck.files import data_head_sha256, data_sha256
from hamcheck.metrics.scales import derivative_std, floor_scales, scales_record
from hamcheck.nn.checkpoint import Checkpoint, save_checkpoint
from hamcheck.nn.hnn import (
    KIND,
    HNNArchitecture,
    SeparableHNN,
    hamiltonian_grad,
    load_hnn,
    load_state_checked,
)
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
from hamcheck.train.presets import HNNPreset
from hamcheck.train.schedule import warmup_cosine_lr
from hamcheck.train.throughput import StepLog, reference, summarise

# load_hnn lives in hamcheck.nn.hnn (re-exported)
__all__ = ["load_hnn", "train_hnn"]

#: What the checkpoint's ``residual_scales`` (robust HamRes σ_q, σ_p) are.
SIGMA_DEFINITION = (
    "sigma_q[j] = std of qdot[j], sigma_p[j] = std of pdot[j] over the training states' "
    "central-difference targets (population std), each floored at preset.scale_floor x the "
    "largest sigma of its block; residuals divided by them are errors relative to how fast "
    "each coordinate moves"
)
#: What the training loss divides its residuals by (``loss_scales``; not the HamRes scales).
LOSS_SCALE_DEFINITION = (
    "q: std of the q-equation target qdot, p: std of the p-equation target tau - pdot "
    "(= dH/dq), each floored at preset.scale_floor x the largest of its block "
    "(preset.normalize_targets); ones when off"
)


@dataclass
class StateTargets:
    """Training pairs: states (q, p) [n, d], targets q̇ and F = τ − ṗ [n, d], and τ [n, d]
    (τ the total generalized force: the arm's own f_arm included when the data carry it)."""

    q: np.ndarray
    p: np.ndarray
    qdot: np.ndarray
    force: np.ndarray
    tau: np.ndarray

    def __len__(self) -> int:
        return self.q.shape[0]

    def tensors(self, dtype: torch.dtype) -> tuple[torch.Tensor, ...]:
        return tuple(torch.from_numpy(x).to(dtype) for x in (self.q, self.p, self.qdot, self.force))


def central_difference_targets(traj: Any, stride: int = 1) -> StateTargets:
    """3-point central differences at interior steps 1..T-2, every ``stride``-th one."""
    if traj.length < 3:
        raise InputError(f"HNN training needs trajectories of at least 3 steps, got {traj.length}")
    if traj.tau.shape[2] != traj.dof:
        raise InputError(
            f"tau has {traj.tau.shape[2]} components but q has {traj.dof}: the HNN needs "
            "generalized joint forces, one per coordinate"
        )
    # τ + f_arm on an arm with forces of its own (port-Hamiltonian: ṗ = −∂H/∂q + τ + f_arm)
    tau = traj.tau if getattr(traj, "f_arm", None) is None else traj.tau + traj.f_arm
    q, p, dt = traj.q, traj.p, traj.dt
    qdot = (q[:, 2:] - q[:, :-2]) / (2 * dt)
    pdot = (p[:, 2:] - p[:, :-2]) / (2 * dt)
    idx = slice(None, None, max(1, int(stride)))
    d = traj.dof

    def flat(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x[:, idx].reshape(-1, d))

    return StateTargets(
        q=flat(q[:, 1:-1]),
        p=flat(p[:, 1:-1]),
        qdot=flat(qdot),
        force=flat(tau[:, 1:-1] - pdot),
        tau=flat(tau[:, 1:-1]),
    )


def split_trajectories(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) trajectory indices; at least one of each."""
    if n < 2:
        raise InputError(f"HNN training needs at least 2 trajectories (train + held out), got {n}")
    n_val = min(n - 1, max(1, round(n * val_fraction)))
    order = np.random.default_rng(seed).permutation(n)
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def hnn_loss(
    model: SeparableHNN,
    q: torch.Tensor,
    p: torch.Tensor,
    qdot: torch.Tensor,
    force: torch.Tensor,
    scale_q: torch.Tensor,
    scale_p: torch.Tensor,
    create_graph: bool = True,
) -> torch.Tensor:
    """Eq. 10 averaged over states: |∂H/∂p − q̇|² + |∂H/∂q − (τ − ṗ)|², each dim / scale²."""
    dh_dq, dh_dp = hamiltonian_grad(model, q, p, create_graph=create_graph)
    res_q = (dh_dp - qdot) / scale_q
    res_p = (dh_dq - force) / scale_p
    return (res_q.square().sum(-1) + res_p.square().sum(-1)).mean()


def target_scales(target: torch.Tensor, rel_floor: float) -> torch.Tensor:
    """Per-dimension std of a loss target, floored at ``rel_floor`` x its largest dimension's.

    The training loss's weights, not the robust-HamRes scales (:func:`hamres_scales`). The
    floor matters: on the planar arm ∂H/∂q1 ≡ 0, so std(τ1 − ṗ1) is pure finite-difference
    noise, and dividing by it would make the loss fit that noise.
    """
    std = target.std(0)
    floor = (rel_floor * std.max()).clamp_min(torch.finfo(target.dtype).tiny ** 0.5)
    return std.clamp_min(floor)


def hamres_scales(targets: StateTargets, floor_fraction: float) -> dict[str, Any]:
    """The robust-HamRes scales of an HNN's training states, as the checkpoint records them:
    σ_q = std of q̇, σ_p = std of ṗ = τ − (τ − ṗ), floored at ``floor_fraction`` x each block's
    largest (a floored dimension raises a :class:`~hamcheck.metrics.ScaleFloorWarning`)."""
    std = derivative_std(targets.qdot, targets.tau - targets.force)
    scales = floor_scales(std, floor_fraction, "the HNN training states")
    return scales_record(scales, floor_fraction)


@dataclass
class HNNTrainResult:
    model: SeparableHNN
    config: dict[str, Any]
    val_targets: StateTargets
    val_indices: np.ndarray
    steps: StepLog | None = None  # this call's optimiser steps: seconds, states, FLOPs


def _seeded_model(arch: HNNArchitecture, seed: int, dtype: torch.dtype) -> SeparableHNN:
    with torch.random.fork_rng(devices=[]):  # do not disturb the caller's global RNG
        torch.manual_seed(seed)
        return SeparableHNN(arch).to(dtype)


def _evaluate(model, tensors, scale_q, scale_p, chunk: int = 16384) -> float:
    q, p, qdot, force = tensors
    total = 0.0
    for s in range(0, q.shape[0], chunk):
        sl = slice(s, s + chunk)
        loss = hnn_loss(model, q[sl], p[sl], qdot[sl], force[sl], scale_q, scale_p, False)
        total += loss.item() * q[sl].shape[0]
    return total / max(q.shape[0], 1)


def _optimiser_step(
    model: SeparableHNN,
    optimizer: torch.optim.Optimizer,
    batch: tuple[torch.Tensor, ...],
    scale_q: torch.Tensor,
    scale_p: torch.Tensor,
    lr: float,
    grad_clip: float,
) -> torch.Tensor:
    """One training step on ``batch`` = (q, p, q̇, F): loss, backward, clipping, AdamW."""
    for group in optimizer.param_groups:
        group["lr"] = lr
    loss = hnn_loss(model, *batch, scale_q, scale_p)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    optimizer.step()
    return loss


def step_flops(
    model: SeparableHNN,
    preset: HNNPreset,
    tensors: tuple[torch.Tensor, ...],
    scale_q: torch.Tensor,
    scale_p: torch.Tensor,
    batch: int,
) -> int:
    """Counted FLOPs of one training step on ``batch`` states (forward, the double backward,
    clipping and AdamW; elementwise ops uncounted), on a copy of ``model`` and a fresh
    optimizer: the model, its optimizer and every random stream are left as they were."""
    from hamcheck.flops import count_flops

    twin = copy.deepcopy(model).train()
    optimizer = torch.optim.AdamW(twin.parameters(), lr=preset.lr, weight_decay=preset.weight_decay)
    rows = tuple(x[:batch] for x in tensors)
    with torch.random.fork_rng(devices=[]):
        return count_flops(
            lambda: _optimiser_step(
                twin, optimizer, rows, scale_q, scale_p, preset.lr, preset.grad_clip
            )
        )


def residual_std(model: SeparableHNN, targets: StateTargets) -> dict[str, list[float]]:
    """Per-dim std of the learned residuals on some states (reported, not used as σ)."""
    q, p, qdot, force = targets.tensors(model.dtype)
    res_q, res_p = [], []
    for s in range(0, q.shape[0], 65536):
        dh_dq, dh_dp = hamiltonian_grad(model, q[s : s + 65536], p[s : s + 65536])
        res_q.append(dh_dp - qdot[s : s + 65536])
        res_p.append(dh_dq - force[s : s + 65536])
    return {"q": torch.cat(res_q).std(0).tolist(), "p": torch.cat(res_p).std(0).tolist()}


class _Run:
    """One :func:`train_hnn` call: its data, model, optimiser and scales, and what the run has
    done (``epochs_done``, ``step``, ``seconds``, ``history``: updated together at the end of
    each epoch, so after Ctrl-C they describe the last finished one)."""

    def __init__(self, traj: Any, preset: HNNPreset, seed: int, arm: Any, data_info: Any):
        self.traj, self.preset, self.seed, self.arm = traj, preset, seed, arm
        self.dtype = {"float32": torch.float32, "float64": torch.float64}[preset.dtype]
        train_idx, self.val_idx = split_trajectories(traj.n, preset.val_fraction, seed)
        self.train_t = central_difference_targets(traj.select(train_idx), preset.time_stride)
        self.val_t = central_difference_targets(traj.select(self.val_idx), preset.time_stride)
        self.tensors = self.train_t.tensors(self.dtype)
        self.val_tensors = self.val_t.tensors(self.dtype)
        self.arch = HNNArchitecture(
            dof=traj.dof, width=preset.width, depth=preset.depth, kinetic=preset.kinetic,
            features=preset.features,
        )  # fmt: skip
        self.model = _seeded_model(self.arch, seed, self.dtype)
        q, p, qdot, force = self.tensors
        self.model.set_normalisation(q, p, qdot, force)
        if preset.normalize_targets:  # the loss's weights: targets q̇ and τ − ṗ
            self.scale_q = target_scales(qdot, preset.scale_floor)
            self.scale_p = target_scales(force, preset.scale_floor)
        else:
            self.scale_q = self.scale_p = torch.ones(traj.dof, dtype=self.dtype)
        # robust HamRes σ_q, σ_p: std of q̇ and ṗ over the same training states
        self.scales = hamres_scales(self.train_t, preset.scale_floor)
        self.optimizer = torch.optim.AdamW(
            self.model.parameters(), lr=preset.lr, weight_decay=preset.weight_decay
        )
        self.steps_per_epoch = math.ceil(len(self.train_t) / preset.batch_size)
        self.data_hash, self.data_info = data_sha256(traj), data_info or {}
        self.data_head = data_head_sha256(traj)
        self.epochs_done, self.step, self.seconds, self.history = 0, 0, 0.0, []
        self.total_epochs, self.commands = preset.epochs, []
        self.log, self.epoch_seconds, self.throughput = StepLog(), 0.0, None  # this call's
        self.kept: tuple[int, dict, dict] | None = None  # (epochs, weights, optimiser) copied

    def resume(self, ckpt: Checkpoint) -> None:
        load_state_checked(self.model, ckpt)
        self.optimizer.load_state_dict(ckpt.optimizer)
        tr = ckpt.config["training"]
        self.epochs_done, self.step, self.history = tr["epochs_done"], tr["step"], tr["history"]
        self.seconds = tr["seconds"]

    def epoch(self, epoch: int) -> dict[str, str]:
        """Train epoch ``epoch``: its shuffle is a function of (seed, epoch), the learning
        rate of the step, so a resumed run repeats an uninterrupted one bit for bit."""
        preset, model = self.preset, self.model
        q, p, qdot, force = self.tensors
        t0 = time.perf_counter()
        model.train()
        order = torch.randperm(len(self.train_t), generator=_epoch_generator(self.seed, epoch))
        running, step = 0.0, self.step
        total_steps = self.total_epochs * self.steps_per_epoch
        for b in range(self.steps_per_epoch):
            t_step = time.perf_counter()
            idx = order[b * preset.batch_size : (b + 1) * preset.batch_size]
            lr = warmup_cosine_lr(step, total_steps, preset.lr, preset.min_lr)
            batch = (q[idx], p[idx], qdot[idx], force[idx])
            loss = _optimiser_step(
                model, self.optimizer, batch, self.scale_q, self.scale_p, lr, preset.grad_clip
            )
            running += loss.item() * idx.numel()
            step += 1
            self.log.add(time.perf_counter() - t_step, idx.numel())
        model.eval()
        val_loss = _evaluate(model, self.val_tensors, self.scale_q, self.scale_p)
        elapsed = time.perf_counter() - t0
        train_loss = running / len(self.train_t)
        self.history.append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss})
        self.epochs_done, self.step, self.seconds = epoch + 1, step, self.seconds + elapsed
        self.epoch_seconds += elapsed
        return {"train": f"{train_loss:.3g}", "val": f"{val_loss:.3g}"}

    def keep(self, epochs: int) -> None:
        """A copy of the weights and the optimiser after ``epochs`` epochs, for a checkpoint
        written after Ctrl-C half-way through the next one."""
        weights = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        self.kept = (epochs, weights, copy.deepcopy(self.optimizer.state_dict()))

    def save(self, out: str | Path, epochs: int) -> None:
        """The checkpoint after ``epochs`` epochs: the live state, or the copy :meth:`keep`
        made of it."""
        if self.kept is not None and self.kept[0] == epochs:
            weights, optimiser = self.kept[1], self.kept[2]
        else:
            weights, optimiser = self.model.state_dict(), self.optimizer.state_dict()
        save_checkpoint(out, KIND, self.config(), weights, optimiser)

    def config(self) -> dict[str, Any]:
        traj, model = self.traj, self.model
        training = training_record(
            seed=self.seed, step=self.step, seconds=self.seconds, commands=self.commands
        ) | {
            "epochs_done": self.epochs_done,
            "epochs_total": self.total_epochs,
            "steps_per_epoch": self.steps_per_epoch,
            "history": self.history,
        }
        if self.throughput is not None:
            training["throughput"] = self.throughput
        return {
            "kind": KIND,
            "arm": arm_record(self.arm, traj.dof),
            "preset": self.preset.to_dict(),
            "architecture": self.arch.to_dict(),
            "normalisation": model.normalisation(),
            "residual_scales": {**self.scales, "definition": SIGMA_DEFINITION},
            "loss_scales": {
                "q": self.scale_q.tolist(),
                "p": self.scale_p.tolist(),
                "definition": LOSS_SCALE_DEFINITION,
            },
            "data": {
                "sha256": self.data_hash,
                "head": self.data_head,
                "n_trajectories": traj.n,
                "length": traj.length,
                "dt": traj.dt,
                "n_train_states": len(self.train_t),
                "n_val_states": len(self.val_t),
                "val_indices": self.val_idx.tolist(),
                **self.data_info,
            },
            "training": training,
            "versions": run_versions(),
        }


def train_hnn(
    traj: Any,
    preset: HNNPreset,
    seed: int = 0,
    arm: Any = None,
    out: str | Path | None = None,
    resume: bool = False,
    epochs: int | None = None,
    progress: bool = False,
    checkpoint_every: int = 1,
    command: str | None = None,
    data_info: dict[str, Any] | None = None,
    stop_after: int | None = None,
    flops: bool = True,
    matmul_reference: bool = True,
) -> HNNTrainResult:
    """Train (or, with ``resume``, continue training) an HNN on ``traj``.

    ``epochs`` overrides the preset's total; on resume it may extend a finished run (the
    cosine schedule is then laid over the new total). With ``out`` the checkpoint is written
    every ``checkpoint_every`` epochs, at the end and on Ctrl-C (the last finished epoch:
    :func:`hamcheck.train.loop.run_units`). ``stop_after`` ends this call after that many
    epochs (the schedule still spans the full total), for time-boxed jobs that ``resume``
    later; it gives the same result as an uninterrupted run.

    The config's ``training.throughput`` is this call's (:mod:`hamcheck.train.throughput`):
    ``flops`` counts the FLOPs of a step (once per batch size, after the loop) and
    ``matmul_reference`` times the float32 matmul it is compared with; neither changes the
    training.
    """
    run = _Run(traj, preset, seed, arm, data_info)
    run.total_epochs = int(epochs if epochs is not None else preset.epochs)
    ckpt = None
    if resume:
        ckpt = resume_from(
            out, KIND, arm, data_hash=run.data_hash, preset=preset.to_dict(),
            saved_preset=_with_defaults, seed=seed,
        )  # fmt: skip
        run.resume(ckpt)
        if epochs is None:
            run.total_epochs = ckpt.config["training"]["epochs_total"]
        check_total(out, "epoch", run.epochs_done, run.total_epochs, f"--epochs {run.total_epochs}")
    run.commands = resumed_commands(ckpt, command)
    start = run.epochs_done
    end = run.total_epochs if stop_after is None else min(run.total_epochs, start + stop_after)
    run_units(
        TrainingSpan("epoch", start, end, run.total_epochs, checkpoint_every),
        run.epoch, lambda done: run.save(out, done), out=out, resumed=resume,
        desc=f"train hnn ({preset.name})", progress=progress, keep=run.keep,
    )  # fmt: skip
    model, log = run.model, run.log
    model.eval()
    if flops:
        counted = {
            n: step_flops(model, preset, run.tensors, run.scale_q, run.scale_p, n)
            for n in sorted(set(log.samples))
        }
        log.flops = [counted[n] for n in log.samples]
    run.throughput = _throughput(log, end - start, run.epoch_seconds, matmul_reference)
    cfg = run.config()
    cfg["residual_std_val"] = residual_std(model, run.val_t)
    if out is not None:
        save_checkpoint(out, KIND, cfg, model.state_dict(), run.optimizer.state_dict())
    return HNNTrainResult(
        model=model, config=cfg, val_targets=run.val_t, val_indices=run.val_idx, steps=log
    )


def _throughput(
    log: StepLog, epochs: int, epoch_seconds: float, with_reference: bool
) -> dict[str, Any]:
    """This call's throughput record: :func:`~hamcheck.train.throughput.summarise` of its
    steps (``samples`` are states), with its epochs and their wall time (validation included).
    """
    record = summarise(log, reference() if with_reference and log.flops else None)
    return {
        "epochs": epochs,
        "epoch_seconds": epoch_seconds,
        "epochs_per_s": epochs / epoch_seconds if epochs and epoch_seconds > 0 else None,
        **record,
    }


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed * 1_000_003 + epoch)


def _with_defaults(saved: dict[str, Any]) -> dict[str, Any]:
    """A recorded preset with the defaults of the fields added after it was written."""
    defaults = {f.name: f.default for f in fields(HNNPreset) if f.default is not MISSING}
    return {**defaults, **saved}
