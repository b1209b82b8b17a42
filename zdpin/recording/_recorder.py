"""The :class:`Recorder` sink: one run streamed into a recording, block by block."""

from __future__ import annotations

import json
import math
import os
import re
import time
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import rerun as rr

import zdpin.recording._columns as columns
from zdpin.checks import check_choice, check_count, check_nonneg
from zdpin.control import RESIDUAL_NAMES, Event, RunInfo, RunResult, Sink, StepBlock, records
from zdpin.errors import ConfigError, StateError, ZdpinWarning
from zdpin.recording._common import APPLICATION_ID, MARGINS, PLOTS, SERIES, TIME, Array, check_prefix, run_label
from zdpin.recording._layouts import send_layout
from zdpin.recording._runs import blueprint_runs, close, is_closed, recorded_runs, set_blueprint_runs
from zdpin.recording._streams import flush_recording, open_recording
from zdpin.recording._urdf import JointSet, log_robot
from zdpin.recording._values import camera, flat, jsonable, nullspace_norm, task_positions

if TYPE_CHECKING:
    from zdpin.robot import Robot

_LOG10_FLOOR = 1e-16  # ‖ε‖ below this is drawn at -16 on the log10 plot (ε_0 = 0 is common)
_PALETTE = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (148, 103, 189),
    (255, 127, 14),
    (23, 190, 207),
    (227, 119, 194),
    (140, 86, 75),
]
_EVENT_LEVEL = {
    "singular-enter": rr.TextLogLevel.WARN,
    "limit-exit": rr.TextLogLevel.WARN,
    "velocity-scaled": rr.TextLogLevel.INFO,
    "divergence": rr.TextLogLevel.ERROR,
    "singular-start": rr.TextLogLevel.WARN,
    "damped-start": rr.TextLogLevel.WARN,
    "reanchor": rr.TextLogLevel.WARN,
}
_RESIDUAL_LABEL = {"zd": "zd = penrose2"}
#: The run's series this recorder draws in its own entities (below); any other series of
#: :data:`zdpin.control.SERIES` is recorded as it is under ``P/signals/<name>`` (a new signal needs no edit here).
_DRAWN = frozenset(
    {"t", "q", "qdot", "f", "r_d", "eps", "error_norm", "sigma_min", "manipulability", "scale", "damped"}
    | {"nullspace_norm", "rdot_d"}
)


def _times(t: Array) -> rr.TimeColumn:
    """The ``time`` index of steps at times ``t`` [s], to the nearest ns (Rerun's own cast truncates)."""
    return rr.TimeColumn(TIME, duration=np.round(np.asarray(t, dtype=float) * 1e9).astype("timedelta64[ns]"))


class _Thinning:
    """Which steps a 3-D drawing is logged at, so that it never lags the run by more than ``spacing``.

    The first step, then each one at which it has moved a further ``spacing`` (the running sum of
    its motion per step, carried from one send to the next), and, with ``keep_last``, the last step
    of every send. Between two logged steps the drawing is never more than ``spacing`` from where
    the run was; 0 keeps every step.

    Args:
        spacing: How far the drawing may lag [m, or rad for joints].
        euclidean: Motion per step as the Euclidean norm of the change of a row (a point), else as
            its largest absolute entry (joint values: every joint within ``spacing``).
        keep_last: Also keep the last step of every send (the pose shown when a run stops is exact).
    """

    def __init__(self, spacing: float, euclidean: bool, keep_last: bool) -> None:
        self.spacing, self.euclidean, self.keep_last = spacing, euclidean, keep_last
        self.prev: Array | None = None  # the row of the last step sent
        self.along = 0.0  # motion since the last logged step

    def rows(self, values: Array) -> Array:
        """Indices of the rows of ``values`` (n, d) to log."""
        n = values.shape[0]
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        if self.spacing <= 0:
            return np.arange(n)
        first = self.prev is None
        width = int(values.shape[1])
        before: Array = values[0] if self.prev is None else self.prev
        change = np.empty((n, width))  # float64 whatever the values (float32 points)
        np.subtract(values[0], before, out=change[0])
        np.subtract(values[1:], values[:-1], out=change[1:])
        if self.euclidean:
            moved = np.sqrt(np.einsum("ij,ij->i", change, change))
        else:  # the largest |change| of a row, column by column (10x numpy's max over a short axis)
            np.abs(change, out=change)
            moved = change[:, 0].copy() if width else np.zeros(n)
            for j in range(1, width):
                np.maximum(moved, change[:, j], out=moved)
        total = np.cumsum(moved)
        total += self.along
        level = np.floor(total / self.spacing)
        keep = np.empty(n, dtype=bool)
        keep[0] = first or level[0] > 0
        np.not_equal(level[1:], level[:-1], out=keep[1:])  # level never decreases
        self.along = float(total[-1] - level[-1] * self.spacing)
        if self.keep_last:
            keep[-1], self.along = True, 0.0
        self.prev = np.array(values[-1], dtype=float)
        return np.flatnonzero(keep)


