"""zdpin's benchmarks (issue #7): speed against the peers and against the floor, side by side.

    python benchmarks/run.py [--quick] [--markdown] [--json out.json] [--items 1,2,...]

Prints one table: item, case, measured, reference, ratio, target, met?. These machines are shared
and noisy, so every figure is a ratio of two things measured in the same run, interleaved
(A B A B …), each the median over the repeats (the ratio is the median of the per-repeat ratios).
In-process timings use the CPU time of the process (``time.process_time``: all its threads, so
Rerun's encoder threads count, while time spent descheduled by other processes does not);
``--clock wall`` uses ``time.perf_counter`` instead. The garbage collector is off inside the timed
loops (as in ``timeit``). Peak memory and start-up are measured in fresh subprocesses, the latter
and ``zdpin paper`` in wall time and in CPU time (user + system).

Items:
  1. Solver update cost per step vs ``numpy.linalg.pinv`` on the same Jacobian sequence
     (planar5 2×5, Panda 3×7 position, Panda 6×7 pose), every registered solver.
  2. The floor (Pinocchio FK + frame Jacobian + integrate, bare loop) vs the whole zdpin step;
     also the bare Python MVN loop (FK, J, tdtzd-u, command, integrate: nothing else).
  3. Recording overhead: S1 with an ``.rrd`` recording vs without.
  4. The peers: the Panda's tool point on a 3-D circle, zdpin vs a numpy ``pinv`` loop vs Pink.
  5. End to end: ``zdpin paper`` wall time.
  6. Scaling with the number of joints: planar chains of 3, 7, 15, 30 links.
  7. Peak RSS for 1e4, 1e5, 1e6 steps, full arrays and streaming (``keep_arrays=False``).
  8. Start-up: ``import zdpin`` and ``zdpin --help``; heavy modules imported only where used.

Item 4 needs the ``bench`` extra (``pip install "zdpin[bench]"``: pin-pink, daqp); threadpoolctl,
if installed, names numpy's BLAS kernel in the machine line. ``--profile`` adds a cProfile summary.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TAU = 1e-3  # [s]
#: The clock of the in-process timings: CPU time of the process (all its threads) by default, since
#: these machines are shared; ``--clock wall`` switches to ``time.perf_counter``.
CLOCK: Callable[[], float] = time.process_time
CHAPTER_DISCRETE = ("edtzd-k", "edtzd-u", "tdtzd-k", "tdtzd-u", "newton")
HEAVY = ("rerun", "yourdfpy", "matplotlib", "trimesh", "tqdm", "scipy")

# -- the table ------------------------------------------------------------------------------------


@dataclass
class Row:
    """One line of the table. ``measured``/``reference`` are numbers in ``unit`` (or text)."""

    item: str
    case: str
    measured: float | str
    reference: float | str | None
    unit: str
    ratio: float | None = None
    target: str = "—"
    met: bool | None = None
    raw: dict[str, Any] = field(default_factory=dict)


def _fmt_value(v: float | str | None, unit: str) -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "nan"
    if unit == "m":
        return f"{v:.2e} m"
    if unit == "MB":
        return f"{v:.0f} MB"
    if unit == "s":
        return f"{v:.3g} s"
    if unit == "µs":
        return f"{v:.3g} µs"
    return f"{v:.3g} {unit}".strip()


def _fmt_row(r: Row) -> list[str]:
    ratio = "—" if r.ratio is None else f"{r.ratio:.3g}×"
    met = "—" if r.met is None else ("yes" if r.met else "**no**")
    return [
        r.item,
        r.case,
        _fmt_value(r.measured, r.unit),
        _fmt_value(r.reference, r.unit),
        ratio,
        r.target,
        met,
    ]


HEAD = ["item", "case", "measured", "reference", "ratio", "target", "met?"]


def table(rows: Sequence[Row], markdown: bool) -> str:
    """The rows as a Markdown table or an aligned text table."""
    cells = [_fmt_row(r) for r in rows]
    if markdown:
        lines = ["| " + " | ".join(HEAD) + " |", "|" + "|".join("---" for _ in HEAD) + "|"]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    plain = [[c.replace("**", "") for c in row] for row in cells]
    widths = [max(len(h), *(len(row[i]) for row in plain)) for i, h in enumerate(HEAD)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(
        [
            fmt.format(*HEAD),
            fmt.format(*("-" * w for w in widths)),
            *(fmt.format(*r) for r in plain),
        ]
    )


# -- timing helpers -------------------------------------------------------------------------------


@contextmanager
def _no_gc() -> Iterator[None]:
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _timed(fn: Callable[[], Any]) -> float:
    """Wall time of one call [s], garbage collector off."""
    with _no_gc():
        t0 = CLOCK()
        fn()
        return CLOCK() - t0


def _interleaved(fns: dict[str, Callable[[], float]], repeats: int) -> dict[str, list[float]]:
    """Call every function once per repeat, in rotating order; each returns its own measure."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    names = list(fns)
    for rep in range(repeats):
        order = names[rep % len(names) :] + names[: rep % len(names)]
        for name in order:
            out[name].append(fns[name]())
    return out


