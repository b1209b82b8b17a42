"""The sweep loop: points of a grid → tasks on a backend → rows, logged as they finish."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zdpin.checks import check_choice
from zdpin.control.options import ENGINES, Engine
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.sweep.backends import check_backend, execute
from zdpin.sweep.grid import PARAM_NAMES, Grid, Point, point_key
from zdpin.sweep.store import ResultStore
from zdpin.sweep.worker import COLUMN_KINDS, COLUMNS, ENGINE_COLUMN, check_point

#: The columns a stored row must have to be kept (the engine's may be missing: older stores).
_STORED_KINDS = {name: kind for name, kind in COLUMN_KINDS.items() if name != ENGINE_COLUMN}

GridLike = Grid | Mapping[str, Any] | Sequence[Mapping[str, Any]]
_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


@dataclass
class SweepResult:
    """What a sweep gives back.

    Attributes:
        rows: One row per point of the grid that has one, in grid order (see
            :data:`zdpin.sweep.COLUMNS`); failed points are rows with their error.
        ran: Points run by this call.
        skipped: Points not run because the output folder already held their row (resuming).
        lost: Points the backend lost (a worker died); they have no row and run next time.
        failed: Rows of this sweep whose status is not ``ok``.
        out: The output folder (``None``: nothing written).
        files: The table files written.
        wall_time_s: Duration of the call [s].
    """

    rows: list[dict[str, Any]]
    ran: int = 0
    skipped: int = 0
    lost: int = 0
    failed: int = 0
    out: Path | None = None
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0


def as_grid(grid: GridLike) -> Grid:
    """A :class:`Grid` from a grid, a mapping of axes or a list of them."""
    return grid if isinstance(grid, Grid) else Grid.of(grid)


def run_sweep(
    grid: GridLike,
    out: str | os.PathLike[str] | None = None,
    *,
    backend: str = "process",
    address: str | None = None,
    workers: int | None = None,
    record: bool | None = None,
    resume: bool = True,
    progress: bool = False,
    engine: Engine = "numpy",
) -> SweepResult:
    """Run every point of ``grid`` as an independent task and collect one row per point.

    The ``process`` and ``dask`` backends start their workers with ``spawn``: as with any
    multiprocessing code, a script that calls this at top level needs an
    ``if __name__ == "__main__":`` guard (the ``zdpin`` command and notebooks do not). One sweep
    at a time per output folder.

    Args:
        grid: A :class:`Grid`, or axes ``{"solver": [...], "tau": [...], ...}`` (a list of such
            mappings: the union of their products).
        out: Output folder: ``results.jsonl`` (appended per finished point), ``results.csv``,
            ``results.json``, ``results.parquet``, ``recordings/<key>.rrd``. ``None``: keep the
            rows in memory only.
        backend: ``inline``, ``process`` (default: a local pool, all cores) or ``dask``.
        address: Dask scheduler address (``tcp://host:8786``); none: a local Dask cluster.
        workers: Worker processes of the pool or local cluster (default: all cores).
        record: Save a Rerun recording of every point (``True``), of none (``False``), or of the
            points the grid asks for (``None``, default: :attr:`Grid.record`); needs ``out``.
        resume: Skip the points whose row is already in ``out`` (a crashed or interrupted sweep
            goes on where it stopped; a grown grid runs only its new points).
        progress: A progress bar over points.
        engine: The tick's engine of every point: ``numpy`` (the reference), ``numba`` or ``auto``
            (:class:`~zdpin.control.RunOptions`): the same rows to rounding (1e-12), each saying
            which ran; a worker loads the kernels once (about 0.4 s) and then runs its points
            7-14x faster a step. A resumed sweep keeps the rows it has, whichever engine made them.

    Returns:
        The :class:`SweepResult`.

    Raises:
        ConfigError, UnknownNameError: a bad grid, backend or output folder — before any point runs.
        KeyboardInterrupt: after writing the tables of the points finished so far (Ctrl-C); also
            :class:`Terminated` for SIGTERM and SIGHUP. The process backend's workers are stopped.
    """
    t0 = time.perf_counter()
    check_choice("engine", engine, ENGINES)
    g = as_grid(grid)
    points = g.points()
    check_backend(backend, address, workers)
    for p in {(p["robot"], p["frame"], p["task"], str(p["q0"])): p for p in points}.values():
        check_point(p)
    store = ResultStore(out) if out is not None else None
    done = store.load(_STORED_KINDS, _belongs) if store is not None and resume else {}
    for row in done.values():  # a row of a store older than the engine column
        row.setdefault(ENGINE_COLUMN, None)
    keys = [point_key(p) for p in points]
    todo = [(k, p) for k, p in zip(keys, points, strict=True) if k not in done]
    tasks = [(p, _recording(store, k, p, g, record), engine) for k, p in todo]
    rows = {k: done[k] for k in keys if k in done}
    result = SweepResult(rows=[], skipped=len(rows), out=store.folder if store else None)
    bar = _bar(len(points), len(rows), progress)
    failed = sum(r["status"] != "ok" for r in rows.values())
    signals = contextlib.ExitStack()
    gate = signals.enter_context(terminate_as_interrupt())
    try:
        for i, outcome in execute(tasks, backend, address, workers):
            if isinstance(outcome, BaseException):
                if isinstance(outcome, KeyboardInterrupt):
                    raise outcome
                result.lost += 1
                warnings.warn(
                    f"point {todo[i][0]} was lost by the {backend} backend ({outcome!r}); "
                    "it has no row and runs when the sweep runs again",
                    ZdpinWarning,
                    stacklevel=2,
                )
                continue
            rrd = tasks[i][1]
            if rrd is not None and store is not None:
                outcome["recording"] = Path(rrd).relative_to(store.folder.resolve()).as_posix()
            rows[todo[i][0]] = outcome
            result.ran += 1
            if store is not None:
                store.append(outcome)
            failed += outcome["status"] != "ok"
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
    finally:
        gate.hold()  # a signal from here on waits until the tables are written
        if bar is not None:
            bar.close()
        result.rows = [rows[k] for k in keys if k in rows]
        result.failed = sum(r["status"] != "ok" for r in result.rows)
        if store is not None:
            result.files = store.write_tables(result.rows, COLUMNS, kinds=COLUMN_KINDS)
        result.wall_time_s = time.perf_counter() - t0
        signals.close()
    return result


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP during a sweep, handled like Ctrl-C (the tables of the points done are written).

    Attributes:
        signum: The signal number; the command exits with :attr:`exit_code` = 128 + signum.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process ended by it."""
        return 128 + self.signum


class SignalGate:
    """While open, SIGTERM and SIGHUP raise :class:`Terminated`; once :meth:`hold` is called they are
    only remembered, and :meth:`close` raises the first one (after the tables are written)."""

    def __init__(self) -> None:
        self.held = False
        self.pending: int | None = None

    def handler(self, signum: int, frame: Any) -> None:
        if self.held or self.pending is not None:  # nothing may cut the tables short
            self.pending = self.pending or signum
            return
        self.pending = signum
        raise Terminated(signum)

    def hold(self) -> None:
        """From now on, remember a signal instead of raising it."""
        self.held = True


@contextlib.contextmanager
def terminate_as_interrupt(signums: Sequence[int] = _TERMINATING) -> Iterator[SignalGate]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` (see :class:`SignalGate`).

    A signal held by :meth:`SignalGate.hold` and not raised yet is raised when the block ends.
    Only in the main thread (elsewhere Python cannot set handlers: the block runs unchanged).
    """
    gate = SignalGate()
    if threading.current_thread() is not threading.main_thread():
        yield gate
        return
    previous = {s: signal.signal(s, gate.handler) for s in signums}
    try:
        yield gate
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if gate.held and gate.pending is not None:  # reached only when the block ended without an exception
        raise Terminated(gate.pending)


def _belongs(row: Mapping[str, Any]) -> str | None:
    """Why a logged row is not the row of its key's point (``None``: it is): its parameters hash to its key."""
    try:
        key = point_key({k: row[k] for k in PARAM_NAMES})
    except (TypeError, ValueError) as exc:
        return f"its parameters do not make a point key: {exc}"
    return None if key == row["key"] else f"its parameters give key {key}, not {row['key']}"


def _recording(store: ResultStore | None, key: str, point: Point, grid: Grid, record: bool | None) -> str | None:
    wanted = grid.records(point) if record is None else record
    if not wanted:
        return None
    if store is None:
        raise ConfigError("recordings need an output folder (out)")
    folder = (store.folder / "recordings").resolve()
    folder.mkdir(exist_ok=True)
    return str(folder / f"{key}.rrd")


def _bar(total: int, initial: int, progress: bool) -> Any:
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="point", desc="sweep", dynamic_ncols=True)
