"""The whole ``hamcheck train hnn`` job: data -> training -> checkpoint -> accuracy report.

The report (``<checkpoint stem>.accuracy.json`` beside the checkpoint) measures the trained
HNN on the *held-out* trajectories' states: always against the data (vector-field R²), and
against a reference Hamiltonian's exact gradients when one is given or available (the
Pinocchio oracle for shipped arms; any object with the numpy protocol in the API).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck.errors import InputError
from hamcheck.files import atomic_write_text, file_sha256
from hamcheck.nn.hnn import HNNHamiltonian
from hamcheck.train.hnn import StateTargets, train_hnn
from hamcheck.train.hnn_accuracy import gradient_accuracy
from hamcheck.train.presets import get_preset

MAX_REPORT_STATES = 20000  # enough for a stable figure; keeps a looped oracle cheap


def report_path(checkpoint: str | Path) -> Path:
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(f"{checkpoint.stem}.accuracy.json")


def _subsample(t: StateTargets, n_max: int) -> StateTargets:
    if len(t) <= n_max:
        return t
    idx = np.linspace(0, len(t) - 1, n_max).round().astype(int)
    return StateTargets(*(x[idx] for x in (t.q, t.p, t.qdot, t.force, t.tau)))


def _write_json(path: Path, obj: Any) -> None:
    """The report as ``json.dump`` writes it (indent 2, one newline), atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def train_and_report(
    traj: Any,
    out: str | Path,
    preset: str = "cpu",
    seed: int = 0,
    arm: Any = None,
    epochs: int | None = None,
    resume: bool = False,
    reference: Any = None,
    reference_note: str | None = None,
    progress: bool = False,
    command: str | None = None,
    data_info: dict[str, Any] | None = None,
    kinetic: str | None = None,
    flops: bool = True,
    features: str | None = None,
) -> dict[str, Any]:
    """Train, write the checkpoint ``out`` and its accuracy report; return the report.

    ``kinetic`` and ``features`` override the preset's kinetic-energy form and position
    features (None: the preset's). ``flops``:
    count the steps' FLOPs for the throughput record (``train_hnn``)."""
    out = Path(out)
    result = train_hnn(
        traj,
        get_preset("hnn", preset, kinetic=kinetic, features=features),
        seed=seed,
        arm=arm,
        out=out,
        resume=resume,
        epochs=epochs,
        progress=progress,
        command=command,
        data_info=data_info,
        flops=flops,
        matmul_reference=flops,
    )
    held_out = _subsample(result.val_targets, MAX_REPORT_STATES)
    figures = gradient_accuracy(
        HNNHamiltonian(result.model),
        held_out.q,
        held_out.p,
        held_out.qdot,
        held_out.force,
        held_out.tau,
        reference=reference,
    )
    cfg = result.config
    report = {
        "checkpoint": str(out),
        "checkpoint_sha256": file_sha256(out),
        "arm": cfg["arm"],
        "preset": preset,
        "seed": seed,
        "epochs": cfg["training"]["epochs_done"],
        "train_seconds": cfg["training"]["seconds"],
        "throughput": cfg["training"]["throughput"],
        "final_train_loss": cfg["training"]["history"][-1]["train_loss"],
        "final_val_loss": cfg["training"]["history"][-1]["val_loss"],
        "data_sha256": cfg["data"]["sha256"],
        "data_head": cfg["data"].get("head"),  # hamcheck.files.data_head_sha256
        "held_out": {
            "n_trajectories": len(result.val_indices),
            "n_states": len(held_out),
            "what": "interior states of the held-out trajectories (time stride of the preset)",
        },
        "reference": None if reference is None else type(reference).__name__,
        "reference_note": reference_note,
        **figures,
    }
    _write_json(report_path(out), report)
    return report


def pinocchio_reference(arm: Any) -> tuple[Any, str | None]:
    """The Pinocchio oracle for ``arm``, or (None, why not)."""
    try:
        from hamcheck.oracles import PinocchioHamiltonian
    except ImportError as exc:
        return (
            None,
            f"no gradient reference: hamcheck.oracles.PinocchioHamiltonian unavailable ({exc})",
        )
    return PinocchioHamiltonian(arm), None


def train_hnn_from_file(
    data: str | Path,
    out: str | Path,
    preset: str,
    seed: int,
    epochs: int | None,
    resume: bool,
    arm_name: str | None,
    use_oracle: bool,
    progress: bool,
    command: str | None,
    kinetic: str | None = None,
    flops: bool = True,
    features: str | None = None,
) -> dict[str, Any]:
    """What the CLI runs: read the HDF5 dataset, resolve the arm, train and report."""
    data = Path(data)
    if not data.exists():
        raise InputError(f"data file {data} does not exist")
    try:
        from hamcheck.data import load as load_data
    except ImportError as exc:
        raise InputError(f"cannot read {data}: hamcheck.data is not available ({exc})") from None
    from hamcheck.arms.record import resolve

    traj = load_data(data)
    arm = resolve(traj.meta, arm_name, str(data))  # the recorded arm, or --arm checked by hash
    if arm.dof != traj.dof:
        raise InputError(f"{data} has {traj.dof}-dof states but arm {arm.name!r} has {arm.dof} dof")
    reference, note = pinocchio_reference(arm) if use_oracle else (None, "disabled (--no-oracle)")
    return train_and_report(
        traj,
        out,
        preset=preset,
        seed=seed,
        arm=arm,
        epochs=epochs,
        resume=resume,
        reference=reference,
        reference_note=note,
        progress=progress,
        command=command,
        data_info={"path": str(data), "file_sha256": file_sha256(data)},
        kinetic=kinetic,
        flops=flops,
        features=features,
    )
