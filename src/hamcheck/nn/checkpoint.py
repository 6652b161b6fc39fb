"""The one checkpoint format of every hamcheck model: named tensors plus a JSON config.

On disk it is a ``torch.save`` file of plain containers only::

    {"format": "hamcheck-checkpoint", "version": 1,
     "config": "<JSON text>",                 # kind, arm, preset, architecture, ... (str)
     "tensors": {name: Tensor},                # the model's state_dict (buffers included)
     "optimizer": {...} | {}}                  # optimizer state_dict, for resuming

and is read back with ``torch.load(weights_only=True)``, which refuses anything but tensors and
primitive containers: loading a checkpoint never executes code from the file. The config is
JSON text rather than a nested dict so it can be read, diffed and hashed on its own.

Every config carries at least ``kind`` (e.g. "hnn", "dpf") and ``arm`` ({"name", "sha256"});
:func:`load_checkpoint` checks both when the caller says what it expects. A trained model's
config also has the record every training loop writes (:mod:`hamcheck.train.loop`):
``versions`` and, in ``training``, ``seed``, ``step``, ``seconds`` and ``commands``. Configs
of an earlier record name two of these fields otherwise; :func:`upgrade_config`, the one
read-time upgrade of checkpoint configs, reads them under the current names.
"""

from __future__ import annotations

import hashlib
import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from hamcheck.errors import InputError
from hamcheck.files import atomic_path
from hamcheck.files import file_sha256 as file_sha256  # re-exported: callers import it from here

FORMAT = "hamcheck-checkpoint"
VERSION = 1


@dataclass
class Checkpoint:
    kind: str
    config: dict[str, Any]
    tensors: dict[str, torch.Tensor]
    optimizer: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    sha256: str | None = None  # of the file's bytes as read: a run records it

    @property
    def arm(self) -> dict[str, Any]:
        return self.config.get("arm", {})


def save_checkpoint(
    path: str | Path,
    kind: str,
    config: dict[str, Any],
    tensors: dict[str, torch.Tensor],
    optimizer: dict[str, Any] | None = None,
) -> Path:
    """Write atomically (:func:`hamcheck.files.atomic_path`: a temporary file beside the
    target, fsynced, then renamed): an interrupt never leaves half a file. Missing parent
    folders are created; the file gets ordinary (umask) permissions."""
    path = Path(path)
    config = {**config, "kind": kind}
    if "arm" not in config:
        raise ValueError("a checkpoint config needs 'arm': {'name', 'sha256'}")
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": json.dumps(config, sort_keys=True),
        "tensors": {k: v.detach().cpu().clone() for k, v in tensors.items()},
        "optimizer": optimizer or {},
    }
    with atomic_path(path, make_parents=True) as tmp, open(tmp, "xb") as f:
        torch.save(payload, f)
    return path


def load_checkpoint(
    path: str | Path | Checkpoint, kind: str | None = None, arm: Any | None = None
) -> Checkpoint:
    """Read a checkpoint without executing code; check its ``kind`` and ``arm`` if given.

    ``path`` may be a :class:`Checkpoint` read already: it is checked, not read again, so a
    command that reads a file once can hand the result to every loader.
    ``arm`` is an :class:`hamcheck.arms.Arm` (compared by name and MJCF sha256) or a name.
    Every problem is an :class:`InputError` naming the file.
    """
    ckpt = path if isinstance(path, Checkpoint) else _read(Path(path))
    if kind is not None and ckpt.kind != kind:
        raise InputError(
            f"{ckpt.path} is a {ckpt.kind!r} checkpoint, expected a {kind!r} checkpoint"
        )
    if arm is not None:
        check_arm(ckpt, arm)
    return ckpt


def _read(path: Path) -> Checkpoint:
    if not path.exists():
        raise InputError(f"checkpoint {path} does not exist")
    if path.is_dir():
        raise InputError(f"checkpoint {path} is a directory, not a file")
    raw = path.read_bytes()  # hashed and parsed from one read
    try:
        with warnings.catch_warnings():
            # A raw pickle (not torch.save) of protocol > 2 makes torch warn before it refuses
            # the file: the refusal below says all there is to say.
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            payload = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle, zip and EOF errors all mean "not a readable file"
        # torch's own text suggests weights_only=False, the one thing not to do with a file
        # of unknown origin: name the error class only.
        raise InputError(
            f"{path} is not a readable hamcheck checkpoint: corrupted, truncated, or holding "
            f"objects other than tensors and plain containers ({type(exc).__name__}; "
            "nothing in it was executed)"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError(f"{path} is not a hamcheck checkpoint (no '{FORMAT}' header)")
    if payload.get("version") != VERSION:
        raise InputError(
            f"{path} has checkpoint format version {payload.get('version')}; "
            f"this hamcheck reads version {VERSION}"
        )
    try:
        config = json.loads(payload["config"])
        tensors = dict(payload["tensors"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} has a malformed checkpoint config: {exc}") from None
    if not all(isinstance(v, torch.Tensor) for v in tensors.values()):
        raise InputError(f"{path} has non-tensor entries among its tensors")
    return Checkpoint(
        kind=str(config.get("kind")),
        config=upgrade_config(config),
        tensors=tensors,
        optimizer=payload.get("optimizer") or {},
        path=path,
        sha256=hashlib.sha256(raw).hexdigest(),
    )


def upgrade_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with the training record's current field names. An earlier record names two
    of them otherwise, and reads as the current one: an HNN's ``training.command`` (the one
    command, a string) as ``training.commands`` ([command]), a diffusion model's
    ``hamcheck_version`` as ``versions`` ({"hamcheck": version}). Nothing is written back."""
    config = dict(config)
    if "hamcheck_version" in config:
        version = config.pop("hamcheck_version")
        config.setdefault("versions", {"hamcheck": version})
    training = config.get("training")
    if isinstance(training, dict) and "command" in training:
        training = dict(training)
        command = training.pop("command")
        training.setdefault("commands", [command] if command else [])
        config["training"] = training
    return config


def check_arm(ckpt: Checkpoint, arm: Any) -> None:
    """Refuse a checkpoint trained on another arm: by the compiled model's sha256 when the
    checkpoint records it (same MuJoCo version), else by name and MJCF sha256."""
    saved = ckpt.arm
    name = arm if isinstance(arm, str) else getattr(arm, "name", None)
    sha = None if isinstance(arm, str) else getattr(arm, "sha256", None)
    where = ckpt.path or "checkpoint"
    if saved.get("model_sha256") and getattr(arm, "model", None) is not None:
        import mujoco

        from hamcheck.arms.record import model_sha256

        if saved.get("mujoco_version") == mujoco.__version__:  # the compiled model decides
            mine = model_sha256(arm.model)
            if mine != saved["model_sha256"]:
                given = getattr(arm, "xml_path", None) or name
                raise InputError(
                    f"{where} was trained on arm {saved.get('name')!r} (sha256 "
                    f"{saved['model_sha256'][:12]}), not on {given} (sha256 {mine[:12]})"
                )
            return
    if name is not None and saved.get("name") != name:
        raise InputError(f"{where} was trained on arm {saved.get('name')!r}, not {name!r}")
    if sha is not None and saved.get("sha256") not in (None, sha):
        raise InputError(
            f"{where} was trained on a different {name!r} model (MJCF sha256 "
            f"{str(saved.get('sha256'))[:12]}..., this arm {sha[:12]}...)"
        )
