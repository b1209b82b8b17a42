"""Checks of a task before a run, so that a task at fault is blamed, not the solver.

A run whose start is singular, whose path leaves the arm's workspace or moves too far in one
sampling period fails at its first steps whatever the pseudoinverse model; the loop would report
"solver ... diverged at step 0". These checks say what is wrong with the task instead, before
anything runs:

- :func:`check_start`: J(q_0) has full row rank (else :class:`SingularStartError`; a task frame
  that no configuration can move in every task direction is named as such). The command line and
  sweeps let a singular start through to the run's ``on_singular`` policy (a damped start, or a
  "singular start" stop) and refuse only a frame that is singular everywhere;
- :func:`check_path`: every point of r_d lies within the arm's reach (else
  :class:`UnreachablePathError`, with how far out) and the path moves less than a tenth of the
  reach per step of τ and is sampled at least :data:`MIN_STEPS_PER_PERIOD` times per period
  (else :class:`PathTooFastError`, with its speed against τ);
- :func:`check_task`: all of them.

The reach is a bound, not the workspace: for a serial chain of revolute (and bounded prismatic)
joints, ‖f(q) − o_1‖ ≤ Σ‖o_{i+1} − o_i‖ (+ the prismatic strokes), o_i the joint origins from the
first moving joint to the task frame. A point beyond it is unreachable; a point within it may
still be (holes of the workspace are not detected). See ``docs/theory.md#singularities``.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, SingularityError
from zdpin.paths import DesiredPath
from zdpin.robot import Robot

#: σ_min(J) / σ_max(J) below this is a rank-deficient (singular) Jacobian.
RANK_TOLERANCE = 1e-9
#: A path may move at most this fraction of the arm's reach in one step of τ.
MAX_STEP_FRACTION = 0.1
#: A periodic path needs at least this many steps of τ per period.
MIN_STEPS_PER_PERIOD = 4
#: Samples of r_d checked at most (the run's own times t_k when it has fewer steps).
MAX_SAMPLES = 4097

_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned", "JointModelSpherical")
_REVOLUTE_2 = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


class TaskError(ConfigError):
    """A task the arm cannot do, whatever the solver (a bad start, path or sampling)."""


class SingularStartError(SingularityError, TaskError):
    """J(q_0) is rank-deficient: the run would start at a singularity.

    Attributes:
        sigma_min: σ_min(J(q_0)).
        structural: Whether J is rank-deficient at every configuration tried (the task frame
            cannot move in every task direction at all).
    """

    def __init__(self, message: str, sigma_min: float, structural: bool) -> None:
        super().__init__(message, step=0)
        self.sigma_min = sigma_min
        self.structural = structural


class UnreachablePathError(TaskError):
    """A point of the desired path lies beyond the arm's reach.

    Attributes:
        distance: Largest distance of a path point from the first moving joint [m].
        reach: The arm's reach bound [m].
        t: Time of that point [s].
    """

    def __init__(self, message: str, distance: float, reach: float, t: float) -> None:
        super().__init__(message)
        self.distance, self.reach, self.t = distance, reach, t


class PathTooFastError(TaskError):
    """The desired path moves too far in one sampling period τ, or is sampled too coarsely.

    Attributes:
        speed: Largest speed ‖ṙ_d‖ of the path's position [m/s].
        tau: The sampling period [s].
    """

    def __init__(self, message: str, speed: float, tau: float) -> None:
        super().__init__(message)
        self.speed, self.tau = speed, tau


def _rank_deficient(J: np.ndarray) -> tuple[bool, float]:
    s = np.linalg.svd(J, compute_uv=False)
    sigma_min = float(s[-1]) if len(s) >= J.shape[0] else 0.0
    return not (np.all(np.isfinite(s)) and sigma_min > RANK_TOLERANCE * max(float(s[0]), 1e-300)), sigma_min


def _random_configurations(robot: Robot, count: int, seed: int = 20261215) -> list[np.ndarray]:
    """``count`` configurations spread over every joint's travel (±π from neutral), seeded."""
    rng = np.random.default_rng(seed)
    q0 = pin.neutral(robot.model)
    return [pin.integrate(robot.model, q0, rng.uniform(-math.pi, math.pi, robot.nv)) for _ in range(count)]


def check_start(robot: Robot, q0: Any, *, allow_singular: bool = False) -> np.ndarray:
    """Fail when J(q_0) is rank-deficient; return q_0 checked (nq).

    Args:
        robot: The arm.
        q0: The start configuration.
        allow_singular: Let a singular start pass when some configuration is not singular: the run's
            ``on_singular`` policy handles it (``damp`` starts damped, ``stop`` stops with "singular
            start"). A task frame that is singular everywhere is refused all the same.

    Raises:
        TaskError: the task has more rows than the arm has joints.
        SingularStartError: the start is singular; ``structural`` when no configuration helps
            (the task frame is moved by too few joints, or in too few directions).
    """
    q = robot.check_q(q0, "q0")
    if robot.m > robot.nv:
        raise TaskError(
            f"the task has m = {robot.m} rows but the arm only nv = {robot.nv} joints: no configuration can follow "
            f"a {robot.task} path; use a smaller task (--task) or unlock joints"
        )
    deficient, sigma_min = _rank_deficient(robot.jacobian(q))
    if not deficient:
        return q
    ranks = [int(np.linalg.matrix_rank(robot.jacobian(qr))) for qr in _random_configurations(robot, 8)]
    if max(ranks) < robot.m:
        raise SingularStartError(
            f"the {robot.task} task of frame {robot.frame!r} has {robot.m} directions, but the frame can move "
            f"in at most {max(ranks)} of them at any configuration (J has rank {max(ranks)}); "
            "choose a frame further along the chain (--frame) or a smaller task (--task)",
            sigma_min,
            True,
        )
    if allow_singular:
        return q
    raise SingularStartError(
        f"singular start: at q0 the arm is at a singularity (sigma_min(J) = {sigma_min:.3g}; e.g. stretched out "
        f"or folded), so no solver can start there; choose another start (--q0), away from it",
        sigma_min,
        False,
    )


