"""The library's error and warning types.

Every failure zdpin reports is a subclass of :class:`ZdpinError`, so callers can catch
one type; each subclass also derives from the closest built-in exception.
Messages state the value given and what is allowed.
"""

from __future__ import annotations


class ZdpinError(Exception):
    """Base class of every error raised by zdpin."""


class ConfigError(ZdpinError, ValueError):
    """A parameter value is outside its allowed range (τ ≤ 0, NaN, wrong shape, ...)."""


class UnknownNameError(ZdpinError, LookupError):
    """A name (solver, robot, frame, joint, path, scenario) that does not exist."""

    def __str__(self) -> str:  # LookupError/KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class RobotFileError(ZdpinError, OSError):
    """A robot description that cannot be read: missing, empty or malformed URDF."""


class RobotModelError(ZdpinError, ValueError):
    """A robot model that does not fit the request (floating base, task frame moved by no joint)."""


class DivergenceError(ZdpinError, FloatingPointError):
    """A run whose state became non-finite or exploded.

    Attributes:
        step: Index k of the first bad step.
        solver: Name of the solver in use.
    """

    def __init__(self, message: str, step: int = -1, solver: str = "") -> None:
        super().__init__(message)
        self.step = step
        self.solver = solver


class SingularityError(ZdpinError, ArithmeticError):
    """σ_min(J) fell below the threshold and the run was asked to stop there."""

    def __init__(self, message: str, step: int = -1) -> None:
        super().__init__(message)
        self.step = step


class ZdpinWarning(UserWarning):
    """Base class of zdpin's warnings (unstable step size, joint limits, weak cascade, ...)."""


class StateError(ZdpinError, RuntimeError):
    """An object used out of order, e.g. a solver stepped before its ``reset``."""


#: The errors that mean bad input — an option, a file, a robot model (bad URDF, unknown frame, kinematic
#: loop, ...), a name, a path: the command line exits with code 2 on every one of them (1 is kept for
#: runs that failed). Subclasses count too (e.g. ``AmbiguousFrameError``, ``TaskError``).
INPUT_ERRORS: tuple[type[ZdpinError], ...] = (ConfigError, UnknownNameError, RobotFileError, RobotModelError)
