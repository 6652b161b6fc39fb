"""The fixed-base arms of Pinocchio's companion package example-robot-data, by name.

``example-robot-data:panda`` finds the installed URDF (``pip install 'hamcheck[robots]'``);
``example-robot-data:ur10_joint_limited_robot`` (any URDF file stem of the package) works too.
A name may lock joints by default (the Panda's fingers); ``…?lock=JOINT=VALUE,…`` replaces
those locks (:func:`hamcheck.arms.load`).

The table lists the package's robots whose URDF is a fixed-base arm (or chain) with no mimic
joint left once its locks apply; the legged, flying and humanoid robots are left out (their
URDFs describe a floating base that the file itself does not declare).
"""

from __future__ import annotations

import site
import sys
from dataclasses import dataclass, field
from pathlib import Path

from hamcheck.errors import InputError

PREFIX = "example-robot-data:"
PACKAGE = "example-robot-data"
#: Where the package's wheel puts its robots, under a site-packages folder.
ROBOTS_SUBDIR = Path("cmeel.prefix") / "share" / "example-robot-data" / "robots"
#: The Panda's fingers are locked half open (each finger 0–0.04 m).
PANDA_FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
#: Baxter's second finger of each gripper mimics the first: locked at its closed end.
BAXTER_MIMICS = {"l_gripper_r_finger_joint": 0.0, "r_gripper_r_finger_joint": 0.0}


@dataclass(frozen=True)
class Robot:
    name: str
    path: str  # relative to the package's robots folder
    about: str
    lock: dict[str, float] = field(default_factory=dict)


ROBOTS = {
    r.name: r
    for r in (
        Robot("panda", "panda_description/urdf/panda.urdf", "Franka Panda, 7 arm joints, fingers locked 2 cm open", PANDA_FINGERS),
        Robot("ur3", "ur_description/urdf/ur3_robot.urdf", "Universal Robots UR3, 6 joints"),
        Robot("ur5", "ur_description/urdf/ur5_robot.urdf", "Universal Robots UR5, 6 joints"),
        Robot("ur10", "ur_description/urdf/ur10_robot.urdf", "Universal Robots UR10, 6 joints"),
        Robot("so100", "so_arm_description/urdf/so100.urdf", "LeRobot SO-100 arm, 5 joints and the gripper"),
        Robot("so101", "so_arm_description/urdf/so101.urdf", "LeRobot SO-101 arm, 5 joints and the gripper"),
        Robot("kinova", "kinova_description/robots/kinova.urdf", "Kinova Gen2 arm, 6 joints (3 continuous)"),
        Robot("xarm7", "xarm_description/urdf/xarm7.urdf", "UFactory xArm 7, 7 joints"),
        Robot("z1", "z1_description/urdf/z1.urdf", "Unitree Z1 arm, 6 joints and the gripper"),
        Robot("talos_left_arm", "talos_data/robots/talos_left_arm.urdf", "PAL Talos's left arm: 6 joints and the gripper"),
        Robot("baxter", "baxter_description/urdf/baxter.urdf", "Rethink Baxter: head, two 7-joint arms, one finger per gripper (the mimicking fingers locked shut)", BAXTER_MIMICS),
        Robot("double_pendulum", "double_pendulum_description/urdf/double_pendulum.urdf", "double pendulum, 2 joints"),
        Robot("double_pendulum_continuous", "double_pendulum_description/urdf/double_pendulum_continuous.urdf", "double pendulum, 2 continuous joints"),
        Robot("double_pendulum_simple", "double_pendulum_description/urdf/double_pendulum_simple.urdf", "double pendulum with box links, 2 joints"),
        Robot("asr_twodof", "asr_twodof_description/urdf/TwoDofs.urdf", "planar two-joint arm"),
    )
}  # fmt: skip


def robots_dir() -> Path | None:
    """The installed package's robots folder, or None when it is not installed."""
    roots = [*site.getsitepackages(), site.getusersitepackages(), *sys.path]
    for root in roots:
        folder = Path(root) / ROBOTS_SUBDIR
        if folder.is_dir():
            return folder
    return None


def is_robot_spec(text: str) -> bool:
    return text.startswith(PREFIX)


def find(spec: str) -> tuple[str, Path, dict[str, float]]:
    """(name, URDF path, default locks) of ``example-robot-data:NAME``."""
    name = spec.removeprefix(PREFIX)
    folder = robots_dir()
    if folder is None:
        raise InputError(
            f"arm {spec!r} needs the {PACKAGE} package: pip install 'hamcheck[robots]'"
        )
    robot = ROBOTS.get(name)
    if robot is not None:
        return name, folder / robot.path, dict(robot.lock)
    stems = {p.stem: p for p in sorted(folder.glob("*/*/*.urdf"))}
    if name in stems:
        return name, stems[name], {}
    import difflib

    close = difflib.get_close_matches(name, [*ROBOTS, *stems], n=1, cutoff=0.5)
    hint = f"; did you mean {PREFIX}{close[0]}?" if close else ""
    raise InputError(
        f"{PACKAGE} has no robot {name!r} (named arms: {', '.join(ROBOTS)}; `hamcheck arms` "
        f"lists them){hint}"
    )
