"""What a run produces and hands on: the step record, events, blocks, sinks and the result."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np

from zdpin import diagnostics
from zdpin.control.options import RunOptions
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver

Array = np.ndarray
RESIDUAL_NAMES = diagnostics.Residuals._fields


#: The per-step series a StepBlock and a RunResult share (besides the residuals).
_SERIES = (
    "t",
    "q",
    "qdot",
    "f",
    "r_d",
    "rdot_d",
    "eps",
    "error_norm",
    "sigma_min",
    "manipulability",
    "scale",
    "damped",
    "nullspace_norm",
)


def residual_names(pinv_error: bool = False) -> tuple[str, ...]:
    """The residual series a run records (``pinv_error`` only when asked for)."""
    return tuple(n for n in RESIDUAL_NAMES if pinv_error or n != "pinv_error")


class Step(NamedTuple):
    """What one MVN step computes at θ_k."""

    f: Array  #: task value f(θ_k)
    J: Array  #: task Jacobian J_k (m × nv)
    X: Array  #: the pseudoinverse estimate used (nv × m)
    eps: Array  #: task error ε_k = r_d ⊖ f
    qdot: Array  #: commanded joint velocity θ̇_k (nv)
    scale: float  #: velocity-limit scaling applied (1: none)
    null_norm: float = 0.0  #: ‖(I − XJ) z‖, the null-space part of θ̇_k after scaling (0: none)


@dataclass(frozen=True)
class Event:
    """Something that happened during a run, at a step."""

    step: int
    t: float
    kind: str  #: singular-enter, singular-exit, limit-exit, limit-enter, velocity-scaled, divergence, ...
    message: str


@dataclass
class StepBlock:
    """A block of consecutive steps k0 … k0 + len − 1, as handed to the sinks.

    Arrays have one row per step; ``residuals`` maps each name of
    :class:`zdpin.diagnostics.Residuals` to its (len,) array.
    """

    k0: int
    t: Array
    q: Array
    qdot: Array
    f: Array
    r_d: Array
    rdot_d: Array
    eps: Array
    error_norm: Array
    residuals: dict[str, Array]
    sigma_min: Array
    manipulability: Array
    scale: Array
    damped: Array
    events: list[Event]
    nullspace_norm: Array = field(default_factory=lambda: np.zeros(0))  #: ‖(I − XJ) z‖ per step

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class RunInfo:
    """What a sink learns when a run starts."""

    robot: Robot
    path: DesiredPath
    solver: Solver
    options: RunOptions
    q0: Array
    steps: int
    settings: dict[str, Any]


class Sink:
    """Receives a run block by block. Subclass and override what you need.

    A sink may raise to stop the run; the loop still hands the finished part to every sink's
    :meth:`on_end` and attaches the partial result to the exception (``exc.result``).
    """

    def on_start(self, info: RunInfo) -> None:
        """Called once before the first step."""

    def on_block(self, block: StepBlock) -> None:
        """Called after every block of steps."""

    def on_end(self, result: RunResult) -> None:
        """Called once at the end, also after a failure (with the partial result)."""


@dataclass
class RunResult:
    """A run: every step's arrays (unless streamed), settings, events and summary figures.

    Arrays have N + 1 rows (k = 0 … N) for a complete run, fewer for a run that stopped.
    """

    settings: dict[str, Any]
    t: Array
    q: Array
    qdot: Array
    f: Array
    r_d: Array
    rdot_d: Array
    eps: Array
    error_norm: Array
    residuals: dict[str, Array]
    sigma_min: Array
    manipulability: Array
    scale: Array
    damped: Array
    events: list[Event] = field(default_factory=list)
    steps_done: int = 0
    max_error: float = math.nan
    final_error: float = math.nan
    wall_time_s: float = 0.0
    status: str = "ok"  #: ok, diverged, singular, interrupted, failed
    error: str | None = None
    limit_violations: dict[str, dict[str, float]] = field(default_factory=dict)
    singular_steps: int = 0
    damped_steps: int = 0
    scaled_steps: int = 0
    max_residual: dict[str, float] = field(default_factory=dict)
    min_sigma: float = math.nan
    nullspace_norm: Array = field(default_factory=lambda: np.zeros(0))  #: ‖(I − XJ) z‖ per step

    @property
    def steps(self) -> int:
        """N: the number of steps taken (samples − 1)."""
        return max(self.steps_done - 1, 0)

    def event_count(self, kind: str) -> int:
        """How many events of one kind happened."""
        return sum(e.kind == kind for e in self.events)

    def summary(self) -> dict[str, Any]:
        """Summary figures as a JSON-ready dict."""
        return {
            "status": self.status,
            "error": self.error,
            "steps": self.steps,
            "max_error": self.max_error,
            "final_error": self.final_error,
            "wall_time_s": self.wall_time_s,
            "time_per_step_us": 1e6 * self.wall_time_s / max(self.steps_done, 1),
            "max_residual": dict(self.max_residual),
            "min_sigma": self.min_sigma,
            "singular_steps": self.singular_steps,
            "damped_steps": self.damped_steps,
            "scaled_steps": self.scaled_steps,
            "limit_violations": self.limit_violations,
            "events": [asdict(e) for e in self.events],
        }

    def to_record(self, **extra: Any) -> dict[str, Any]:
        """The run's record: settings and summary, plus ``extra`` keys (JSON-ready)."""
        s = self.settings
        return {
            "solver": s["solver"],
            "tau": s["tau"],
            "h": s["h"],
            "kappa": s["kappa"],
            "duration": s["duration"],
            **extra,
            **self.summary(),
            "settings": s,
        }


class _Buffers:
    """Preallocated block buffers."""

    def __init__(self, B: int, nq: int, nv: int, m: int) -> None:
        self.q = np.empty((B, nq))
        self.qdot = np.empty((B, nv))
        self.f = np.empty((B, m))
        self.eps = np.empty((B, m))
        self.J = np.empty((B, m, nv))
        self.X = np.empty((B, nv, m))
        self.scale = np.ones(B)
        self.damped = np.zeros(B, dtype=bool)
        self.null_norm = np.zeros(B)


def _empty_result(settings: dict[str, Any], n: int, nq: int, nv: int, m: int, names: tuple[str, ...]) -> RunResult:
    def z(*shape: int) -> Array:
        return np.full(shape, np.nan)

    return RunResult(
        settings=settings,
        t=z(n),
        q=z(n, nq),
        qdot=z(n, nv),
        f=z(n, m),
        r_d=z(n, m),
        rdot_d=z(n, m),
        eps=z(n, m),
        error_norm=z(n),
        residuals={k: z(n) for k in names},
        sigma_min=z(n),
        manipulability=z(n),
        scale=np.ones(n),
        damped=np.zeros(n, dtype=bool),
        nullspace_norm=np.zeros(n),
    )
