"""Cold start of ``zdpin paper`` per engine: a fresh install's first run and its second, side by side.

    python benchmarks/cold_start_engines.py [--engines default,auto,numba] [--repeats 3]

Each repeat gives every engine a new empty numba cache (``NUMBA_CACHE_DIR`` set to a new
directory: a fresh install) and runs ``zdpin paper --no-progress`` (the chapter's scenarios and
the second-order table, no outputs) twice in new processes: the *first* run (compilation
included where the engine compiles) and the *second* (on the cache the first left), with
``--engine`` (``default``: none given, i.e. numpy). With ``auto`` the first run starts the background
compilation; the script waits for it to end before the second run and reports how long after the
first run's end it finished. Wall times in seconds, and the CPU time (user + system) of paper's two
processes (not of the detached background compilation): median [min-max] over the repeats; the
repeats are interleaved (default, auto, numba, default, ...), so a busy machine slows all alike.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from zdpin_bench.machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent

#: The child: ``zdpin paper --no-progress`` with the engine of ``ZDPIN_BENCH_ENGINE`` ("default": none given).
CHILD = """
import os, sys
from zdpin.cli import main
engine = os.environ["ZDPIN_BENCH_ENGINE"]
if __name__ == "__main__":
    sys.exit(main(["paper", "--no-progress", *(["--engine", engine] if engine != "default" else [])]))
"""


def paper(script: Path, engine: str, cache: str | None, python: str | None = None) -> tuple[float, float]:
    """Wall and CPU time [s] of one ``zdpin paper`` in a new process with numba's cache at ``cache``.

    ``python``: another interpreter, whose installed zdpin (and numba cache) is used, with ``cache``
    None; by default this interpreter with this source tree.
    """
    env = {**os.environ, "ZDPIN_BENCH_ENGINE": engine}
    env.pop("NUMBA_CACHE_DIR", None)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    if python is None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [python or sys.executable, str(script)], env=env, cwd=script.parent, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # paper and its waited-for pool process
    if proc.returncode not in (0, 3):
        raise SystemExit(f"zdpin paper failed with engine {engine}: {proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def wait_for_background(cache: str, timeout: float = 600.0) -> float:
    """Seconds until the background compilation for ``cache`` has taken and released its lock."""
    from zdpin.kernels import warmup

    before = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = cache  # the lock's key names the cache
    try:
        lock = warmup.lock_path()
        t0 = time.perf_counter()
        while not lock.exists() or warmup.filling():
            if time.perf_counter() - t0 > timeout:
                raise SystemExit(f"the background compilation did not end within {timeout:g} s")
            time.sleep(0.1)
        waited = time.perf_counter() - t0
        failure = warmup.last_failure()
        if failure:
            raise SystemExit(f"the background compilation failed: {failure}")
        lock.unlink()
        return waited
    finally:
        if before is None:
            del os.environ["NUMBA_CACHE_DIR"]
        else:
            os.environ["NUMBA_CACHE_DIR"] = before


def spread(values: list[float]) -> str:
    """``median [min-max]``."""
    return f"{statistics.median(values):6.2f} [{min(values):5.2f}-{max(values):5.2f}]"


def main() -> None:
    """Print each engine's first and second run of ``zdpin paper`` on a fresh cache."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--engines", default="default,auto,numba")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    sys.path.insert(0, str(ROOT))
    engines = args.engines.split(",")
    first: dict[str, list[tuple[float, float]]] = {e: [] for e in engines}
    second: dict[str, list[tuple[float, float]]] = {e: [] for e in engines}
    background: list[float] = []
    with tempfile.TemporaryDirectory(prefix="zdpin-cold-") as tmp:
        script = Path(tmp) / "paper_child.py"
        script.write_text(CHILD, encoding="utf-8")
        for r in range(args.repeats):
            for engine in engines:
                cache = str(Path(tmp) / f"cache-{engine}-{r}")
                os.mkdir(cache)
                first[engine].append(paper(script, engine, cache))
                if engine == "auto":
                    background.append(wait_for_background(cache))
                second[engine].append(paper(script, engine, cache))
                (a, ca), (b, cb) = first[engine][-1], second[engine][-1]
                line = f"first {a:6.2f} s (CPU {ca:5.2f})  second {b:6.2f} s (CPU {cb:5.2f})"
                print(f"  repeat {r + 1} {engine:8s} {line}", flush=True)
    print(f"\nzdpin paper [s], median [min-max] of {args.repeats}; CPU: {cpu_model()}, {os.cpu_count()} cores")
    head = ("first run wall", "first run CPU", "second run wall", "second run CPU")
    print(f"{'engine':9s}" + "".join(f"{h:>22s}" for h in head))
    for engine in engines:
        cols = [[w for w, _ in first[engine]], [c for _, c in first[engine]]]
        cols += [[w for w, _ in second[engine]], [c for _, c in second[engine]]]
        print(f"{engine:9s}" + "".join(f"{spread(c):>22s}" for c in cols))
    if background:
        print(f"auto: the background compilation ended {spread(background)} s after the first run's end")


if __name__ == "__main__":
    main()
