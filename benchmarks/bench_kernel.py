"""Benchmark of the compiled kernels (zdpin.kernels) against Pinocchio's floor and the numpy engine.

A standalone script (run from the repository root):

    python benchmarks/bench_kernel.py            # full: 9 interleaved repeats
    python benchmarks/bench_kernel.py --quick    # 3 repeats, shorter runs

It prints, with the CPU model from /proc/cpuinfo:

1. Per-step CPU time of a whole run on planar5 (S1: tdtzd-u, h = 0.3, κ = 0) and on the Panda
   circle (r = 0.1 m, 10 s period, τ = 1 ms, κ = 10, tdtzd-u): the floor (Pinocchio's
   ``computeFrameJacobian`` + ``integrate`` and nothing else), ``zdpin.run`` (numpy engine) and
   ``zdpin.run`` with ``RunOptions(engine="numba")`` (the kernels; q + τθ̇ in the tick on revolute and
   prismatic chains), also with the second-order joint update, which adds one J̇ evaluation by
   Pinocchio per step. Repeats are interleaved
   (floor, numpy, kernel, ... in turn); medians with min–max, ratios taken per repeat.
2. The ZD update alone on a 3×7 J: numpy's SVD ``pinv``, the numpy solver's ``step``, the
   kernel's update called from Python and inside a compiled loop.
3. Cold start: a paper-like workload (S1's four models + S2's four runs) with the kernel, in a
   fresh process with an empty numba cache (compilation included), again with the cache filled,
   and warm (second pass in the same process); and the numpy engine for the same workload.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # zdpin_bench
from zdpin_bench.machine import cpu_model  # noqa: E402

TAU = 1e-3
CLOCK = time.process_time


def machine() -> str:
    """One line: CPU, cores, Python, numpy, numba, Pinocchio, the OpenBLAS core type."""
    import numba
    import pinocchio as pin

    return (
        f"CPU: {cpu_model()} ({os.cpu_count()} cores); Python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}, pin {pin.__version__}; "
        f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '-')}"
    )


# -- 1. per-step cost ------------------------------------------------------------------------------------------


def cases() -> dict[str, tuple[Any, Any, np.ndarray, dict[str, Any]]]:
    """Robot, path, q0 and run options of the two benchmark cases (planar5 S1, the Panda circle)."""
    from zdpin.paths import Circle
    from zdpin.robot import load_robot
    from zdpin.scenarios import get_scenario

    sc = get_scenario("S1")
    r5 = load_robot("planar5")
    panda = load_robot("panda")
    M = panda.placement(np.asarray(panda.q_reference))
    return {
        "planar5 S1 (tdtzd-u, h=0.3, kappa=0)": (r5, sc.path(r5), np.array(sc.q0), {"kappa": 0.0}),
        "Panda circle (tdtzd-u, h=0.3, kappa=10)": (
            panda,
            Circle(M.translation, 0.1, 10.0, plane="xy"),
            np.asarray(panda.q_reference),
            {"kappa": 10.0},
        ),
    }


def floor(robot: Any, q0: np.ndarray, steps: int) -> float:
    """CPU time per step of the bare Pinocchio loop: ``computeFrameJacobian`` + ``integrate``."""
    import pinocchio as pin

    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    jac, integrate = pin.computeFrameJacobian, pin.integrate
    dq = np.full(robot.nv, 1e-4)
    q = q0.copy()
    t0 = CLOCK()
    for _ in range(steps):
        jac(model, data, q, fid, lwa)
        q = integrate(model, q, dq)
    return (CLOCK() - t0) / steps


def engine_run(robot: Any, path: Any, q0: np.ndarray, opts: Any, **kw: Any) -> float:
    """CPU time per step of one whole tdtzd-u run by ``zdpin.run`` (``kw``: RunOptions fields to change)."""
    from zdpin.control import run

    t0 = CLOCK()
    res = run(robot, path, "tdtzd-u", q0=q0, options=dataclasses.replace(opts, **kw), h=0.3)
    return (CLOCK() - t0) / res.steps_done


def per_step(repeats: int, duration: float) -> list[str]:
    """Table 1: per-step cost of each engine against the floor, interleaved repeats."""
    from zdpin.control import RunOptions

    lines = [
        "",
        f"1. Per-step CPU time, {duration:g} s runs (tau = 1 ms), {repeats} interleaved repeats: "
        "median [min-max] us/step, x floor (median of per-repeat ratios)",
        f"{'case':42s} {'engine':34s} {'us/step':>22s} {'x floor':>16s}",
    ]
    for title, (robot, path, q0, extra) in cases().items():
        opts = RunOptions(tau=TAU, duration=duration, progress=False, **extra)
        steps = opts.steps + 1
        rows: dict[str, Callable[[], float]] = {
            "floor: computeFrameJacobian+integrate": lambda r=robot, q=q0, s=steps: floor(r, q, s),
            "numpy engine": lambda r=robot, p=path, q=q0, o=opts: engine_run(r, p, q, o),
            "numba engine": lambda r=robot, p=path, q=q0, o=opts: engine_run(r, p, q, o, engine="numba"),
            "numba engine, second-order joint update": lambda r=robot, p=path, q=q0, o=opts: engine_run(
                r, p, q, o, engine="numba", joint_update="second-order"
            ),
        }
        for fn in rows.values():  # warm-up: compilation / cache load, first-touch allocations
            fn()
        times: dict[str, list[float]] = {name: [] for name in rows}
        gc.disable()
        try:
            for _ in range(repeats):
                for name, fn in rows.items():
                    times[name].append(fn())
        finally:
            gc.enable()
        base = times["floor: computeFrameJacobian+integrate"]
        for name, ts in times.items():
            ratios = [t / b for t, b in zip(ts, base, strict=True)]
            lines.append(
                f"{title:42s} {name:34s} {1e6 * statistics.median(ts):7.2f} [{1e6 * min(ts):5.2f}-{1e6 * max(ts):5.2f}]"
                f" {statistics.median(ratios):6.2f} [{min(ratios):4.2f}-{max(ratios):4.2f}]"
            )
            title = ""
    return lines


# -- 2. the update alone --------------------------------------------------------------------------------------


def update_alone(repeats: int) -> list[str]:
    """Table 2: the ZD update alone against numpy's SVD pinv on a 3×7 J."""
    import numba

    from zdpin.kernels import layout as L  # noqa: N812
    from zdpin.kernels.models import model_for
    from zdpin.kernels.tick import TickSettings, allocate, start, view
    from zdpin.kernels.update import update
    from zdpin.solvers import make_solver

    @numba.njit
    def compiled_loop(S: np.ndarray, J6: np.ndarray, n: int) -> None:
        for _ in range(n):
            update(S, J6)

    rng = np.random.default_rng(7)
    m, n = 3, 7
    J = rng.normal(size=(m, n)) + 2 * np.eye(m, n)
    J6 = np.zeros((6, n))
    J6[:m] = J
    solver = make_solver("tdtzd-u", tau=TAU, h=0.3)
    solver.reset(J)
    S = allocate(model_for(solver), L.BufferLayout(n, n, m), TickSettings(tau=TAU, steps=10**9))
    start(S, np.linalg.pinv(J), J)
    view(S, L.O_JK, m * n)[:] = J.ravel()
    N = 20000
    compiled_loop(S, J6, 10)

    def t_pinv() -> float:
        t0 = CLOCK()
        for _ in range(N):
            np.linalg.pinv(J)
        return (CLOCK() - t0) / N

    def t_solver() -> float:
        t0 = CLOCK()
        for _ in range(N):
            solver.step(J, None)
        return (CLOCK() - t0) / N

    def t_call() -> float:
        t0 = CLOCK()
        for _ in range(N):
            update(S, J6)
        return (CLOCK() - t0) / N

    def t_loop() -> float:
        t0 = CLOCK()
        compiled_loop(S, J6, N)
        return (CLOCK() - t0) / N

    rows = {
        "numpy.linalg.pinv (SVD)": t_pinv,
        "numpy solver tdtzd-u .step": t_solver,
        "kernel update, one Python call each": t_call,
        "kernel update inside a compiled loop": t_loop,
    }
    times: dict[str, list[float]] = {name: [] for name in rows}
    gc.disable()
    try:
        for _ in range(repeats):
            for name, fn in rows.items():
                times[name].append(fn())
    finally:
        gc.enable()
    base = times["numpy.linalg.pinv (SVD)"]
    lines = [
        "",
        f"2. The ZD update alone on a 3x7 J (tdtzd-u), {repeats} interleaved repeats of {N} calls",
        f"{'':42s} {'us/call':>22s} {'x pinv':>8s}",
    ]
    for name, ts in times.items():
        ratio = statistics.median([t / b for t, b in zip(ts, base, strict=True)])
        lines.append(
            f"{name:42s} {1e6 * statistics.median(ts):7.3f} [{1e6 * min(ts):5.3f}-{1e6 * max(ts):5.3f}] {ratio:8.4f}"
        )
    return lines


