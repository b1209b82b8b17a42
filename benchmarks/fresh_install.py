"""A fresh install, then its first runs of ``zdpin paper`` per engine: what a new user waits for.

    python benchmarks/fresh_install.py [--engines numba,auto,default] [--repeats 3]

Creates two new virtual environments and runs ``pip install <this tree>`` in each, one with the
wheel's build hook compiling the kernels (``hatch_build.py``, the default) and one with it switched
off (``ZDPIN_PREBUILD_KERNELS=0``), and times both installs. Then, in the environment with the
compiled kernels and with numba's default cache (no ``NUMBA_CACHE_DIR``), it runs ``zdpin paper
--no-progress`` (the chapter's scenarios and the second-order table) with each engine in a new
process: the very first run after the install (the first engine in ``--engines``), then the
repeats, interleaved. A run that compiles shows it: ``numba`` without a compiled cache takes ~20 s.
The same runs of the environment without the hook are the comparison (``numba`` there compiles on
its first run). Wall time and the CPU time (user + system) of paper's two processes. Needs pip's
package index (the installs); nothing else of the machine's environments is touched.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cold_start_engines import CHILD, ROOT, paper, spread
from zdpin_bench.machine import cpu_model


def install(venv: Path, prebuild: bool) -> float:
    """Create ``venv`` and ``pip install`` this tree into it; the wall time of the install [s]."""
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = {**os.environ, "ZDPIN_PREBUILD_KERNELS": "1" if prebuild else "0"}
    env.pop("NUMBA_CACHE_DIR", None)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "-q", str(ROOT)], env=env, capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        raise SystemExit(f"pip install failed: {proc.stderr[-2000:]}")
    return time.perf_counter() - t0


def versions(python: Path) -> str:
    """numba, rerun-sdk and pin of an environment."""
    code = "from importlib.metadata import version as v; print(*(f'{p} {v(p)}' for p in ('numba', 'rerun-sdk', 'pin')))"
    return subprocess.run([str(python), "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def main() -> None:
    """Print the two installs and each engine's runs in both environments."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--engines", default="numba,auto,default")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    engines = args.engines.split(",")
    with tempfile.TemporaryDirectory(prefix="zdpin-fresh-") as tmp:
        script = Path(tmp) / "paper_child.py"
        script.write_text(CHILD, encoding="utf-8")
        envs = {"hook": Path(tmp) / "with-hook", "no hook": Path(tmp) / "without-hook"}
        seconds = {}
        for name, venv in envs.items():
            print(f"installing ({name}) ...", flush=True)
            seconds[name] = install(venv, prebuild=name == "hook")
        runs: dict[tuple[str, str], list[tuple[float, float]]] = {(n, e): [] for n in envs for e in engines}
        for r in range(args.repeats):
            for name, venv in envs.items():
                for engine in engines:
                    wall, cpu = paper(script, engine, None, python=str(venv / "bin" / "python"))
                    runs[name, engine].append((wall, cpu))
                    print(f"  run {r + 1} {name:8s} {engine:8s} {wall:6.2f} s (CPU {cpu:5.2f})", flush=True)
        print(f"\nCPU: {cpu_model()}, {os.cpu_count()} cores; {versions(envs['hook'] / 'bin' / 'python')}")
        for name in envs:
            print(f"pip install . ({name}): {seconds[name]:.1f} s wall")
        print(f"\nzdpin paper [s]: the first run after the install, then median [min-max] of the {args.repeats} runs")
        head = ("first run wall", "first run CPU", "all runs wall", "all runs CPU")
        print(f"{'install':9s}{'engine':9s}" + "".join(f"{h:>22s}" for h in head))
        for name in envs:
            for engine in engines:
                done = runs[name, engine]
                walls, cpus = [w for w, _ in done], [c for _, c in done]
                cols = f"{walls[0]:22.2f}{cpus[0]:22.2f}{spread(walls):>22s}{spread(cpus):>22s}"
                print(f"{name:9s}{engine:9s}" + cols)


if __name__ == "__main__":
    main()
