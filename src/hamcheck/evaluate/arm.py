"""The arm of a run: ``--arm`` when given, else the arm the run's own checkpoint was trained on,
else :data:`DEFAULT_ARM`.

A checkpoint records its arm's name, hashes and compiled model (MJB bytes). A shipped arm
comes back by its name; a user arm from the compiled model the checkpoint holds (the
checkpoint's path is then the run's ``--arm``), or, for a checkpoint written before it held
one, through the dataset an HNN checkpoint was trained on (it records that file's path and
sha256), whose recorded arm (:mod:`hamcheck.arms.record`) is the run's arm. ``--arm`` may
name such a dataset or checkpoint directly. A given ``--arm`` is checked against every
checkpoint by hash when the checkpoint is loaded (:func:`hamcheck.nn.checkpoint.check_arm`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hamcheck.errors import InputError
from hamcheck.evaluate.loading import CheckpointReader

#: The arm of a run that names none and whose checkpoint records none (or that has none).
DEFAULT_ARM = "2dof"


def default_arm(
    checkpoint: str | None, hnn: str | None, read: CheckpointReader | None = None
) -> str:
    """The arm the run's checkpoint records (``--checkpoint``, else ``--hnn``): a shipped arm's
    name, or the path of the dataset an HNN checkpoint of a user arm was trained on; else
    :data:`DEFAULT_ARM`. A checkpoint of a user arm that names no dataset still there, unchanged,
    is one line asking for ``--arm``. ``read``: the command's checkpoint reader (else one of
    its own)."""
    read = read or CheckpointReader()
    for path in (checkpoint, None if hnn == "none" else hnn):
        if path is None or not Path(path).is_file():
            continue  # a missing file is refused where checkpoints are located
        recorded = _recorded(Path(path), read)
        if recorded is not None:
            return _arm_of(Path(path), *recorded)
    return DEFAULT_ARM


def _recorded(path: Path, read: CheckpointReader) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(arm, data) records of a hamcheck checkpoint; None for a file that is none (a plugin's
    own format) or where torch, which reads one, is missing: the generator's loader says so."""
    checkpoint = read(path)
    if checkpoint is None:
        return None
    arm, data = checkpoint.config.get("arm"), checkpoint.config.get("data")
    return (arm if isinstance(arm, dict) else {}), (data if isinstance(data, dict) else {})


def _arm_of(path: Path, arm: dict[str, Any], data: dict[str, Any]) -> str:
    from hamcheck.arms import BUILTIN

    name = arm.get("name")
    if name in BUILTIN:  # a shipped arm: by its name (a changed model is refused on loading)
        return str(name)
    if _compiled_arm(arm, str(path)) is not None:  # the checkpoint holds the arm itself
        return str(path)
    dataset = _training_data(path, data)
    if dataset is not None:
        return str(dataset)
    said = f"arm {name!r}, which is not shipped" if name else "an arm it does not name"
    raise InputError(
        f"{path} was trained on {said}, and no dataset it was trained on is at hand to rebuild "
        "that arm from: pass --arm with the arm's MJCF file or a dataset simulated on it "
        "(checked against the checkpoint by hash)"
    )


def _training_data(checkpoint: Path, data: dict[str, Any]) -> Path | None:
    """The dataset the checkpoint records by path and file sha256, looked for as written
    (relative to the working folder) and beside the checkpoint; None if neither is it."""
    from hamcheck.files import file_sha256

    where, sha = data.get("path"), data.get("file_sha256")
    if not isinstance(where, str) or not where or not isinstance(sha, str):
        return None
    for candidate in dict.fromkeys((Path(where), checkpoint.parent / where)):
        if candidate.is_file() and file_sha256(candidate) == sha:
            return candidate
    return None


def load_arm(spec: Any, read: CheckpointReader | None = None) -> Any:
    """The :class:`~hamcheck.arms.Arm` of ``--arm``: a shipped name, an MJCF path, an HDF5
    dataset or a checkpoint (read by ``read``, the command's reader), whose recorded arm it
    is."""
    from hamcheck.arms import load

    path = Path(str(spec))
    if path.is_file() and _is_hdf5(path):
        from hamcheck.arms.record import resolve
        from hamcheck.data import load as load_data

        return resolve(load_data(path, length=1).meta, None, str(path))
    is_checkpoint = path.is_file() and path.suffix == ".pt"
    recorded = _recorded(path, read or CheckpointReader()) if is_checkpoint else None
    if recorded is not None:
        arm = _compiled_arm(recorded[0], str(path))
        if arm is not None:
            return arm
    return load(spec)


def _compiled_arm(arm: dict[str, Any], where: str) -> Any:
    """The arm a checkpoint records as its compiled model (MJB bytes, same MuJoCo version,
    checked against its sha256), else None."""
    import base64

    import numpy as np

    from hamcheck.arms.record import recorded_arm

    if not isinstance(arm.get("model_mjb_base64"), str) or arm.get("name") is None:
        return None
    blob = np.frombuffer(base64.b64decode(arm["model_mjb_base64"]), dtype=np.uint8)
    meta = {
        "arm": arm["name"],
        "arm_mjb": blob,
        "arm_model_sha256": arm.get("model_sha256"),
        "arm_mujoco_version": arm.get("mujoco_version"),
        "arm_format": arm.get("format", "mjcf"),
        "arm_xml": arm.get("urdf", ""),
    }
    return recorded_arm(meta, where)  # None where another MuJoCo wrote the MJB bytes


def _is_hdf5(path: Path) -> bool:
    import h5py

    return bool(h5py.is_hdf5(path))
