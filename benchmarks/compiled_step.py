"""Where a step of the numba engine goes, and what a step costs per solver and joint update.

    python benchmarks/compiled_step.py [--robot panda] [--steps 20000] [--repeats 3]

One process; the Panda on a 0.1 m circle (κ = 10, τ = 1 ms; h = 0.3, a ZeaD model its own h),
streamed (no result arrays, no sinks), the kernels loaded from numba's cache before timing. First
table: CPU per step of ``zdpin.run`` for each solver and joint update (min of the repeats). Second
table (``tdtzd-u``, Euler): the wall time per step inside the blocks of ticks the kernels run in
one call (``CompiledTick._run_block``), inside the block diagnostics, and the rest (the per-block
Python: the path's samples, the buffer's columns, events, summary), median of the repeats.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from typing import Any

from zdpin_bench.machine import cpu_model

from zdpin.control import RunOptions, run
from zdpin.errors import ZdpinError
from zdpin.kernels.engine import CompiledTick
from zdpin.paths import Circle
from zdpin.robot import load_robot

CASES = [("tdtzd-u", "euler"), ("edtzd-k", "euler"), ("tdtzd-k", "euler"), ("edtzd-k", "second-order"),
         ("tdtzd-u", "second-order"), ("zead5-u", "euler")]  # fmt: skip


def main() -> None:
    """Print the two tables."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="panda")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    try:
        robot = load_robot(args.robot)
    except ZdpinError as exc:  # an unknown robot or a URDF that does not load: one line
        raise SystemExit(f"compiled_step.py: {exc}") from None
    path = Circle(robot.fk(robot.q_reference), 0.1, 10.0)

    def options(update: str, steps: int) -> RunOptions:
        return RunOptions(tau=1e-3, duration=steps * 1e-3, kappa=10.0, progress=False, engine="numba",
                          keep_arrays=False, joint_update=update)  # type: ignore[arg-type]  # fmt: skip

    print(f"CPU: {cpu_model()}; {args.robot}, {args.steps} steps, {args.repeats} repeats\n")
    print("| solver | joint update | CPU per step (min) |\n|---|---|---|")
    for solver, update in CASES:
        h = {} if solver.startswith("zead") else {"h": 0.3}  # a ZeaD model's own h (its stable interval)
        run(robot, path, solver, options=options(update, 10), **h)  # load the kernels
        times = []
        for _ in range(args.repeats):
            gc.collect()
            t0 = time.process_time()
            run(robot, path, solver, options=options(update, args.steps), **h)
            times.append(time.process_time() - t0)
        print(f"| `{solver}` | {update} | {min(times) / args.steps * 1e6:.2f} µs |")

    spent: dict[str, float] = {}
    originals = {name: getattr(CompiledTick, name) for name in ("_run_block", "diagnostics")}

    def timed(name: str) -> Any:
        original = originals[name]

        def wrapper(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            out = original(*a, **k)
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t0
            return out

        return wrapper

    for name in originals:
        setattr(CompiledTick, name, timed(name))
    parts: dict[str, list[float]] = {"blocks of ticks (`run_block`)": [], "block diagnostics": [], "the rest": []}
    try:
        for _ in range(args.repeats):
            spent.clear()
            gc.collect()
            gc.disable()
            t0 = time.perf_counter()
            run(robot, path, "tdtzd-u", options=options("euler", args.steps), h=0.3)
            total = time.perf_counter() - t0
            gc.enable()
            blocks, diagnostics = spent.get("_run_block", 0.0), spent.get("diagnostics", 0.0)
            for key, value in zip(parts, (blocks, diagnostics, total - blocks - diagnostics), strict=True):
                parts[key].append(value / args.steps * 1e6)
    finally:
        for name, original in originals.items():
            setattr(CompiledTick, name, original)
    print("\n| `tdtzd-u`, Euler: a step's part | wall per step, median [min–max] |\n|---|---|")
    for key, values in parts.items():
        print(f"| {key} | {statistics.median(values):.2f} µs [{min(values):.2f}–{max(values):.2f}] |")


if __name__ == "__main__":
    main()
