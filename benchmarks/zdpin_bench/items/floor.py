"""Item 2: the whole zdpin step vs the Pinocchio floor (FK + frame Jacobian + integrate)."""

from __future__ import annotations

from zdpin_bench import cases
from zdpin_bench.harness import Bench
from zdpin_bench.table import Row, ratio_row

NUMBER = 2
TITLE = "The whole zdpin step vs the Pinocchio floor on planar5 (S1) and the Panda (circle)."


def available() -> str | None:
    """Always available."""
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """The zdpin step, the floor and the bare Python MVN loop, interleaved."""
    duration, repeats = (2.0, 3) if quick else (10.0, 9)
    steps = round(duration / cases.TAU)
    rows = []
    for label, robot, path, q0, kappa in cases.two_arms():
        times = bench.interleaved(
            {
                "zdpin": cases.zdpin_run(bench, robot, path, q0, duration, kappa),
                "floor": cases.floor(bench, robot, q0, steps),
                "bare": cases.bare_loop(bench, robot, path, q0, steps, kappa),
            },
            repeats,
        )
        case = f"{label}: zdpin step (tdtzd-u) vs FK + J + integrate"
        rows.append(ratio_row("2 floor", case, times["zdpin"], times["floor"], "≤ 8× floor", 8.0))
        case = f"{label}: bare Python MVN loop (no checks, buffers, diagnostics)"
        rows.append(ratio_row("2 floor", case, times["bare"], times["floor"]))
    return rows
