"""One sweep point as an independent task: build the run, run it, return its row.

:func:`run_point` is what every backend calls (in the sweep's own process, a pool worker or a
Dask worker). It never raises for a failed run: a divergence, a singularity stop or any other
error becomes the row's ``status``, ``error_type`` and ``error``, with the figures of the steps
done before. Rows hold only plain values (numbers, strings, lists), so they are JSON-ready and
equal on every backend; only the :data:`TIMING_COLUMNS` differ from run to run.

The steady-state residual of a run is the maximum of ‖J_k X_k − I‖ over the second half of the
planned run (samples k ≥ (N + 1) // 2, i.e. t ≥ T/2), where the start-up transient of every
model is over; it is NaN for a run that did not finish (no steady state).
"""

from __future__ import annotations

import math
import threading
import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from zdpin.control import RunInfo, RunOptions, RunResult, Sink, StepBlock, run
from zdpin.control.options import Engine
from zdpin.errors import ZdpinWarning
from zdpin.preflight import check_task
from zdpin.robot import Robot, load_robot
from zdpin.sweep.grid import PARAM_NAMES, PARAMS, point_key

RESULT_COLUMNS = (
    "status",  # ok, diverged, singular, failed
    "error_type",
    "error",
    "steps",
    "max_error",  # max ‖ε‖ [m]
    "final_error",
    "steady_residual",  # max ‖JX − I‖ over the second half of the run
    "max_right_inverse",
    "max_zd",
    "max_min_norm",
    "min_sigma",
    "singular_steps",
    "damped_steps",
    "scaled_steps",
    "events",
    "warnings",
    "h_used",  # the solver's h (1 for newton, None for pinv/dls)
    "gamma_used",
    "recording",  # the run's .rrd file, relative to the output folder
)
TIMING_COLUMNS = ("wall_time_s", "time_per_step_us")
#: Which engine ran the point (``numpy``, ``numba``; null when it failed before its run): the
#: engines' rows agree to rounding (1e-12), their timing columns do not. A row of an older store
#: without it is read as null.
ENGINE_COLUMN = "engine"
COLUMNS = ("key", *PARAM_NAMES, *RESULT_COLUMNS, ENGINE_COLUMN, *TIMING_COLUMNS)


def _kind(name: str) -> str:
    if name in PARAMS:
        return PARAMS[name].kind
    if name in ("key", "status", "error_type", "error", "warnings", "recording", ENGINE_COLUMN):
        return "str"
    if name in ("steps", "singular_steps", "damped_steps", "scaled_steps", "events"):
        return "int"
    return "float"


#: The kind of every column: ``str``, ``float``, ``int`` or ``vector`` (a list of floats).
COLUMN_KINDS: dict[str, str] = {name: _kind(name) for name in COLUMNS}

_cache = threading.local()


def robot_for(point: Mapping[str, Any]) -> Robot:
    """The point's arm, loaded once per worker thread."""
    robots: dict[tuple[Any, ...], Robot] = _cache.__dict__.setdefault("robots", {})
    key = (point["robot"], point["frame"], point["task"])
    if key not in robots:
        robots[key] = load_robot(point["robot"], frame=point["frame"], task=point["task"])
    return robots[key]


def check_point(point: Mapping[str, Any]) -> None:
    """Fail early, before a sweep starts, on a robot, frame or q0 that cannot be used."""
    robot = robot_for(point)
    if point["q0"] is not None:
        robot.check_q(point["q0"], "q0")


def _path(point: Mapping[str, Any], robot: Robot, q: np.ndarray) -> Any:
    from zdpin.paths import PosePath, make_path

    kw = {"size": point["size"], "plane": point["plane"], "period": point["period"]}
    if robot.task == "pose":
        start = robot.placement(q)
        return PosePath(make_path(point["path"], start.translation, point["duration"], **kw), start.rotation)
    if robot.task == "planar":
        kw["plane"] = "xy"
    return make_path(point["path"], np.asarray(robot.fk(q)), point["duration"], **kw)


class _Figures(Sink):
    """The figures of a run that its summary lacks in streaming mode (no per-step arrays)."""

    def __init__(self) -> None:
        self.half = 0
        self.steady = math.nan
        self.max_residual = {"right_inverse": math.nan, "zd": math.nan, "min_norm": math.nan}
        self.min_sigma = math.nan

    def on_start(self, info: RunInfo) -> None:
        self.half = (info.steps + 1) // 2

    def on_block(self, block: StepBlock) -> None:
        for name in self.max_residual:
            self.max_residual[name] = float(np.fmax(self.max_residual[name], np.max(block.residuals[name])))
        start = max(self.half - block.k0, 0)
        if start < len(block):
            self.steady = float(np.fmax(self.steady, np.max(block.residuals["right_inverse"][start:])))
        self.min_sigma = float(np.fmin(self.min_sigma, np.min(block.sigma_min)))