def _median_ratio(a: Sequence[float], b: Sequence[float]) -> float:
    return statistics.median(x / y for x, y in zip(a, b, strict=True))


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- shared set-up --------------------------------------------------------------------------------


def _quiet() -> None:
    from zdpin.errors import ZdpinWarning

    warnings.simplefilter("ignore", ZdpinWarning)


def _panda_circle(task: str = "position") -> tuple[Any, Any]:
    """The Panda (fingers locked, tool frame panda_hand_tcp) and its tool point's 3-D circle."""
    from zdpin.paths import Circle, PosePath
    from zdpin.robot import load_robot

    robot = load_robot("panda", task=task)
    M = robot.placement(np.asarray(robot.q_reference))
    circle = Circle(M.translation, 0.1, 10.0, plane="xy")
    return robot, (PosePath(circle, M.rotation) if task == "pose" else circle)


def _s1() -> tuple[Any, Any, np.ndarray]:
    from zdpin.robot import load_robot
    from zdpin.scenarios import get_scenario

    sc = get_scenario("S1")
    robot = load_robot(sc.robot)
    return robot, sc.path(robot), np.array(sc.q0)


def _options(duration: float, kappa: float, **kw: Any) -> Any:
    from zdpin.control import RunOptions

    return RunOptions(tau=TAU, duration=duration, kappa=kappa, progress=False, **kw)


def _zdpin_run(robot: Any, path: Any, q0: np.ndarray | None, duration: float, kappa: float) -> Callable[[], float]:
    """A whole zdpin run (tdtzd-u, h = 0.3): wall time per step [s] (outer wall / samples)."""
    from zdpin.control import run

    opts = _options(duration, kappa)

    def go() -> float:
        with _no_gc():
            t0 = CLOCK()
            res = run(robot, path, "tdtzd-u", q0=q0, options=opts, h=0.3)
            wall = CLOCK() - t0
        assert res.status == "ok", res.error
        go.last = res  # type: ignore[attr-defined]
        return wall / res.steps_done

    return go


def _pinv_loop(robot: Any, path: Any, q0: np.ndarray, steps: int, kappa: float) -> Callable[[], float]:
    """A plain MVN loop with ``numpy.linalg.pinv`` every step: time per step [s], max error kept."""
    import pinocchio as pin

    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    m = robot.m
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    R, V = path.evaluate(TAU * np.arange(steps + 1))
    pinv, integrate, jac = np.linalg.pinv, pin.integrate, pin.computeFrameJacobian

    def go() -> float:
        q = q0.copy()
        worst = 0.0
        with _no_gc():
            t0 = CLOCK()
            for k in range(steps + 1):
                J = jac(model, data, q, fid, lwa)[:m]
                e = R[k] - data.oMf[fid].translation[:m]
                worst = max(worst, math.sqrt(e @ e))
                if k == steps:
                    break
                qdot = pinv(J) @ (V[k] + kappa * e)
                q = integrate(model, q, qdot * TAU)
            wall = CLOCK() - t0
        go.max_error = worst  # type: ignore[attr-defined]
        return wall / (steps + 1)

    return go


def _jacobian_sequence(robot: Any, path: Any, q0: np.ndarray | None, steps: int, kappa: float) -> tuple[list, list]:
    """J_k and J̇_k along a zdpin run of the arm on the path (C-contiguous, as the loop has them)."""
    from zdpin.control import run

    res = run(robot, path, "tdtzd-u", q0=q0, options=_options(steps * TAU, kappa), h=0.3)
    Js = [np.ascontiguousarray(robot.jacobian(q)) for q in res.q[:steps]]
    Jds = [np.ascontiguousarray(robot.jacobian_dot(q, v)) for q, v in zip(res.q[:steps], res.qdot[:steps], strict=True)]
    return Js, Jds


