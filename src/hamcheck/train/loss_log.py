"""A diffusion model's per-step training loss, ``<checkpoint stem>.loss.csv`` (step, loss,
lr): written by the training loop, read back on ``--resume`` and by the training-curve figure.

numpy only, so the figure code reads it without importing torch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hamcheck.files import atomic_write_text

HEADER = "step,loss,lr"


def loss_path(checkpoint: str | Path) -> Path:
    """``<checkpoint stem>.loss.csv``: the training loss of every step (step, loss, lr)."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(f"{checkpoint.stem}.loss.csv")


def write_loss_csv(path: Path, curve: list[tuple[int, float, float]]) -> Path:
    lines = [HEADER] + [f"{s},{loss:.6g},{lr:.6g}" for s, loss, lr in curve]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_loss_csv(path: str | Path) -> list[tuple[int, float, float]]:
    """The rows of a loss CSV; none if it is missing (a checkpoint from before the CSV) or holds
    only its header (a checkpoint resumed without it, before its first new step)."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()[1:]
    if not any(line.strip() for line in lines):
        return []
    rows = np.loadtxt(lines, delimiter=",", ndmin=2)
    return [(int(r[0]), float(r[1]), float(r[2])) for r in rows]
