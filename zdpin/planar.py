"""Planar serial chains as URDF: the chapter's five- and three-link arms and any other.

Every joint is revolute about z, link i has length l_i along its local x axis, the base sits at
the origin and a fixed joint carries the ``end_effector`` frame at the tip of the last link.
The URDF is written with yourdfpy's URDF classes, with visuals (a cylinder per link, a disc per
joint, a sphere at the tip) so that the arm looks right in a viewer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from zdpin.errors import ConfigError

#: Name of the tip frame of every generated planar chain.
END_EFFECTOR = "end_effector"

_LINK_RADIUS = 0.04  # [m]
_JOINT_RADIUS = 0.08  # [m]
_JOINT_LENGTH = 0.06  # [m]


def _origin(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous 4×4 transform from xyz [m] and roll-pitch-yaw [rad]."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = [  # R = Rz(y) Ry(p) Rx(r), the URDF convention
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = xyz
    return T


def planar_urdf(
    lengths: Sequence[float],
    name: str | None = None,
    joint_limit: float = 2.0 * math.pi,
    velocity_limit: float = 10.0,
) -> str:
    """URDF text of a planar chain of revolute joints about z.

    Args:
        lengths: Link lengths l_1 … l_n [m], each > 0.
        name: Robot name; ``planar{n}`` by default.
        joint_limit: Symmetric joint position limit ±value [rad].
        velocity_limit: Joint velocity limit [rad/s].

    Returns:
        The URDF document as a string (UTF-8 XML with declaration).
    """
    from lxml import etree
    from yourdfpy import URDF
    from yourdfpy.urdf import (
        Color,
        Cylinder,
        Geometry,
        Inertial,
        Joint,
        Limit,
        Link,
        Material,
        Robot,
        Sphere,
        Visual,
    )

    ls = [float(x) for x in lengths]
    if not ls or not all(math.isfinite(x) and x > 0 for x in ls):
        raise ConfigError(f"link lengths must be a non-empty list of finite values > 0, got {lengths!r}")
    n = len(ls)
    name = name or f"planar{n}"
    grey = Material(name="link_grey", color=Color(rgba=np.array([0.65, 0.67, 0.72, 1.0])))
    orange = Material(name="joint_orange", color=Color(rgba=np.array([0.95, 0.55, 0.15, 1.0])))
    red = Material(name="tip_red", color=Color(rgba=np.array([0.85, 0.15, 0.15, 1.0])))

    def joint_marker(label: str) -> Visual:
        return Visual(
            name=label,
            origin=_origin(),
            geometry=Geometry(cylinder=Cylinder(radius=_JOINT_RADIUS, length=_JOINT_LENGTH)),
            material=orange,
        )

    links = [
        Link(
            name="base_link",
            visuals=[
                Visual(
                    name="base",
                    origin=_origin((0.0, 0.0, -0.05)),
                    geometry=Geometry(cylinder=Cylinder(radius=0.15, length=0.04)),
                    material=grey,
                )
            ],
        )
    ]
    joints = []
    parent = "base_link"
    for i, length in enumerate(ls, start=1):
        link = f"link{i}"
        links.append(
            Link(
                name=link,
                inertial=Inertial(
                    origin=_origin((length / 2, 0.0, 0.0)),
                    mass=1.0,
                    inertia=np.diag([1e-4, length**2 / 12, length**2 / 12]),
                ),
                visuals=[
                    joint_marker(f"joint{i}_marker"),
                    Visual(
                        name=f"link{i}_body",
                        origin=_origin((length / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0)),
                        geometry=Geometry(cylinder=Cylinder(radius=_LINK_RADIUS, length=length)),
                        material=grey,
                    ),
                ],
            )
        )
        joints.append(
            Joint(
                name=f"joint{i}",
                type="revolute",
                parent=parent,
                child=link,
                origin=_origin((ls[i - 2] if i > 1 else 0.0, 0.0, 0.0)),
                axis=np.array([0.0, 0.0, 1.0]),
                limit=Limit(effort=100.0, velocity=velocity_limit, lower=-joint_limit, upper=joint_limit),
            )
        )
        parent = link
    links.append(
        Link(
            name=END_EFFECTOR,
            visuals=[
                Visual(
                    name="tip",
                    origin=_origin(),
                    geometry=Geometry(sphere=Sphere(radius=0.06)),
                    material=red,
                )
            ],
        )
    )
    joints.append(
        Joint(
            name="end_effector_joint",
            type="fixed",
            parent=parent,
            child=END_EFFECTOR,
            origin=_origin((ls[-1], 0.0, 0.0)),
        )
    )
    urdf = URDF(robot=Robot(name=name, links=links, joints=joints), load_meshes=False)
    text: bytes = etree.tostring(urdf.write_xml(), xml_declaration=True, encoding="utf-8", pretty_print=True)
    return text.decode("utf-8")


def planar_tip(lengths: Sequence[float], q: np.ndarray) -> np.ndarray:
    """Analytic tip position (x, y) [m] of a planar chain (docs/theory.md#robots)."""
    phi = np.cumsum(np.asarray(q, dtype=float))
    ls = np.asarray(lengths, dtype=float)
    return np.array([np.sum(ls * np.cos(phi)), np.sum(ls * np.sin(phi))])


def planar_jacobian(lengths: Sequence[float], q: np.ndarray) -> np.ndarray:
    """Analytic 2×n Jacobian of the tip position (chapter §1.3.1).

    J_1i = −Σ_{j≥i} l_j sin(θ_1+…+θ_j), J_2i = Σ_{j≥i} l_j cos(θ_1+…+θ_j).
    """
    phi = np.cumsum(np.asarray(q, dtype=float))
    ls = np.asarray(lengths, dtype=float)
    s = (ls * np.sin(phi))[::-1].cumsum()[::-1]
    c = (ls * np.cos(phi))[::-1].cumsum()[::-1]
    return np.vstack([-s, c])
