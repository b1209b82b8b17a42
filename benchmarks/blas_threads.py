"""What an OpenBLAS thread pool costs the command line: ``zdpin`` in new processes, by OPENBLAS_NUM_THREADS.

Each command runs with ``OPENBLAS_NUM_THREADS=1`` (what the CLI sets unless told otherwise) and
with OpenBLAS's own default, one thread per core (the variable set to the core count), interleaved.

    python benchmarks/blas_threads.py [--repeats 5]

Each OpenBLAS library a process loads (numpy's; SciPy's when numba loads its kernels) starts a thread
per further core, which spins for about 80 ms of CPU before it sleeps. zdpin's matrices never reach
the sizes at which OpenBLAS would use those threads. Prints wall and CPU time (user + system, all
threads) of each command, median [min-max], and the medians' ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

from engine_break_even import child_env, cli_process, spread, table_head


def commands(folder: Path) -> dict[str, list[str]]:
    """The commands timed: a short run of each engine (one recorded) and the chapter's scenarios."""
    panda = ["--robot", "panda", "--path", "circle", "--radius", "0.1", "--duration", "10"]
    return {
        "zdpin --help": ["--help"],
        "run, numpy, 10 s, not recorded": ["run", *panda, "--engine", "numpy", "--headless"],
        "run, numba, 10 s, recorded": ["run", *panda, "--engine", "numba", "--save", str(folder / "run.rrd")],
        "paper, numpy": ["paper"],
    }


def main() -> None:
    """Print the table: each command under both settings."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    settings = {"1 (the CLI's)": "1", f"{os.cpu_count()} (OpenBLAS's default)": str(os.cpu_count())}
    with tempfile.TemporaryDirectory() as tmp:
        cmds = commands(Path(tmp))
        for argv in cmds.values():  # a first process of each: kernels found in the cache, meshes converted
            cli_process(argv)
        got: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for r in range(args.repeats):
            for name, argv in cmds.items():
                for label, value in settings.items():
                    env = {**child_env(), "OPENBLAS_NUM_THREADS": value}
                    got.setdefault((name, label), []).append(cli_process(argv, env))
            print(f"  repeat {r + 1} of {args.repeats} done", flush=True)
    table_head(
        f"`zdpin` in a new process [s], median [min-max] of {args.repeats}, by OPENBLAS_NUM_THREADS",
        ["command", "OPENBLAS_NUM_THREADS", "wall", "CPU", "wall / CPU vs 1"],
    )
    for name in cmds:
        base = [statistics.median(v[k] for v in got[(name, "1 (the CLI's)")]) for k in (0, 1)]
        for label in settings:
            wall = [w for w, _ in got[(name, label)]]
            cpu = [c for _, c in got[(name, label)]]
            ratio = f"{statistics.median(wall) / base[0]:.3f}× / {statistics.median(cpu) / base[1]:.3f}×"
            print(f"| {name} | {label} | {spread(wall)} | {spread(cpu)} | {ratio} |")


if __name__ == "__main__":
    main()
