"""The output folder of a sweep: the append-only log of finished points and the final tables.

``results.jsonl`` gets one line per finished point, appended and flushed to disk (fsync) as the
point finishes, so a crash loses at most the point being written; a torn last line is dropped
when the folder is opened again. It is the sweep's memory: points whose key is in it are not run
again. ``results.csv``, ``results.json`` and ``results.parquet`` (via pyarrow, when installed) hold
the table of the sweep's grid, one row per point in grid order, each written atomically.
"""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from zdpin.control import STATUSES as RUN_STATUSES
from zdpin.errors import ZdpinWarning
from zdpin.io import atomic_open, check_writable_dir, output_target, write_json

LOG_NAME = "results.jsonl"
TABLE_FORMATS = ("csv", "json", "parquet")


def _cell(value: Any) -> Any:
    """A CSV cell: empty for None, JSON for lists, ``repr`` for floats (exact round trip)."""
    if value is None:
        return ""
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


def write_csv(path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> Path:
    """Write rows as CSV atomically (columns in this order; keys not in ``columns`` after them)."""
    names = list(columns) + sorted({k for r in rows for k in r} - set(columns))
    with atomic_open(path) as fh:
        w = csv.DictWriter(fh, fieldnames=names, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k)) for k in names})
    return Path(path)


def write_parquet(
    path: str | os.PathLike[str],
    rows: Sequence[Mapping[str, Any]],
    kinds: Mapping[str, str] | None = None,
) -> Path | None:
    """Write rows as Parquet atomically; ``None`` (nothing written) without pyarrow.

    Args:
        path: The file.
        rows: The rows.
        kinds: Column → ``str``, ``float``, ``int`` or ``vector``: a fixed schema (the same
            column types in every sweep); ``None``: types inferred from the values.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    schema = None
    if kinds is not None:
        types = {
            "str": pa.string(),
            "float": pa.float64(),
            "int": pa.int64(),
            "vector": pa.list_(pa.float64()),
        }
        schema = pa.schema([(name, types[kind]) for name, kind in kinds.items()])
    table = pa.Table.from_pylist([dict(r) for r in rows], schema=schema)
    with atomic_open(path, "wb") as fh:
        pq.write_table(table, fh)
    return Path(path)


class ResultStore:
    """A sweep's output folder (created if needed).

    Args:
        folder: The folder.
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = check_writable_dir(folder, "sweep output folder")
        for name in (LOG_NAME, *(f"results.{ext}" for ext in TABLE_FORMATS)):  # regular files, before any point runs
            output_target(self.folder / name, "sweep output")
        self.log = output_target(self.folder / LOG_NAME, "sweep log")

    def load(
        self, kinds: Mapping[str, str] | None = None, check: Callable[[Mapping[str, Any]], str | None] | None = None
    ) -> dict[str, dict[str, Any]]:
        """The rows of the log by key (the last one of a key wins); drops a torn last line.

        Every line is validated: a line that is not a JSON object with a ``key``, or (with ``kinds``)
        whose columns are missing or of the wrong type (:func:`row_problem`), or that ``check``
        rejects (a reason, or ``None`` for a good row), is skipped with a warning naming the line
        and why: its point has no row, so it runs again.
        """
        rows: dict[str, dict[str, Any]] = {}
        if not self.log.is_file():
            return rows
        data = self.log.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):  # a line cut short by a crash: never finished, so not a result
            with open(self.log, "r+b") as fh:
                fh.truncate(end)
        for number, line in enumerate(data[:end].decode("utf-8", errors="replace").splitlines(), 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                row = None
            if not isinstance(row, dict) or not isinstance(row.get("key"), str):
                warnings.warn(
                    f"{self.log}: line {number} is not a result row; ignored",
                    ZdpinWarning,
                    stacklevel=2,
                )
                continue
            problem = row_problem(row, kinds) if kinds is not None else None
            if problem is None and check is not None:
                problem = check(row)
            if problem is not None:
                warnings.warn(
                    f"{self.log}: line {number} (key {row['key']}) is not a valid result row ({problem}); "
                    "ignored, the point runs again",
                    ZdpinWarning,
                    stacklevel=2,
                )
                rows.pop(row["key"], None)  # an earlier good row of the key is superseded: run it again
                continue
            rows[row["key"]] = row
        return rows

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row to the log and flush it to disk."""
        line = json.dumps(row, allow_nan=True) + "\n"
        with open(self.log, "a", encoding="utf-8") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())

    def write_tables(
        self,
        rows: Sequence[Mapping[str, Any]],
        columns: Sequence[str],
        stem: str = "results",
        kinds: Mapping[str, str] | None = None,
    ) -> list[Path]:
        """Write ``stem``.csv, .json and .parquet (when pyarrow is installed) atomically."""
        written = [
            write_csv(self.folder / f"{stem}.csv", rows, columns),
            write_json(self.folder / f"{stem}.json", [dict(r) for r in rows]),
        ]
        pq = write_parquet(self.folder / f"{stem}.parquet", rows, kinds)
        if pq is not None:
            written.append(pq)
        return written


#: The status of a logged row: a run that ended (:data:`zdpin.control.STATUSES` without ``running``, and
#: without ``interrupted``: an interrupted point has no row, it runs again).
STATUSES = tuple(s for s in RUN_STATUSES if s not in ("running", "interrupted"))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def row_problem(row: Mapping[str, Any], kinds: Mapping[str, str]) -> str | None:
    """Why ``row`` is not a valid table row of these column kinds (``None``: it is).

    Every column must be present; ``str`` columns hold a string or null, ``int`` an integer,
    ``float`` a number or null (NaN included), ``vector`` a list of numbers or null; ``key`` is a
    string and ``status`` one of :data:`STATUSES`. Timing columns aside, nothing else is trusted.
    """
    missing = [name for name in kinds if name not in row]
    if missing:
        return f"missing {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
    for name, kind in kinds.items():
        v = row[name]
        if kind == "int":
            ok = isinstance(v, int) and not isinstance(v, bool) and v >= 0
            want = "an integer >= 0"
        elif kind == "float":
            ok = v is None or _is_number(v)
            want = "a number or null"
        elif kind == "vector":
            ok = v is None or (isinstance(v, list) and all(_is_number(x) for x in v))
            want = "a list of numbers or null"
        else:
            ok = v is None or isinstance(v, str)
            want = "a string or null"
        if not ok:
            return f"{name} must be {want}, got {v!r}"[:200]
    if not isinstance(row.get("key"), str):
        return f"key must be a string, got {row.get('key')!r}"
    if row.get("status") not in STATUSES:
        return f"status must be one of {', '.join(STATUSES)}, got {row.get('status')!r}"
    return None


def comparable(row: Mapping[str, Any], drop: Sequence[str] = ()) -> dict[str, Any]:
    """A row without the ``drop`` columns, NaN as ``None``: rows that compare with ``==``."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items() if k not in drop}
