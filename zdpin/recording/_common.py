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
#: The entity of a run's plotted series, ``P/series``: one component per plot (below), so that a
#: step costs one row id and one time for all of them (an entity per plot cost ~14 B a step each).
SERIES = "series"
#: The plotted series by name, and the field of the ``P/series`` component each is recorded in.
#: :func:`~zdpin.recording.read_scalars` takes ``P/<name>`` (the entity each had of its own before).
PLOTS = {
    "error/log10_norm": "log10_norm",
    "error/eps": "eps",
    "joints/q": "q",
    "joints/qdot": "qdot",
    MARGINS: "limit_margin",
    "diagnostics/residuals": "residuals",
    "diagnostics/conditioning": "conditioning",
    "diagnostics/command": "command",
}
SERIES_ARCHETYPE = "zdpin.Series"


def series_component(name: str, what: str = "") -> str:
    """The ``P/series`` component of the plot ``name`` (:data:`PLOTS`): its values, or its ``names`` or ``colors``."""
    return f"{SERIES_ARCHETYPE}:{PLOTS[name]}" + (f"_{what}" if what else "")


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
