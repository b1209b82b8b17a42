"""The checks every setting goes through: one rule per kind of value, one wording of its error.

A setting is validated where it is stored, once, by one of these; the error names the setting,
the rule and the value given (``tau must be a finite number > 0 [s], got 0.0``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

from zdpin.errors import ConfigError

__all__ = ["check_choice", "check_count", "check_nonneg", "check_positive"]


def _real(name: str, value: object, rule: str, unit: str) -> float:
    """``value`` as a float (a Python or numpy number, not a bool), else ConfigError naming ``rule``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a finite number {rule}{unit}, got {value!r}")
    return float(value)


def check_positive(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float if it is a finite number > 0, else ConfigError (``unit``: e.g. ``" [s]"``)."""
    x = _real(name, value, "> 0", unit)
    if not (math.isfinite(x) and x > 0):
        raise ConfigError(f"{name} must be a finite number > 0{unit}, got {value!r}")
    return x


def check_nonneg(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float if it is a finite number >= 0, else ConfigError."""
    x = _real(name, value, ">= 0", unit)
    if not (math.isfinite(x) and x >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0{unit}, got {value!r}")
    return x


def check_count(name: str, value: object, minimum: int) -> int:
    """``value`` as an int if it is an integer (Python or numpy, not a bool) >= ``minimum``, else ConfigError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:  # np.bool_: not Integral
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_choice(name: str, value: object, choices: Sequence[str]) -> None:
    """ConfigError unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ConfigError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