def send_default_blueprint(recording: rr.RecordingStream) -> None:
    """Send the default blueprint of every run recorded into ``recording`` so far (active and default).

    A :class:`Recorder` sends it when its run starts (``blueprint=True``), so that a viewer shows
    each run as it comes. Each blueprint has views for every run so far, so a file of many runs
    pays for them again and again (a 30-run blueprint costs ~0.2 s): record the runs after the
    first with ``blueprint=False`` and send it once when the last has ended, as ``zdpin compare``,
    ``paper`` and ``noise`` do for a file. Sends nothing when the last one sent showed these runs.
    A layout sent before (in this process or an earlier one) is sent again from its chunks, at a
    third of the cost of building it (:mod:`zdpin.recording._layouts`).
    """
    runs = recorded_runs(recording)
    if runs and blueprint_runs(recording) != runs:
        send_layout(recording, runs)  # kept from an earlier run where the layout is the same
        set_blueprint_runs(recording, runs)


#: The plotted series' values in the file, by :class:`Recorder`'s ``precision``.
_PRECISIONS: dict[str, type[np.floating]] = {"float64": np.float64, "float32": np.float32}
#: The first Rerun whose viewer draws float32 series where they are: 0.41's and 0.46's draw a
#: float32 component mapped onto a plot's lines squeezed in time (seen in screenshots).
FLOAT32_RERUN = (0, 47)


def rerun_version() -> tuple[int, int]:
    """The (major, minor) of the installed rerun-sdk."""
    found = re.match(r"(\d+)\.(\d+)", rr.__version__)
    return (int(found[1]), int(found[2])) if found else (0, 0)


