"""Arms: the shipped MJCF models and loading of user MJCF or URDF files of hinge/slide chains.

>>> arm = load("2dof")          # or load("path/to/my_arm.xml"), load("robot.urdf")
>>> arm = load("example-robot-data:panda")      # a robot of Pinocchio's companion package
>>> arm = load("robot.urdf?lock=finger1=0.02")  # a joint locked at a value
>>> arm.dof, arm.xml_path, arm.format
"""

from __future__ import annotations

import hashlib
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from hamcheck.arms import shipped
from hamcheck.errors import InputError

#: The shipped arms: NAME.xml each, and their settings in arms.toml (:mod:`hamcheck.arms.shipped`).
MODELS_DIR = Path(__file__).parent / "models"


def __getattr__(name: str) -> Any:
    # BUILTIN is read from MODELS_DIR when asked for, so that it is never out of step with it.
    if name == "BUILTIN":
        return available()
    raise AttributeError(f"module 'hamcheck.arms' has no attribute {name!r}")


class NonConservativeArmWarning(UserWarning):
    """The arm has damping, friction, springs, limits or contacts: H is not its whole story,
    and its own generalized force f_arm (:mod:`hamcheck.arms.forces`) enters the residuals."""


@dataclass(frozen=True, eq=False)
class Arm:
    """A rigid arm: a compiled MuJoCo model of a chain of hinge/slide joints.

    ``tau`` everywhere in hamcheck is the generalized joint force (one entry per joint,
    ``dof`` of them), applied through ``qfrc_applied``; with the shipped gear-1 motors this
    is bit-identical to driving ``ctrl``.
    """

    name: str
    xml_path: Path | None
    #: The arm's text: MJCF, or for a URDF arm the URDF as hamcheck compiles it
    #: (:func:`hamcheck.arms.urdf.prepare`: geometry dropped, locked joints welded).
    xml: str = field(repr=False)
    #: MuJoCo's binary model (MJB) when the arm was rebuilt from a dataset's record
    #: (:mod:`hamcheck.arms.record`); then it, not ``xml``, is compiled.
    mjb: bytes | None = field(default=None, repr=False)
    #: "mjcf" or "urdf": a URDF arm's Pinocchio oracle is Pinocchio's own parse of ``xml``.
    format: str = "mjcf"

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.xml.encode()).hexdigest()

    @cached_property
    def model(self) -> Any:
        """The compiled ``mujoco.MjModel`` (shared: copy before changing options)."""
        if self.mjb is not None:
            from hamcheck.arms.record import compile_mjb

            return compile_mjb(self.mjb)
        # A URDF arm compiles from its prepared text (no mesh paths left to resolve).
        return _compile(self.xml, None if self.format == "urdf" else self.xml_path)

    @property
    def dof(self) -> int:
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        import mujoco

        m = self.model
        return [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(m.njnt)
        ]

    @property
    def conservative(self) -> bool:
        """No damping, friction, springs, limits, contacts or servos: f_arm ≡ 0
        (:mod:`hamcheck.arms.forces`)."""
        from hamcheck.arms.forces import is_conservative

        return is_conservative(self.model)

    def __repr__(self) -> str:
        return f"Arm({self.name!r}, dof={self.dof})"


def is_shipped(arm: Any) -> bool:
    """Whether ``arm`` is one of the shipped arms, unchanged (its name and its MJCF text)."""
    name = getattr(arm, "name", None)
    if name not in available():
        return False
    return getattr(arm, "sha256", None) == load(name).sha256


def pinocchio_parser(arm: Any) -> str:
    """What builds the Pinocchio oracle of ``arm``: Pinocchio's own URDF parser
    ("pinocchio-urdf") or a model built from MuJoCo's compile ("mujoco-compile",
    :mod:`hamcheck.arms.pinocchio_model`)."""
    return "pinocchio-urdf" if getattr(arm, "format", "mjcf") == "urdf" else "mujoco-compile"


def available() -> tuple[str, ...]:
    """Names of the shipped arms (also ``BUILTIN``): the tables of ``MODELS_DIR/arms.toml``,
    in their order, each with its ``MODELS_DIR/NAME.xml``."""
    return tuple(shipped.read(MODELS_DIR))


def settings(name: str) -> shipped.ArmSettings | None:
    """The settings of the shipped arm ``name`` (its table in ``arms.toml``); None for a name
    that is not a shipped arm's."""
    return shipped.read(MODELS_DIR).get(name)