def _plain(x: Any) -> Any:
    """A float that is NaN (or a missing figure) becomes NaN; numpy scalars become Python ones."""
    if x is None:
        return math.nan
    return float(x)


def _row(
    point: Mapping[str, Any],
    result: RunResult | None,
    fig: _Figures,
    exc: BaseException | None,
    caught: list[str],
    wall: float,
) -> dict[str, Any]:
    row: dict[str, Any] = {"key": point_key(point), **{k: point[k] for k in PARAM_NAMES}}
    settings = result.settings if result is not None else {}
    h = settings.get("h")
    gamma = settings.get("gamma")
    row.update(
        status=result.status if result is not None else "failed",
        error_type=type(exc).__name__ if exc is not None else None,
        error=(str(exc) or type(exc).__name__) if exc is not None else None,
        steps=result.steps if result is not None else 0,
        max_error=_plain(result.max_error if result is not None else None),
        final_error=_plain(result.final_error if result is not None else None),
        steady_residual=fig.steady if result is not None and result.status == "ok" else math.nan,
        max_right_inverse=fig.max_residual["right_inverse"],
        max_zd=fig.max_residual["zd"],
        max_min_norm=fig.max_residual["min_norm"],
        min_sigma=fig.min_sigma,
        singular_steps=result.singular_steps if result is not None else 0,
        damped_steps=result.damped_steps if result is not None else 0,
        scaled_steps=result.scaled_steps if result is not None else 0,
        events=len(result.events) if result is not None else 0,
        warnings="; ".join(caught) or None,
        h_used=None if h is None or math.isnan(h) else float(h),
        gamma_used=None if gamma is None or math.isnan(gamma) else float(gamma),
        recording=None,
        engine=settings.get("engine"),
        wall_time_s=wall,
        time_per_step_us=(result.time_per_step_us or math.nan) if result is not None else math.nan,
    )
    return row


def run_point(point: Mapping[str, Any], record: str | None = None, engine: Engine = "numpy") -> dict[str, Any]:
    """Run one sweep point and return its row (see :data:`COLUMNS`).

    Args:
        point: A complete point (from :meth:`zdpin.sweep.Grid.points`).
        record: Save the run's Rerun recording to this ``.rrd`` file.
        engine: The tick's engine (:class:`~zdpin.control.RunOptions`); the row's ``engine`` says which ran.

    Returns:
        The row: the point's parameters, ``key``, the run's figures; a failed run's error in
        ``status``, ``error_type`` and ``error``. Only ``KeyboardInterrupt`` propagates.
    """
    t0 = time.perf_counter()
    fig = _Figures()
    result: RunResult | None = None
    error: BaseException | None = None
    try:  # loading warns once per worker, not per run: its warnings stay out of the row
        robot = robot_for(point)
    except Exception as exc:
        return _row(point, None, fig, exc, [], time.perf_counter() - t0)
    with warnings.catch_warnings(record=True) as log:
        warnings.simplefilter("always", ZdpinWarning)
        try:
            q0: Any = robot.q_reference if point["q0"] is None else point["q0"]
            q = robot.check_q(q0, "q0")
            path = _path(point, robot, q)
            check_task(robot, path, point["tau"], point["duration"], q, allow_singular=True)  # blame the task
            opts = RunOptions(
                tau=point["tau"],
                duration=point["duration"],
                kappa=point["kappa"],
                on_singular=point["on_singular"],
                keep_arrays=False,
                progress=False,
                engine=engine,
            )
            gain = {k: point[k] for k in ("h", "gamma") if point[k] is not None}
            sinks: list[Sink] = [fig]
            if record is not None:
                from zdpin.recording import Recorder

                sinks.append(Recorder.to_file(record, prefix="run"))
            result = run(robot, path, point["solver"], q0=q, options=opts, sinks=sinks, **gain)
        except Exception as exc:  # every failure is a row, never a crashed sweep
            error = exc
            result = getattr(exc, "result", None)
    ours = [w for w in log if issubclass(w.category, ZdpinWarning)]
    for w in log:  # other libraries' warnings go their usual way
        if w not in ours:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    caught = list(dict.fromkeys(str(w.message) for w in ours))
    return _row(point, result, fig, error, caught, time.perf_counter() - t0)