# -- item 1 ---------------------------------------------------------------------------------------


def item1_solver_cost(quick: bool) -> list[Row]:
    """Solver update (estimate + step) per step vs ``numpy.linalg.pinv`` on the same J sequence."""
    from zdpin.solvers import make_solver, solver_names

    steps, repeats = (400, 5) if quick else (2000, 11)
    robot5, path5, q05 = _s1()
    pr, pp = _panda_circle("position")
    qr, qp = _panda_circle("pose")
    cases = [
        ("planar5 2×5", robot5, path5, q05, 0.0),
        ("Panda 3×7", pr, pp, None, 10.0),
        ("Panda pose 6×7", qr, qp, None, 10.0),
    ]
    rows: list[Row] = []
    for label, robot, path, q0, kappa in cases:
        Js, Jds = _jacobian_sequence(robot, path, q0, steps, kappa)
        n = len(Js)

        def ref(Js: list = Js) -> float:
            pinv = np.linalg.pinv
            with _no_gc():
                t0 = CLOCK()
                for J in Js:
                    pinv(J)
                return (CLOCK() - t0) / len(Js)

        def solver_fn(name: str, Js: list = Js, Jds: list = Jds) -> Callable[[], float]:
            kw = {} if name in ("newton", "pinv", "dls") else {"h": 0.3}
            s = make_solver(name, tau=TAU, **kw)
            Jd_in = Jds if s.needs_jdot else [None] * len(Js)

            def go() -> float:
                s.reset(Js[0])
                est, step = s.estimate, s.step
                with _no_gc():
                    t0 = CLOCK()
                    for J, Jd in zip(Js, Jd_in, strict=True):
                        est(J)
                        step(J, Jd)
                    return (CLOCK() - t0) / len(Js)

            return go

        fns: dict[str, Callable[[], float]] = {"__pinv__": ref}
        fns.update({name: solver_fn(name) for name in solver_names()})
        times = _interleaved(fns, repeats)
        for name in solver_names():
            chapter = name in CHAPTER_DISCRETE
            ratio = _median_ratio(times[name], times["__pinv__"])
            rows.append(
                Row(
                    "1 solver update",
                    f"{label} {name}",
                    1e6 * statistics.median(times[name]),
                    1e6 * statistics.median(times["__pinv__"]),
                    "µs",
                    ratio,
                    "≤ 0.25× pinv" if chapter else "—",
                    (ratio <= 0.25) if chapter else None,
                )
            )
        _log(f"  item 1: {label} done ({n} steps × {repeats} repeats)")
    return rows


# -- item 2 ---------------------------------------------------------------------------------------


def _floor(robot: Any, q0: np.ndarray, steps: int) -> Callable[[], float]:
    """Bare loop of ``computeFrameJacobian`` (FK + frame placement + J) and ``integrate``."""
    import pinocchio as pin

    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    dq = np.full(robot.nv, 1e-4)
    jac, integrate = pin.computeFrameJacobian, pin.integrate

    def go() -> float:
        q = q0.copy()
        with _no_gc():
            t0 = CLOCK()
            for _ in range(steps):
                jac(model, data, q, fid, lwa)
                q = integrate(model, q, dq)
            return (CLOCK() - t0) / steps

    return go


def _bare_loop(robot: Any, path: Any, q0: np.ndarray, steps: int, kappa: float) -> Callable[[], float]:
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

    def go() -> float:
        s = make_solver("tdtzd-u", tau=TAU, h=0.3)
        q = q0.copy()
        s.reset(jac(model, data, q, fid, lwa)[:m])
        est, step = s.estimate, s.step
        p = data.oMf[fid].translation[:m]  # a live view into data
        with _no_gc():
            t0 = CLOCK()
            for k in range(steps):
                J = jac(model, data, q, fid, lwa)[:m]
                X = est(J)
                qdot = X.dot(V[k] + (R[k] - p) * kappa)
                step(J, None)
                q = integrate(model, q, qdot * TAU)
            return (CLOCK() - t0) / steps

    return go


