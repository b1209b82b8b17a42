"""Recording streams and their outputs (file, native viewer, gRPC, served web viewer); the blueprint."""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import errno
import importlib.util
import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import ComponentSourceKind, VisualizerComponentMapping

from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.recording._common import (
    APPLICATION_ID,
    MARGINS,
    SERIES,
    TIME,
    View,
    check_prefix,
    run_label,
    series_component,
)

_DEFAULT_GRPC = "rerun+http://127.0.0.1:9876/proxy"
# runs recorded into each recording (by recording id) and their cameras, for the default blueprint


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
    grpc_port: int | None = None,
    recording_name: str | None = None,
) -> rr.RecordingStream:
    """A new recording stream (its own recording id) with the chosen outputs, any combination.

    Args:
        application_id: Rerun application id.
        recording_id: Recording id; a fresh UUID by default (each run its own recording).
        save: Write the recording to this ``.rrd`` file.
        spawn: Start the native viewer (``rerun``, shipped with rerun-sdk) and stream to it; a
            ConfigError without a display.
        connect: Stream to a running viewer: ``True`` for the default address, or its gRPC URL
            ``rerun+http://HOST:PORT/proxy`` (anything else is a ConfigError). A viewer that does
            not accept a connection within :data:`CONNECT_TIMEOUT` s is skipped with a warning, the
            other outputs still written, and :func:`close_recording` raises naming it.
        serve: Host the web viewer and its gRPC proxy (a ``rerun --serve-web`` process that keeps the
            data for late viewers); :func:`wait_for_viewers` keeps it up until Ctrl-C.
        bind: IP address the web viewer and the proxy listen on with ``serve``: loopback by
            default; any other address warns, since it exposes the recording to the network. Ports
            already in use are a ConfigError.
        web_port: Port of the web viewer with ``serve`` (9090 by default).
        grpc_port: Port of its gRPC proxy with ``serve`` (9876 by default).
        recording_name: Name shown in the viewer.

    Without any output the data stays buffered in memory until a sink is attached.
    """
    bind = _check_bind(bind) if serve else bind
    url = None
    if connect or spawn:
        url = _check_grpc_url(_DEFAULT_GRPC if connect is True or not connect else str(connect))
    if spawn:
        _check_display()
    rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
    sinks: list[Any] = []
    problems: list[str] = []
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    if spawn:
        rr.spawn(connect=False, recording=rec)  # without ``recording`` a stream-less process is "disabled"
    if url is not None:
        reason = _unreachable(url, timeout=SPAWN_TIMEOUT if spawn else CONNECT_TIMEOUT)
        if reason is None:
            sinks.append(rr.GrpcSink(url))
        else:
            what = "the spawned viewer" if spawn else "a viewer"
            problems.append(f"cannot stream to {what} at {url}: {reason}")
            warnings.warn(f"{problems[-1]}; the other outputs are still written", ZdpinWarning, stacklevel=2)
    if serve:
        sinks.append(rr.GrpcSink(_start_web_viewer(rec.get_recording_id(), bind, web_port or 9090, grpc_port or 9876)))
    if sinks:
        rec.set_sinks(*sinks)
    if recording_name:
        rec.send_recording_name(recording_name)
    _OUTPUTS[rec.get_recording_id()] = (None if save is None else str(save), problems, [])
    return rec


#: Seconds to wait for a viewer at a ``connect`` URL to accept a connection, and for a spawned one to start.
CONNECT_TIMEOUT = 3.0
SPAWN_TIMEOUT = 15.0
_GRPC_SCHEMES = ("rerun", "rerun+http", "rerun+https")
_GRPC_FORM = "rerun+http://HOST:PORT/proxy (e.g. rerun+http://127.0.0.1:9876/proxy)"
# the file and the failed outputs of each open recording (by recording id), for close_recording
# (the .rrd file, the failed outputs' messages, why the file failed)
_OUTPUTS: dict[str, tuple[str | None, list[str], list[str]]] = {}


def _check_grpc_url(url: str) -> str:
    """``url`` when it is a Rerun gRPC URL ``rerun+http://HOST:PORT/proxy``; else a ConfigError saying the form."""
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port
    except ValueError:
        parts, port = None, None
    if parts is None or parts.scheme not in _GRPC_SCHEMES or not parts.hostname or port is None or port == 0:
        raise ConfigError(f"connect URL {url!r} is not a Rerun gRPC URL; expected {_GRPC_FORM}")
    if parts.path.rstrip("/") != "/proxy":
        raise ConfigError(f"connect URL {url!r} must end in /proxy; expected {_GRPC_FORM}")
    return url