def load(name_or_path: str | Path) -> Arm:
    """Load a shipped arm by name (:func:`available`), a user MJCF or URDF file, or
    ``example-robot-data:NAME`` (:mod:`hamcheck.arms.robots`). A URDF arm may lock joints:
    ``PATH?lock=JOINT=VALUE,…`` (a named robot's default locks are replaced).

    Raises :class:`InputError` (one clear line) for a missing file, a file that is neither
    MJCF nor URDF, or a model whose joints are not all hinges or slides.
    """
    if isinstance(name_or_path, Arm):
        return name_or_path
    key, lock = _split_lock(str(name_or_path))
    from hamcheck.arms import robots

    if robots.is_robot_spec(key):
        name, path, default_lock = robots.find(key)
        text = path.read_text(encoding="utf-8", errors="replace")
        locks = default_lock if lock is None else lock
        return from_urdf(text, name=name, path=path, lock=locks, where=key)
    builtin = settings(key)
    if builtin is not None:
        path = builtin.xml_path
        name = key
    else:
        path = Path(key)
        if not path.exists():
            raise InputError(
                f"arm {key!r} is neither a shipped arm ({', '.join(available())}) nor an "
                "existing file"
            )
        if path.is_dir():
            raise InputError(f"arm path {key!r} is a directory, not an MJCF file")
        name = path.stem
    xml = path.read_text(encoding="utf-8", errors="replace")
    if lock is not None or path.suffix.lower() == ".urdf" or _root_tag(xml) == "robot":
        return from_urdf(xml, name=name, path=path.resolve(), lock=lock)
    return from_xml(xml, name=name, path=path.resolve())


def _split_lock(key: str) -> tuple[str, dict[str, float] | None]:
    """``"PATH?lock=j1=0.1,j2=0"`` -> (PATH, {j1: 0.1, j2: 0}); (key, None) without one."""
    base, sep, query = key.partition("?")
    if not sep:
        return key, None
    from hamcheck.arms.urdf import parse_lock

    if not query.startswith("lock="):
        raise InputError(f"arm {key!r}: after '?' only lock=JOINT=VALUE,... is understood")
    return base, parse_lock(query.removeprefix("lock="), base)


def _root_tag(xml: str) -> str | None:
    try:
        return ET.fromstring(xml).tag
    except ET.ParseError:
        return None


def from_xml(xml: str, name: str = "custom", path: Path | None = None) -> Arm:
    """Build an :class:`Arm` from MJCF (or URDF) text, validated and compiled at once."""
    where = str(path) if path else name
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise InputError(f"{where} is not MJCF: XML parse error ({exc})") from None
    if root.tag == "robot":
        return from_urdf(xml, name=name, path=path)
    if root.tag != "mujoco":
        raise InputError(
            f"{where} is neither MJCF nor URDF: root element is <{root.tag}>, expected "
            "<mujoco> or <robot>"
        )
    arm = Arm(name=name, xml_path=path, xml=xml)
    _validate(arm.model, where)
    return arm


def from_urdf(
    text: str,
    name: str = "custom",
    path: Path | None = None,
    lock: dict[str, float] | None = None,
    mjb: bytes | None = None,
    where: str | None = None,
) -> Arm:
    """Build a URDF :class:`Arm` (:mod:`hamcheck.arms.urdf`): compiled by MuJoCo, parsed by
    Pinocchio, and the two checked against each other (:mod:`hamcheck.arms.pinocchio_urdf`)."""
    from hamcheck.arms.pinocchio_urdf import check_parsers
    from hamcheck.arms.urdf import prepare
    from hamcheck.mujoco_warnings import messages

    where = where or (str(path) if path else name)
    arm = Arm(name=name, xml_path=path, xml=prepare(text, where, lock), mjb=mjb, format="urdf")
    with messages() as printed:  # MuJoCo's URDF compiler warns: no console, no log file
        arm.model  # noqa: B018 (compiled here, once: the property caches it)
    for line in printed:
        warnings.warn(f"{where}: MuJoCo: {line.removeprefix('WARNING: ')}", stacklevel=2)
    _validate(arm.model, where)
    check_parsers(arm)
    return arm


def _compile(xml: str, path: Path | None) -> Any:
    import mujoco

    try:
        if path is not None:  # from the file, so relative includes and meshes resolve
            return mujoco.MjModel.from_xml_path(str(path))
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        raise InputError(f"MuJoCo cannot compile {path or 'the MJCF'}: {msg}") from None


def _validate(m: Any, where: str) -> None:
    import mujoco

    jt = mujoco.mjtJoint
    allowed = {int(jt.mjJNT_HINGE), int(jt.mjJNT_SLIDE)}
    if m.njnt == 0:
        raise InputError(f"{where} has no joints: hamcheck needs a chain of hinge/slide joints")
    bad = [
        (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}", jt(int(m.jnt_type[j])).name)
        for j in range(m.njnt)
        if int(m.jnt_type[j]) not in allowed
    ]
    if bad:
        listed = ", ".join(f"{n} ({t.removeprefix('mjJNT_').lower()})" for n, t in bad)
        raise InputError(f"{where} has joints other than hinges/slides: {listed}")
    from hamcheck.arms.forces import features

    issues = features(m)
    if issues:
        warnings.warn(
            f"{where} is not dissipation-free ({', '.join(issues)}): its own forces f_arm "
            "enter the residuals (ṗ = −∂H/∂q + τ + f_arm, docs/metrics.md)",
            NonConservativeArmWarning,
            stacklevel=3,
        )
