"""Per-tick cost of the loop: this tree's run() (a loop over Controller) against another tree's.

Usage: python benchmarks/controller_tick.py OLD_TREE [ROUNDS]

Interleaved: each round runs one child process per tree and case (alternating which tree goes first);
the table gives medians of the per-step wall times (µs/step) over the rounds, and the median of the
per-round ratios. The child measures run() on a streamed run (no result
arrays, no progress bar, no sinks), so what is compared is the loop itself.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import sys, time, warnings
warnings.simplefilter("ignore")
from zdpin.control import RunOptions, run
from zdpin.paths import Circle
from zdpin.robot import load_robot
robot_name, solver, steps, update = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
robot = load_robot(robot_name)
path = Circle(robot.fk(robot.q_reference), 0.05, 10.0)
kw = {} if update == "euler" else {"joint_update": update}
opts = RunOptions(tau=1e-3, duration=steps * 1e-3, kappa=10.0, keep_arrays=False, progress=False, **kw)
run(robot, path, solver, options=opts)  # warm-up
t0 = time.perf_counter()
run(robot, path, solver, options=opts)
print(1e6 * (time.perf_counter() - t0) / (steps + 1))
"""

CASES = [("planar5", "tdtzd-u"), ("panda", "tdtzd-u"), ("panda", "edtzd-k"), ("panda", "pinv")]


def _time(tree: Path, robot: str, solver: str, steps: int, update: str = "euler") -> float:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, robot, solver, str(steps), update], env=env, capture_output=True, text=True
    )
    if out.returncode:
        raise RuntimeError(out.stderr)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    old = Path(sys.argv[1]).resolve()
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    new = Path(__file__).resolve().parents[1]
    steps = 20_000
    times: dict[tuple[str, str, str], list[float]] = {}
    for r in range(rounds):
        for robot, solver in CASES:
            order = (("old", old), ("new", new)) if r % 2 == 0 else (("new", new), ("old", old))
            for label, tree in order:  # alternating which goes first cancels a slow drift of the load
                times.setdefault((robot, solver, label), []).append(_time(tree, robot, solver, steps))
            times.setdefault((robot, solver, "second-order"), []).append(
                _time(new, robot, solver, steps, "second-order")
            )
    print(
        "| arm | solver | old loop [µs/step] | Controller loop [µs/step] | ratio (median of paired rounds) "
        "| second-order [µs/step] | ratio to Euler |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for robot, solver in CASES:
        o = statistics.median(times[(robot, solver, "old")])
        n = statistics.median(times[(robot, solver, "new")])
        s = statistics.median(times[(robot, solver, "second-order")])
        pairs = zip(times[(robot, solver, "new")], times[(robot, solver, "old")], strict=True)
        paired = statistics.median(a / b for a, b in pairs)
        print(f"| {robot} | {solver} | {o:.1f} | {n:.1f} | {paired:.3f} | {s:.1f} | {s / n:.2f} |")


if __name__ == "__main__":
    main()
