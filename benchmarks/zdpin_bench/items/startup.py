"""Item 8: start-up of ``import zdpin`` and ``zdpin --help``; heavy modules imported only where used."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable

from zdpin_bench import cases
from zdpin_bench.harness import Bench, median, median_ratio, ratio_spread
from zdpin_bench.table import Row

NUMBER = 8
TITLE = "Start-up times in fresh processes, and which heavy modules each entry point loads."


def available() -> str | None:
    """Always available."""
    return None


def _heavy(bench: Bench, what: str) -> str:
    p = subprocess.run(
        bench.child("heavy", what, ",".join(cases.HEAVY)),
        capture_output=True,
        text=True,
        check=True,
        env=bench.child_env(),
    )
    return p.stderr.strip().splitlines()[-1]


def run(bench: Bench, quick: bool) -> list[Row]:
    """Wall (and CPU) time of four commands, interleaved; the heavy modules of three entry points."""
    repeats = 5 if quick else 11
    py = sys.executable
    cmds = {
        "python": [py, "-c", "pass"],
        "import": [py, "-c", "import zdpin"],
        "help": [*cases.zdpin_command(), "--help"],
        "control": [py, "-c", "from zdpin.control import run"],
    }
    cpu: dict[str, list[float]] = {k: [] for k in cmds}

    def timer(name: str) -> Callable[[], float]:
        def go() -> float:
            w, c = bench.subprocess_times(cmds[name])
            cpu[name].append(c)
            return w

        return go

    wall = bench.interleaved({k: timer(k) for k in cmds}, repeats)
    med = {k: median(v) for k, v in wall.items()}
    cmed = {k: median(v) for k, v in cpu.items()}
    heavy = {w: _heavy(bench, w) for w in ("import", "help", "run")}
    return [
        Row(
            "8 start-up",
            "import zdpin, wall (vs python -c pass)",
            med["import"],
            med["python"],
            "s",
            median_ratio(wall["import"], wall["python"]),
            spread=ratio_spread(wall["import"], wall["python"]),
        ),
        Row("8 start-up", "zdpin --help, wall", med["help"], 0.3, "s", med["help"] / 0.3, "< 0.3 s", med["help"] < 0.3),
        Row(
            "8 start-up",
            "zdpin --help, CPU time (user + sys)",
            cmed["help"],
            0.3,
            "s",
            cmed["help"] / 0.3,
            "< 0.3 s",
            cmed["help"] < 0.3,
        ),
        Row(
            "8 start-up",
            "from zdpin.control import run (numpy, Pinocchio), wall",
            med["control"],
            med["python"],
            "s",
            median_ratio(wall["control"], wall["python"]),
            spread=ratio_spread(wall["control"], wall["python"]),
        ),
        Row(
            "8 start-up",
            "heavy modules loaded by import zdpin / zdpin --help / a run without recording",
            " / ".join(heavy[w] for w in ("import", "help", "run")),
            None,
            "",
            None,
            f"none of {', '.join(cases.HEAVY)}",
            all(v == "none" for v in heavy.values()),
        ),
    ]
