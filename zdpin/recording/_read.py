"""Reading saved recordings back: the runs of a file, scalar series, the notebook viewer."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import rerun as rr

from zdpin.errors import ConfigError
from zdpin.recording._common import PLOTS, SERIES, TIME, Array, View, series_component
from zdpin.recording._streams import default_blueprint

if TYPE_CHECKING:
    from rerun.notebook import Viewer


def runs_in(rrd_path: str | os.PathLike[str]) -> list[str]:
    """The entity prefixes of the runs recorded in an ``.rrd`` file, in recording order."""
    return list(_runs_and_views(rrd_path))


def read_scalars(rrd_path: str | os.PathLike[str], entity: str) -> tuple[Array, Array]:
    """A scalar series of a saved recording: the steps k (n,) and the values (n, series), by step.

    The steps are t / τ, with τ the time step recorded in the settings of the run the entity
    belongs to. The values are float64: the run's own, or, from a recording made with
    ``Recorder(precision="float32")``, the run's rounded to float32.

    Args:
        rrd_path: An ``.rrd`` file.
        entity: A plotted series by its run's prefix and name, e.g. ``runs/tdtzd-u/error/eps`` (the
            ``P/series`` component it is recorded in, see :mod:`zdpin.recording`; in a file of an
            earlier zdpin, which gave each plot an entity of its own, that entity), or the path of
            an entity with ``Scalars`` (``runs/tdtzd-u/signals/noise``).

    Raises:
        ConfigError: the series has rows but no run of the file holds it (no τ to count steps with).
    """
    target = "/" + entity.strip("/")
    sources = {target: "Scalars:scalars"}  # entity → the column of its values
    for name in PLOTS:
        if target.endswith(f"/{name}"):
            sources = {target[: -len(name)] + SERIES: series_component(name), **sources}
    found: dict[str, tuple[list[int], list[list[float]]]] = {e: ([], []) for e in sources}
    taus: dict[str, float] = {}  # run prefix → τ [s]
    for chunk in rr.chunk.RrdReader(Path(rrd_path)).stream():
        path = chunk.entity_path
        if path.startswith("/__properties/") and path.endswith(".settings"):
            with contextlib.suppress(KeyError, TypeError, ValueError, IndexError):
                row = chunk.to_record_batch().to_pylist()[-1]
                taus[str(row["prefix"][0])] = float(row["tau"][0])
            continue
        if path not in sources or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if sources[path] not in batch.schema.names or TIME not in batch.schema.names:
            continue
        found[path][0].extend(batch.column(TIME).cast(pa.int64()).to_pylist())
        found[path][1].extend(batch.column(sources[path]).to_pylist())
    times, values = next((rows for rows in found.values() if rows[0]), ([], []))  # P/series first
    if not times:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0))
    runs = [p for p in taus if target.startswith(f"/{p}/")]
    if not runs:
        recorded = ", ".join(taus) or "none"
        raise ConfigError(f"{entity!r} belongs to none of the runs recorded in {rrd_path} (runs: {recorded})")
    tau_ns = 1e9 * taus[max(runs, key=len)]
    steps = np.rint(np.asarray(times, dtype=float) / tau_ns).astype(np.int64)
    order = np.argsort(steps, kind="stable")
    return steps[order], np.array(values, dtype=float)[order]


def read_scalar_rows(rrd_path: str | os.PathLike[str], entity: str) -> int:
    """How many steps a scalar series of a saved recording holds (0 if it has none)."""
    return int(read_scalars(rrd_path, entity)[0].size)


def _runs_and_views(rrd_path: str | os.PathLike[str], plotted: set[str] | None = None) -> dict[str, View | None]:
    """Prefix → camera of its 3-D view (as recorded), for each run of a file.

    ``plotted``, if given, receives the prefixes whose plots are one ``P/series`` entity.
    """
    settings, views = [], {}
    for chunk in rr.chunk.RrdReader(Path(rrd_path)).stream():
        path = chunk.entity_path
        if plotted is not None and path.endswith(f"/{SERIES}"):
            plotted.add(path.strip("/")[: -len(SERIES) - 1])
        if path.endswith("/settings") and not path.startswith("/__properties"):
            if "TextDocument:text" in chunk.to_record_batch().schema.names:
                settings.append(path.strip("/")[: -len("/settings")])
        elif path.startswith("/__properties/") and path.endswith(".view"):
            row = chunk.to_record_batch().to_pylist()[-1]
            with contextlib.suppress(KeyError, TypeError, ValueError):
                pos, target = row["position"], row["look_target"]
                views[path[len("/__properties/") : -len(".view")]] = (tuple(pos), tuple(target))
    return {p: views.get(p.replace("/", ".")) for p in dict.fromkeys(settings)}


def show_notebook(
    rrd_path: str | os.PathLike[str],
    width: int | None = None,
    height: int | None = None,
    *,
    display: bool = True,
) -> Viewer:
    """Show a saved recording in a Jupyter notebook, offline (the viewer is inlined in the page).

    The file is replayed into a fresh stream attached to the notebook viewer (a notebook viewer
    replaces a stream's sinks, so record to a file first, show it after), with the default
    blueprint of the runs it holds. Needs the ``rerun-sdk[notebook]`` extra.

    Args:
        rrd_path: A file written by a :class:`Recorder`.
        width, height: Size of the viewer [px].
        display: Display it now (else return it, to show as a cell's value).

    Returns:
        The ``rerun.notebook.Viewer``.
    """
    path = Path(rrd_path)
    if not path.is_file():
        raise ConfigError(f"no recording file {path}")
    # the widget loads its code from the internet unless told to inline it; read at import
    os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "inline")
    from rerun.notebook import Viewer

    reader = rr.chunk.RrdReader(path)
    viewer = Viewer(width=width, height=height, use_global_recording=False)
    plotted: set[str] = set()
    runs = _runs_and_views(path, plotted)
    # a file of an earlier zdpin (an entity per plot) is shown with the viewer's own layout
    blueprint = default_blueprint(list(runs), views=runs) if runs and plotted >= set(runs) else None
    for entry in reader.recordings():
        rec = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id, send_properties=False)
        viewer.add_recording(rec, blueprint=blueprint)
        rr.send_chunks(reader.stream(store=entry), recording=rec)
        rec.flush()
    if display:
        viewer.display()
    return viewer
