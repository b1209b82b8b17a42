"""Parameter sweeps: every point of a grid as an independent run, one table row per run.

>>> from zdpin.sweep import run_sweep
>>> res = run_sweep({"solver": ["newton", "tdtzd-u"], "tau": [1e-2, 1e-3], "duration": 2.0},
...                 out="sweep-out", backend="process")          # doctest: +SKIP
>>> res.rows[0]["max_error"], res.ran, res.skipped                 # doctest: +SKIP

The package, one module per concern:

- :mod:`~zdpin.sweep.grid`: the parameters of a point (:data:`PARAMS`: solver, τ, h or γ, κ,
  robot, path, scenario preset, q_0, ...), axes and their Cartesian product, point keys;
- :mod:`~zdpin.sweep.worker`: :func:`run_point`, one point → one row (a failed run is a row
  with its error);
- :mod:`~zdpin.sweep.backends`: ``inline``, ``process`` (default, all cores) and ``dask``
  (Dask ``distributed``, the optional extra ``zdpin[cluster]``; the module says why Dask);
- :mod:`~zdpin.sweep.store`: the output folder, resumable (``results.jsonl``), and the tables;
- :mod:`~zdpin.sweep.runner`: :func:`run_sweep`;
- :mod:`~zdpin.sweep.views`: residual vs τ with fitted slopes, the stability map in h;
- :mod:`~zdpin.sweep.cli`: ``zdpin sweep``.
"""

from __future__ import annotations

from zdpin.sweep.backends import BACKENDS
from zdpin.sweep.cli import cli_sweep
from zdpin.sweep.grid import PARAM_NAMES, PARAMS, Grid, load_grid, parse_axis, point_key
from zdpin.sweep.runner import SweepResult, run_sweep
from zdpin.sweep.store import ResultStore, comparable
from zdpin.sweep.views import (
    format_slopes,
    format_stability,
    loglog_slope,
    plot_residual_vs_tau,
    plot_stability_map,
    residual_slopes,
    stability_map,
)
from zdpin.sweep.worker import COLUMN_KINDS, COLUMNS, RESULT_COLUMNS, TIMING_COLUMNS, run_point

__all__ = [
    "BACKENDS",
    "COLUMNS",
    "COLUMN_KINDS",
    "PARAMS",
    "PARAM_NAMES",
    "RESULT_COLUMNS",
    "TIMING_COLUMNS",
    "Grid",
    "ResultStore",
    "SweepResult",
    "cli_sweep",
    "comparable",
    "format_slopes",
    "format_stability",
    "load_grid",
    "loglog_slope",
    "parse_axis",
    "plot_residual_vs_tau",
    "plot_stability_map",
    "point_key",
    "residual_slopes",
    "run_point",
    "run_sweep",
    "stability_map",
]