class Recorder(Sink):
    """A sink that streams one run into a Rerun recording, block by block.

    Args:
        recording: The stream to log to (see :func:`open_recording`).
        prefix: Entity prefix of the run, e.g. ``runs/tdtzd-u``; ``runs/<solver name>`` by default.
            Recorders sharing a recording need distinct prefixes.
        robot: Log the robot's URDF visuals and animate its joints.
        blueprint: Send the default blueprint (covering every run of the recording) at the start
            (see :func:`send_default_blueprint` for many runs into one file).
        close: Close the recording's sinks (file, connection) when the run ends; set by
            :meth:`to_file`. Leave it ``False`` when several runs share the recording.
        path_samples: Most points of the static desired-path line strip (one per step up to this).
            A periodic path (:attr:`~zdpin.paths.DesiredPath.period`) is drawn over its first lap,
            which the later laps retrace: a 60 s run of a 10 s circle draws 10,001 points, not 60,001.
        flush_steps, flush_seconds: Blocks are gathered and sent once this many steps have come
            or this long [s] after the last send, whichever first (fewer, larger ``send_columns``
            calls: each costs ~0.15 ms whatever its length; a connected viewer still fills in
            several times a second). The end of the run, also a failed one, sends the rest.
        trace_spacing: The end-effector trace, the tip marker and the target marker (drawings:
            ``P/trace``, ``P/ee``, ``P/target``; ``P/path`` is the desired path) keep a point each
            time they have gone this far [m], the two markers also at the end of every send; 0
            keeps every step.
        robot_tolerance: The drawn robot's joint transforms are logged once the joints have moved
            this much [rad or m] since the last logged pose, and at the end of every send, so the
            drawing is never further than this from any step (the q plot has every step); 0
            logs every step.
        precision: The plotted series' values in the file (``P/series``, every step):
            ``"float64"``, the run's values to the last bit, as :func:`read_scalars` gives them
            back; ``"float32"``, each rounded to float32 (7 significant digits, as the 3-D
            drawings are), a third fewer bytes a step and a cheaper recording (docs/performance.md,
            "Stop 27"); it needs rerun-sdk 0.47 or newer, whose viewer draws float32 series right.
            The run's result keeps float64 either way.

    Example:
        >>> rec = Recorder.to_file("run.rrd")  # doctest: +SKIP
        >>> run(robot, path, "tdtzd-u", sinks=[rec], h=0.3)  # doctest: +SKIP
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        prefix: str | None = None,
        *,
        robot: bool = True,
        blueprint: bool = True,
        close: bool = False,
        path_samples: int = 100_000,
        flush_steps: int = 20_000,
        flush_seconds: float = 0.2,
        trace_spacing: float = 1e-3,
        robot_tolerance: float = 1e-3,
        precision: str = "float64",
    ) -> None:
        if not isinstance(recording, rr.RecordingStream):
            raise ConfigError(f"recording must be a rerun.RecordingStream, got {type(recording).__name__}")
        if is_closed(recording):
            raise StateError(
                "the recording was closed (close_recording): nothing more can be written to it; open a new one"
            )
        check_count("path_samples", path_samples, 2)
        check_count("flush_steps", flush_steps, 1)
        check_nonneg("flush_seconds", flush_seconds, " [s]")
        check_nonneg("trace_spacing", trace_spacing, " [m]")
        check_nonneg("robot_tolerance", robot_tolerance, " [rad or m]")
        check_choice("precision", precision, tuple(_PRECISIONS))
        if precision == "float32" and rerun_version() < FLOAT32_RERUN:
            raise ConfigError(
                f"precision='float32' needs rerun-sdk >= {'.'.join(map(str, FLOAT32_RERUN))}, this is "
                f"{rr.__version__}: its viewer draws float32 series at the wrong times; record float64"
            )
        self.recording = recording
        self.prefix = check_prefix(prefix) if prefix is not None else None
        self.log_robot = robot
        self.send_blueprint = blueprint
        self.close_at_end = close
        self.path_samples = int(path_samples)
        self.flush_steps = int(flush_steps)
        self.flush_seconds = float(flush_seconds)
        self.trace_spacing = float(trace_spacing)
        self.robot_tolerance = float(robot_tolerance)
        self.precision = precision
        self._dtype = _PRECISIONS[precision]
        self.steps_logged = 0  #: steps sent to the recording so far
        self._pending: list[dict[str, Array]] = []
        self._pending_k0 = 0
        self._pending_steps = 0
        self._pending_events: list[Event] = []
        self._last_send = time.perf_counter()
        self._started = False
        self._closed = False
        self._events_logged = 0
        self._thin = {  # the 3-D drawings logged at a spatial resolution, not every step
            "trace": _Thinning(self.trace_spacing, euclidean=True, keep_last=False),
            "target": _Thinning(self.trace_spacing, euclidean=True, keep_last=True),
            "robot": _Thinning(self.robot_tolerance, euclidean=False, keep_last=True),
        }
        self._batch: tuple[dict[str, Array], set[str]] | None = None  # the send under way

    @classmethod
    def to_file(
        cls,
        path: str | os.PathLike[str],
        prefix: str | None = None,
        *,
        application_id: str = APPLICATION_ID,
        recording_id: str | None = None,
        **options: Any,
    ) -> Recorder:
        """A recorder of a new recording (own id) saved to an ``.rrd`` file, closed at the end.

        ``options`` are those of the constructor.
        """
        rec = open_recording(application_id, recording_id, save=path)
        return cls(rec, prefix, close=True, **options)

    # -- Sink -------------------------------------------------------------------------------------

    def on_start(self, info: RunInfo) -> None:
        """Log the static content: settings, robot, desired path, styles; send the blueprint."""
        if self._started:
            raise StateError("a Recorder records one run; make a new Recorder for the next run")
        self._started = True
        self.prefix = self.prefix or "runs/" + re.sub(r"[^A-Za-z0-9_.\-]", "_", info.solver.name)
        if is_closed(self.recording):
            raise StateError(
                "the recording was closed (close_recording): nothing more can be written to it; open a new one"
            )
        runs = recorded_runs(self.recording)
        if self.prefix in runs:
            raise ConfigError(
                f"entity prefix {self.prefix!r} is already used in this recording; give each run its own prefix"
            )
        runs[self.prefix] = None
        self._P: str = self.prefix
        self._color = _PALETTE[(len(runs) - 1) % len(_PALETTE)]
        self._info = info
        self._robot = info.robot
        self._tau = info.options.period
        self._coords = task_positions(info.robot, info.q0)
        self._limited = info.robot.limited.names
        self._margins = info.robot.limit_margins
        self._other_series = [
            s.name
            for s in records.SERIES
            if s.name not in _DRAWN and (not s.optional or info.settings.get(s.name) is not None)
        ]
        self._signal_entities = tuple(f"signals/{name}" for name in self._other_series)
        self._plots = [name for name in PLOTS if name != MARGINS or self._limited]
        self._label = run_label(self._P)
        # pinv_error is only computed on request (an SVD per step); penrose2 is zd, ‖X J X − X‖, recorded once
        self._residual_names = [
            r for r in RESIDUAL_NAMES if r != "penrose2" and (r != "pinv_error" or info.options.pinv_error)
        ]
        self._log_settings(info)
        self._joints = JointSet([])
        self._joint_columns: list[int] = []  # column of each animated joint in joint_angles(q)
        if self.log_robot:
            try:
                self._log_robot(info.robot, info.options.progress)
            except Exception as exc:  # a URDF Rerun cannot read must not stop the run
                warnings.warn(
                    f"the robot is not drawn: Rerun could not load {info.robot.urdf_path}: {exc}",
                    ZdpinWarning,
                    stacklevel=2,
                )
                self._joint_columns = []
        path_points = self._log_path(info)
        self._log_styles(info.robot)
        runs[self._P] = view = camera(info.robot, info.q0, path_points)
        self.recording.send_property(
            self._property_name("view"), columns.properties({"position": view[0], "look_target": view[1]})
        )
        self._last_send = time.perf_counter()
        if self.send_blueprint:
            send_default_blueprint(self.recording)

    def on_block(self, block: StepBlock) -> None:
        """Take one block of steps.

        What has gathered is sent once it is ``flush_steps`` long or ``flush_seconds`` old (a few
        ``send_columns`` calls).
        """
        if self._closed:
            return
        n = len(block)
        part = {  # copies: the loop reuses its block buffers
            "t": np.array(block.t, dtype=float),
            "ee": self._coords(block.f),
            "target": self._coords(block.r_d),
            "error/log10_norm": np.log10(np.maximum(block.error_norm, _LOG10_FLOOR)),
            "error/eps": np.array(block.eps, dtype=float),
            "joints/q": self._robot.joint_angles(block.q),  # one angle per joint
            "joints/qdot": np.array(block.qdot, dtype=float),
            "diagnostics/residuals": self._residuals(block),
            "diagnostics/conditioning": np.column_stack([block.sigma_min, block.manipulability]),
            "diagnostics/command": np.column_stack([block.scale, block.damped, nullspace_norm(block)]),
        }
        if self._limited:
            part[MARGINS] = self._margins(block.q)
        for name in self._other_series:
            part[f"signals/{name}"] = np.asarray(getattr(block, name), dtype=float)
        if self._pending and block.k0 != self._pending_k0 + self._pending_steps:
            self._send()  # not contiguous (should not happen): send what came before
        if not self._pending:
            self._pending_k0 = block.k0
        self._pending.append(part)
        self._pending_steps += n
        self._pending_events.extend(block.events)
        if self._pending_steps >= self.flush_steps or time.perf_counter() - self._last_send >= self.flush_seconds:
            self._send()

    def _send(self) -> None:
        """Send the gathered steps: one ``send_columns`` call per entity, columns made without a copy.

        The gathered block is cleared only once every entity has it: a send that fails or is
        interrupted part-way resumes at the first entity that has not got it, so the recording never
        loses (nor doubles) a step the run handed on.
        """
        if not self._pending:
            return
        parts, k0, n = self._pending, self._pending_k0, self._pending_steps
        if self._batch is None:
            data = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
            # the steps each drawing is logged at
            data["trace rows"] = self._thin["trace"].rows(data["ee"])
            # the tip marker: the trace's steps and the last one (its lag stays within the trace's)
            data["ee rows"] = np.union1d(data["trace rows"], [len(data["t"]) - 1])
            data["target rows"] = self._thin["target"].rows(data["target"])
            if self._joint_columns:
                data["robot rows"] = self._thin["robot"].rows(data["joints/q"][:, self._joint_columns])
            self._batch = (data, set())
        data, sent = self._batch
        P, rec = self._P, self.recording
        idx = [_times(data["t"])]
        if self._joint_columns and "robot/joints" not in sent:
            rows = data["robot rows"]
            t, q = self._joints.transforms(data["joints/q"][rows][:, self._joint_columns])
            robot_idx = [_times(data["t"][rows])]
            for j, joint in enumerate(self._joints.joints):  # one entity per joint: its frames on every row
                if joint.entity in sent:
                    continue
                cols = [columns.translations(t[:, j]), columns.quaternions(q[:, j])]
                cols += columns.frames(joint.parent, joint.child, rows.size)
                rec.send_columns(joint.entity, indexes=robot_idx, columns=cols)
                sent.add(joint.entity)
            sent.add("robot/joints")
        for name, points in (("trace", "ee"), ("ee", "ee"), ("target", "target")):  # the thinned drawings
            keep = data[f"{name} rows"]
            if name not in sent and keep.size:
                positions = columns.positions(data[points][keep])
                rec.send_columns(f"{P}/{name}", indexes=[_times(data["t"][keep])], columns=[positions])
            sent.add(name)
        if SERIES not in sent:  # the plotted series: one entity, a component each
            plots = [columns.scalars(data[name], columns.series(name), self._dtype) for name in self._plots]
            rec.send_columns(f"{P}/{SERIES}", indexes=idx, columns=plots)
            sent.add(SERIES)
        for name in self._signal_entities:
            if name not in sent:
                rec.send_columns(f"{P}/{name}", indexes=idx, columns=[columns.scalars(data[name])])
                sent.add(name)
        if "events" not in sent:
            self._log_events(self._pending_events)
            sent.add("events")
        self._pending, self._pending_steps, self._pending_events, self._batch = [], 0, [], None
        self.steps_logged = k0 + n
        self._last_send = time.perf_counter()

    def on_end(self, result: RunResult) -> None:
        """Log the remaining events, the end of the run and its summary; flush (and close)."""
        if self._closed:
            return
        try:
            if self._started:
                self._send()
                self._log_events(result.events[self._events_logged :])
                self._log_end(result)
        finally:
            if self.close_at_end:
                self.close()
            else:
                flush_recording(self.recording)  # a failed write is reported when the recording closes

    def close(self) -> None:
        """Flush the recording and close its sinks (the file is complete afterwards)."""
        if self._closed:
            return
        self._closed = True
        close(self.recording)

    # -- static content ---------------------------------------------------------------------------

    def _log_settings(self, info: RunInfo) -> None:
        settings = jsonable(info.settings)
        text = f"# Run `{self._P}`\n\n```json\n{json.dumps(settings, indent=2)}\n```\n"
        self.recording.log(
            f"{self._P}/settings",
            rr.TextDocument(text, media_type="text/markdown"),
            static=True,
        )
        values = {"prefix": self._P, **flat(info.settings)}
        self.recording.send_property(self._property_name("settings"), columns.properties(values))

    def _property_name(self, what: str) -> str:
        return f"{self._P.replace('/', '.')}.{what}"

    def _log_robot(self, robot: Robot, progress: bool | None) -> None:
        self._joints, self._joint_columns = log_robot(self.recording, robot, self._P, progress)

    def _log_path(self, info: RunInfo) -> Array:
        tau, steps = info.options.period, info.steps
        lap = getattr(info.path, "period", None)  # a path object of its own may not say
        if lap is not None and steps >= 1:  # one lap at every t_k of it: the later laps retrace it
            steps = min(steps, math.ceil(lap / tau - 1e-9))
        duration = steps * tau
        samples = min(steps + 1, self.path_samples) if steps >= 1 else 2
        pts = np.asarray(info.path.polyline(duration, samples=samples), dtype=float).copy()
        if info.robot.task == "planar":
            pts[:, 2] = self._coords.z
        self.recording.log(
            f"{self._P}/path",
            rr.LineStrips3D([pts], colors=[(120, 210, 120)], radii=rr.Radius.ui_points(3.0)),
            static=True,
        )
        return pts

    def _log_styles(self, robot: Robot) -> None:
        P, rec, lab, color = self._P, self.recording, self._label, self._color
        rec.log(
            f"{P}/ee",
            rr.Points3D.from_fields(radii=rr.Radius.ui_points(7.0), colors=[color]),
            static=True,
        )
        rec.log(
            f"{P}/target",
            rr.Points3D.from_fields(radii=rr.Radius.ui_points(5.0), colors=[(60, 180, 60)]),
            static=True,
        )
        rec.log(
            f"{P}/trace",
            rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.5), colors=[color]),
            static=True,
        )
        axes = ["x", "y", "z", "rx", "ry", "rz"][: robot.m] if robot.task != "planar" else ["x", "y"]
        joints = robot.joint_names
        styles = {
            "error/log10_norm": [f"log10 ‖ε‖ {lab}"],
            "error/eps": [f"ε_{a} {lab}" for a in axes],
            "joints/q": joints,
            "joints/qdot": [f"{j} (rate)" for j in joints],
            "diagnostics/residuals": [f"{_RESIDUAL_LABEL.get(r, r)} {lab}" for r in self._residual_names],
            "diagnostics/conditioning": [f"σ_min(J) {lab}", f"manipulability {lab}"],
            "diagnostics/command": [f"velocity scale {lab}", f"damped {lab}", f"‖(I − XJ) z‖ {lab}"],
        }
        if self._limited:
            styles[MARGINS] = [f"{j} margin" for j in self._limited]
        # the legends, and the run's colour for log10 ‖ε‖ (the plot every run shares; the others
        # colour each series apart); the blueprint's views map them onto their lines
        rgba = (color[0] << 24) | (color[1] << 16) | (color[2] << 8) | 0xFF
        style = [columns.static(columns.series(name, "names"), pa.array(n, pa.string())) for name, n in styles.items()]
        style.append(columns.static(columns.series("error/log10_norm", "colors"), pa.array([rgba], pa.uint32())))
        rec.log(f"{P}/{SERIES}", style, static=True)

    # -- per block --------------------------------------------------------------------------------

    def _residuals(self, block: StepBlock) -> Array:
        out = np.full((len(block), len(self._residual_names)), np.nan)
        for i, name in enumerate(self._residual_names):
            values = block.residuals.get(name)
            if values is not None and np.shape(values) == (len(block),):
                out[:, i] = values
        return out

    def _log_events(self, events: Sequence[Event]) -> None:
        if not events:
            return
        steps = np.array([e.step for e in events])
        self.recording.send_columns(
            f"{self._P}/events",
            indexes=[_times(self._tau * steps)],
            columns=rr.TextLog.columns(
                text=[f"{e.kind}: {e.message}" for e in events],
                level=[_EVENT_LEVEL.get(e.kind, rr.TextLogLevel.INFO) for e in events],
            ),
        )
        self._events_logged += len(events)

    def _log_end(self, result: RunResult) -> None:
        raw = result.summary()
        raw.pop("events", None)  # logged one by one
        raw["steps_recorded"] = self.steps_logged
        summary = jsonable(raw)
        # at the last step recorded, or after a divergence at the step that failed
        last = max([self.steps_logged - 1, 0, *(int(e.step) for e in result.events)])
        level = rr.TextLogLevel.INFO if result.status == "ok" else rr.TextLogLevel.ERROR
        n = self.steps_logged
        recorded = f"{n} samples recorded (k = 0 … {n - 1})" if n else "no sample recorded"
        text = (
            f"run {result.status}: {recorded}, "
            f"max ‖ε‖ = {result.max_error:.3g} m, "
            f"final ‖ε‖ = {result.final_error:.3g} m" + (f" ({result.error})" if result.error else "")
        )
        self.recording.send_columns(
            f"{self._P}/events",
            indexes=[_times(self._tau * np.array([last]))],
            columns=rr.TextLog.columns(text=[text], level=[level]),
        )
        body = json.dumps(summary, indent=2)
        doc = f"# Run `{self._P}`: {result.status}\n\n```json\n{body}\n```\n"
        self.recording.log(f"{self._P}/summary", rr.TextDocument(doc, media_type="text/markdown"), static=True)
        self.recording.send_property(self._property_name("summary"), columns.properties(flat(raw)))
