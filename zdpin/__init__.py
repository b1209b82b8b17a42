"""zdpin: redundancy resolution of robot arms with zeroing-dynamics (ZD) pseudoinverse solvers.

Pinocchio supplies the kinematics, ZD models carry the Jacobian pseudoinverse along the motion,
a minimum-velocity-norm (MVN) loop with position feedback drives the arm, and every step can be
streamed to a Rerun recording.
"""

from __future__ import annotations

from zdpin.errors import (
    ConfigError,
    DivergenceError,
    RobotFileError,
    RobotModelError,
    SingularityError,
    UnknownNameError,
    ZdpinError,
    ZdpinWarning,
)
from zdpin.robot import KNOWN_ROBOTS, Robot, load_robot, robot_names

__version__ = "0.1.0"

__all__ = [
    "KNOWN_ROBOTS",
    "ConfigError",
    "DivergenceError",
    "Robot",
    "RobotFileError",
    "RobotModelError",
    "SingularityError",
    "UnknownNameError",
    "ZdpinError",
    "ZdpinWarning",
    "__version__",
    "load_robot",
    "robot_names",
]
