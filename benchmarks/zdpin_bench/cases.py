"""The cases the items share: arms, paths, and the loops timed against each other.

Each loop factory returns a function of no argument that runs the loop once and returns its time
per step [s] on the :class:`~zdpin_bench.harness.Bench`'s clock, so that the harness can interleave
it with others. A loop keeps what it measured besides time as attributes of that function
(``last``: the zdpin result; ``max_error``: max ‖r_d(t_k) − p(q_k)‖ [m]).
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from zdpin_bench.harness import Bench, no_gc

TAU = 1e-3  # [s]
CHAPTER_DISCRETE = ("edtzd-k", "edtzd-u", "tdtzd-k", "tdtzd-u", "newton")
HEAVY = ("rerun", "yourdfpy", "matplotlib", "trimesh", "tqdm", "scipy")

Loop = Callable[[], float]


def quiet() -> None:
    """Silence zdpin's warnings (stable-range and settings notes) for the whole benchmark."""
    from zdpin.errors import ZdpinWarning

    warnings.simplefilter("ignore", ZdpinWarning)


def panda_circle(task: str = "position") -> tuple[Any, Any]:
    """The Panda (fingers locked, tool frame panda_hand_tcp) and its tool point's 3-D circle."""
    from zdpin.paths import Circle, PosePath
    from zdpin.robot import load_robot

    robot = load_robot("panda", task=task)
    M = robot.placement(np.asarray(robot.q_reference))
    circle = Circle(M.translation, 0.1, 10.0, plane="xy")
    return robot, (PosePath(circle, M.rotation) if task == "pose" else circle)


def s1() -> tuple[Any, Any, np.ndarray]:
    """The chapter's S1: planar5, its square, θ_0."""
    from zdpin.robot import load_robot
    from zdpin.scenarios import get_scenario

    sc = get_scenario("S1")
    robot = load_robot(sc.robot)
    return robot, sc.path(robot), np.array(sc.q0)


def two_arms(s1_label: str = "planar5 S1 square") -> list[tuple[str, Any, Any, np.ndarray, float]]:
    """The two arms the per-step items compare on: (label, robot, path, q0, κ) for S1 (κ = 0) and the Panda (κ = 10)."""
    robot5, path5, q05 = s1()
    pr, pp = panda_circle()
    return [(s1_label, robot5, path5, q05, 0.0), ("Panda circle κ=10", pr, pp, pr.q_reference, 10.0)]


def planar_chain(n: int, folder: Path) -> Any:
    """A planar chain of n links of 2/n m, at a quarter-circle arc (away from the straight singularity)."""
    from zdpin.planar import planar_urdf
    from zdpin.robot import load_robot

    path = folder / f"planar{n}.urdf"
    path.write_text(planar_urdf([2.0 / n] * n))
    q0 = np.full(n, 0.5 * math.pi / n)
    return load_robot(path, task="planar", q_reference=q0)


def options(duration: float, kappa: float, solver: Any = None, **kw: Any) -> Any:
    """RunOptions at τ = 1 ms, no progress bar (a solver object brings its own τ: pass it as ``solver``)."""
    from zdpin.control import RunOptions

    tau = TAU if solver is None or isinstance(solver, str) else None
    return RunOptions(tau=tau, duration=duration, kappa=kappa, progress=False, **kw)


def gain_options(name: str, h: float = 0.3) -> dict[str, Any]:
    """``{"h": h}`` for a solver that takes a gain, ``{}`` otherwise (by the solver's traits if it has them)."""
    from zdpin.solvers import solver_class

    cls = solver_class(name)
    traits = getattr(cls, "traits", None)
    has_gain = getattr(traits, "has_gain", None)
    if has_gain is None:  # before solver traits: the models without a gain
        has_gain = name not in ("newton", "pinv", "dls")
    return {"h": h} if has_gain else {}


