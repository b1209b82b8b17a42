"""Item 10: the cost of the second-order joint update per step, as a ratio to the Euler step."""

from __future__ import annotations

from zdpin_bench import cases
from zdpin_bench.harness import Bench, median, median_ratio, ratio_spread
from zdpin_bench.table import Row

NUMBER = 10
TITLE = "Second-order joint update vs forward Euler: time per step and max error (S1, Panda circle)."


def available() -> str | None:
    """Needs ``RunOptions(joint_update=...)`` (issue 15)."""
    from zdpin.control import RunOptions

    if "joint_update" not in getattr(RunOptions, "__dataclass_fields__", {}):
        return "RunOptions has no joint_update in this installation"
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """tdtzd-u at the chapter's S1 settings (κ = 0) and on the Panda circle (κ = 10), both updates."""
    duration, repeats = (2.0, 3) if quick else (10.0, 5)
    rows = []
    for label, robot, path, q0, kappa in cases.two_arms("planar5 S1 square κ=0"):
        fns = {
            update: cases.zdpin_run(bench, robot, path, q0, duration, kappa, joint_update=update)
            for update in ("euler", "second-order")
        }
        times = bench.interleaved(fns, repeats)
        err = {k: f.last.max_error for k, f in fns.items()}  # type: ignore[attr-defined]
        rows.append(
            Row(
                "10 second-order",
                f"{label} {duration:g} s: tdtzd-u step, second-order vs Euler update",
                1e6 * median(times["second-order"]),
                1e6 * median(times["euler"]),
                "µs",
                median_ratio(times["second-order"], times["euler"]),
                spread=ratio_spread(times["second-order"], times["euler"]),
            )
        )
        rows.append(
            Row(
                "10 second-order",
                f"{label} {duration:g} s: max error, second-order vs Euler update",
                err["second-order"],
                err["euler"],
                "m",
                err["second-order"] / err["euler"],
            )
        )
    return rows
