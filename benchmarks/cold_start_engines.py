"""Cold start of ``zdpin paper`` per engine: a new process, an empty numba cache, wall time.

    python benchmarks/cold_start_engines.py [--engines numpy,auto,numba] [--warm]

Each measurement runs ``zdpin paper`` (the chapter's scenarios, outputs to a temporary folder) in a
new Python process with ``NUMBA_CACHE_DIR`` set to a new empty directory (a fresh install's first
run), with the scenarios' ``RunOptions`` given the engine (``zdpin paper`` itself uses the default
engine). ``--warm`` also runs each engine a second time on the now-filled cache; ``--filled``
runs ``auto`` once more after ``python -m zdpin.kernels`` filled an empty cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

CHILD = """
import functools, sys
import zdpin.scenarios as sc
from zdpin.control import RunOptions
engine = sys.argv[1]
if engine != "default":
    sc.RunOptions = functools.partial(RunOptions, engine=engine)
from zdpin.cli import main
sys.exit(main(["paper", "--no-progress"]))
"""


def once(engine: str, cache: str) -> float:
    """Wall time [s] of one ``zdpin paper`` in a new process with numba's cache at ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, engine], env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 3):
        raise SystemExit(f"zdpin paper failed with engine {engine}: {proc.stderr[-2000:]}")
    return wall


def main() -> None:
    """Print the wall time of each engine's first (and with --warm, second) run."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--engines", default="default,auto,numba")
    p.add_argument("--warm", action="store_true")
    p.add_argument("--filled", action="store_true")
    args = p.parse_args()
    if args.filled:
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            subprocess.run([sys.executable, "-m", "zdpin.kernels"], env=env, check=True, capture_output=True)
            print(f"auto     after python -m zdpin.kernels:    {once('auto', cache):6.2f} s", flush=True)
    for engine in args.engines.split(","):
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
            first = once(engine, cache)
            line = f"{engine:8s} first run (empty numba cache): {first:6.2f} s"
            if args.warm:
                line += f"   second run: {once(engine, cache):6.2f} s"
            print(line, flush=True)


if __name__ == "__main__":
    main()
