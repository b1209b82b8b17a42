"""When the numba engine pays for itself: ``zdpin run`` in new processes, both engines, runs of several lengths.

    python benchmarks/engine_break_even.py [--robots panda,planar5] [--durations 5,20,60,120] [--repeats 3]

A new process that runs the numba engine first imports numba and loads the kernels' machine code
from numba's cache (nothing is compiled: run ``python -m zdpin.kernels`` or install with
``pip install .`` first); the numpy engine pays neither. Each repeat runs ``zdpin run --robot R
--duration D --engine E --no-progress`` (τ = 1 ms, tdtzd-u; the Panda on a 0.1 m circle, planar5 on
its default square) in a new process for every
robot, duration and engine, interleaved (so a busy machine slows all alike), and reports the wall
and CPU time (user + system) of the process, median [min-max]. A line fitted through each engine's
medians (time = start + per step × steps) gives the per-process start, the cost per step and the
run length beyond which numba's process is the shorter one.

The same process's start is then taken apart: importing numba, the first kernel loaded from the
cache (numba's own setup comes with it), the other entry points.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from zdpin_bench.machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent
#: The path options of each robot (a robot not named here runs its default path).
PATHS = {"panda": ["--path", "circle", "--radius", "0.1"]}

#: The pieces of the numba engine's start in a new process, printed as JSON.
PARTS = """
import json, time
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
from zdpin.kernels import warmup
fns, sig = warmup.entry_points(), warmup.signatures()
order = ["block_diagnostics", "tick", "tick_at", "correct", "advance"]
times = []
for name in order:
    t = time.perf_counter()
    fns[name].compile(sig[name])
    times.append(time.perf_counter() - t)
misses = sum(sum(fn.stats.cache_misses.values()) for fn in fns.values())
print(json.dumps({"import numba": t1 - t0, "first kernel": times[0], "the others": sum(times[1:]), "misses": misses}))
"""


def child_env() -> dict[str, str]:
    """This source tree first on the path; numba's cache where this tree keeps it."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return env


def cli_process(args: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU time [s] (user + system, all threads) of ``zdpin ARGS --no-progress`` in a new process."""
    code = f"import sys; from zdpin.cli import main; sys.exit(main({[*args, '--no-progress']!r}))"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", code]
    proc = subprocess.run(cmd, env=env or child_env(), capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"zdpin {' '.join(args)} failed: {proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run_once(robot: str, duration: float, engine: str) -> tuple[float, float]:
    """Wall and CPU time [s] of one ``zdpin run`` in a new process."""
    path = PATHS.get(robot, [])
    return cli_process(["run", "--robot", robot, *path, "--duration", f"{duration:g}", "--engine", engine])


def table_head(title: str, columns: list[str]) -> None:
    """Print a table's title, the machine it ran on and its Markdown header."""
    print(f"\n{title}")
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; python {sys.version.split()[0]}\n")
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))


def spread(values: list[float]) -> str:
    """``median [min-max]``."""
    return f"{statistics.median(values):.3f} [{min(values):.3f}-{max(values):.3f}]"


def fit(steps: list[int], times: list[float]) -> tuple[float, float]:
    """Least-squares ``time = start + per_step × steps``: (start [s], per step [s])."""
    slope, start = np.polyfit(np.asarray(steps, dtype=float), np.asarray(times), 1)
    return float(start), float(slope)


def main() -> None:
    """Print the table of both engines' processes, the fitted lines and the start's parts."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--robots", default="panda,planar5")
    p.add_argument("--durations", default="5,20,60,120")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    robots, durations = args.robots.split(","), [float(d) for d in args.durations.split(",")]
    engines = ("numpy", "numba")
    for robot in robots:  # a first process of each: the kernels found in the cache, the meshes converted
        for engine in engines:
            run_once(robot, 1.0, engine)
    got: dict[tuple[str, float, str], list[tuple[float, float]]] = {}
    for r in range(args.repeats):
        for robot in robots:
            for duration in durations:
                for engine in engines:
                    got.setdefault((robot, duration, engine), []).append(run_once(robot, duration, engine))
        print(f"  repeat {r + 1} of {args.repeats} done", flush=True)
    table_head(f"`zdpin run` in a new process [s], median [min-max] of {args.repeats}",
               ["robot", "run", "engine", "wall", "CPU"])  # fmt: skip
    for robot in robots:
        for duration in durations:
            for engine in engines:
                wall = [w for w, _ in got[(robot, duration, engine)]]
                cpu = [c for _, c in got[(robot, duration, engine)]]
                print(f"| {robot} | {duration:g} s | {engine} | {spread(wall)} | {spread(cpu)} |")
    print("\n| robot | measure | engine | process start | per step | numba's process shorter beyond |")
    print("|---|---|---|---|---|---|")
    for robot in robots:
        steps = [round(d / 1e-3) for d in durations]
        for k, measure in enumerate(("wall", "CPU")):
            lines = {
                e: fit(steps, [statistics.median(v[k] for v in got[(robot, d, e)]) for d in durations]) for e in engines
            }
            (a0, b0), (a1, b1) = lines["numpy"], lines["numba"]
            beyond = (a1 - a0) / (b0 - b1) if b0 > b1 else float("inf")
            for e in engines:
                a, b = lines[e]
                tail = f"{beyond:,.0f} steps ({beyond * 1e-3:.0f} s at τ = 1 ms)" if e == "numba" else ""
                print(f"| {robot} | {measure} | {e} | {a:.3f} s | {1e6 * b:.2f} µs | {tail} |")
    parts: list[dict[str, float]] = []
    for _ in range(args.repeats):
        out = subprocess.run(
            [sys.executable, "-c", PARTS], env=child_env(), capture_output=True, text=True, check=True
        ).stdout
        parts.append(json.loads(out.strip().splitlines()[-1]))
    if any(p["misses"] for p in parts):
        print("\n(the parts' process compiled the kernels: the cache is not filled, so these are not loads)")
    print("\nThe numba engine's start in a new process (wall [s], median [min-max]):")
    for key in ("import numba", "first kernel", "the others"):
        print(f"  {key:13s} {spread([p[key] for p in parts])}")


if __name__ == "__main__":
    main()
