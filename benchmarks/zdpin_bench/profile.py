"""``--profile``: a cProfile summary of one zdpin run (where a step's time goes)."""

from __future__ import annotations

import cProfile
import io
import pstats

from zdpin_bench import cases


def profile(top: int = 18) -> str:
    """A cProfile of one zdpin run (Panda circle, tdtzd-u, κ = 10, 10 s), sorted by own time."""
    from zdpin.control import run

    robot, path = cases.panda_circle()
    opts = cases.options(10.0, 10.0)
    run(robot, path, "tdtzd-u", options=opts, h=0.3)  # warm up
    prof = cProfile.Profile()
    prof.enable()
    res = run(robot, path, "tdtzd-u", options=opts, h=0.3)
    prof.disable()
    out = io.StringIO()
    out.write(f"profile: Panda circle, {res.steps_done} steps (cProfile adds its own cost per call)\n")
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()
