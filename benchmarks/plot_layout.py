"""What the plots' entity layout costs a recording: one ``P/series`` entity against an entity per plot.

The recorder writes a run's plots as one entity with a component each. The layout it replaced, an
entity per plot (``P/error/eps``, ``P/joints/q``, ..., each with ``Scalars``), is emulated here by
sending each component to an entity of its own. Both record the same 60 s Panda run (numba engine,
no blueprint: the blueprint's own cost is not part of this), in pairs, the order alternating, in one
process; CPU time of all threads.

    python benchmarks/plot_layout.py [--pairs 10] [--duration 60]

Prints the CPU of each layout (median [min-max]), the paired ratio and the bytes per step of each file.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from engine_break_even import spread, table_head
from zdpin_bench import cases

from zdpin.control import run
from zdpin.recording import Recorder, close_recording, open_recording
from zdpin.recording._columns import scalars
from zdpin.recording._common import PLOTS, SERIES, series_component


class EntityPerPlot(Recorder):
    """The recorder with the earlier layout: each plot's component sent to an entity of its own."""

    def _send(self) -> None:
        rec, prefix = self.recording, self._P
        send = rec.send_columns
        names = {series_component(name): name for name in PLOTS}

        def per_plot(entity: str, indexes: Any, columns: Any) -> None:
            if entity != f"{prefix}/{SERIES}":
                send(entity, indexes=indexes, columns=columns)
                return
            data = self._batch[0] if self._batch is not None else {}
            for column in columns:
                name = names[column.component_descriptor().component]
                send(f"{prefix}/{name}", indexes=indexes, columns=[scalars(data[name])])

        rec.send_columns = per_plot  # type: ignore[method-assign]
        try:
            super()._send()
        finally:
            del rec.send_columns


def recorded(recorder: type[Recorder], duration: float, path: Path) -> tuple[float, float]:
    """CPU [s] of one recorded Panda run and the file's bytes per step."""
    robot, circle = cases.panda_circle()
    options = cases.options(duration, 10.0, engine="numba")
    gc.collect()
    gc.disable()
    t0 = time.process_time()
    rec = open_recording(save=path)
    result = run(robot, circle, "tdtzd-u", q0=robot.q_reference, options=options, h=0.3,
                 sinks=[recorder(rec, prefix="run", blueprint=False)])  # fmt: skip
    close_recording(rec)
    cpu = time.process_time() - t0
    gc.enable()
    return cpu, os.path.getsize(path) / (result.steps + 1)


def main() -> None:
    """Print the table."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--pairs", type=int, default=10)
    p.add_argument("--duration", type=float, default=60.0, help="[s] of the run, at τ = 1 ms")
    args = p.parse_args()
    layouts = {"one entity, P/series (the recorder)": Recorder, "an entity per plot (earlier)": EntityPerPlot}
    cpu: dict[str, list[float]] = {name: [] for name in layouts}
    size: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for cls in layouts.values():  # kernels, meshes and the robot read once before timing
            recorded(cls, 0.5, Path(tmp) / "warm.rrd")
        for k in range(args.pairs):
            order = list(layouts) if k % 2 == 0 else list(layouts)[::-1]
            for name in order:
                cpu[name].append(recorded(layouts[name], args.duration, Path(tmp) / "run.rrd")[0])
            print(f"  pair {k + 1} of {args.pairs} done", flush=True)
        for name, cls in layouts.items():
            size[name] = recorded(cls, args.duration, Path(tmp) / "size.rrd")[1]
    first, second = list(layouts)
    ratios = [a / b for a, b in zip(cpu[first], cpu[second], strict=True)]
    table_head(
        f"A recorded {args.duration:g} s Panda run (numba, no blueprint), {args.pairs} pairs: CPU [s] and bytes",
        ["layout", "CPU, median [min-max]", "CPU / the earlier layout's, paired", "bytes per step"],
    )
    for name in layouts:
        ratio = spread(ratios) if name == first else "1"
        print(f"| {name} | {spread(cpu[name])} | {ratio} | {size[name]:.0f} |")
    saved = statistics.median(b - a for a, b in zip(cpu[first], cpu[second], strict=True))
    print(f"\nCPU saved per step by one entity (median of the pairs): {saved / (args.duration * 1000) * 1e6:.2f} µs")


if __name__ == "__main__":
    main()