# -- 3. cold start -------------------------------------------------------------------------------------------

_WORKLOAD = r"""
import sys, time, warnings
t0 = time.perf_counter()
sys.path.insert(0, {root!r})
warnings.simplefilter("ignore")
import numpy as np
from zdpin.control import RunOptions, run
from zdpin.robot import load_robot
from zdpin.scenarios import SCENARIOS
engine = {engine!r}
def workload():
    out = []
    for sc in SCENARIOS.values():
        robot = load_robot(sc.robot)
        path = sc.path(robot)
        for spec in sc.runs:
            opts = RunOptions(tau=spec.tau, duration=sc.duration, kappa=sc.kappa, progress=False, engine=engine)
            res = run(robot, path, spec.solver, q0=np.array(sc.q0), options=opts, h=spec.h)
            out.append(res.max_error)
    return out
t1 = time.perf_counter()
first = workload()
t2 = time.perf_counter()
second = workload()
t3 = time.perf_counter()
assert first == second
print(f"{{t1 - t0:.3f}} {{t2 - t1:.3f}} {{t3 - t2:.3f}}")
"""


def cold_start() -> list[str]:
    """Table 3: the paper-like workload in new processes (empty numba cache, filled cache, numpy)."""
    lines = [
        "",
        "3. Paper-like workload (S1: 4 models x 20 s at 1 ms; S2: 4 runs, 40 s at 10 ms and 1 ms), wall time [s] "
        "in a new process: imports / first pass / second pass (warm)",
    ]
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label, engine in (
            ("numba, empty numba cache (compiles)", "numba"),
            ("numba, numba cache filled", "numba"),
            ("numpy engine", "numpy"),
        ):
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", _WORKLOAD.format(root=str(ROOT), engine=engine)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            total = time.perf_counter() - t0
            imports, first, second = (float(x) for x in proc.stdout.split())
            lines.append(
                f"{label:40s} total {total:6.2f}   imports {imports:5.2f}   first pass {first:6.2f}   "
                f"warm pass {second:6.2f}"
            )
    return lines


def main(argv: list[str] | None = None) -> None:
    """Run the three tables and print them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats, 2 s runs")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--duration", type=float, default=None, help="run length [s] of table 1")
    parser.add_argument("--skip-cold", action="store_true", help="leave out table 3 (it compiles in a child)")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 9)
    duration = args.duration or (2.0 if args.quick else 10.0)
    warnings.simplefilter("ignore")
    lines = [machine()]
    lines += per_step(repeats, duration)
    lines += update_alone(repeats)
    if not args.skip_cold:
        lines += cold_start()
    print("\n".join(lines))


if __name__ == "__main__":
    main()
