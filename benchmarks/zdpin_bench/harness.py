"""How figures are measured: one clock, interleaved repeats, medians, spread, subprocesses.

These machines are shared and noisy, so every figure is a ratio of two things measured in the same
run, interleaved (A B A B …, the order rotating between repeats), each the median over the repeats;
a ratio is the median of the per-repeat ratios. In-process timings use the :class:`Bench`'s clock:
the CPU time of the process (``time.process_time``: all its threads, so Rerun's encoder threads
count, while time spent descheduled by other processes does not) or wall time
(``time.perf_counter``). The garbage collector is off inside timed code (as in ``timeit``).
"""

from __future__ import annotations

import gc
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CLOCKS: dict[str, tuple[Callable[[], float], str]] = {
    "cpu": (time.process_time, "process CPU time (all threads)"),
    "wall": (time.perf_counter, "wall (perf_counter)"),
}


@contextmanager
def no_gc() -> Iterator[None]:
    """Collect, then keep the garbage collector off for the block."""
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def median(values: Sequence[float]) -> float:
    """The median of the repeats."""
    return statistics.median(values)


def median_ratio(a: Sequence[float], b: Sequence[float]) -> float:
    """Median of the per-repeat ratios a_i / b_i (a and b measured side by side)."""
    return statistics.median(x / y for x, y in zip(a, b, strict=True))


def spread(values: Sequence[float]) -> float:
    """Half the range of the values over their median: the ± of a figure."""
    m = statistics.median(values)
    return (max(values) - min(values)) / (2 * m) if m else float("nan")


def ratio_spread(a: Sequence[float], b: Sequence[float]) -> float:
    """The spread of the per-repeat ratios a_i / b_i."""
    return spread([x / y for x, y in zip(a, b, strict=True)])


@dataclass(frozen=True)
class Bench:
    """The measuring context handed to every item: its clock and the child-process environment.

    Attributes:
        clock: ``"cpu"`` or ``"wall"``, the clock of in-process timings.
    """

    clock: str = "cpu"

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {sorted(CLOCKS)}, got {self.clock!r}")

    @property
    def now(self) -> Callable[[], float]:
        """The clock function [s]."""
        return CLOCKS[self.clock][0]

    @property
    def clock_name(self) -> str:
        """What the clock measures, for the machine line."""
        return CLOCKS[self.clock][1]

    @property
    def is_cpu(self) -> bool:
        """Whether in-process timings are CPU time."""
        return self.clock == "cpu"

    def timed(self, fn: Callable[[], Any]) -> float:
        """Time of one call of ``fn`` on the clock [s], garbage collector off."""
        now = self.now
        with no_gc():
            t0 = now()
            fn()
            return now() - t0

    @staticmethod
    def interleaved(fns: Mapping[str, Callable[[], float]], repeats: int) -> dict[str, list[float]]:
        """Call every function once per repeat, in rotating order; each returns its own measure."""
        out: dict[str, list[float]] = {k: [] for k in fns}
        names = list(fns)
        for rep in range(repeats):
            order = names[rep % len(names) :] + names[: rep % len(names)]
            for name in order:
                out[name].append(fns[name]())
        return out

    @staticmethod
    def child_env() -> dict[str, str]:
        """The environment of child processes: they import the same zdpin as this process."""
        import zdpin

        root = str(Path(zdpin.__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        return env

    def subprocess_times(self, cmd: Sequence[str], cwd: str | None = None) -> tuple[float, float]:
        """Wall time and CPU time (user + system, all threads) of a command run to its end [s]."""
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            cmd, cwd=cwd, env=self.child_env(), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    def child(self, script: str, *args: str) -> list[str]:
        """The command line running ``children/<script>.py`` with this Python."""
        return [sys.executable, str(Path(__file__).with_name("children") / f"{script}.py"), *args]


def log(msg: str) -> None:
    """Progress on stderr (the table goes to stdout)."""
    print(msg, file=sys.stderr, flush=True)