def reach(robot: Robot) -> tuple[np.ndarray, float] | None:
    """Centre (the first moving joint's origin, 3-D) and radius [m] of a ball holding every f(q).

    ``None`` when the chain has a joint whose travel is unbounded (a prismatic joint without
    limits, a planar or free joint) or of a kind not handled.
    """
    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    chain = [j for j in model.supports[model.frames[robot.frame_id].parentJoint] if j != 0]
    total = 0.0
    for j in chain:
        kind = model.joints[j].shortname()
        if kind in _PRISMATIC:
            i = model.joints[j].idx_q
            stroke = max(abs(model.lowerPositionLimit[i]), abs(model.upperPositionLimit[i]))
            if not math.isfinite(stroke) or stroke > 1e6:
                return None
            total += stroke
        elif kind not in _REVOLUTE + _REVOLUTE_2:
            return None
    points = [data.oMi[j].translation for j in chain] + [data.oMf[robot.frame_id].translation]
    total += sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(points))
    return np.array(points[0]), total


def _sample_times(path: DesiredPath, tau: float, duration: float) -> np.ndarray:
    steps = max(1, round(duration / tau))
    t = np.arange(steps + 1) * tau if steps + 1 <= MAX_SAMPLES else np.linspace(0.0, duration, MAX_SAMPLES)
    period = getattr(path, "period", None) or getattr(getattr(path, "position", None), "period", None)
    if period is not None and period < duration:
        t = np.concatenate([t, np.linspace(0.0, period, 1025)])
    return t


def check_path(robot: Robot, path: DesiredPath, tau: float, q0: Any = None, duration: float | None = None) -> None:
    """Fail when the path leaves the arm's reach or is too fast for τ.

    Args:
        robot: The arm.
        path: The desired path.
        tau: Sampling period τ [s].
        q0: Start configuration (unused by the bounds; checked when given).
        duration: Duration of the run [s] (default: the path's period or duration, else 1 s).

    Raises:
        UnreachablePathError: a point beyond the reach bound, with the distance and the bound.
        PathTooFastError: the path moves more than :data:`MAX_STEP_FRACTION` of the reach per step,
            or has fewer than :data:`MIN_STEPS_PER_PERIOD` steps per period.
    """
    if q0 is not None:
        robot.check_q(q0, "q0")
    period = getattr(path, "period", None) or getattr(getattr(path, "position", None), "period", None)
    if period is not None and period < MIN_STEPS_PER_PERIOD * tau:
        raise PathTooFastError(
            f"path too fast for tau = {tau:g} s: its period {period:g} s is {period / tau:.3g} steps, "
            f"at least {MIN_STEPS_PER_PERIOD} are needed to follow it; lengthen --period or shorten --tau",
            math.inf,
            tau,
        )
    if duration is None:
        duration = float(period or getattr(path, "duration", None) or 1.0)
    t = _sample_times(path, tau, duration)
    r, v = path.evaluate(t)
    dim = min(path.dim, 3)
    pos, vel = r[:, :dim], v[:, :dim]
    bound = reach(robot)
    if bound is None:
        return
    centre, radius = bound[0][:dim], bound[1]
    distance = np.linalg.norm(pos - centre, axis=1)
    k = int(np.argmax(distance))
    if not np.isfinite(distance[k]) or distance[k] > radius * (1 + 1e-9) + 1e-12:
        d = float(distance[k])
        raise UnreachablePathError(
            f"unreachable path: at t = {t[k]:.4g} s it is {d:.4g} m from the arm's first joint, but the arm reaches "
            f"at most {radius:.4g} m, so the path leaves the workspace by {d - radius:.4g} m; "
            "make it smaller (--radius, --side, --size) or start elsewhere (--q0)",
            d,
            radius,
            float(t[k]),
        )
    speed = float(np.max(np.linalg.norm(vel, axis=1)))
    if speed * tau > MAX_STEP_FRACTION * radius:
        raise PathTooFastError(
            f"path too fast for tau = {tau:g} s: it moves at up to {speed:.4g} m/s, {speed * tau:.4g} m per step, "
            f"against the arm's reach of {radius:.4g} m (at most {MAX_STEP_FRACTION * radius / tau:.4g} m/s at "
            "this tau); slow it (longer --period or --duration) or shorten --tau",
            speed,
            tau,
        )


def check_task(
    robot: Robot, path: DesiredPath, tau: float, duration: float, q0: Any = None, *, allow_singular: bool = False
) -> np.ndarray:
    """Every check before a run: the start (:func:`check_start`), then the path (:func:`check_path`).

    ``allow_singular`` is :func:`check_start`'s (the CLI and sweeps pass ``True``: the run's
    singularity policy handles a singular start).

    Returns:
        q_0 checked (nq): ``q0``, or the robot's reference configuration.
    """
    q = check_start(robot, robot.q_reference if q0 is None else q0, allow_singular=allow_singular)
    check_path(robot, path, tau, duration=duration)
    return q
