"""Item 7: peak RSS of S1-style runs of 1e4, 1e5, 1e6 steps, full arrays and streaming."""

from __future__ import annotations

import json
import subprocess
from typing import Any

from zdpin_bench.harness import Bench, log
from zdpin_bench.table import Row

NUMBER = 7
TITLE = "Peak RSS (fresh subprocess each) of S1-style runs of growing length, full vs streaming."


def available() -> str | None:
    """Always available."""
    return None


def _start(bench: Bench, steps: int, mode: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        bench.child("rss", str(steps), mode),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=bench.child_env(),
    )


def run(bench: Bench, quick: bool) -> list[Row]:
    """Each run in its own process (children/rss.py), two at a time: memory, not time, is measured."""
    sizes = (10_000, 100_000) if quick else (10_000, 100_000, 1_000_000)
    jobs = [(n, mode) for n in sizes for mode in ("full", "streaming")]
    results: dict[tuple[int, str], dict[str, Any]] = {}
    for i in range(0, len(jobs), 2):
        procs = {job: _start(bench, *job) for job in jobs[i : i + 2]}
        for job, p in procs.items():
            out, err = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"RSS child {job} failed: {err}")
            results[job] = json.loads(out.strip().splitlines()[-1])
        log(f"  item 7: {', '.join(f'{n:g} {m}' for n, m in procs)} done")
    rows = []
    first = sizes[0]
    for mode in ("full", "streaming"):
        base = results[(first, mode)]["peak_kb"] / 1024
        for n in sizes:
            r = results[(n, mode)]
            peak = r["peak_kb"] / 1024
            later = n != first
            flat = mode == "streaming" and later
            rows.append(
                Row(
                    "7 memory",
                    f"S1 {n:.0e} steps, {mode} (run adds {peak - r['before_kb'] / 1024:.0f} MB)",
                    peak,
                    base if later else None,
                    "MB",
                    peak / base if later else None,
                    "≤ 1.10× the 1e4 run" if flat else "—",
                    (peak / base <= 1.10) if flat else None,
                    raw=r,
                )
            )
    return rows
