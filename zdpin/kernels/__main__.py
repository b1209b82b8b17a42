"""``python -m zdpin.kernels``: compile the kernels now (or load them from numba's cache) and say how long it took.

Useful once after installing (the first compilation takes 10–15 s on a 2-core machine; later
processes load the machine code from the cache in well under a second).
"""

from __future__ import annotations

import time
import warnings

import numpy as np


def main() -> None:
    """Compile (or load) every kernel entry point with one short run that reaches each of them."""
    t0 = time.perf_counter()
    from zdpin.control import RunOptions
    from zdpin.errors import ZdpinWarning
    from zdpin.kernels import CompiledTick, TickSettings, run_compiled
    from zdpin.paths import Circle
    from zdpin.robot import load_robot
    from zdpin.solvers import make_solver

    robot = load_robot("planar3")
    q0 = robot.check_q(robot.neutral()) + 0.3
    path = Circle(robot.fk(q0), 0.05, 1.0)
    t1 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        opts = RunOptions(duration=0.003, progress=False)
        run_compiled(robot, path, "edtzd-k", q0=q0, options=opts, joint_update="second-order")
        ct = CompiledTick(robot, make_solver("edtzd-k", tau=opts.period), TickSettings(tau=opts.period, steps=10))
        ct.reset(q0)
        ct.step(q0, path.evaluate(np.zeros(1))[0][0], np.zeros(robot.m))
    t2 = time.perf_counter()
    print(f"zdpin kernels ready: imports {t1 - t0:.2f} s, compile or cache load {t2 - t1:.2f} s")


if __name__ == "__main__":
    main()
