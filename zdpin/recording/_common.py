"""Names shared by the recording modules: timelines, application id, entity prefixes, cameras."""

from __future__ import annotations

import re

import numpy as np

from zdpin.errors import ConfigError

Array = np.ndarray

#: The timeline every step is logged on: t_k = k τ, a duration [s]. (There is no step timeline: the
#: step k is t/τ, and a second index column would cost more per row than most series' values.)
TIME = "time"

APPLICATION_ID = "zdpin"
#: Also recorded when the arm has joints with position limits: distance to the nearest limit [rad or m].
MARGINS = "joints/limit_margin"
_PREFIX_PART = re.compile(r"^[A-Za-z0-9_.\-]+$")
#: A 3-D view's camera: eye position and look target [m].
View = tuple[tuple[float, float, float], tuple[float, float, float]]


def check_prefix(prefix: str) -> str:
    """The prefix as ``a/b/c`` names, or ConfigError naming what is allowed."""
    parts = [p for p in prefix.strip().strip("/").split("/") if p]
    bad = [p for p in parts if not _PREFIX_PART.match(p)]
    if not parts or bad:
        raise ConfigError(
            f"entity prefix {prefix!r} must be one or more '/'-separated names made of letters, digits, '_', '-', '.'"
        )
    return "/".join(parts)


def run_label(prefix: str) -> str:
    """The short name of a run in legends: the last part of its prefix."""
    return prefix.rstrip("/").rsplit("/", 1)[-1]
