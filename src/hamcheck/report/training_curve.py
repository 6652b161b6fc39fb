"""The training curve of a model, as a PNG beside its checkpoint (``<stem>.loss.png``).

Diffusion models log every step (``<stem>.loss.csv``: step, loss, lr); the HNN logs one
train and one validation loss per epoch in its checkpoint. Both are drawn on a log scale
with a moving average over the noisy per-step loss. The figure is a standalone matplotlib
``Figure`` (no pyplot), so drawing it never changes a notebook's backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hamcheck.report import save_figure


def curve_path(checkpoint: str | Path) -> Path:
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(f"{checkpoint.stem}.loss.png")


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    window = max(1, min(window, len(values)))
    sums = np.cumsum(np.insert(values, 0, 0.0))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    return (sums[1:] - sums[np.maximum(np.arange(1, len(values) + 1) - window, 0)]) / counts


def _figure(title: str):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.6), dpi=110)
    ax = fig.add_subplot()
    ax.set_title(title, fontsize=10)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.25)
    return fig, ax


def draw_diffusion_curve(csv_path: str | Path, png_path: str | Path, title: str) -> Path | None:
    """Per-step loss (light), its moving average and the learning rate; None if no rows."""
    from hamcheck.train.loss_log import read_loss_csv

    rows = np.asarray(read_loss_csv(csv_path), dtype=np.float64)
    if rows.size == 0:
        return None
    step, loss, lr = rows[:, 0], rows[:, 1], rows[:, 2]
    fig, ax = _figure(title)
    ax.plot(step, loss, color="#4c72b0", alpha=0.25, lw=0.6, label="loss per step")
    window = max(1, len(loss) // 50)
    ax.plot(step, moving_average(loss, window), color="#4c72b0", lw=1.5,
            label=f"moving average ({window} steps)")  # fmt: skip
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("training loss")
    twin = ax.twinx()
    twin.plot(step, lr, color="#8c8c8c", lw=1, ls="--", label="learning rate")
    twin.set_ylabel("learning rate", color="#8c8c8c")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [line.get_label() for line in lines], loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, png_path)


def draw_epoch_curve(history: list[dict], png_path: str | Path, title: str) -> Path | None:
    """Train and validation loss per epoch (the HNN's ``training.history``)."""
    if not history:
        return None
    epoch = [h["epoch"] for h in history]
    fig, ax = _figure(title)
    ax.plot(epoch, [h["train_loss"] for h in history], color="#4c72b0", label="train")
    ax.plot(epoch, [h["val_loss"] for h in history], color="#dd8452", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, png_path)


def draw_checkpoint_curve(checkpoint: str | Path) -> Path:
    """``hamcheck report CHECKPOINT.pt``: the curve of any hamcheck checkpoint, beside it.

    A diffusion model's comes from its ``<stem>.loss.csv``; an HNN's from the per-epoch
    history its checkpoint records."""
    from hamcheck.errors import InputError
    from hamcheck.nn.checkpoint import load_checkpoint

    checkpoint = Path(checkpoint)
    ckpt = load_checkpoint(checkpoint)
    png, title = curve_path(checkpoint), f"{ckpt.kind} training, {checkpoint.name}"
    if ckpt.kind == "hnn":
        drawn = draw_epoch_curve(ckpt.config.get("training", {}).get("history", []), png, title)
    else:
        from hamcheck.train.loss_log import loss_path

        csv = loss_path(checkpoint)
        if not csv.is_file():
            raise InputError(f"{checkpoint}: no {csv.name} beside it (trained before the loss log)")
        drawn = draw_diffusion_curve(csv, png, title)
    if drawn is None:
        raise InputError(f"{checkpoint} records no training losses to draw")
    return drawn
