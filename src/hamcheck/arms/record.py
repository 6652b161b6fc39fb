"""An arm recorded with what was made on it (a dataset's meta, a checkpoint's config).

A dataset records the *compiled* arm: MuJoCo's binary model (MJB: bodies, joints, meshes and
options in one self-contained blob) with its sha256 and the MuJoCo version that wrote it, next
to the MJCF text of the arm's file (``arm_xml``) and that text's sha256 (``arm_sha256``)::

    meta.update(record(arm))          # when a dataset is made
    arm = resolve(meta, None, "d.h5")  # the arm it was made on: no file, no name needed
    arm = resolve(meta, "my.xml", "d.h5")  # --arm PATH, checked against the record by hash

The compiled model's hash is the identity: an MJCF file that includes others or loads meshes
is the same arm exactly when it compiles to the same model. MJB bytes are specific to a
MuJoCo version; a record from another version falls back to the MJCF text's hash and, for a
shipped arm, to its name.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from hamcheck.errors import InputError

#: The virtual file name the MJB bytes are compiled from (MuJoCo's in-memory assets).
MJB_NAME = "arm.mjb"


def model_bytes(model: Any) -> bytes:
    """The compiled MjModel as MuJoCo's binary model file (MJB), in memory."""
    import mujoco

    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def model_sha256(model: Any) -> str:
    """sha256 of :func:`model_bytes`: equal for two MJCF files that compile to the same arm."""
    return hashlib.sha256(model_bytes(model)).hexdigest()


def compile_mjb(data: bytes) -> Any:
    """An MjModel from MJB bytes (one clear line if MuJoCo cannot read them)."""
    import mujoco

    try:
        return mujoco.MjModel.from_binary_path(MJB_NAME, assets={MJB_NAME: bytes(data)})
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        raise InputError(f"MuJoCo cannot read the recorded arm model: {msg}") from None


def record(arm: Any) -> dict[str, Any]:
    """What a dataset records about its arm (meta keys)."""
    import mujoco

    blob = model_bytes(arm.model)
    return {
        "arm": arm.name,
        "arm_xml": arm.xml,
        "arm_format": getattr(arm, "format", "mjcf"),
        "arm_sha256": arm.sha256,
        "arm_mjb": np.frombuffer(blob, dtype=np.uint8).copy(),
        "arm_model_sha256": hashlib.sha256(blob).hexdigest(),
        "arm_mujoco_version": mujoco.__version__,
    }


def _same_version(meta: Mapping[str, Any]) -> bool:
    import mujoco

    return meta.get("arm_mujoco_version") == mujoco.__version__


def recorded_arm(meta: Mapping[str, Any], where: str) -> Any:
    """The arm a record describes, or None when it records none that can be rebuilt.

    In order: a shipped arm of the recorded name whose MJCF hash matches (or that records no
    hash: older datasets), the MJB bytes (same MuJoCo version), the MJCF text itself when it
    compiles on its own (no includes or meshes)."""
    from hamcheck.arms import BUILTIN, Arm, from_xml, load

    name = meta.get("arm")
    name = name if isinstance(name, str) and name else "arm"
    if name in BUILTIN and meta.get("arm_sha256") in (None, load(name).sha256):
        return load(name)  # a shipped arm, unchanged: its own file
    blob = meta.get("arm_mjb")
    xml = meta.get("arm_xml") if isinstance(meta.get("arm_xml"), str) else ""
    if blob is not None and _same_version(meta):
        data = np.asarray(blob, dtype=np.uint8).tobytes()
        if hashlib.sha256(data).hexdigest() != meta.get("arm_model_sha256"):
            raise InputError(f"{where}: the recorded arm model does not match its sha256")
        if meta.get("arm_format") == "urdf":
            return _urdf_arm(name, xml, data, where)
        return Arm(name=name, xml_path=None, xml=xml, mjb=data)
    if xml:
        try:
            return from_xml(xml, name=name)
        except InputError:
            return None
    return None


def _urdf_arm(name: str, text: str, mjb: bytes, where: str) -> Any:
    """A recorded URDF arm: MuJoCo's recorded model, and the recorded (prepared) URDF text for
    Pinocchio's parser, the two checked against each other again."""
    from hamcheck.arms import Arm
    from hamcheck.arms.pinocchio_urdf import check_parsers

    if not text:
        raise InputError(f"{where} records a URDF arm without its URDF text")
    arm = Arm(name=name, xml_path=None, xml=text, mjb=mjb, format="urdf")
    check_parsers(arm)
    return arm


def resolve(meta: Mapping[str, Any], given: Any, where: str) -> Any:
    """The arm of a dataset: ``given`` (a name, path or Arm; checked against the record by
    hash) or, when None, the one the dataset records. Every refusal is one line naming both
    arms."""
    from hamcheck.arms import load

    if given is None:
        arm = recorded_arm(meta, where)
        if arm is None:
            what = meta.get("arm")
            said = f"arm {what!r}, which is not shipped and" if what else "no arm that"
            raise InputError(f"{where} records {said} cannot be rebuilt from it: pass --arm PATH")
        return arm
    arm = load(given)
    check(meta, arm, where)
    return arm


def check(meta: Mapping[str, Any], arm: Any, where: str) -> None:
    """Refuse ``arm`` when the record says another: by the compiled model's sha256 (same
    MuJoCo version), else by the MJCF text's, else by the shipped arm's name."""
    from hamcheck.arms import BUILTIN

    recorded = meta.get("arm")
    label = f"{recorded!r}" if recorded else "its arm"
    given = repr(arm.name) if arm.name in BUILTIN or arm.xml_path is None else arm.xml_path
    if meta.get("arm_model_sha256") and _same_version(meta):
        mine, theirs = model_sha256(arm.model), str(meta["arm_model_sha256"])
    elif meta.get("arm_sha256"):
        mine, theirs = arm.sha256, str(meta["arm_sha256"])
    else:
        if recorded and (recorded in BUILTIN or arm.name in BUILTIN) and recorded != arm.name:
            raise InputError(f"{where} was made on arm {label}, not on {given}")
        return
    if mine != theirs:
        raise InputError(
            f"{where} was made on arm {label} (sha256 {theirs[:12]}), not on {given} "
            f"(sha256 {mine[:12]})"
        )
