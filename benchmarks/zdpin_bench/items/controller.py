"""Item 9: the controller's cost per tick (your own loop over ``Controller.step``) vs zdpin's run loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from zdpin_bench import cases
from zdpin_bench.cases import Loop
from zdpin_bench.harness import Bench, median, median_ratio, no_gc, ratio_spread
from zdpin_bench.table import Row

NUMBER = 9
TITLE = "Controller per tick (step at the measured q + integrate) vs a zdpin run step and the bare loop."


def available() -> str | None:
    """Needs ``zdpin.control.Controller`` (issue 13)."""
    try:
        from zdpin.control import Controller  # noqa: F401
    except ImportError:
        return "zdpin.control has no Controller in this installation"
    return None


def controller_loop(bench: Bench, robot: Any, path: Any, q0: np.ndarray, steps: int, kappa: float) -> Loop:
    """A user's loop: ``Controller.step`` at the configuration reached, then ``integrate``: time per tick [s]."""
    from zdpin.control import Controller

    R, V = path.evaluate(cases.TAU * np.arange(steps))
    now = bench.now

    def go() -> float:
        ctrl = Controller(robot, "tdtzd-u", tau=cases.TAU, kappa=kappa, h=0.3)
        q = np.array(q0, dtype=float)
        ctrl.reset(q)
        step, integrate, tau = ctrl.step, robot.integrate, cases.TAU
        with no_gc():
            t0 = now()
            for k in range(steps):
                cmd = step(q, R[k], V[k], k * tau)
                q = integrate(q, cmd.qdot, tau)
            return (now() - t0) / steps

    return go


def run(bench: Bench, quick: bool) -> list[Row]:
    """Panda circle, tdtzd-u, κ = 10: the three loops interleaved."""
    duration, repeats = (2.0, 3) if quick else (10.0, 9)
    steps = round(duration / cases.TAU)
    robot, path = cases.panda_circle()
    q0 = robot.q_reference
    times = bench.interleaved(
        {
            "controller": controller_loop(bench, robot, path, q0, steps, 10.0),
            "run": cases.zdpin_run(bench, robot, path, q0, duration, 10.0),
            "bare": cases.bare_loop(bench, robot, path, q0, steps, 10.0),
        },
        repeats,
    )
    us = {k: 1e6 * median(v) for k, v in times.items()}
    ratio = median_ratio(times["controller"], times["run"])
    return [
        Row(
            "9 controller",
            "Panda circle κ=10: Controller.step + integrate vs a zdpin run step (tdtzd-u)",
            us["controller"],
            us["run"],
            "µs",
            ratio,
            "≤ 1.10× the loop",
            ratio <= 1.10,
            ratio_spread(times["controller"], times["run"]),
        ),
        Row(
            "9 controller",
            "Panda circle κ=10: Controller.step + integrate vs the bare Python MVN loop",
            us["controller"],
            us["bare"],
            "µs",
            median_ratio(times["controller"], times["bare"]),
            spread=ratio_spread(times["controller"], times["bare"]),
        ),
    ]
