"""HNN training (paper eq. 10, Appendix A): fit ∂H/∂p to q̇ and ∂H/∂q to τ − ṗ.

Targets come from 3-point central differences along each trajectory (interior steps only).
AdamW with a per-step cosine schedule down to ``min_lr``, gradient-norm clipping, a held-out
split by *trajectory* (neighbouring states of one trajectory are near-duplicates, so a split
by state would leak), a tqdm bar on stderr, and checkpoints written atomically every
``checkpoint_every`` epochs that resume bit-identically: the shuffling order of epoch e is a
function of (seed, e) and the learning rate a function of the step, so nothing but the
weights, the optimizer state and the step counter needs saving.

Each call also records its throughput (``config["training"]["throughput"]``,
:mod:`hamcheck.train.throughput`): epochs/s, optimiser steps/s, states/s, and the FLOP/s of
the steps, counted after the loop on a copy of the model, against a float32 matmul.
"""

from __future__ import annotations

import copy
import hashlib
import math
import sys
import time
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from hamcheck.errors import InputError
from hamcheck.files import file_sha256, hamcheck_version
from hamcheck.metrics.scales import derivative_std, floor_scales, scales_record
from hamcheck.nn.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from hamcheck.nn.hnn import (
    KIND,
    HNNArchitecture,
    SeparableHNN,
    hamiltonian_grad,
    load_hnn,
    load_state_checked,
)
from hamcheck.train.interrupt import TrainingInterrupted
from hamcheck.train.presets import HNNPreset
from hamcheck.train.schedule import warmup_cosine_lr
from hamcheck.train.throughput import StepLog, reference, summarise

# load_hnn lives in hamcheck.nn.hnn (re-exported)
__all__ = ["load_hnn", "recompute_residual_scales", "train_hnn"]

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


def data_sha256(traj: Any) -> str:
    """Hash of the arrays a model is trained on (independent of the file format)."""
    h = hashlib.sha256()
    for x in (traj.q, traj.p, traj.tau):
        h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    h.update(repr(float(traj.dt)).encode())
    return h.hexdigest()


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


def _arm_info(arm: Any, dof: int) -> dict[str, Any]:
    if arm is None:
        return {"name": None, "sha256": None, "dof": dof}
    if isinstance(arm, str):
        return {"name": arm, "sha256": None, "dof": dof}
    info = {"name": getattr(arm, "name", None), "sha256": getattr(arm, "sha256", None), "dof": dof}
    if getattr(arm, "model", None) is not None:  # the compiled model's hash (arms.record)
        import mujoco

        from hamcheck.arms.record import model_sha256

        info["model_sha256"] = model_sha256(arm.model)
        info["mujoco_version"] = mujoco.__version__
    return info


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


