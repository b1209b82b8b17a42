"""The named arms: :class:`KnownRobot` entries in :data:`KNOWN_ROBOTS` and where their files are."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from zdpin.errors import RobotFileError


@dataclass(frozen=True)
class KnownRobot:
    """A named arm: where its URDF is and how to use it by default.

    Attributes:
        urdf: Path of the URDF, relative to the robot directory of its source.
        source: ``"zdpin"`` (shipped in ``robots/``) or ``"example-robot-data"``.
        frame: Default task frame.
        task: Default task kind.
        lock: Joints locked by default (their value comes from the reference configuration).
        srdf: SRDF with a reference configuration, relative like ``urdf`` (or ``None``).
        reference: Name of the SRDF group state used as reference configuration.
        q_reference: Explicit reference configuration of the unlocked joints (overrides SRDF).
    """

    urdf: str
    source: str
    frame: str
    task: str = "position"
    lock: tuple[str, ...] = ()
    srdf: str | None = None
    reference: str = "default"
    q_reference: tuple[float, ...] | None = None


def _cs(angle: float) -> tuple[float, float]:
    """(cos, sin) coordinates of a continuous joint at ``angle`` [rad]."""
    return (math.cos(angle), math.sin(angle))


_S1_Q0 = (math.pi / 4, math.pi / 12, math.pi / 4, math.pi / 12, math.pi / 4)
_S2_Q0 = (math.pi / 6, math.pi / 6, math.pi / 6)

KNOWN_ROBOTS: dict[str, KnownRobot] = {
    "planar5": KnownRobot("planar5.urdf", "zdpin", "end_effector", "planar", q_reference=_S1_Q0),
    "planar3": KnownRobot("planar3.urdf", "zdpin", "end_effector", "planar", q_reference=_S2_Q0),
    "panda": KnownRobot(
        "panda_description/urdf/panda.urdf",
        "example-robot-data",
        "panda_hand_tcp",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        srdf="panda_description/srdf/panda.srdf",
    ),
    "ur3": KnownRobot(
        "ur_description/urdf/ur3_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "ur5": KnownRobot(
        "ur_description/urdf/ur5_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "ur10": KnownRobot(
        "ur_description/urdf/ur10_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "kinova": KnownRobot(
        "kinova_description/robots/kinova.urdf",
        "example-robot-data",
        "j2s6s200_end_effector",
        # the SRDF's "arm_up" state lies outside joint 3's limits; continuous joints are (cos, sin)
        q_reference=(*_cs(0.21), 3.43, 1.5, *_cs(3.10), 4.43, *_cs(2.96)),
    ),
    "xarm7": KnownRobot(
        "xarm_description/urdf/xarm7.urdf",
        "example-robot-data",
        "link_eef",
        q_reference=(0.0, -0.4, 0.0, 0.6, 0.0, 1.0, 0.0),
    ),
    "z1": KnownRobot(
        "z1_description/urdf/z1.urdf",
        "example-robot-data",
        "gripperStator",
        lock=("jointGripper",),
        q_reference=(0.0, 1.0, -1.2, 0.3, 0.0, 0.0),
    ),
    "so101": KnownRobot(
        "so_arm_description/urdf/so101.urdf",
        "example-robot-data",
        "gripper_frame_link",
        lock=("gripper",),
        q_reference=(0.0, -0.8, 0.8, 0.6, 0.0),
    ),
    "talos_left_arm": KnownRobot(
        "talos_data/robots/talos_left_arm.urdf",
        "example-robot-data",
        "gripper_left_base_link",
        lock=("gripper_left_joint",),
        q_reference=(1.54, 1.42, -1.88, -0.63, -0.32, -0.38),
    ),
}


def robot_names() -> list[str]:
    """Names accepted by :func:`load_robot`, shipped arms first."""
    return list(KNOWN_ROBOTS)


def shipped_robots_dir() -> Path:
    """Folder of the shipped planar URDFs: inside the installed package, else the source tree."""
    here = Path(__file__).resolve().parents[1]  # the zdpin/ folder (this file is zdpin/robot/catalog.py)
    for candidate in (here / "robots", here.parent / "robots"):
        if (candidate / "planar5.urdf").is_file():
            return candidate
    raise RobotFileError(f"the shipped robots are missing: looked in {here / 'robots'} and {here.parent / 'robots'}")


@cache
def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data (the ``package://`` root of its meshes)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError as exc:
        raise RobotFileError("example-robot-data is not installed: pip install example-robot-data") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share"))).resolve()
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotFileError(f"example-robot-data has no robots folder under {share}")
    return share


def robot_file(entry: KnownRobot, relative: str) -> Path:
    """The file ``relative`` of a known robot, in zdpin's ``robots/`` or example-robot-data's share."""
    if entry.source == "zdpin":
        return shipped_robots_dir() / relative
    return example_robot_data_share() / "example-robot-data" / "robots" / relative
