"""Robot arms from URDF through Pinocchio: task map f(q), Jacobian J, its time derivative J̇.

A :class:`Robot` holds one Pinocchio model and data (fixed base, chosen joints locked), the task
frame and the task kind, and offers what the MVN loop needs at each step: f(q), J(q) in
``LOCAL_WORLD_ALIGNED`` rows, J̇(q, v), the configuration step q ⊕ v·dt, limits, singular values.

Tasks (``docs/theory.md#tasks``):

- ``planar``: the frame origin's (x, y), m = 2;
- ``position``: the frame origin's (x, y, z), m = 3;
- ``pose``: position and orientation, m = 6. The task value is ``[p, log3(R)]``; the error is
  ``[p_d − p, log3(R_d Rᵀ)]`` (world frame), whose rate is the frame's world angular velocity.

The package, one module per kind of thing:

- :mod:`~zdpin.robot.catalog`: the named arms (:class:`KnownRobot`, :data:`KNOWN_ROBOTS`) and where
  their files are;
- :mod:`~zdpin.robot.urdf`: URDF reading (once, checked in URDF terms) and SRDF states;
- :mod:`~zdpin.robot.xacro`: ``.xacro`` files through the optional ``xacro`` package;
- :mod:`~zdpin.robot.tree`: chains of moving joints and the default tool frame;
- :mod:`~zdpin.robot.reference`: a reference configuration where J has full rank;
- :mod:`~zdpin.robot.meshes`: the one mesh resolver, and which files are meshes;
- :mod:`~zdpin.robot.model`: the task kinds (:data:`TASKS`) and :class:`Robot`;
- :mod:`~zdpin.robot.loader`: :func:`load_robot`.
"""

from __future__ import annotations

from zdpin.robot.catalog import KNOWN_ROBOTS, KnownRobot, example_robot_data_share, robot_names, shipped_robots_dir
from zdpin.robot.loader import load_robot
from zdpin.robot.meshes import MeshResolver, is_mesh_file
from zdpin.robot.model import TASKS, Robot
from zdpin.robot.tree import AmbiguousFrameError, choose_tool_frame

__all__ = [
    "KNOWN_ROBOTS",
    "TASKS",
    "AmbiguousFrameError",
    "KnownRobot",
    "MeshResolver",
    "Robot",
    "choose_tool_frame",
    "example_robot_data_share",
    "is_mesh_file",
    "load_robot",
    "robot_names",
    "shipped_robots_dir",
]