# Over 100 lines: one loop whose state (model, optimiser, RNG, loss curve, checkpoint record)
# every step shares; the step, the evaluation and the saving are helpers.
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
    every ``checkpoint_every`` epochs and at the end. ``stop_after`` ends this call after
    that many epochs (the schedule still spans the full total), for time-boxed jobs that
    ``resume`` later; it gives the same result as an uninterrupted run.

    The config's ``training.throughput`` is this call's (:mod:`hamcheck.train.throughput`):
    ``flops`` counts the FLOPs of a step (once per batch size, after the loop) and
    ``matmul_reference`` times the float32 matmul it is compared with; neither changes the
    training.
    """
    dtype = {"float32": torch.float32, "float64": torch.float64}[preset.dtype]
    dof = traj.dof
    train_idx, val_idx = split_trajectories(traj.n, preset.val_fraction, seed)
    train_t = central_difference_targets(traj.select(train_idx), preset.time_stride)
    val_t = central_difference_targets(traj.select(val_idx), preset.time_stride)
    q, p, qdot, force = train_t.tensors(dtype)
    val_tensors = val_t.tensors(dtype)

    arch = HNNArchitecture(
        dof=dof,
        width=preset.width,
        depth=preset.depth,
        kinetic=preset.kinetic,
        features=preset.features,
    )
    model = _seeded_model(arch, seed, dtype)
    model.set_normalisation(q, p, qdot, force)
    if preset.normalize_targets:  # the loss's weights: targets q̇ and τ − ṗ
        scale_q = target_scales(qdot, preset.scale_floor)
        scale_p = target_scales(force, preset.scale_floor)
    else:
        scale_q = scale_p = torch.ones(dof, dtype=dtype)
    # robust HamRes σ_q, σ_p: std of q̇ and ṗ over the same training states
    scales = hamres_scales(train_t, preset.scale_floor)

    optimizer = torch.optim.AdamW(
        model.parameters(), lr=preset.lr, weight_decay=preset.weight_decay
    )
    steps_per_epoch = math.ceil(len(train_t) / preset.batch_size)
    total_epochs = int(epochs if epochs is not None else preset.epochs)
    data_hash = data_sha256(traj)
    start_epoch, step, history, seconds = 0, 0, [], 0.0
    log, epoch_seconds, throughput = StepLog(), 0.0, None  # this call's

    if resume:
        if out is None or not Path(out).exists():
            raise InputError(f"--resume needs an existing checkpoint at {out}")
        ckpt = load_checkpoint(out, kind=KIND, arm=arm)
        _check_resumable(ckpt, preset, data_hash, seed)
        load_state_checked(model, ckpt)
        optimizer.load_state_dict(ckpt.optimizer)
        tr = ckpt.config["training"]
        start_epoch, step, history = tr["epochs_done"], tr["step"], tr["history"]
        seconds = tr["seconds"]
        if epochs is None:
            total_epochs = tr["epochs_total"]
        elif total_epochs < start_epoch:  # equal is fine: a finished run resumes to itself
            raise InputError(
                f"{out} is at epoch {start_epoch}; --epochs {total_epochs} would end before "
                f"it: --epochs must be at least {start_epoch}"
            )

    def config() -> dict[str, Any]:
        return {
            "kind": KIND,
            "arm": _arm_info(arm, dof),
            "preset": preset.to_dict(),
            "architecture": arch.to_dict(),
            "normalisation": model.normalisation(),
            "residual_scales": {**scales, "definition": SIGMA_DEFINITION},
            "loss_scales": {
                "q": scale_q.tolist(),
                "p": scale_p.tolist(),
                "definition": LOSS_SCALE_DEFINITION,
            },
            "data": {
                "sha256": data_hash,
                "n_trajectories": traj.n,
                "length": traj.length,
                "dt": traj.dt,
                "n_train_states": len(train_t),
                "n_val_states": len(val_t),
                "val_indices": val_idx.tolist(),
                **(data_info or {}),
            },
            "training": {
                "seed": seed,
                "epochs_done": epoch_done,
                "epochs_total": total_epochs,
                "step": step,
                "steps_per_epoch": steps_per_epoch,
                "seconds": round(seconds, 3),
                "command": command,
                "history": history,
            }
            | ({"throughput": throughput} if throughput is not None else {}),
            "versions": {"hamcheck": hamcheck_version(), "torch": torch.__version__},
        }

    total_steps = total_epochs * steps_per_epoch
    epoch_done = start_epoch
    end_epoch = total_epochs if stop_after is None else min(total_epochs, start_epoch + stop_after)
    bar = tqdm(
        range(start_epoch, end_epoch),
        desc=f"train hnn ({preset.name})",
        file=sys.stderr,
        disable=not progress,
        initial=start_epoch,
        total=total_epochs,
    )
    saved = start_epoch if resume else None  # the epoch the checkpoint at ``out`` holds
    try:
        for epoch in bar:
            t0 = time.perf_counter()
            model.train()
            order = torch.randperm(len(train_t), generator=_epoch_generator(seed, epoch))
            running = 0.0
            for b in range(steps_per_epoch):
                t_step = time.perf_counter()
                idx = order[b * preset.batch_size : (b + 1) * preset.batch_size]
                lr = warmup_cosine_lr(step, total_steps, preset.lr, preset.min_lr)
                batch = (q[idx], p[idx], qdot[idx], force[idx])
                loss = _optimiser_step(
                    model, optimizer, batch, scale_q, scale_p, lr, preset.grad_clip
                )
                running += loss.item() * idx.numel()
                step += 1
                log.add(time.perf_counter() - t_step, idx.numel())
            model.eval()
            val_loss = _evaluate(model, val_tensors, scale_q, scale_p)
            seconds += time.perf_counter() - t0
            epoch_seconds += time.perf_counter() - t0
            epoch_done = epoch + 1
            history.append(
                {"epoch": epoch_done, "train_loss": running / len(train_t), "val_loss": val_loss}
            )
            bar.set_postfix(train=f"{running / len(train_t):.3g}", val=f"{val_loss:.3g}")
            periodic = epoch_done % max(1, checkpoint_every) == 0 and epoch_done < end_epoch
            if out is not None and periodic:  # the final one is written below
                _save(out, model, optimizer, config())
                saved = epoch_done
    except KeyboardInterrupt:
        raise TrainingInterrupted(out, "epoch", saved, total_epochs) from None
    finally:
        bar.close()
    model.eval()
    if flops:
        counted = {
            n: step_flops(model, preset, (q, p, qdot, force), scale_q, scale_p, n)
            for n in sorted(set(log.samples))
        }
        log.flops = [counted[n] for n in log.samples]
    throughput = _throughput(log, end_epoch - start_epoch, epoch_seconds, matmul_reference)
    cfg = config()
    cfg["residual_std_val"] = residual_std(model, val_t)
    if out is not None:
        _save(out, model, optimizer, cfg)
    return HNNTrainResult(
        model=model, config=cfg, val_targets=val_t, val_indices=val_idx, steps=log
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


def recompute_residual_scales(
    path: str | Path, traj: Any, command: str | None = None, arm: Any = None
) -> dict[str, Any]:
    """Rewrite the ``residual_scales`` of HNN checkpoint ``path`` from its training data.

    For checkpoints written before the scales had a ``version`` (σ_p from τ − ṗ). ``traj``
    must be the data the checkpoint was trained on (its recorded hash is checked); the
    training states are rebuilt from the recorded held-out indices and the preset's stride,
    and an old record must be reproduced from them exactly before it is replaced. Only the
    config's ``residual_scales`` (and a ``loss_scales`` entry, the old values, which were the
    loss's weights) change: the tensors and the optimizer state are written back untouched.
    The new record keeps the old one and the previous file's sha256 under ``recomputed``.
    Returns the new record.
    """
    from hamcheck.metrics.scales import is_current

    ckpt = load_checkpoint(path, kind=KIND, arm=arm)
    cfg = ckpt.config
    if cfg["data"]["sha256"] != data_sha256(traj):
        raise InputError(f"{ckpt.path} was not trained on this data (data hash differs)")
    defaults = {f.name: f.default for f in fields(HNNPreset) if f.default is not MISSING}
    preset = HNNPreset(**{**defaults, **cfg["preset"]})
    val = np.asarray(cfg["data"]["val_indices"], dtype=int)
    train_idx = np.setdiff1d(np.arange(traj.n), val)
    targets = central_difference_targets(traj.select(train_idx), preset.time_stride)
    if len(targets) != cfg["data"]["n_train_states"]:
        raise InputError(f"{ckpt.path}: the rebuilt training set has {len(targets)} states, "
                         f"the checkpoint records {cfg['data']['n_train_states']}")  # fmt: skip
    old = cfg.get("residual_scales") or {}
    has_old = isinstance(old, dict) and {"sigma_q", "sigma_p"} <= old.keys()
    if has_old and not is_current(old):  # the old definition, the loss's weights: reproduce
        dtype = {"float32": torch.float32, "float64": torch.float64}[preset.dtype]
        qdot, force = (torch.from_numpy(x).to(dtype) for x in (targets.qdot, targets.force))
        again = {"sigma_q": target_scales(qdot, preset.scale_floor).tolist(),
                 "sigma_p": target_scales(force, preset.scale_floor).tolist()}  # fmt: skip
        for key, values in again.items():
            if not np.allclose(values, old[key], rtol=1e-6, atol=0):
                raise InputError(
                    f"{ckpt.path}: its recorded {key} {old[key]} is not reproduced from this "
                    f"data ({values}); not rewritten"
                )
        if "loss_scales" not in cfg:
            ones = [1.0] * traj.dof
            cfg["loss_scales"] = {
                "q": old["sigma_q"] if preset.normalize_targets else ones,
                "p": old["sigma_p"] if preset.normalize_targets else ones,
                "definition": LOSS_SCALE_DEFINITION,
            }
    record = {**hamres_scales(targets, preset.scale_floor), "definition": SIGMA_DEFINITION}
    record["recomputed"] = {
        "previous": old,
        "previous_file_sha256": file_sha256(ckpt.path),
        "command": command,
        "hamcheck": hamcheck_version(),
    }
    cfg["residual_scales"] = record
    save_checkpoint(ckpt.path, KIND, cfg, ckpt.tensors, ckpt.optimizer)
    return record


def _epoch_generator(seed: int, epoch: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed * 1_000_003 + epoch)


def _save(out, model, optimizer, cfg) -> None:
    save_checkpoint(out, KIND, cfg, model.state_dict(), optimizer.state_dict())


def _check_resumable(ckpt: Checkpoint, preset: HNNPreset, data_hash: str, seed: int) -> None:
    cfg = ckpt.config
    if cfg["data"]["sha256"] != data_hash:
        raise InputError(f"{ckpt.path} was trained on other data (data hash differs): no resume")
    # A checkpoint written before a preset field existed had that field's default.
    defaults = {f.name: f.default for f in fields(HNNPreset) if f.default is not MISSING}
    saved = {**defaults, **cfg["preset"]}
    if saved != preset.to_dict():
        ours = preset.to_dict()
        differ = ", ".join(f"{k} {saved.get(k)!r} (now {v!r})" for k, v in ours.items()
                           if saved.get(k) != v)  # fmt: skip
        raise InputError(
            f"{ckpt.path} was trained with preset {cfg['preset']['name']!r} and other "
            f"settings: {differ}; no resume"
        )
    if cfg["training"]["seed"] != seed:
        raise InputError(f"{ckpt.path} was trained with seed {cfg['training']['seed']}, not {seed}")
