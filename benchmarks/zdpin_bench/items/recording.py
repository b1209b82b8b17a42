"""Item 3: recording overhead, S1 with an ``.rrd`` recording vs without."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from zdpin_bench.harness import Bench, median, no_gc
from zdpin_bench.table import Row, ratio_row

NUMBER = 3
TITLE = "S1 (every model) with a Rerun .rrd recording vs without (CPU: Rerun's threads too)."


def available() -> str | None:
    """Needs rerun-sdk (a dependency of zdpin)."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return "rerun-sdk not installed"
    return None


def _close(rec: Any) -> None:
    import zdpin.recording as recording

    closer = getattr(recording, "close_recording", None)
    if closer is not None:
        closer(rec)
    else:  # a recording package without close_recording: finish the stream ourselves
        rec.flush()
        rec.disconnect()


def run(bench: Bench, quick: bool) -> list[Row]:
    """The recorded and the plain S1 runs, interleaved; CPU (or the bench clock) and wall."""
    from zdpin.recording import Recorder, open_recording
    from zdpin.scenarios import run_scenario

    solvers = ["tdtzd-u"] if quick else None
    repeats = 3 if quick else 5
    tmp = Path(tempfile.mkdtemp(prefix="zdpin-bench-"))
    sizes: list[int] = []
    wall: dict[str, list[float]] = {"plain": [], "recorded": []}
    now = bench.now

    def plain() -> float:
        with no_gc():
            w0, t0 = time.perf_counter(), now()
            run_scenario("S1", solvers=solvers)
            wall["plain"].append(time.perf_counter() - w0)
            return now() - t0

    def recorded() -> float:
        path = tmp / f"S1_{len(sizes)}.rrd"
        with no_gc():
            w0, t0 = time.perf_counter(), now()
            rec = open_recording(recording_name="bench S1", save=str(path))
            try:
                run_scenario(
                    "S1",
                    solvers=solvers,
                    sinks=lambda spec: [Recorder(rec, prefix=f"{spec.solver}_tau{spec.tau:g}")],
                )
            finally:
                _close(rec)
            wall["recorded"].append(time.perf_counter() - w0)
            elapsed = now() - t0
        sizes.append(path.stat().st_size)
        path.unlink()
        return elapsed

    times = bench.interleaved({"plain": plain, "recorded": recorded}, repeats)
    tmp.rmdir()
    case = "S1 " + ("tdtzd-u, 20k steps" if quick else "4 models, 80k steps")
    mb = median(sizes) / 1e6
    clock = "CPU" if bench.is_cpu else "wall"
    with_rrd = f"{case} with .rrd ({mb:.1f} MB) vs without, {clock} time"
    return [
        ratio_row("3 recording", with_rrd, times["recorded"], times["plain"], "≤ 1.3×", 1.3, unit="s", scale=1.0),
        ratio_row(
            "3 recording",
            f"{case} with .rrd vs without, wall time",
            wall["recorded"],
            wall["plain"],
            "≤ 1.3×",
            1.3,
            unit="s",
            scale=1.0,
        ),
    ]
