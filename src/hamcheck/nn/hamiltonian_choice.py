"""Which Hamiltonian a user's spec names: the one resolver behind ``hamcheck score
--hamiltonian``, ``hamcheck eval --hnn`` and a guidance energy.

A spec is ``"pinocchio"`` (the arm's analytic oracle), the path of an HNN checkpoint, or an
object with the numpy Hamiltonian protocol (``energy(q, p)``, ``grad(q, p)``). The answer,
:class:`HamiltonianChoice`, holds the numpy-protocol Hamiltonian, the robust-HamRes scales an
HNN checkpoint records, and for an HNN its torch model (what differentiable guidance needs).

Importing this module imports neither torch nor pinocchio: ``"pinocchio"`` works without
torch, and an HNN checkpoint without torch is one clear error.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hamcheck.errors import InputError, missing_extra


@dataclass
class HamiltonianChoice:
    """A resolved Hamiltonian and the residual scales it comes with."""

    name: str  # "pinocchio", a checkpoint path, or a class name for an object given
    hamiltonian: Any  # numpy protocol: energy(q, p), grad(q, p)
    scale_q: Any = None
    scale_p: Any = None
    info: dict[str, Any] = field(default_factory=dict)
    model: Any = None  # the HNN's torch module, for an HNN checkpoint

    @property
    def is_oracle(self) -> bool:
        return self.name == "pinocchio"


def is_hamiltonian(obj: Any) -> bool:
    """True for an object with the numpy protocol's ``energy`` and ``grad``."""
    return callable(getattr(obj, "grad", None)) and callable(getattr(obj, "energy", None))


def resolve_hamiltonian(spec: Any, arm: Any) -> HamiltonianChoice:
    """``"pinocchio"``, a path to an HNN checkpoint, or an object with ``energy``/``grad``."""
    if not isinstance(spec, str | os.PathLike):
        if not is_hamiltonian(spec):
            raise InputError(
                f"a Hamiltonian needs energy(q, p) and grad(q, p); got {type(spec).__name__}"
            )
        return HamiltonianChoice(type(spec).__name__, spec)
    if str(spec) == "pinocchio":
        if arm is None:
            raise InputError("the 'pinocchio' Hamiltonian needs the arm")
        from hamcheck.oracles import PinocchioHamiltonian

        return HamiltonianChoice("pinocchio", PinocchioHamiltonian(arm))
    path = Path(spec)
    if not path.exists():
        raise InputError(f"hamiltonian {spec}: neither 'pinocchio' nor an existing checkpoint")
    if path.is_dir():
        raise InputError(f"hamiltonian {spec}: is a directory, not a checkpoint file")
    return load_hnn_hamiltonian(path, arm)


def _hnn_module() -> Any:
    """:mod:`hamcheck.nn.hnn` (torch); ImportError where this installation lacks it."""
    import importlib

    return importlib.import_module("hamcheck.nn.hnn")


def load_hnn_hamiltonian(path: Any, arm: Any) -> HamiltonianChoice:
    """The numpy-protocol Hamiltonian of an HNN checkpoint (a path, or a
    :class:`~hamcheck.nn.checkpoint.Checkpoint` read already), its model and residual scales."""
    try:
        hnn = _hnn_module()
    except ImportError as exc:
        extra = missing_extra(exc)
        if extra is not None:  # the usual case: torch is missing
            raise InputError(f"HNN checkpoints need {extra}") from None
        raise InputError(
            f"HNN checkpoints need the hnn module (hamcheck.nn.hnn with its checkpoint loader "
            f"and torch), which this installation lacks ({exc}); use the 'pinocchio' "
            "Hamiltonian instead"
        ) from None
    model, checkpoint = hnn.load_hnn(path, arm=arm)
    where = str(path) if isinstance(path, str | os.PathLike) else str(checkpoint.path)
    dof = model.arch.dof if arm is None else arm.dof
    scale_q, scale_p = checkpoint_residual_scales(checkpoint, dof)
    info = {
        "checkpoint": where,
        "scales_from_checkpoint": scale_q is not None,
        "checkpoint_scales": checkpoint_scales_status(checkpoint),
    }
    if scale_q is not None:
        record = checkpoint.config["residual_scales"]
        info["checkpoint_scale_floor_fraction"] = record.get("floor_fraction")
    return HamiltonianChoice(where, hnn.HNNHamiltonian(model), scale_q, scale_p, info, model=model)


def _recorded(checkpoint: Any) -> Any:
    config = getattr(checkpoint, "config", None) or {}
    return config.get("residual_scales") if isinstance(config, Mapping) else None


def checkpoint_residual_scales(checkpoint: Any, dof: int) -> tuple[Any, Any]:
    """(scale_q, scale_p) for robust HamRes from an HNN checkpoint, or (None, None).

    Reads ``config["residual_scales"]``: ``sigma_q``, ``sigma_p`` (per-dimension lists, the
    std of q̇ and of ṗ over the HNN's training states, floored; ``hamcheck.metrics.scales``)
    and ``version``. A checkpoint without them gives (None, None); one whose scales have the
    old definition (no ``version``: σ_p was the std of τ − ṗ) gives (None, None) too, with an
    :class:`~hamcheck.metrics.OldScalesWarning`, so that the caller falls back to the arm's
    reference scales instead of using them as if they were current. The metric's ``floor``
    applies on top.
    """
    from hamcheck.metrics.scales import recorded_scales

    where = str(getattr(checkpoint, "path", None) or "checkpoint")
    return recorded_scales(_recorded(checkpoint), dof, where)


def checkpoint_scales_status(checkpoint: Any) -> str:
    """What an HNN checkpoint's residual scales are: ``"current"`` (version 2: std of q̇ and
    ṗ), ``"old definition, not used"`` (std of τ − ṗ, no version) or ``"absent"``."""
    from hamcheck.metrics.scales import is_current

    scales = _recorded(checkpoint)
    if not isinstance(scales, Mapping) or "sigma_q" not in scales or "sigma_p" not in scales:
        return "absent"
    return "current" if is_current(scales) else "old definition, not used"
