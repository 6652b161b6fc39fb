"""The one skeleton of hamcheck's training loops: the HNN's (its units are epochs) and the
diffusion models' (optimiser steps).

- :func:`run_units` drives the loop: units ``start .. end - 1``, a tqdm bar on stderr, a
  checkpoint every ``every`` units (the final one is the caller's, written with what it
  measures after the loop), and Ctrl-C: the checkpoint of the last finished unit is written
  (unless the file holds it already) and :class:`TrainingInterrupted` says where it is and
  how to continue.
- :func:`resume_from` and :func:`check_total` are the one rule of ``--resume``: a checkpoint at
  ``out`` trained on the same data (hash), with the same preset and seed, and a total that does
  not end before it; anything else is one :class:`~hamcheck.errors.InputError` line.
- :func:`arm_record`, :func:`run_versions` and :func:`training_record` are the fields every
  checkpoint record carries, whatever the model: ``arm``, ``versions`` (hamcheck, torch), and
  in ``training`` the seed, the optimiser ``step``, the accumulated wall ``seconds`` and every
  ``commands`` that trained it (the first and each ``--resume``).
"""

from __future__ import annotations

import base64
import hashlib
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from hamcheck.errors import InputError
from hamcheck.files import hamcheck_version
from hamcheck.nn.checkpoint import Checkpoint, load_checkpoint

#: The ``training`` fields of every checkpoint record (:func:`training_record`).
TRAINING_FIELDS = ("seed", "step", "seconds", "commands")


class TrainingInterrupted(KeyboardInterrupt):
    """A KeyboardInterrupt (so every ``except KeyboardInterrupt`` still sees it) whose text is
    the user's next step. ``at`` is the step or epoch the checkpoint at ``out`` holds, None
    when this run saved nothing there."""

    def __init__(self, out: str | Path | None, unit: str, at: int | None, total: int):
        self.out, self.unit, self.at, self.total = out, unit, at, total
        super().__init__(self.message())

    def message(self) -> str:
        if self.out is None:
            return "nothing was saved (no checkpoint path)"
        if self.at is None:
            return (
                f"no {self.unit} finished, nothing was saved to {self.out}; rerun the same "
                "command to start over"
            )
        return (
            f"checkpoint {self.out} saved at {self.unit} {self.at} of {self.total}; rerun the "
            "same command with --resume to continue it"
        )


@dataclass(frozen=True)
class TrainingSpan:
    """The units (epochs or steps) one training call runs: their ``name`` ("epoch", "step"),
    the units done before this call (``start``), where this call stops (``end``), the run's
    ``total`` and the checkpoint interval ``every``."""

    name: str
    start: int
    end: int
    total: int
    every: int


def run_units(
    span: TrainingSpan,
    run: Callable[[int], Mapping[str, str]],
    save: Callable[[int], None],
    *,
    out: str | Path | None,
    resumed: bool,
    desc: str,
    progress: bool,
    after: Callable[[int], None] | None = None,
    keep: Callable[[int], None] | None = None,
    rank: int = 0,
    world: int = 1,
) -> int:
    """Run units ``span.start .. span.end - 1``; returns the units done.

    ``run(i)`` trains unit i and returns the bar's postfix; ``after(done)`` is called once
    unit ``done - 1`` is complete. ``save(done)`` writes the checkpoint of the state after
    ``done`` units: every ``span.every`` units but the last, and on Ctrl-C when the file does
    not hold the last finished unit yet. A loop whose unit, stopped half-way, leaves no state
    to resume (an epoch) copies that state in ``keep(done)``, called after each unit but the
    last that no checkpoint wrote, for its ``save`` after Ctrl-C. Without ``out`` nothing is
    saved or kept. Ctrl-C ends in
    :class:`TrainingInterrupted`; on a rank other than 0 (which saves) in a KeyboardInterrupt
    saying so.
    """
    bar = tqdm(
        total=span.total, initial=span.start, desc=desc, unit=span.name,
        disable=not progress or rank != 0, file=sys.stderr,
    )  # fmt: skip
    done = span.start
    saved = span.start if resumed else None  # the unit the checkpoint at ``out`` holds
    try:
        for index in range(span.start, span.end):
            postfix = run(index)
            done = index + 1
            if after is not None:
                after(done)
            bar.update(1)
            bar.set_postfix(postfix)
            if out is None or done == span.end:
                continue  # the caller writes the last checkpoint, with what it measures after
            if done % max(1, span.every) == 0:
                save(done)
                saved = done
            elif keep is not None:
                keep(done)
    except KeyboardInterrupt:
        if rank != 0:
            raise KeyboardInterrupt(
                f"rank {rank} of {world}; rank 0 saves the checkpoint"
            ) from None
        if out is not None and done > 0 and done != saved:
            save(done)  # resumable from the last finished unit
            saved = done
        raise TrainingInterrupted(out, span.name, saved, span.total) from None
    finally:
        bar.close()
    return done


