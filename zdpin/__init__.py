"""zdpin: redundancy resolution of robot arms with zeroing-dynamics (ZD) pseudoinverse solvers.

Pinocchio supplies the kinematics, ZD models carry the Jacobian pseudoinverse along the motion,
a minimum-velocity-norm (MVN) loop with position feedback drives the arm, and every step can be
streamed to a Rerun recording.

The public names below are imported on first use, so ``import zdpin`` (and ``zdpin --help``)
stays fast; ``from zdpin import run`` works as usual.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS = {
    "ConfigError": "zdpin.errors",
    "DivergenceError": "zdpin.errors",
    "RobotFileError": "zdpin.errors",
    "RobotModelError": "zdpin.errors",
    "SingularityError": "zdpin.errors",
    "UnknownNameError": "zdpin.errors",
    "ZdpinError": "zdpin.errors",
    "ZdpinWarning": "zdpin.errors",
    "KNOWN_ROBOTS": "zdpin.robot",
    "Robot": "zdpin.robot",
    "load_robot": "zdpin.robot",
    "robot_names": "zdpin.robot",
    "make_solver": "zdpin.solvers",
    "solver_names": "zdpin.solvers",
    "Solver": "zdpin.solvers",
    "RunOptions": "zdpin.control",
    "RunResult": "zdpin.control",
    "Sink": "zdpin.control",
    "run": "zdpin.control",
    "mvn_step": "zdpin.control",
    "Controller": "zdpin.control",
    "Command": "zdpin.control",
    "Square": "zdpin.paths",
    "Circle": "zdpin.paths",
    "Line": "zdpin.paths",
    "Lissajous": "zdpin.paths",
    "Waypoints": "zdpin.paths",
    "CallablePath": "zdpin.paths",
    "PosePath": "zdpin.paths",
    "make_path": "zdpin.paths",
    "run_scenario": "zdpin.scenarios",
    "paper": "zdpin.scenarios",
}

__all__ = [*sorted(_EXPORTS), "__version__"]

if TYPE_CHECKING:
    from zdpin.control import Command, Controller, RunOptions, RunResult, Sink, mvn_step, run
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
    from zdpin.paths import CallablePath, Circle, Line, Lissajous, PosePath, Square, Waypoints, make_path
    from zdpin.robot import KNOWN_ROBOTS, Robot, load_robot, robot_names
    from zdpin.scenarios import paper, run_scenario
    from zdpin.solvers import Solver, make_solver, solver_names


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'zdpin' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