def item2_floor(quick: bool) -> list[Row]:
    """The whole zdpin step vs the Pinocchio floor on planar5 (S1) and the Panda (circle)."""
    duration, repeats = (2.0, 3) if quick else (10.0, 9)
    steps = round(duration / TAU)
    robot5, path5, q05 = _s1()
    pr, pp = _panda_circle()
    rows = []
    for label, robot, path, q0, kappa in (
        ("planar5 S1 square", robot5, path5, q05, 0.0),
        ("Panda circle κ=10", pr, pp, pr.q_reference, 10.0),
    ):
        times = _interleaved(
            {
                "zdpin": _zdpin_run(robot, path, q0, duration, kappa),
                "floor": _floor(robot, q0, steps),
                "bare": _bare_loop(robot, path, q0, steps, kappa),
            },
            repeats,
        )
        ratio = _median_ratio(times["zdpin"], times["floor"])
        floor = 1e6 * statistics.median(times["floor"])
        rows.append(
            Row(
                "2 floor",
                f"{label}: zdpin step (tdtzd-u) vs FK + J + integrate",
                1e6 * statistics.median(times["zdpin"]),
                floor,
                "µs",
                ratio,
                "≤ 8× floor",
                ratio <= 8.0,
            )
        )
        rows.append(
            Row(
                "2 floor",
                f"{label}: bare Python MVN loop (no checks, buffers, diagnostics)",
                1e6 * statistics.median(times["bare"]),
                floor,
                "µs",
                _median_ratio(times["bare"], times["floor"]),
            )
        )
    return rows


# -- item 3 ---------------------------------------------------------------------------------------


def _close(rec: Any) -> None:
    import zdpin.recording as recording

    closer = getattr(recording, "close_recording", None)
    if closer is not None:
        closer(rec)
    else:  # recording.py without close_recording: finish the stream ourselves
        rec.flush()
        rec.disconnect()


def item3_recording(quick: bool) -> list[Row]:
    """S1 (every model) with a Rerun ``.rrd`` recording vs without (CPU: Rerun's threads too)."""
    from zdpin.recording import Recorder, open_recording
    from zdpin.scenarios import run_scenario

    solvers = ["tdtzd-u"] if quick else None
    repeats = 3 if quick else 5
    tmp = Path(tempfile.mkdtemp(prefix="zdpin-bench-"))
    sizes: list[int] = []
    wall: dict[str, list[float]] = {"plain": [], "recorded": []}

    def plain() -> float:
        with _no_gc():
            w0, t0 = time.perf_counter(), CLOCK()
            run_scenario("S1", solvers=solvers)
            wall["plain"].append(time.perf_counter() - w0)
            return CLOCK() - t0

    def recorded() -> float:
        path = tmp / f"S1_{len(sizes)}.rrd"
        with _no_gc():
            w0, t0 = time.perf_counter(), CLOCK()
            rec = open_recording(recording_name="bench S1", save=str(path))
            try:
                run_scenario(
                    "S1",
                    solvers=solvers,
                    sinks=lambda spec: [Recorder(rec, prefix=f"{spec.solver}_tau{spec.tau:g}")],
                )
            finally:
                _close(rec)
            wall["recorded"].append(time.perf_counter() - w0)
            cpu = CLOCK() - t0
        sizes.append(path.stat().st_size)
        path.unlink()
        return cpu

    times = _interleaved({"plain": plain, "recorded": recorded}, repeats)
    case = "S1 " + ("tdtzd-u, 20k steps" if quick else "4 models, 80k steps")
    mb = statistics.median(sizes) / 1e6
    clock = "CPU" if CLOCK is time.process_time else "wall"
    r_cpu = _median_ratio(times["recorded"], times["plain"])
    r_wall = _median_ratio(wall["recorded"], wall["plain"])
    return [
        Row(
            "3 recording",
            f"{case} with .rrd ({mb:.1f} MB) vs without, {clock} time",
            statistics.median(times["recorded"]),
            statistics.median(times["plain"]),
            "s",
            r_cpu,
            "≤ 1.3×",
            r_cpu <= 1.3,
        ),
        Row(
            "3 recording",
            f"{case} with .rrd vs without, wall time",
            statistics.median(wall["recorded"]),
            statistics.median(wall["plain"]),
            "s",
            r_wall,
            "≤ 1.3×",
            r_wall <= 1.3,
        ),
    ]


# -- item 4 ---------------------------------------------------------------------------------------


def _pink_loop(robot: Any, path: Any, steps: int, lookahead: bool) -> Callable[[], float]:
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

    def go() -> float:
        cfg = pink.Configuration(model, model.createData(), robot.q_reference.copy())
        task = FrameTask(frame, position_cost=1.0, orientation_cost=0.0)
        worst = 0.0
        with _no_gc():
            t0 = CLOCK()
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
            wall = CLOCK() - t0
        go.max_error = worst  # type: ignore[attr-defined]
        return wall / (steps + 1)

    return go