def make_bench_solver(name: str, h: float = 0.3) -> Any:
    """A solver at τ = 1 ms and h (when it takes one); its own default h where h is outside its stable range."""
    from zdpin.errors import ConfigError
    from zdpin.solvers import make_solver

    try:
        return make_solver(name, tau=TAU, **gain_options(name, h))
    except ConfigError:  # a model that refuses this h (outside its stable interval): its default
        return make_solver(name, tau=TAU)


def zdpin_run(
    bench: Bench,
    robot: Any,
    path: Any,
    q0: np.ndarray | None,
    duration: float,
    kappa: float,
    solver: str = "tdtzd-u",
    h: float = 0.3,
    **run_options: Any,
) -> Loop:
    """A whole zdpin run (tdtzd-u, h = 0.3 by default): time per step [s] (the run's time / steps)."""
    from zdpin.control import run

    opts = options(duration, kappa, **run_options)
    now = bench.now

    def go() -> float:
        with no_gc():
            t0 = now()
            res = run(robot, path, solver, q0=q0, options=opts, **gain_options(solver, h))
            elapsed = now() - t0
        assert res.status == "ok", res.error
        go.last = res  # type: ignore[attr-defined]
        return elapsed / res.steps_done

    return go


def pinv_loop(bench: Bench, robot: Any, path: Any, q0: np.ndarray, steps: int, kappa: float) -> Loop:
    """A plain MVN loop with ``numpy.linalg.pinv`` every step: time per step [s], max error kept."""
    import pinocchio as pin

    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    m = robot.m
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    R, V = path.evaluate(TAU * np.arange(steps + 1))
    pinv, integrate, jac = np.linalg.pinv, pin.integrate, pin.computeFrameJacobian
    now = bench.now

    def go() -> float:
        q = q0.copy()
        worst = 0.0
        with no_gc():
            t0 = now()
            for k in range(steps + 1):
                J = jac(model, data, q, fid, lwa)[:m]
                e = R[k] - data.oMf[fid].translation[:m]
                worst = max(worst, math.sqrt(e @ e))
                if k == steps:
                    break
                qdot = pinv(J) @ (V[k] + kappa * e)
                q = integrate(model, q, qdot * TAU)
            elapsed = now() - t0
        go.max_error = worst  # type: ignore[attr-defined]
        return elapsed / (steps + 1)

    return go


def jacobian_sequence(robot: Any, path: Any, q0: np.ndarray | None, steps: int, kappa: float) -> tuple[list, list]:
    """J_k and J̇_k along a zdpin run of the arm on the path (C-contiguous, as the loop has them)."""
    from zdpin.control import run

    res = run(robot, path, "tdtzd-u", q0=q0, options=options(steps * TAU, kappa), h=0.3)
    Js = [np.ascontiguousarray(robot.jacobian(q)) for q in res.q[:steps]]
    Jds = [np.ascontiguousarray(robot.jacobian_dot(q, v)) for q, v in zip(res.q[:steps], res.qdot[:steps], strict=True)]
    return Js, Jds


def pinv_sequence(bench: Bench, Js: list) -> Loop:
    """``numpy.linalg.pinv`` over a Jacobian sequence: time per J [s]."""
    now = bench.now

    def go() -> float:
        pinv = np.linalg.pinv
        with no_gc():
            t0 = now()
            for J in Js:
                pinv(J)
            return (now() - t0) / len(Js)

    return go


def solver_sequence(bench: Bench, solver: Any, Js: list, Jds: list | None) -> Loop:
    """A solver's update (estimate + step) over a Jacobian sequence: time per J [s]."""
    now = bench.now
    Jd_in = Jds if (Jds is not None and solver.needs_jdot) else [None] * len(Js)

    def go() -> float:
        solver.reset(Js[0])
        est, step = solver.estimate, solver.step
        with no_gc():
            t0 = now()
            for J, Jd in zip(Js, Jd_in, strict=True):
                est(J)
                step(J, Jd)
            return (now() - t0) / len(Js)

    return go


