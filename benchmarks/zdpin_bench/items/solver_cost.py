"""Item 1: solver update cost per step vs ``numpy.linalg.pinv`` on the same Jacobian sequence."""

from __future__ import annotations

from zdpin_bench import cases
from zdpin_bench.harness import Bench, log, median, median_ratio, ratio_spread
from zdpin_bench.table import Row

NUMBER = 1
TITLE = "Solver update (estimate + step) per step vs numpy.linalg.pinv on the same J sequence."


def available() -> str | None:
    """Always available."""
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """Every registered solver on planar5 2×5, Panda 3×7 position and Panda 6×7 pose."""
    from zdpin.solvers import solver_names

    steps, repeats = (400, 5) if quick else (2000, 11)
    robot5, path5, q05 = cases.s1()
    pr, pp = cases.panda_circle("position")
    qr, qp = cases.panda_circle("pose")
    rows: list[Row] = []
    for label, robot, path, q0, kappa in (
        ("planar5 2×5", robot5, path5, q05, 0.0),
        ("Panda 3×7", pr, pp, None, 10.0),
        ("Panda pose 6×7", qr, qp, None, 10.0),
    ):
        Js, Jds = cases.jacobian_sequence(robot, path, q0, steps, kappa)
        fns = {"__pinv__": cases.pinv_sequence(bench, Js)}
        fns.update(
            {name: cases.solver_sequence(bench, cases.make_bench_solver(name), Js, Jds) for name in solver_names()}
        )
        times = bench.interleaved(fns, repeats)
        ref = times["__pinv__"]
        for name in solver_names():
            chapter = name in cases.CHAPTER_DISCRETE
            ratio = median_ratio(times[name], ref)
            rows.append(
                Row(
                    "1 solver update",
                    f"{label} {name}",
                    1e6 * median(times[name]),
                    1e6 * median(ref),
                    "µs",
                    ratio,
                    "≤ 0.25× pinv" if chapter else "—",
                    (ratio <= 0.25) if chapter else None,
                    ratio_spread(times[name], ref),
                )
            )
        log(f"  item 1: {label} done ({len(Js)} steps × {repeats} repeats)")
    return rows