def item4_peers(quick: bool) -> list[Row]:
    """The Panda's tool point on a 3-D circle (r 0.1 m, 10 s, τ 1 ms): zdpin, pinv loop, Pink."""
    duration, repeats = (2.0, 3) if quick else (10.0, 5)
    steps = round(duration / TAU)
    robot, path = _panda_circle()
    q0 = robot.q_reference
    fns: dict[str, Callable[[], float]] = {
        "zdpin": _zdpin_run(robot, path, q0, duration, 10.0),
        "pinv": _pinv_loop(robot, path, q0, steps, 10.0),
    }
    try:
        import pink  # noqa: F401
    except ImportError:
        have_pink = False
    else:
        have_pink = True
        fns["pink"] = _pink_loop(robot, path, steps, lookahead=False)
        fns["pink+1"] = _pink_loop(robot, path, steps, lookahead=True)
    times = _interleaved(fns, repeats)
    zd_err = fns["zdpin"].last.max_error  # type: ignore[attr-defined]
    pinv_err = fns["pinv"].max_error  # type: ignore[attr-defined]
    us = {k: 1e6 * statistics.median(v) for k, v in times.items()}
    case = f"Panda circle {steps} steps"
    rows = [
        Row(
            "4 peers",
            f"{case}: zdpin tdtzd-u κ=10 vs numpy pinv loop κ=10",
            us["zdpin"],
            us["pinv"],
            "µs",
            _median_ratio(times["zdpin"], times["pinv"]),
        ),
        Row(
            "4 peers",
            f"{case}: max error zdpin vs pinv loop",
            zd_err,
            pinv_err,
            "m",
            zd_err / pinv_err,
        ),
    ]
    if not have_pink:
        rows.append(Row("4 peers", "Pink", "pin-pink not installed (pip install zdpin[bench])", None, ""))
        return rows
    pk_err = fns["pink"].max_error  # type: ignore[attr-defined]
    pk1_err = fns["pink+1"].max_error  # type: ignore[attr-defined]
    ratio = _median_ratio(times["zdpin"], times["pink"])
    rows += [
        Row(
            "4 peers",
            f"{case}: zdpin vs Pink (daqp), target r_d(t_k)",
            us["zdpin"],
            us["pink"],
            "µs",
            ratio,
            "≤ 0.15× Pink",
            ratio <= 0.15,
        ),
        Row(
            "4 peers",
            f"{case}: max error zdpin vs Pink, target r_d(t_k)",
            zd_err,
            pk_err,
            "m",
            zd_err / pk_err,
            "≤ Pink's",
            zd_err <= pk_err,
        ),
        Row(
            "4 peers",
            f"{case}: zdpin vs Pink, target r_d(t_k+1) (look-ahead)",
            us["zdpin"],
            us["pink+1"],
            "µs",
            _median_ratio(times["zdpin"], times["pink+1"]),
            "≤ 0.15× Pink",
            _median_ratio(times["zdpin"], times["pink+1"]) <= 0.15,
        ),
        Row(
            "4 peers",
            f"{case}: max error zdpin vs Pink, target r_d(t_k+1)",
            zd_err,
            pk1_err,
            "m",
            zd_err / pk1_err,
            "≤ Pink's",
            zd_err <= pk1_err,
        ),
    ]
    return rows


# -- item 5 ---------------------------------------------------------------------------------------


def _zdpin_command() -> list[str]:
    exe = Path(sys.executable).parent / "zdpin"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "zdpin"]


