"""Item 5: end to end, ``zdpin paper`` (S1 and S2, every model) in a fresh process."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from zdpin_bench import cases
from zdpin_bench.harness import Bench, median
from zdpin_bench.table import Row

NUMBER = 5
TITLE = "zdpin paper (S1 and S2, every model) wall time, start-up included."


def available() -> str | None:
    """Always available."""
    return None


def run(bench: Bench, quick: bool) -> list[Row]:
    """Wall and CPU time (user + system) of ``zdpin paper --no-progress`` (its default engine), median of repeats."""
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory() as tmp:
        command = [*cases.zdpin_command(), "paper", "--no-progress", "--json", "paper.json"]
        runs = [bench.subprocess_times(command, cwd=tmp) for _ in range(repeats)]
        records = json.loads((Path(tmp) / "paper.json").read_text())
    steps = sum(r["steps"] for r in records)  # what it ran, and on which engine (the default: auto)
    engines = "/".join(sorted({r["engine"] for r in records}))
    wall = median([w for w, _ in runs])
    cpu = median([c for _, c in runs])
    case = f"zdpin paper (S1 + S2, {steps / 1000:.0f}k steps, engine {engines}), wall"
    return [
        Row("5 end to end", case, wall, 5.0, "s", wall / 5.0, "< 5 s", wall < 5.0),
        Row("5 end to end", "zdpin paper, CPU time (user + sys)", cpu, 5.0, "s", cpu / 5.0, "< 5 s", cpu < 5.0),
    ]
