"""Item 6: scaling with the number of joints, planar chains of 3, 7, 15 and 30 links."""

from __future__ import annotations

import tempfile
from pathlib import Path

from zdpin_bench import cases
from zdpin_bench.harness import Bench, median, median_ratio, ratio_spread
from zdpin_bench.table import Row

NUMBER = 6
TITLE = "Time per step vs number of joints: zdpin run and a plain pinv loop; solver update vs pinv."


def available() -> str | None:
    """Always available."""
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """Per chain: zdpin's step vs the pinv loop's, and the tdtzd-u update vs pinv."""
    from zdpin.paths import Circle
    from zdpin.solvers import make_solver

    duration, repeats = (1.0, 3) if quick else (5.0, 5)
    steps = round(duration / cases.TAU)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (3, 7, 15, 30):
            robot = cases.planar_chain(n, Path(tmp))
            q0 = robot.q_reference
            path = Circle(robot.fk(q0), 0.1, 10.0)
            Js, _ = cases.jacobian_sequence(robot, path, q0, min(steps, 2000), 10.0)
            times = bench.interleaved(
                {
                    "zdpin": cases.zdpin_run(bench, robot, path, q0, duration, 10.0),
                    "loop": cases.pinv_loop(bench, robot, path, q0, steps, 10.0),
                    "upd": cases.solver_sequence(bench, make_solver("tdtzd-u", tau=cases.TAU, h=0.3), Js, None),
                    "pinv": cases.pinv_sequence(bench, Js),
                },
                repeats,
            )
            med = {k: 1e6 * median(v) for k, v in times.items()}
            rows.append(
                Row(
                    "6 scaling",
                    f"planar{n} (2×{n}): zdpin step vs pinv-loop step",
                    med["zdpin"],
                    med["loop"],
                    "µs",
                    median_ratio(times["zdpin"], times["loop"]),
                    spread=ratio_spread(times["zdpin"], times["loop"]),
                )
            )
            rows.append(
                Row(
                    "6 scaling",
                    f"planar{n} (2×{n}): tdtzd-u update vs pinv",
                    med["upd"],
                    med["pinv"],
                    "µs",
                    median_ratio(times["upd"], times["pinv"]),
                    spread=ratio_spread(times["upd"], times["pinv"]),
                )
            )
    return rows