def _subprocess_times(cmd: Sequence[str], cwd: str | None = None) -> tuple[float, float]:
    """Wall time and CPU time (user + system, all threads) of a command run to its end [s]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def item5_paper(quick: bool) -> list[Row]:
    """``zdpin paper`` (S1 and S2, every model) wall time, start-up included."""
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory() as tmp:
        runs = [_subprocess_times([*_zdpin_command(), "paper", "--no-progress"], cwd=tmp) for _ in range(repeats)]
    wall = statistics.median(w for w, _ in runs)
    cpu = statistics.median(c for _, c in runs)
    return [
        Row(
            "5 end to end",
            "zdpin paper (S1 + S2, 168k steps), wall",
            wall,
            5.0,
            "s",
            wall / 5.0,
            "< 5 s",
            wall < 5.0,
        ),
        Row(
            "5 end to end",
            "zdpin paper, CPU time (user + sys)",
            cpu,
            5.0,
            "s",
            cpu / 5.0,
            "< 5 s",
            cpu < 5.0,
        ),
    ]


# -- item 6 ---------------------------------------------------------------------------------------


def _planar_chain(n: int, folder: Path) -> Any:
    from zdpin.planar import planar_urdf
    from zdpin.robot import load_robot

    path = folder / f"planar{n}.urdf"
    path.write_text(planar_urdf([2.0 / n] * n))
    q0 = np.full(n, 0.5 * math.pi / n)  # a quarter-circle arc: well away from the straight singularity
    return load_robot(path, task="planar", q_reference=q0)


def item6_scaling(quick: bool) -> list[Row]:
    """Time per step vs number of joints: zdpin run and a plain pinv loop; solver update vs pinv."""
    from zdpin.paths import Circle
    from zdpin.solvers import make_solver

    duration, repeats = (1.0, 3) if quick else (5.0, 5)
    steps = round(duration / TAU)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (3, 7, 15, 30):
            robot = _planar_chain(n, Path(tmp))
            q0 = robot.q_reference
            path = Circle(robot.fk(q0), 0.1, 10.0)
            Js, _ = _jacobian_sequence(robot, path, q0, min(steps, 2000), 10.0)
            s = make_solver("tdtzd-u", tau=TAU, h=0.3)

            def upd(Js: list = Js, s: Any = s) -> float:
                s.reset(Js[0])
                est, step = s.estimate, s.step
                with _no_gc():
                    t0 = CLOCK()
                    for J in Js:
                        est(J)
                        step(J, None)
                    return (CLOCK() - t0) / len(Js)

            def ref(Js: list = Js) -> float:
                pinv = np.linalg.pinv
                with _no_gc():
                    t0 = CLOCK()
                    for J in Js:
                        pinv(J)
                    return (CLOCK() - t0) / len(Js)

            times = _interleaved(
                {
                    "zdpin": _zdpin_run(robot, path, q0, duration, 10.0),
                    "loop": _pinv_loop(robot, path, q0, steps, 10.0),
                    "upd": upd,
                    "pinv": ref,
                },
                repeats,
            )
            med = {k: 1e6 * statistics.median(v) for k, v in times.items()}
            rows.append(
                Row(
                    "6 scaling",
                    f"planar{n} (2×{n}): zdpin step vs pinv-loop step",
                    med["zdpin"],
                    med["loop"],
                    "µs",
                    _median_ratio(times["zdpin"], times["loop"]),
                )
            )
            rows.append(
                Row(
                    "6 scaling",
                    f"planar{n} (2×{n}): tdtzd-u update vs pinv",
                    med["upd"],
                    med["pinv"],
                    "µs",
                    _median_ratio(times["upd"], times["pinv"]),
                )
            )
    return rows


# -- item 7 ---------------------------------------------------------------------------------------

_RSS_CHILD = textwrap.dedent(
    """
    import json, resource, sys, warnings
    from zdpin.control import RunOptions, run
    from zdpin.robot import load_robot
    from zdpin.scenarios import get_scenario

    def status(key):  # VmRSS / VmHWM [kB]: per address space, unlike ru_maxrss (kept across exec)
        try:
            with open("/proc/self/status") as f:
                return int(next(l for l in f if l.startswith(key)).split()[1])
        except OSError:  # not Linux: the peak so far (bytes on macOS, kB elsewhere)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            return peak // 1024 if sys.platform == "darwin" else peak

    warnings.simplefilter("ignore")
    steps, keep = int(sys.argv[1]), sys.argv[2] == "full"
    sc = get_scenario("S1")
    robot = load_robot(sc.robot)
    path = sc.path(robot)
    opts = RunOptions(tau=1e-3, duration=steps * 1e-3, kappa=0.0, keep_arrays=keep, progress=False)
    before = status("VmRSS")
    res = run(robot, path, "tdtzd-u", q0=sc.q0, options=opts, h=0.3)
    peak = status("VmHWM")
    print(json.dumps({"before_kb": before, "peak_kb": peak, "steps": res.steps,
                      "status": res.status, "max_error": res.max_error, "wall": res.wall_time_s}))
    """
)


def _rss(steps: int, mode: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", _RSS_CHILD, str(steps), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def item7_memory(quick: bool) -> list[Row]:
    """Peak RSS (fresh subprocess each) of S1-style runs of growing length, full vs streaming."""
    sizes = (10_000, 100_000) if quick else (10_000, 100_000, 1_000_000)
    jobs = [(n, mode) for n in sizes for mode in ("full", "streaming")]
    results: dict[tuple[int, str], dict[str, Any]] = {}
    # two at a time (2 cores): memory, not time, is measured here
    for i in range(0, len(jobs), 2):
        procs = {job: _rss(*job) for job in jobs[i : i + 2]}
        for job, p in procs.items():
            out, err = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"RSS child {job} failed: {err}")
            results[job] = json.loads(out.strip().splitlines()[-1])
        _log(f"  item 7: {', '.join(f'{n:g} {m}' for n, m in procs)} done")
    rows = []
    first = sizes[0]
    for mode in ("full", "streaming"):
        base = results[(first, mode)]["peak_kb"] / 1024
        for n in sizes:
            r = results[(n, mode)]
            peak = r["peak_kb"] / 1024
            flat = mode == "streaming" and n != first
            rows.append(
                Row(
                    "7 memory",
                    f"S1 {n:.0e} steps, {mode} (run adds {peak - r['before_kb'] / 1024:.0f} MB)",
                    peak,
                    base if n != first else None,
                    "MB",
                    peak / base if n != first else None,
                    "≤ 1.10× the 1e4 run" if mode == "streaming" and n != first else "—",
                    (peak / base <= 1.10) if flat else None,
                    raw=r,
                )
            )
    return rows


# -- item 8 ---------------------------------------------------------------------------------------

_HEAVY_CHILD = textwrap.dedent(
    """
    import sys
    what = sys.argv[1]
    if what == "import":
        import zdpin
    elif what == "run":
        from zdpin.control import RunOptions, run
        from zdpin.paths import Circle
        from zdpin.robot import load_robot
        robot = load_robot("panda")
        run(robot, Circle(robot.fk(robot.q_reference), 0.1, 10.0), "tdtzd-u",
            options=RunOptions(duration=0.01, progress=False))
    else:
        from zdpin.cli import main
        try:
            main(["--help"])
        except SystemExit:
            pass
    heavy = {heavy!r}
    print(",".join(m for m in heavy if m in sys.modules) or "none", file=sys.stderr)
    """
).replace("{heavy!r}", repr(HEAVY))


def _heavy(what: str) -> str:
    p = subprocess.run([sys.executable, "-c", _HEAVY_CHILD, what], capture_output=True, text=True, check=True)
    return p.stderr.strip().splitlines()[-1]


def item8_startup(quick: bool) -> list[Row]:
    """Start-up times in fresh processes, and which heavy modules each entry point loads."""
    repeats = 5 if quick else 11
    py = sys.executable
    cmds = {
        "python": [py, "-c", "pass"],
        "import": [py, "-c", "import zdpin"],
        "help": [*_zdpin_command(), "--help"],
        "control": [py, "-c", "from zdpin.control import run"],
    }
    cpu: dict[str, list[float]] = {k: [] for k in cmds}

    def timer(name: str) -> Callable[[], float]:
        def go() -> float:
            w, c = _subprocess_times(cmds[name])
            cpu[name].append(c)
            return w

        return go

    wall = _interleaved({k: timer(k) for k in cmds}, repeats)
    med = {k: statistics.median(v) for k, v in wall.items()}
    cmed = {k: statistics.median(v) for k, v in cpu.items()}
    heavy = {w: _heavy(w) for w in ("import", "help", "run")}
    return [
        Row(
            "8 start-up",
            "import zdpin, wall (vs python -c pass)",
            med["import"],
            med["python"],
            "s",
            _median_ratio(wall["import"], wall["python"]),
        ),
        Row(
            "8 start-up",
            "zdpin --help, wall",
            med["help"],
            0.3,
            "s",
            med["help"] / 0.3,
            "< 0.3 s",
            med["help"] < 0.3,
        ),
        Row(
            "8 start-up",
            "zdpin --help, CPU time (user + sys)",
            cmed["help"],
            0.3,
            "s",
            cmed["help"] / 0.3,
            "< 0.3 s",
            cmed["help"] < 0.3,
        ),
        Row(
            "8 start-up",
            "from zdpin.control import run (numpy, Pinocchio), wall",
            med["control"],
            med["python"],
            "s",
            _median_ratio(wall["control"], wall["python"]),
        ),
        Row(
            "8 start-up",
            "heavy modules loaded by import zdpin / zdpin --help / a run without recording",
            " / ".join(heavy[w] for w in ("import", "help", "run")),
            None,
            "",
            None,
            f"none of {', '.join(HEAVY)}",
            all(v == "none" for v in heavy.values()),
        ),
    ]


# -- machine --------------------------------------------------------------------------------------


def machine() -> dict[str, Any]:
    """CPU, cores, Python, numpy and its BLAS kernel, Pinocchio; the OpenBLAS variables."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info: dict[str, Any] = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "not set"),
        "OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE", "not set"),
    }
    try:
        import pinocchio as pin

        info["pinocchio"] = pin.__version__
    except ImportError:
        pass
    try:
        from threadpoolctl import threadpool_info

        blas = [p for p in threadpool_info() if p.get("user_api") == "blas"]
        info["blas"] = ", ".join(
            f"{p.get('internal_api')} {p.get('version')} ({p.get('architecture')}, {p.get('num_threads')} threads)"
            for p in blas
        )
    except ImportError:
        info["blas"] = "unknown (pip install threadpoolctl to see the kernel)"
    for name in ("pin-pink", "daqp", "rerun-sdk"):
        try:
            from importlib.metadata import version

            info[name] = version(name)
        except Exception:
            pass
    return info


