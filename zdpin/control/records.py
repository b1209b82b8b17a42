"""What a run produces and hands on: the step record, events, blocks, sinks and the result."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from zdpin import diagnostics
from zdpin.control.options import RunOptions
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver

Array = np.ndarray
#: What a run's status can be: ``running`` until it ends; ``tracking-lost`` when it ran to the end but
#: its error exceeded the tracking tolerance.
RunStatus = Literal["running", "ok", "tracking-lost", "diverged", "singular", "interrupted", "failed"]
STATUSES: tuple[str, ...] = ("running", "ok", "tracking-lost", "diverged", "singular", "interrupted", "failed")
RESIDUAL_NAMES = diagnostics.Residuals._fields


class Series(NamedTuple):
    """One per-step series of a run: how wide a row is, where it comes from, what fills an empty row."""

    name: str  #: attribute of StepBlock and RunResult, column group of exports and recordings
    width: str  #: "" (one number per step), "nq", "nv" or "m"
    source: str  #: the Command field it is taken from, "q" (the measured θ_k) or "" (computed per block)
    fill: float | bool = math.nan  #: value of rows not (yet) filled
    dtype: type = float
    export: str = ""  #: column name in exports (default: ``name``)
    #: Recorded only in runs whose ``settings[name]`` is set (e.g. a noise the run applies).
    optional: bool = False


#: THE declaration of the per-step series (besides the residuals): blocks, results, buffers, the
#: recorder and the exports take their fields from it. A new signal is one entry here (and a field of
#: :class:`~zdpin.control.controller.Command` if the tick computes it).
SERIES: tuple[Series, ...] = (
    Series("t", "", ""),
    Series("q", "nq", "q"),
    Series("qdot", "nv", "qdot"),
    Series("f", "m", "f"),
    Series("r_d", "m", ""),
    Series("rdot_d", "m", ""),
    Series("eps", "m", "eps"),
    Series("error_norm", "", ""),
    Series("sigma_min", "", ""),
    Series("manipulability", "", ""),
    Series("scale", "", "scale", 1.0, export="velocity_scale"),
    Series("damped", "", "damped", False, bool),
    Series("nullspace_norm", "", "null_norm", 0.0),
    # the noise a run applied (see docs/theory.md#noise-and-activations); NaN where none was
    Series("noise", "m", "noise", optional=True),  # diagonal of the solver's N_k (its last_noise)
    Series("q_noise", "nv", "q_noise", optional=True),  # δ of the joint readings q_measured = q ⊕ δ
    Series("J_noise", "m", "J_noise", optional=True),  # diagonal of ΔJ_k, the solver sees J_k + ΔJ_k
)
SERIES_NAMES = tuple(s.name for s in SERIES)
_SERIES = SERIES_NAMES  # the name this list had before


def series_shapes(nq: int, nv: int, m: int) -> dict[str, tuple[int, ...]]:
    """The shape of one row of each :attr:`Series.width`."""
    return {"": (), "nq": (nq,), "nv": (nv,), "m": (m,)}


def empty_series(n: int, nq: int, nv: int, m: int) -> dict[str, Array]:
    """Arrays of n rows for every series, filled with each one's empty value."""
    widths = series_shapes(nq, nv, m)
    return {s.name: np.full((n, *widths[s.width]), s.fill, dtype=s.dtype) for s in SERIES}


