"""zdpin's benchmarks: speed against the peers and against the floor, side by side.

    python benchmarks/run.py [--quick] [--markdown] [--json out.json] [--items 1,2,...] [--clock cpu|wall]
                             [--spread] [--profile]

Prints one table: item, case, measured, reference, ratio, target, met?. Every figure is a ratio of
two things measured in the same run, interleaved, medians over the repeats (``zdpin_bench.harness``
says how). Items (one module each in ``zdpin_bench/items``):

  1. Solver update cost per step vs numpy.linalg.pinv (planar5 2×5, Panda 3×7, Panda 6×7 pose).
  2. The floor (Pinocchio FK + frame Jacobian + integrate) vs the whole zdpin step; the bare loop.
  3. Recording overhead: S1 with an .rrd recording vs without.
  4. The peers on the Panda's circle: zdpin vs a numpy pinv loop vs Pink.
  5. End to end: zdpin paper, wall and CPU time.
  6. Scaling with the number of joints: planar chains of 3, 7, 15, 30 links.
  7. Peak RSS for 1e4, 1e5, 1e6 steps, full arrays and streaming.
  8. Start-up: import zdpin and zdpin --help; heavy modules imported only where used.
  9. The controller's cost per tick vs zdpin's run loop       (needs zdpin.control.Controller).
 10. The second-order joint update's cost vs Euler's          (needs RunOptions.joint_update).
 11. The ZeaD models' residual orders                         (needs the zead* solvers).
 12. Second-order + displacement feed-forward vs a look-ahead Pink (needs both, and Pink).
 13. The compiled kernel's step vs the floor and the numpy engine (needs zdpin.kernels, numba).
 14. Every model on the Panda circle (second-order, displacement) vs a look-ahead Pink (needs Pink).

An item whose feature or peer is missing here is skipped with the reason printed under the table.
Item 4 and 12 need the bench extra (pip install "zdpin[bench]": pin-pink, daqp); threadpoolctl, if
installed, names numpy's BLAS kernel in the machine line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from zdpin_bench.cases import quiet
from zdpin_bench.harness import Bench, log
from zdpin_bench.items import items
from zdpin_bench.machine import load_average, machine
from zdpin_bench.table import Row, table


def parser(numbers: Sequence[int]) -> argparse.ArgumentParser:
    """The command line (the same flags as the one-file script had, plus ``--spread``)."""
    p = argparse.ArgumentParser(
        description=(__doc__ or "").splitlines()[0], formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="a smoke run (fewer steps and repeats, ~1 min)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--json", metavar="FILE", help="also write the rows and the machine facts as JSON")
    p.add_argument("--items", default=",".join(map(str, numbers)), help="comma-separated item numbers (default: all)")
    p.add_argument(
        "--clock",
        choices=["cpu", "wall"],
        default="cpu",
        help="clock of the in-process timings: CPU time of the process (default; robust on a\n"
        "shared machine) or wall time (time.perf_counter)",
    )
    p.add_argument("--spread", action="store_true", help="add a column with the ± of each ratio over the repeats")
    p.add_argument("--profile", action="store_true", help="also print a cProfile summary of a zdpin run")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the chosen items and print the table."""
    registry = items()
    p = parser(list(registry))
    args = p.parse_args(argv)
    chosen = [int(x) for x in args.items.split(",") if x]
    unknown = [i for i in chosen if i not in registry]
    if unknown:
        p.error(f"unknown item(s) {unknown}; choose from {sorted(registry)}")
    bench = Bench(clock=args.clock)
    quiet()
    facts = machine()
    facts["clock"] = bench.clock_name
    facts["load average"] = load_average()
    rows: list[Row] = []
    skipped: dict[int, str] = {}
    t0 = time.perf_counter()
    for i in chosen:
        module = registry[i]
        reason = module.available()
        if reason is not None:
            skipped[i] = reason
            log(f"item {i}: skipped ({reason})")
            continue
        log(f"item {i}: {module.TITLE}")
        t = time.perf_counter()
        rows.extend(module.run(bench, args.quick))
        log(f"  ({time.perf_counter() - t:.1f} s)")
    total = time.perf_counter() - t0
    command = " ".join(["python benchmarks/run.py", *(argv if argv is not None else sys.argv[1:])])
    print(f"machine: {'; '.join(f'{k}: {v}' for k, v in facts.items())}")
    print(f"command: {command}")
    print(
        "medians over repeats; each ratio is the median of the per-repeat ratios, measured side by "
        f"side; {total:.0f} s in all\n"
    )
    print(table(rows, args.markdown, spread=args.spread))
    met = [r.met for r in rows if r.met is not None]
    print(f"\ntargets met: {sum(met)} of {len(met)}")
    for i, reason in skipped.items():
        print(f"item {i} skipped: {reason}")
    if args.profile:
        from zdpin_bench.profile import profile

        print("\n" + profile())
    if args.json:
        record = {"machine": facts, "command": command, "quick": args.quick, "total_s": total}
        record.update({"skipped": skipped, "rows": [asdict(r) for r in rows]})
        Path(args.json).write_text(json.dumps(record, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
