"""Recording streams and their outputs (file, native viewer, gRPC, served web viewer); the blueprint."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.recording._common import _MARGINS, APPLICATION_ID, STEP, TIME, View, _check_prefix, run_label

_DEFAULT_GRPC = "rerun+http://127.0.0.1:9876/proxy"
# runs recorded into each recording (by recording id) and their cameras, for the default blueprint
_RUNS: dict[str, dict[str, View | None]] = {}


def open_recording(
    application_id: str = APPLICATION_ID,
    recording_id: str | None = None,
    *,
    save: str | os.PathLike[str] | None = None,
    spawn: bool = False,
    connect: bool | str = False,
    serve: bool = False,
    bind: str = "127.0.0.1",
    web_port: int | None = None,
    recording_name: str | None = None,
) -> rr.RecordingStream:
    """A new recording stream (its own recording id) with the chosen outputs, any combination.

    Args:
        application_id: Rerun application id.
        recording_id: Recording id; a fresh UUID by default (each run its own recording).
        save: Write the recording to this ``.rrd`` file.
        spawn: Start the native viewer (``rerun``, shipped with rerun-sdk) and stream to it.
        connect: Stream to a running viewer: ``True`` for the default address, or its gRPC URL.
        serve: Host the web viewer and its gRPC proxy (a ``rerun --serve-web`` process that keeps the
            data for late viewers); :func:`wait_for_viewers` keeps it up until Ctrl-C.
        bind: Address the web viewer and the proxy listen on with ``serve``: loopback by default;
            any other address warns, since it exposes the recording to the network.
        web_port: Port of the web viewer with ``serve`` (9090 by default; the proxy uses 9876).
        recording_name: Name shown in the viewer.

    Without any output the data stays buffered in memory until a sink is attached.
    """
    rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
    sinks: list[Any] = []
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    if spawn:
        rr.spawn(connect=False)
        if not connect:
            connect = True
    if connect:
        sinks.append(rr.GrpcSink(_DEFAULT_GRPC if connect is True else str(connect)))
    if serve:
        sinks.append(rr.GrpcSink(_start_web_viewer(rec.get_recording_id(), bind, web_port or 9090)))
    if sinks:
        rec.set_sinks(*sinks)
    if recording_name:
        rec.send_recording_name(recording_name)
    return rec


_LOOPBACK = ("127.0.0.1", "localhost", "::1")
_SERVERS: dict[str, tuple[subprocess.Popen[bytes], str]] = {}


def _start_web_viewer(recording_id: str, bind: str, web_port: int, grpc_port: int = 9876) -> str:
    """Start ``rerun --serve-web`` listening on ``bind``; return the proxy URL to stream to."""
    if bind not in _LOOPBACK:
        warnings.warn(
            f"the web viewer and its gRPC proxy listen on {bind}: anyone who can reach this machine can "
            "read the recording (the default is 127.0.0.1)",
            ZdpinWarning,
            stacklevel=3,
        )
    exe = shutil.which("rerun", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None:
        raise ConfigError("cannot serve the web viewer: the `rerun` executable of rerun-sdk is not on PATH")
    cmd = [exe, "--serve-web", "--bind", bind, "--port", str(grpc_port), "--web-viewer-port", str(web_port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    deadline = time.monotonic() + 15.0
    while True:  # wait until the proxy accepts connections
        try:
            with socket.create_connection((host, grpc_port), timeout=0.5):
                break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise ConfigError(
                    f"cannot serve the web viewer on {bind}:{web_port} (proxy port {grpc_port}): "
                    "is another viewer already using these ports?"
                ) from None
            time.sleep(0.1)
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    url = f"http://{host}:{web_port}/?url={proxy}"
    _SERVERS[recording_id] = (proc, url)
    print(f"zdpin: web viewer at {url}", file=sys.stderr)
    return proxy


def wait_for_viewers(recording: rr.RecordingStream) -> None:
    """Keep a served web viewer (``serve=True``) up until Ctrl-C, then stop it."""
    entry = _SERVERS.pop(recording.get_recording_id(), None)
    if entry is None:
        return
    proc, url = entry
    print(f"zdpin: serving the recording at {url}; press Ctrl-C to stop", file=sys.stderr)
    try:
        proc.wait()
    except KeyboardInterrupt:
        pass
    finally:
        proc.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=5)


def close_recording(recording: rr.RecordingStream) -> None:
    """Flush a recording and close its sinks: the ``.rrd`` file is complete afterwards."""
    recording.flush()
    recording.disconnect()
    _RUNS.pop(recording.get_recording_id(), None)


def open_recording_from_args(args: Any, application_id: str = APPLICATION_ID) -> rr.RecordingStream:
    """:func:`open_recording` from the standard Rerun CLI flags (``rr.script_add_args``).

    ``--save FILE``, ``--connect`` (with ``--url``), ``--serve``, ``--stdout``, ``--headless``;
    without any of them the native viewer is spawned, as in Rerun's own examples.
    """
    if getattr(args, "stdout", False):
        rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
        rec.stdout()
        return rec
    url = getattr(args, "url", None)
    save = getattr(args, "save", None)
    connect: bool | str = url or bool(getattr(args, "connect", False))
    serve = bool(getattr(args, "serve", False))
    spawn = not (save or connect or serve or getattr(args, "headless", False))
    return open_recording(application_id, save=save, connect=connect, serve=serve, spawn=spawn)


def default_blueprint(prefixes: Sequence[str], views: Mapping[str, View | None] | None = None) -> rrb.Blueprint:
    """The default layout for the runs under ``prefixes``: 3-D views side by side, shared plots.

    One 3-D view per run (robot, desired path, trace, tip and target); the log10 ‖ε‖ plot and the
    per-axis error of every run; q and q̇ of each run; the solver residuals, σ_min(J) and
    manipulability, the velocity scaling; the events and settings.

    Args:
        prefixes: Entity prefixes of the runs.
        views: Camera (eye position, look target) of a run's 3-D view, by prefix (else automatic).
    """
    views = views or {}
    runs = [_check_prefix(p) for p in prefixes]
    if not runs:
        raise ConfigError("default_blueprint needs at least one run prefix")

    def plot(name: str, entity: str, **kwargs: Any) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin="/", contents=[f"/{p}/{entity}" for p in runs], **kwargs)

    trace_range = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                tl,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            for tl in (TIME, STEP)
        ]
    )
    views3d = [
        rrb.Spatial3DView(
            name=f"robot · {run_label(p)}",
            origin=f"/{p}",
            contents=[f"/{p}/robot/**", f"/{p}/path", f"/{p}/trace", f"/{p}/ee", f"/{p}/target"],
            overrides={f"/{p}/trace": trace_range},
            eye_controls=_eye(views.get(p)),
        )
        for p in runs
    ]
    space = rrb.Horizontal(*views3d) if len(views3d) <= 3 else rrb.Grid(*views3d)
    joints = rrb.Tabs(
        *(
            view
            for p in runs
            for view in (
                rrb.TimeSeriesView(name=f"q · {run_label(p)}", origin=f"/{p}/joints/q"),
                rrb.TimeSeriesView(name=f"q̇ · {run_label(p)}", origin=f"/{p}/joints/qdot"),
                rrb.TimeSeriesView(name=f"limit margins · {run_label(p)}", origin=f"/{p}/{_MARGINS}"),
            )
        ),
        name="joints",
    )
    diagnostics = rrb.Tabs(
        plot("solver residuals", "diagnostics/residuals"),
        plot("σ_min(J), manipulability", "diagnostics/conditioning"),
        plot("velocity scale, damped, null-space velocity", "diagnostics/command"),
        name="diagnostics",
    )
    text = rrb.Tabs(
        rrb.TextLogView(name="events", origin="/", contents=[f"/{p}/events" for p in runs]),
        *(rrb.TextDocumentView(name=f"settings · {run_label(p)}", origin=f"/{p}/settings") for p in runs),
        *(rrb.TextDocumentView(name=f"summary · {run_label(p)}", origin=f"/{p}/summary") for p in runs),
    )
    errors = rrb.Vertical(
        plot("log10 ‖ε‖ [m]", "error/log10_norm"),
        rrb.Tabs(plot("ε per axis [m]", "error/eps"), plot("‖ε‖ [m]", "error/norm")),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(space, text, row_shares=[3, 1]),
            rrb.Vertical(errors, joints, diagnostics, row_shares=[2, 1, 1]),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIME),
        collapse_panels=False,
    )


def _eye(view: View | None) -> rrb.EyeControls3D | None:
    if view is None:
        return None
    return rrb.EyeControls3D(position=view[0], look_target=view[1], eye_up=(0.0, 0.0, 1.0))
