"""The URDF joint model: each joint's parent→child transform, for the animated robot."""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from zdpin.recording._common import Array

if TYPE_CHECKING:
    from zdpin.robot import Robot


def _quat_rpy(rpy: Sequence[float]) -> Array:
    """Quaternion (x, y, z, w) of the URDF rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def _quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a ⊗ b of quaternions (x, y, z, w) along the last axis, broadcast."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _rotate(q: Array, v: Array) -> Array:
    """Rotate the vector v (3,) by the unit quaternion q (x, y, z, w)."""
    u, w = q[:3], q[3]
    return np.asarray(v + 2.0 * np.cross(u, np.cross(u, v) + w * v))


@dataclass
class _Joint:
    """A URDF joint's parent→child transform as a function of its value."""

    name: str
    kind: str  # revolute, continuous, prismatic, fixed, ...
    parent: str  # prefixed frame names
    child: str
    xyz: Array
    quat: Array  # of the origin rotation
    axis: Array

    @property
    def moves(self) -> bool:
        return self.kind in ("revolute", "continuous", "prismatic")

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, 3) and quaternions (n, 4; xyzw) at the joint values [rad or m]."""
        t, q = _JointSet([self]).transforms(np.asarray(values, dtype=float).reshape(-1, 1))
        return t[:, 0], q[:, 0]


class _JointSet:
    """Several joints' parent→child transforms at once, for a block of joint values.

    A revolute joint at angle θ turns by q_o ⊗ (sin(θ/2) u, cos(θ/2)) = cos(θ/2) A + sin(θ/2) B,
    with q_o its origin rotation, u its axis, A = q_o and B = q_o ⊗ (u, 0); a prismatic joint at
    d moves its child by d R_o u.
    """

    def __init__(self, joints: Sequence[_Joint]) -> None:
        self.joints = list(joints)
        J = len(self.joints)
        self.xyz = np.array([j.xyz for j in joints]).reshape(J, 3)
        self.A = np.array([j.quat for j in joints]).reshape(J, 4)
        self.B = np.zeros((J, 4))
        self.slide = np.zeros((J, 3))
        self.revolute = np.zeros(J, dtype=bool)
        for i, j in enumerate(joints):
            if j.kind in ("revolute", "continuous"):
                self.B[i] = _quat_mul(j.quat, np.append(j.axis, 0.0))
                self.revolute[i] = True
            elif j.kind == "prismatic":
                self.slide[i] = _rotate(j.quat, j.axis)
        self.turns = bool(self.revolute.any())
        self.slides = bool(self.slide.any())

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, J, 3) and quaternions (n, J, 4; xyzw) at the values (n, J)."""
        n, J = values.shape
        t = np.broadcast_to(self.xyz, (n, J, 3))
        if self.slides:
            t = t + values[:, :, None] * self.slide
        if not self.turns:
            return t, np.broadcast_to(self.A, (n, J, 4))
        half = 0.5 * values[:, :, None]
        if not self.revolute.all():
            half = np.where(self.revolute[:, None], half, 0.0)  # other joints keep q_o
        return t, np.cos(half) * self.A + np.sin(half) * self.B


def _urdf_joints(tree: rr.urdf.UrdfTree, frame_prefix: str) -> list[_Joint]:
    joints = []
    for j in tree.joints():
        axis = np.array(j.axis, dtype=float)
        norm = float(np.linalg.norm(axis))
        joints.append(
            _Joint(
                name=j.name,
                kind=j.joint_type,
                parent=frame_prefix + j.parent_link,
                child=frame_prefix + j.child_link,
                xyz=np.array(j.origin_xyz, dtype=float),
                quat=_quat_rpy(j.origin_rpy),
                axis=axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]),
            )
        )
    return joints


@contextlib.contextmanager
def _package_path(robot: Robot) -> Iterator[None]:
    """Resolve ``package://`` mesh URIs against the robot's package folders (while parsing and
    streaming a URDF: Rerun reads the meshes lazily)."""
    old = os.environ.get("ROS_PACKAGE_PATH")
    dirs = [str(d) for d in robot.package_dirs]
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([*dirs, *([old] if old else [])])
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ROS_PACKAGE_PATH", None)
        else:
            os.environ["ROS_PACKAGE_PATH"] = old