ITEMS: dict[int, Callable[[bool], list[Row]]] = {
    1: item1_solver_cost,
    2: item2_floor,
    3: item3_recording,
    4: item4_peers,
    5: item5_paper,
    6: item6_scaling,
    7: item7_memory,
    8: item8_startup,
}


def profile(top: int = 18) -> str:
    """cProfile of one zdpin run (Panda circle, tdtzd-u, κ = 10, 10 s): where a step's time goes."""
    import cProfile
    import io
    import pstats

    from zdpin.control import run

    robot, path = _panda_circle()
    opts = _options(10.0, 10.0)
    run(robot, path, "tdtzd-u", options=opts, h=0.3)  # warm up
    prof = cProfile.Profile()
    prof.enable()
    res = run(robot, path, "tdtzd-u", options=opts, h=0.3)
    prof.disable()
    out = io.StringIO()
    out.write(f"profile: Panda circle, {res.steps_done} steps (cProfile adds its own cost per call)\n")
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the chosen items and print the table."""
    global CLOCK
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a smoke run (fewer steps and repeats, ~1 min)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--json", metavar="FILE", help="also write the rows and the machine facts as JSON")
    p.add_argument("--items", default="1,2,3,4,5,6,7,8", help="comma-separated item numbers (default: all)")
    p.add_argument(
        "--clock",
        choices=["cpu", "wall"],
        default="cpu",
        help="clock of the in-process timings: CPU time of the process (default; robust on a\n"
        "shared machine) or wall time (time.perf_counter)",
    )
    p.add_argument("--profile", action="store_true", help="also print a cProfile summary of a zdpin run")
    args = p.parse_args(argv)
    chosen = [int(x) for x in args.items.split(",") if x]
    unknown = [i for i in chosen if i not in ITEMS]
    if unknown:
        p.error(f"unknown item(s) {unknown}; choose from {sorted(ITEMS)}")
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    _quiet()
    facts = machine()
    facts["clock"] = "process CPU time (all threads)" if args.clock == "cpu" else "wall (perf_counter)"
    facts["load average"] = " ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    rows: list[Row] = []
    t0 = time.perf_counter()
    for i in chosen:
        _log(f"item {i}: {(ITEMS[i].__doc__ or '').splitlines()[0]}")
        t = time.perf_counter()
        rows.extend(ITEMS[i](args.quick))
        _log(f"  ({time.perf_counter() - t:.1f} s)")
    total = time.perf_counter() - t0
    command = " ".join(["python benchmarks/run.py", *(argv if argv is not None else sys.argv[1:])])
    print(f"machine: {'; '.join(f'{k}: {v}' for k, v in facts.items())}")
    print(f"command: {command}")
    print(
        "medians over repeats; each ratio is the median of the per-repeat ratios, measured side by "
        f"side; {total:.0f} s in all\n"
    )
    print(table(rows, args.markdown))
    met = [r.met for r in rows if r.met is not None]
    print(f"\ntargets met: {sum(met)} of {len(met)}")
    if args.profile:
        print("\n" + profile())
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "machine": facts,
                    "command": command,
                    "quick": args.quick,
                    "total_s": total,
                    "rows": [asdict(r) for r in rows],
                },
                indent=2,
                default=str,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