def series_column(series: Series, values: list[Any], shape: tuple[int, ...]) -> Array:
    """The rows of one series from the ticks' values; a tick's ``None`` (not computed) is the fill."""
    if values and values[0] is not None and values[-1] is not None:
        try:  # the usual case: every tick computed it (one conversion)
            return np.array(values, dtype=series.dtype)
        except (TypeError, ValueError):  # rows of different shapes: some ticks gave None
            pass
    out: Array = np.full((len(values), *shape), series.fill, dtype=series.dtype)
    for i, v in enumerate(values):
        if v is not None:
            out[i] = v
    return out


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
    #: singular-enter/-exit, singular-start, damped-start/-stop, reanchor, limit-exit/-enter,
    #: velocity-scaled/-unscaled, divergence
    kind: str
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
    wall_time_s: float = 0.0  #: the whole run [s]: start-up, steps, the sinks' end
    #: Of which the start-up [s]: the sinks' ``on_start`` (a recording's robot and blueprint) and, on
    #: the numba engine, loading the kernels (or compiling them); the steps are the rest.
    start_time_s: float = 0.0
    status: RunStatus = "ok"  #: one of :data:`STATUSES`
    error: str | None = None
    limit_violations: dict[str, dict[str, float]] = field(default_factory=dict)
    singular_steps: int = 0
    damped_steps: int = 0
    scaled_steps: int = 0
    max_residual: dict[str, float] = field(default_factory=dict)
    min_sigma: float = math.nan
    max_error_t: float = math.nan  #: t [s] of the largest ‖ε‖
    tolerance: float = math.nan  #: the tracking tolerance the run was held to
    nullspace_norm: Array = field(default_factory=lambda: np.zeros(0))  #: ‖(I − XJ) z‖ per step
    noise: Array = field(default_factory=lambda: np.zeros(0))  #: diagonal of the dynamics noise N_k (NaN: none)
    q_noise: Array = field(default_factory=lambda: np.zeros(0))  #: joint-reading noise δ_k (NaN: none)
    J_noise: Array = field(default_factory=lambda: np.zeros(0))  #: diagonal of the Jacobian noise ΔJ_k (NaN: none)

    @property
    def steps(self) -> int:
        """N: the number of steps taken (samples − 1)."""
        return max(self.steps_done - 1, 0)

    def columns(self) -> dict[str, Array]:
        """Every per-step array as export columns, in :data:`SERIES` order, then ``residual_<name>``.

        Booleans become 0/1 floats; a streamed run has columns of length 0. An optional series (the
        noise applied) is a column only when the run applied it.
        """
        cols: dict[str, Array] = {}
        for s in SERIES:  # this module's global: a series added to it shows here
            if s.optional and not self.settings.get(s.name):
                continue
            values = getattr(self, s.name)
            cols[s.export or s.name] = values.astype(float) if s.dtype is bool else values
        cols.update({f"residual_{k}": v for k, v in self.residuals.items()})
        return cols

    def event_count(self, kind: str) -> int:
        """How many events of one kind happened."""
        return sum(e.kind == kind for e in self.events)

    @property
    def time_per_step_us(self) -> float | None:
        """Wall time per step done [µs]: the run's time after its start-up (the steps, the sinks' end)."""
        return 1e6 * (self.wall_time_s - self.start_time_s) / self.steps_done if self.steps_done else None

    def summary(self) -> dict[str, Any]:
        """Summary figures as a JSON-ready dict."""
        return {
            "status": self.status,
            "error": self.error,
            "steps": self.steps,
            "steps_done": self.steps_done,
            "max_error": self.max_error,
            "final_error": self.final_error,
            "wall_time_s": self.wall_time_s,
            "start_time_s": self.start_time_s,
            "max_error_t": self.max_error_t,
            "tolerance": self.tolerance,
            "time_per_step_us": self.time_per_step_us,
            "max_residual": dict(self.max_residual),
            "min_sigma": self.min_sigma,
            "singular_steps": self.singular_steps,
            "damped_steps": self.damped_steps,
            "scaled_steps": self.scaled_steps,
            "limit_violations": self.limit_violations,
            "events": [asdict(e) for e in self.events],
        }

    def to_record(self, joints: Robot | None = None, **extra: Any) -> dict[str, Any]:
        """The run's record: settings and summary, plus ``extra`` keys (JSON-ready).

        Args:
            joints: The robot the run ran on. Given, the record is in joint terms
                (:func:`joint_record`): ``joint_names``, ``q0`` as name → value (a continuous joint
                as one angle) also in ``settings``, the reference configuration and why it was
                chosen, the tool frame and why. Without it, ``settings["q0"]`` is Pinocchio's q.
            **extra: More keys (e.g. ``robot``, ``path``).
        """
        s = self.settings
        terms: dict[str, Any] = joint_record(joints, s.get("q0")) if joints is not None else {}
        settings: dict[str, Any] = dict(s)
        settings.update((k, terms[k]) for k in ("joint_names", "q0") if k in terms)
        return {
            "solver": s["solver"],
            "tau": s["tau"],
            "h": s["h"],
            "kappa": s["kappa"],
            "duration": s["duration"],
            **extra,
            **terms,
            **self.summary(),
            "settings": settings,
        }


# -- jointterms branch: the run's record in joint terms -------------------------------------------------


def _by_joint(robot: Robot, q: Any) -> dict[str, float]:
    """Name → value of each joint of ``robot.joint_names`` at Pinocchio's ``q`` (continuous: one angle)."""
    values = np.asarray(robot.angles(np.asarray(q, dtype=float)), dtype=float).reshape(-1)
    return {name: float(v) for name, v in zip(robot.joint_names, values, strict=True)}


def joint_record(robot: Robot, q0: Any = None) -> dict[str, Any]:
    """The joint-terms part of a run's record: joints, q0, reference configuration and tool frame.

    Returns:
        ``joint_names``; ``q0`` (name → value, when ``q0`` is given) and ``q0_source`` (the reference
        configuration, or given); ``reference`` (``q``: name → value, ``source``: how it was chosen,
        :attr:`Robot.reference_source`); ``tool_frame`` (``name``, ``reason``: :attr:`Robot.frame_reason`).
    """
    out: dict[str, Any] = {"joint_names": list(robot.joint_names)}
    ref = robot.q_reference
    if q0 is not None:
        q = np.asarray(q0, dtype=float)
        out["q0"] = _by_joint(robot, q)
        same = ref is not None and q.shape == np.shape(ref) and bool(np.allclose(q, ref, rtol=0.0, atol=1e-12))
        out["q0_source"] = "the reference configuration" if same else "given"
    out["reference"] = {
        "q": None if ref is None else _by_joint(robot, ref),
        "source": robot.reference_source or None,
    }
    out["tool_frame"] = {"name": robot.frame, "reason": robot.frame_reason or None}
    return out


def empty_result(settings: dict[str, Any], n: int, nq: int, nv: int, m: int, names: tuple[str, ...]) -> RunResult:
    """A result with n empty rows of every series (n = 0: a streamed run), status ``running``."""
    series: dict[str, Any] = empty_series(n, nq, nv, m)
    known = {k: v for k, v in series.items() if k in RunResult.__dataclass_fields__}
    result = RunResult(settings=settings, residuals={k: np.full(n, np.nan) for k in names}, status="running", **known)
    for name in series.keys() - known.keys():  # a series declared only in SERIES (no typed field yet)
        setattr(result, name, series[name])
    return result


def make_block(k0: int, residuals: dict[str, Array], events: list[Event], columns: dict[str, Array]) -> StepBlock:
    """A :class:`StepBlock` of the series in ``columns`` (those without a typed field become attributes)."""
    known = {k: v for k, v in columns.items() if k in StepBlock.__dataclass_fields__}
    block = StepBlock(k0=k0, residuals=residuals, events=events, **known)
    for name in columns.keys() - known.keys():
        setattr(block, name, columns[name])
    return block
