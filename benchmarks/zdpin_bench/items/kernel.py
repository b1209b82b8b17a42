"""Item 13: the compiled kernel's whole step vs Pinocchio's floor and vs the numpy engine."""

from __future__ import annotations

from typing import Any

import numpy as np

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench, median, median_ratio, no_gc, ratio_spread
from zdpin_bench.table import Row

NUMBER = 13
TITLE = "Compiled kernel (zdpin.kernels.run_compiled) vs the floor and the numpy engine, planar5 S1 and Panda circle."


def available() -> str | None:
    """Needs ``zdpin.kernels`` (issue 16) and numba."""
    try:
        from zdpin import kernels
    except ImportError:
        return "zdpin has no kernels package in this installation"
    return None if kernels.available() else "numba not installed (the kernels' dependency)"


def kernel_run(bench: Bench, robot: Any, path: Any, q0: np.ndarray | None, duration: float, kappa: float) -> Loop:
    """A whole run on the kernels (tdtzd-u, h = 0.3): time per step [s]; compiled before the first timing."""
    from zdpin.kernels import run_compiled

    opts = cases.options(duration, kappa)
    run_compiled(robot, path, "tdtzd-u", q0=q0, options=cases.options(0.01, kappa), h=0.3)  # compile or load
    now = bench.now

    def go() -> float:
        with no_gc():
            t0 = now()
            res = run_compiled(robot, path, "tdtzd-u", q0=q0, options=opts, h=0.3)
            elapsed = now() - t0
        assert res.status == "ok", res.error
        return elapsed / res.steps_done

    return go


def run(bench: Bench, quick: bool) -> list[Row]:
    """Floor, numpy engine and kernel, interleaved, on both cases."""
    duration, repeats = (2.0, 3) if quick else (10.0, 9)
    steps = round(duration / cases.TAU)
    robot5, path5, q05 = cases.s1()
    pr, pp = cases.panda_circle()
    rows = []
    for label, robot, path, q0, kappa in (
        ("planar5 S1 square", robot5, path5, q05, 0.0),
        ("Panda circle κ=10", pr, pp, pr.q_reference, 10.0),
    ):
        times = bench.interleaved(
            {
                "kernel": kernel_run(bench, robot, path, q0, duration, kappa),
                "numpy": cases.zdpin_run(bench, robot, path, q0, duration, kappa),
                "floor": cases.floor(bench, robot, q0, steps),
            },
            repeats,
        )
        ratio = median_ratio(times["kernel"], times["floor"])
        rows.append(
            Row(
                "13 kernel",
                f"{label}: compiled step (tdtzd-u) vs FK + J + integrate",
                1e6 * median(times["kernel"]),
                1e6 * median(times["floor"]),
                "µs",
                ratio,
                "≤ 4× floor",
                ratio <= 4.0,
                ratio_spread(times["kernel"], times["floor"]),
            )
        )
        rows.append(
            Row(
                "13 kernel",
                f"{label}: compiled step vs the numpy engine's step",
                1e6 * median(times["kernel"]),
                1e6 * median(times["numpy"]),
                "µs",
                median_ratio(times["kernel"], times["numpy"]),
                spread=ratio_spread(times["kernel"], times["numpy"]),
            )
        )
    return rows
