"""URDF arms: the text MuJoCo compiles and Pinocchio parses, made from a user's URDF file.

Fixed-base joint dynamics need only each link's ``<inertial>``, so the geometry goes: every
``<visual>`` and ``<collision>`` is dropped, and with it every mesh path (``package://…``,
relative paths, ``.dae`` files MuJoCo cannot read). What is kept: the kinematic tree, the
inertials, joint axes and origins, ``<limit>`` (range; ``effort`` becomes MuJoCo's joint
force range) and ``<dynamics>`` (damping, friction: MuJoCo's friction loss). MuJoCo's URDF
compiler is told ``fusestatic="false"`` so that a link welded by a fixed joint stays its own
body with its own inertia, exactly as Pinocchio's parser keeps it.

Refused with one line naming the joint or link: a floating or planar joint (hamcheck's arms
have a fixed base), a mimic joint (a constraint between joints that neither H nor the
simulator models as a free joint), and a moving joint whose link (with everything welded to
it) has no mass.

A joint can be *locked* at a value (the Panda's fingers at a given opening): it becomes a fixed
joint whose origin carries the motion the value makes, so both parsers see the same smaller
arm. The locks are part of the arm's text, hence of its sha256 and of every dataset's record.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import numpy as np

from hamcheck.errors import InputError

#: Joint types hamcheck simulates (MuJoCo: hinge for revolute and continuous, slide).
MOVING = ("revolute", "continuous", "prismatic")
#: Joint types a fixed-base arm cannot have.
FLOATING = ("floating", "planar")


def is_urdf(text: str) -> bool:
    """Whether ``text`` is URDF (root element ``<robot>``), by its first element alone."""
    try:
        return ET.fromstring(text).tag == "robot"
    except ET.ParseError:
        return False


def prepare(text: str, where: str, lock: Mapping[str, float] | None = None) -> str:
    """The URDF text hamcheck compiles: geometry dropped, ``lock`` applied, MuJoCo's compiler
    settings added. One :class:`InputError` line for anything it cannot take."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"{where} is not URDF: XML parse error ({exc})") from None
    if root.tag != "robot":
        raise InputError(f"{where} is not URDF: root element is <{root.tag}>, expected <robot>")
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for old in root.findall("mujoco"):  # a file's own MuJoCo settings give way to ours
        root.remove(old)
    joints = _joints(root, where)
    _lock(joints, dict(lock or {}), where)
    _check_mimics(joints, where)
    _check_masses(root, joints, where)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", fusestatic="false", discardvisual="true")
    return ET.tostring(root, encoding="unicode")


def _joints(root: ET.Element, where: str) -> dict[str, ET.Element]:
    joints: dict[str, ET.Element] = {}
    for joint in root.findall("joint"):  # the tree's joints (not a <transmission>'s)
        name, kind = joint.get("name", "?"), joint.get("type", "")
        if kind in FLOATING:
            raise InputError(
                f"{where}: joint {name!r} is {kind}: hamcheck needs a fixed-base arm "
                "(lock it or remove it from the URDF)"
            )
        if kind not in (*MOVING, "fixed"):
            raise InputError(f"{where}: joint {name!r} has unknown type {kind!r}")
        joints[name] = joint
    return joints


def _check_mimics(joints: dict[str, ET.Element], where: str) -> None:
    for name, joint in joints.items():
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("type") in MOVING:
            raise InputError(
                f"{where}: joint {name!r} mimics joint {mimic.get('joint')!r}: mimic joints "
                f"are not supported (lock it: ?lock={name}=VALUE)"
            )


def _lock(joints: dict[str, ET.Element], lock: dict[str, float], where: str) -> None:
    for name, value in lock.items():
        joint = joints.get(name)
        if joint is None:
            raise InputError(f"{where}: cannot lock joint {name!r}: no joint of that name")
        kind = joint.get("type")
        if kind not in MOVING:
            raise InputError(f"{where}: cannot lock joint {name!r}: it is {kind}, not moving")
        value = float(value)
        limit = joint.find("limit")
        if kind != "continuous" and limit is not None and "lower" in limit.attrib:
            lo, hi = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
            if not (math.isfinite(value) and lo <= value <= hi):
                raise InputError(
                    f"{where}: cannot lock joint {name!r} at {value}: outside its range "
                    f"[{lo}, {hi}]"
                )
        _weld(joint, kind, value)


def _weld(joint: ET.Element, kind: str, value: float) -> None:
    """Turn ``joint`` into a fixed joint at ``value``: origin ← origin · motion(value)."""
    from scipy.spatial.transform import Rotation

    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = _vector(origin.get("xyz"))
    rpy = _vector(origin.get("rpy"))
    axis_el = joint.find("axis")
    axis = _vector(axis_el.get("xyz") if axis_el is not None else "1 0 0")
    axis = axis / np.linalg.norm(axis)
    rotation = Rotation.from_euler("xyz", rpy)  # URDF: R = Rz(yaw) Ry(pitch) Rx(roll)
    if kind == "prismatic":
        xyz = xyz + rotation.apply(axis * value)
    else:
        rotation = rotation * Rotation.from_rotvec(axis * value)
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in rotation.as_euler("xyz")))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration"):
        for element in joint.findall(tag):
            joint.remove(element)


def _vector(text: str | None) -> np.ndarray:
    return np.array([float(x) for x in (text or "0 0 0").split()], dtype=np.float64)


def _check_masses(root: ET.Element, joints: dict[str, ET.Element], where: str) -> None:
    """Every moving joint's child link, with the links welded to it, must have mass."""
    mass = {link.get("name"): _mass(link) for link in root.iter("link")}
    welded: dict[str, list[str]] = {}
    for joint in joints.values():
        if joint.get("type") == "fixed":
            parent, child = _ends(joint)
            welded.setdefault(parent, []).append(child)
    for name, joint in joints.items():
        if joint.get("type") not in MOVING:
            continue
        _, child = _ends(joint)
        group, stack = [], [child]
        while stack:
            link = stack.pop()
            group.append(link)
            stack.extend(welded.get(link, []))
        if not any(mass.get(link, 0.0) > 0 for link in group):
            raise InputError(
                f"{where}: link {child!r} (moved by joint {name!r}) has no <inertial> with "
                "a positive mass: the arm's dynamics need one"
            )


def _ends(joint: ET.Element) -> tuple[str, str]:
    parent, child = joint.find("parent"), joint.find("child")
    return (
        parent.get("link", "") if parent is not None else "",
        child.get("link", "") if child is not None else "",
    )


def _mass(link: ET.Element) -> float:
    inertial = link.find("inertial")
    element = inertial.find("mass") if inertial is not None else None
    try:
        return float(element.get("value", "0")) if element is not None else 0.0
    except ValueError:
        return 0.0


def parse_lock(text: str, where: str) -> dict[str, float]:
    """``"j1=0.02,j2=0.02"`` -> {"j1": 0.02, "j2": 0.02} (one line for a malformed entry)."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise InputError(
                f"{where}: lock entry {item!r} must be JOINT=VALUE with a finite number"
            )
        out[name.strip()] = number
    return out