def resume_from(
    out: str | Path | None,
    kind: str,
    arm: Any,
    *,
    data_hash: str,
    preset: Mapping[str, Any],
    saved_preset: Callable[[Mapping[str, Any]], Mapping[str, Any]],
    seed: int,
) -> Checkpoint:
    """The checkpoint at ``out`` that ``--resume`` continues: of ``kind`` and ``arm``, trained
    on the data of ``data_hash``, with ``preset`` (the settings that must match, compared with
    ``saved_preset(the checkpoint's preset)``) and ``seed``."""
    if out is None or not Path(out).exists():
        raise InputError(f"--resume: there is no checkpoint at {out} to continue")
    ckpt = load_checkpoint(out, kind=kind, arm=arm)
    cfg = ckpt.config
    if cfg.get("data", {}).get("sha256") != data_hash:
        raise InputError(f"{ckpt.path} was trained on other data (data hash differs): no resume")
    saved, ours = _flat(saved_preset(cfg.get("preset", {}))), _flat(preset)
    if saved != ours:
        differ = ", ".join(
            f"{k} {saved.get(k)!r} (now {ours.get(k)!r})"
            for k in dict.fromkeys([*ours, *saved])
            if saved.get(k) != ours.get(k)
        )
        raise InputError(
            f"{ckpt.path} was trained with preset {cfg.get('preset', {}).get('name')!r} and "
            f"other settings: {differ}; no resume"
        )
    if cfg["training"]["seed"] != seed:
        raise InputError(
            f"{ckpt.path} was trained with seed {cfg['training']['seed']}, not {seed}: no resume"
        )
    return ckpt


def check_total(out: str | Path, unit: str, start: int, total: int, given: str) -> None:
    """A resumed run's ``total`` units may equal the ``start`` the checkpoint reached (nothing
    is left to train) but not fall below it; ``given`` names where the total came from."""
    if total < start:
        raise InputError(
            f"{out} is at {unit} {start}; {given} would end before it: --{unit}s must be at "
            f"least {start}"
        )


def _flat(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested preset as {"training.lr": 0.001, ...}, for naming what differs."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def arm_record(arm: Any, dof: int) -> dict[str, Any]:
    """The arm a checkpoint was trained on: name and MJCF sha256, and for an arm with a
    compiled model that model (MJB bytes), its hash and the MuJoCo version (what
    :func:`hamcheck.nn.checkpoint.check_arm` compares first)."""
    if arm is None or isinstance(arm, str):
        return {"name": arm, "sha256": None, "dof": dof}
    info = {"name": getattr(arm, "name", None), "sha256": getattr(arm, "sha256", None), "dof": dof}
    if getattr(arm, "model", None) is not None:
        import mujoco

        from hamcheck.arms.record import model_bytes

        blob = model_bytes(arm.model)
        info["model_sha256"] = hashlib.sha256(blob).hexdigest()
        info["mujoco_version"] = mujoco.__version__
        # The compiled arm itself (a few kB, base64 in the JSON config): a checkpoint of a
        # user arm rebuilds it without the MJCF file or the dataset it was trained on.
        info["model_mjb_base64"] = base64.b64encode(blob).decode("ascii")
    if getattr(arm, "format", "mjcf") == "urdf":  # Pinocchio's oracle parses the URDF itself
        info["format"], info["urdf"] = "urdf", arm.xml
    return info


def run_versions() -> dict[str, str]:
    """The versions a checkpoint records: hamcheck's and torch's."""
    return {"hamcheck": hamcheck_version(), "torch": torch.__version__}


def training_record(*, seed: int, step: int, seconds: float, commands: list[str]) -> dict[str, Any]:
    """The :data:`TRAINING_FIELDS` of a checkpoint's ``training`` section."""
    return {"seed": seed, "step": step, "seconds": round(seconds, 3), "commands": list(commands)}


def resumed_commands(ckpt: Checkpoint | None, command: str | None) -> list[str]:
    """Every command that trained a run: the checkpoint's, then ``command`` (if given)."""
    earlier = [] if ckpt is None else list(ckpt.config.get("training", {}).get("commands", []))
    return earlier + ([command] if command else [])