def floor(bench: Bench, robot: Any, q0: np.ndarray, steps: int) -> Loop:
    """Bare loop of ``computeFrameJacobian`` (FK + frame placement + J) and ``integrate``."""
    import pinocchio as pin

    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    dq = np.full(robot.nv, 1e-4)
    jac, integrate = pin.computeFrameJacobian, pin.integrate
    now = bench.now

    def go() -> float:
        q = q0.copy()
        with no_gc():
            t0 = now()
            for _ in range(steps):
                jac(model, data, q, fid, lwa)
                q = integrate(model, q, dq)
            return (now() - t0) / steps

    return go


def bare_loop(bench: Bench, robot: Any, path: Any, q0: np.ndarray, steps: int, kappa: float) -> Loop:
    """The least a Python MVN step can do: FK, J, tdtzd-u, MVN command, integrate; nothing else.

    No divergence or singularity checks, no buffering, no diagnostics: what is left of zdpin's
    step when everything that is not the formula is taken out (the limit of a Python loop).
    """
    import pinocchio as pin

    from zdpin.solvers import make_solver

    model, data, fid, m = robot.model, robot.model.createData(), robot.frame_id, robot.m
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    R, V = path.evaluate(TAU * np.arange(steps))
    jac, integrate = pin.computeFrameJacobian, pin.integrate
    now = bench.now

    def go() -> float:
        s = make_solver("tdtzd-u", tau=TAU, h=0.3)
        q = q0.copy()
        s.reset(jac(model, data, q, fid, lwa)[:m])
        est, step = s.estimate, s.step
        p = data.oMf[fid].translation[:m]  # a live view into data
        with no_gc():
            t0 = now()
            for k in range(steps):
                J = jac(model, data, q, fid, lwa)[:m]
                X = est(J)
                qdot = X.dot(V[k] + (R[k] - p) * kappa)
                step(J, None)
                q = integrate(model, q, qdot * TAU)
            return (now() - t0) / steps

    return go


def have_pink() -> str | None:
    """None when Pink (and daqp) can be imported, else why not."""
    try:
        import daqp  # noqa: F401
        import pink  # noqa: F401
    except ImportError as exc:
        return f"{exc.name} not installed (pip install zdpin[bench])"
    return None


def pink_loop(bench: Bench, robot: Any, path: Any, steps: int, lookahead: bool) -> Loop:
    """Pink (daqp, position-only FrameTask) on the same model: time per step [s]; max error kept.

    The task's target is the circle point r_d(t_k) (``lookahead``: r_d(t_{k+1})), with the frame's
    current orientation (orientation cost 0). Pink's default limits (configuration and velocity)
    are on, as in its examples.
    """
    import pink
    from pink.tasks import FrameTask

    model, frame = robot.model, robot.frame
    R, _ = path.evaluate(TAU * np.arange(steps + 2))
    shift = 1 if lookahead else 0
    solve_ik = pink.solve_ik
    now = bench.now

    def go() -> float:
        cfg = pink.Configuration(model, model.createData(), robot.q_reference.copy())
        task = FrameTask(frame, position_cost=1.0, orientation_cost=0.0)
        worst = 0.0
        with no_gc():
            t0 = now()
            for k in range(steps + 1):
                T = cfg.get_transform_frame_to_world(frame)
                e = R[k] - T.translation
                worst = max(worst, math.sqrt(e @ e))
                if k == steps:
                    break
                T.translation = R[k + shift]
                task.set_target(T)
                v = solve_ik(cfg, [task], TAU, solver="daqp")
                cfg.integrate_inplace(v, TAU)
            elapsed = now() - t0
        go.max_error = worst  # type: ignore[attr-defined]
        return elapsed / (steps + 1)

    return go


def zdpin_command() -> list[str]:
    """The ``zdpin`` console script next to this Python, else ``python -m zdpin``."""
    exe = Path(sys.executable).parent / "zdpin"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "zdpin"]