def _unreachable(url: str, timeout: float) -> str | None:
    """Why nothing accepts connections at ``url`` within ``timeout`` s (``None``: something does)."""
    parts = urllib.parse.urlsplit(url)
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((parts.hostname, parts.port or 0), timeout=min(timeout, 1.0)):
                return None
        except OSError as exc:
            reason = exc.strerror or str(exc) or type(exc).__name__
        if time.monotonic() + 0.1 > deadline:
            return f"{reason} (nothing listening there after {timeout:g} s; start a viewer with `rerun`, or use --save)"
        time.sleep(0.1)


def _check_display() -> None:
    """Fail when the native viewer cannot open a window (Linux without DISPLAY or WAYLAND_DISPLAY)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError(
            "cannot spawn the native viewer: there is no display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
            "use --save FILE.rrd and open it elsewhere, or --serve for the web viewer"
        )


def _check_bind(bind: str) -> str:
    """``bind`` when it is an IP address (or ``localhost``); else a ConfigError naming it."""
    if bind == "localhost":
        return "127.0.0.1"
    try:
        return str(ipaddress.ip_address(bind))
    except ValueError:
        raise ConfigError(
            f"bind address {bind!r} is not an IP address; give one such as 127.0.0.1 (loopback, the default), "
            "::1 or 0.0.0.0 (every interface)"
        ) from None


def _port_problem(bind: str, port: int) -> str | None:
    """Why a server cannot listen on ``bind:port`` (in use, not an address of this machine), or ``None``."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers do: only a listener is in the way
        try:
            sock.bind((bind, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return f"port {port} on {bind} is already in use (another `zdpin --serve` or Rerun viewer?)"
            if exc.errno == errno.EADDRNOTAVAIL:
                return f"{bind} is not an address of this machine"
            return f"cannot listen on {bind}:{port}: {exc.strerror or exc}"
    return None


_LOOPBACK = ("127.0.0.1", "localhost", "::1")
_SERVERS: dict[str, tuple[subprocess.Popen[bytes], str]] = {}


def _start_web_viewer(recording_id: str, bind: str, web_port: int, grpc_port: int = 9876) -> str:
    """Start ``rerun --serve-web`` listening on ``bind``; return the proxy URL to stream to.

    The ports must be free (a second server would otherwise seem to start while the data went to
    the first); the server dies with this process (SIGTERM on Linux when the parent dies, and
    on exit or an interrupt everywhere).
    """
    for port in (grpc_port, web_port):
        problem = _port_problem(bind, port)
        if problem is not None:
            raise ConfigError(f"cannot serve the web viewer: {problem}")
    if bind not in _LOOPBACK:
        warnings.warn(
            f"the web viewer and its gRPC proxy listen on {bind}: anyone who can reach this machine can "
            "read the recording (the default is 127.0.0.1)",
            ZdpinWarning,
            stacklevel=3,
        )
    exe = _rerun_executable()
    cmd = [exe, "--serve-web", "--bind", bind, "--port", str(grpc_port), "--web-viewer-port", str(web_port)]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, **_die_with_parent()
    )
    _CHILDREN.append(proc)
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    deadline = time.monotonic() + 15.0
    while True:  # wait until the proxy accepts connections
        try:
            with socket.create_connection((host, grpc_port), timeout=0.5):
                break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                _stop(proc)
                raise ConfigError(
                    f"cannot serve the web viewer on {bind}:{web_port} (proxy port {grpc_port}): "
                    + ("`rerun --serve-web` exited" if proc.returncode else "it did not start within 15 s")
                ) from None
            time.sleep(0.1)
    netloc = f"[{host}]" if ":" in host else host  # an IPv6 address in a URL is bracketed
    proxy = f"rerun+http://{netloc}:{grpc_port}/proxy"
    url = f"http://{netloc}:{web_port}/?url={proxy}"
    _SERVERS[recording_id] = (proc, url)
    print(f"zdpin: web viewer at {url}", file=sys.stderr)
    return proxy


def wait_for_viewers(recording: rr.RecordingStream) -> None:
    """Keep a served web viewer (``serve=True``) up until Ctrl-C, then stop it."""
    entry = _SERVERS.pop(recording.get_recording_id(), None)
    if entry is None:
        return
    proc, url = entry
    if proc.poll() is not None:
        raise ConfigError(f"the web viewer at {url} has stopped (exit code {proc.returncode})")
    print(f"zdpin: serving the recording at {url}; press Ctrl-C to stop", file=sys.stderr)
    previous = {}
    if threading.current_thread() is threading.main_thread():  # SIGTERM, SIGHUP: stop serving, like Ctrl-C
        previous = {s: signal.signal(s, _interrupt) for s in _TERMINATING}
    try:
        proc.wait()
    except KeyboardInterrupt:
        pass
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _stop(proc)


_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
# every server started by this process, stopped at exit (and by the kernel on Linux if we die)
_CHILDREN: list[subprocess.Popen[bytes]] = []


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _rerun_executable() -> str:
    """The viewer binary itself (not the ``rerun`` Python wrapper, whose child would outlive it)."""
    exe = os.environ.get("RERUN_CLI_PATH")
    spec = importlib.util.find_spec("rerun_cli")
    if exe is None and spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        exe = str(binary) if binary.is_file() else None
    if exe is None:
        path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
        exe = shutil.which("rerun", path=path)
    if exe is None:
        raise ConfigError("cannot serve the web viewer: the `rerun` executable of rerun-sdk is not on PATH")
    return exe


def _signal_group(proc: subprocess.Popen[bytes], signum: int) -> None:
    """Send ``signum`` to the child's process group (its own session: a wrapper and what it runs)."""
    try:
        os.killpg(proc.pid, signum)
    except (OSError, AttributeError):  # gone already, or no process groups (Windows)
        with contextlib.suppress(OSError):
            proc.send_signal(signum)


def _stop(proc: subprocess.Popen[bytes], timeout: float = 5.0) -> None:
    """Terminate a child server and reap it (SIGKILL after ``timeout`` s)."""
    if proc.poll() is None:
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _signal_group(proc, getattr(signal, "SIGKILL", signal.SIGTERM))
            proc.wait(timeout=timeout)
    with contextlib.suppress(ValueError):
        _CHILDREN.remove(proc)


@atexit.register
def _stop_children() -> None:
    for proc in list(_CHILDREN):
        with contextlib.suppress(Exception):
            _stop(proc)


def _die_with_parent() -> dict[str, Any]:
    """Popen arguments that make the child get SIGTERM when this process dies (Linux: PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return {}
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved before the fork
    except (OSError, AttributeError):
        return {}
    parent = os.getpid()

    def preexec() -> None:  # in the child, before exec: only a C call
        prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before the call took effect
            os._exit(1)

    return {"preexec_fn": preexec}


def flush_recording(recording: rr.RecordingStream) -> None:
    """Flush a recording; a failure (disk full, ...) is kept and raised by :func:`close_recording`."""
    try:
        recording.flush()
    except RuntimeError as exc:  # Rerun's file writer: "No space left on device", "File too large", ...
        save, problems, file_reasons = _OUTPUTS.setdefault(recording.get_recording_id(), (None, [], []))
        problems.append(f"cannot write the recording {save}: {exc}" if save else f"cannot send the recording: {exc}")
        if save:
            file_reasons.append(str(exc))


def close_recording(recording: rr.RecordingStream) -> None:
    """Flush a recording and close its sinks: the ``.rrd`` file is complete afterwards.

    Raises:
        OutputWriteError: the file could not be written (disk full, ...) or a viewer could not be
            reached; the message names the file or the URL. The other sinks are closed all the same.
    """
    rid = recording.get_recording_id()
    try:
        flush_recording(recording)
    finally:
        recording.disconnect()
    _, problems, file_reasons = _OUTPUTS.pop(rid, (None, [], []))
    problems = list(dict.fromkeys(problems))  # the same failure seen by two flushes, once
    if problems:
        from zdpin.io import OutputWriteError

        only_file = len(problems) == len(dict.fromkeys(file_reasons))  # no viewer failed: the reason alone
        raise OutputWriteError("; ".join(problems), reason=file_reasons[0] if only_file else None)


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


#: How much farther a 3-D view's eye is for each further view beside it (up to three in a row, a
#: grid beyond): a view in a row is narrower, and the viewer frames it by its width, so the eye of
#: one of three side by side is 1.35² = 1.8 times as far (chosen by looking: the arm then fits).
FARTHER = 1.35


def default_blueprint(prefixes: Sequence[str], views: Mapping[str, View | None] | None = None) -> rrb.Blueprint:
    """The default layout for the runs under ``prefixes``: 3-D views side by side, shared plots.

    One 3-D view per run (robot, desired path, trace, tip and target); the log10 ‖ε‖ plot and the
    per-axis error of every run; q and q̇ of each run (the tab says dq/dt: the viewer's font drops
    the combining dot of q̇, which made two tabs "q"); the solver residuals, σ_min(J) and
    manipulability, the velocity scaling; the events and settings.

    Args:
        prefixes: Entity prefixes of the runs.
        views: Camera (eye position, look target) of a run's 3-D view, by prefix (else automatic).
    """
    views = views or {}
    runs = [check_prefix(p) for p in prefixes]
    if not runs:
        raise ConfigError("default_blueprint needs at least one run prefix")

    def plot(name: str, series: str, of: Sequence[str] = runs) -> rrb.TimeSeriesView:
        """A plot of one of the series of ``P/series`` for the runs ``of``: its values, legends (and colour)."""
        return rrb.TimeSeriesView(
            name=name, origin="/", contents=[f"/{p}/{SERIES}" for p in of], overrides=_mapped(series, of)
        )

    trace_range = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                TIME,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
        ]
    )
    views3d = [
        rrb.Spatial3DView(
            name=f"robot · {run_label(p)}",
            origin=f"/{p}",
            contents=[f"/{p}/robot/**", f"/{p}/path", f"/{p}/trace", f"/{p}/ee", f"/{p}/target"],
            overrides={f"/{p}/trace": trace_range},
            eye_controls=_eye(views.get(p), farther=FARTHER ** (len(runs) - 1) if len(runs) <= 3 else 1.0),
        )
        for p in runs
    ]
    space = rrb.Horizontal(*views3d) if len(views3d) <= 3 else rrb.Grid(*views3d)
    joints = rrb.Tabs(
        *(
            view
            for p in runs
            for view in (
                plot(f"q · {run_label(p)}", "joints/q", [p]),
                plot(f"dq/dt · {run_label(p)}", "joints/qdot", [p]),
                plot(f"limit margins · {run_label(p)}", MARGINS, [p]),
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
    errors = rrb.Vertical(plot("log10 ‖ε‖ [m]", "error/log10_norm"), plot("ε per axis [m]", "error/eps"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(space, text, row_shares=[3, 1]),
            rrb.Vertical(errors, joints, diagnostics, row_shares=[2, 1, 1]),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIME),
        collapse_panels=False,
    )


def _mapped(series: str, runs: Sequence[str]) -> dict[Any, rrb.Visualizer]:
    """Overrides that draw the plot ``series`` of each run's ``P/series`` entity as its lines.

    Rerun's time series view draws an entity's ``Scalars``; the series of a run share one entity,
    each a component of its own, so each view maps its own onto the lines, with its legends (and
    the run's colour for log10 ‖ε‖, the plot that has one line a run).
    """
    mapping = [
        ("Scalars:scalars", series_component(series)),
        ("SeriesLines:names", series_component(series, "names")),
    ]
    if series == "error/log10_norm":
        mapping.append(("SeriesLines:colors", series_component(series, "colors")))
    source = ComponentSourceKind.SourceComponent
    return {  # a visualizer each (each has its own id in the blueprint)
        f"/{p}/{SERIES}": rr.SeriesLines().visualizer(
            mappings=[VisualizerComponentMapping(target=t, source_kind=source, source_component=c) for t, c in mapping]
        )
        for p in runs
    }


def _eye(view: View | None, farther: float = 1.0) -> rrb.EyeControls3D | None:
    """The eye of a run's 3-D view, ``farther`` times as far from its target (narrower views see less)."""
    if view is None:
        return None
    eye, target = view
    position = tuple(t + farther * (e - t) for e, t in zip(eye, target, strict=True))
    return rrb.EyeControls3D(position=position, look_target=target, eye_up=(0.0, 0.0, 1.0))
