"""``zdpin sweep``: a grid from a TOML/JSON file and/or ``--param`` axes, run, tables and views.

Examples::

    zdpin sweep --param solver=newton,edtzd-k,tdtzd-u --param tau=1e-2,5e-3,2e-3,1e-3 \\
        --param path=circle --param size=0.2 --param duration=2 --out sweep-tau
    zdpin sweep grid.toml --backend dask --address tcp://scheduler:8786 --out results/
    zdpin sweep --param solver=edtzd-k,tdtzd-u --param h=0.1:2.5:13 --param duration=2 --out sweep-h
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

from zdpin.errors import ConfigError
from zdpin.sweep.grid import Grid, load_grid, parse_axis
from zdpin.sweep.runner import SweepResult, run_sweep
from zdpin.sweep.store import ResultStore
from zdpin.sweep.views import (
    format_slopes,
    format_stability,
    has_map,
    plot_residual_vs_tau,
    plot_stability_map,
    residual_slopes,
    stability_map,
    varying_params,
)

MAX_PRINTED_ROWS = 40


def grid_from_args(grid_file: str | None, params: Sequence[str], record: Sequence[str] = ()) -> Grid:
    """The grid of the command line: the file's, with the ``--param`` axes set in every product."""
    axes = dict(parse_axis(p) for p in params)
    if grid_file is None and not axes:
        raise ConfigError("give a grid file (TOML or JSON) or --param NAME=V1,V2,... axes")
    grid = load_grid(grid_file) if grid_file else Grid(({},))
    grid = grid.with_axes(axes)
    if record:
        spec = True if "all" in record else ({name: values for name, values in map(parse_axis, record)},)
        grid = Grid(grid.products, spec)
    return grid


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ",".join(f"{x:.3g}" for x in v) + "]"
    return str(v)


def rows_table(rows: Sequence[dict[str, Any]], limit: int = MAX_PRINTED_ROWS) -> str:
    """The rows as a text table: the parameters that vary, status and the main figures."""
    params = varying_params(rows) or ["solver"]
    head = [*params, "status", "max ||e||", "steady ||JX-I||", "us/step"]
    body = [
        [
            *(_fmt(r[p]) for p in params),
            r["status"],
            _fmt(r["max_error"]),
            _fmt(r["steady_residual"]),
            f"{r['time_per_step_us']:.1f}" if isinstance(r["time_per_step_us"], float) else "-",
        ]
        for r in rows[:limit]
    ]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [
        fmt.format(*head),
        fmt.format(*("-" * w for w in widths)),
        *(fmt.format(*b) for b in body),
    ]
    if len(rows) > limit:
        lines.append(f"... {len(rows) - limit} more rows")
    return "\n".join(lines)


def write_views(result: SweepResult) -> list[str]:
    """Write and return the text of the derived views that the grid allows (into ``result.out``).

    ``slopes.*`` and ``residual_vs_tau.png`` when a model ran at two τ or more;
    ``stability.*`` and ``stability.png`` when a solver ran at two h or more.
    """
    texts = []
    store = ResultStore(result.out) if result.out is not None else None
    slopes = residual_slopes(result.rows)
    if slopes:
        texts.append("steady-state residual vs tau, fitted log-log slopes:\n" + format_slopes(slopes))
        if store is not None:
            store.write_tables(slopes, list(slopes[0]), stem="slopes")
            plot_residual_vs_tau(slopes, store.folder / "residual_vs_tau.png")
    smap = stability_map(result.rows)
    if has_map(smap):
        texts.append("stability map, max ||e|| [m] (div: diverged):\n" + format_stability(smap))
        if store is not None:
            store.write_tables(smap, list(smap[0]), stem="stability")
            plot_stability_map(smap, store.folder / "stability.png")
    return texts


def cli_sweep(args: argparse.Namespace) -> int:
    """Run ``zdpin sweep`` from parsed arguments; returns the exit code (0: the sweep finished)."""
    grid = grid_from_args(args.grid, args.param, getattr(args, "record", None) or ())
    result = run_sweep(
        grid,
        args.out,
        backend=args.backend,
        address=args.address,
        workers=args.workers,
        progress=not args.no_progress,
        engine=args.engine,
    )
    print(rows_table(result.rows))
    print(
        f"{len(result.rows)} points: {result.ran} run, {result.skipped} already done (skipped), "
        f"{result.failed} failed"
        + (f", {result.lost} lost (run again to retry)" if result.lost else "")
        + f"; {result.wall_time_s:.1f} s"
    )
    for text in write_views(result):
        print()
        print(text)
    if result.out is not None:
        print(f"\nresults: {result.out}/ (results.csv, results.json, results.parquet, results.jsonl)")
    return 0
