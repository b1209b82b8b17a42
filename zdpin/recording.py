"""Stream runs into Rerun recordings: the animated robot, both paths, every signal.

The only module of zdpin that imports rerun. A :class:`Recorder` is a sink of the MVN loop
(:func:`zdpin.control.run`): it logs the robot's URDF, the desired path and the settings once
(static), then sends each block of steps with ``send_columns`` (a few calls per block, not one
``log`` per step) on a ``time`` timeline [s] and a ``step`` timeline, so a connected viewer fills
in while the run goes.

Entities of one run, under its prefix ``P`` (``runs/<solver>`` by default)::

    P/robot/...               URDF visuals, fixed and locked joints (static)
    P/robot/joints            each moving joint's Transform3D (URDF frames) at every step
    P/path                    desired path (static line strip)
    P/trace, P/ee, P/target   end-effector trace (shown up to the time cursor), current tip, target
    P/error/norm, P/error/eps ‖ε‖ [m] and ε per axis
    P/error/log10_norm        log10 ‖ε‖ (Rerun 0.41 plots have no log axis)
    P/joints/q, P/joints/qdot one series per moving joint [rad, rad/s]
    P/diagnostics/residuals   the solver residuals of zdpin.diagnostics
    P/diagnostics/conditioning σ_min(J), manipulability
    P/diagnostics/command     velocity-limit scale, damped-fallback flag
    P/events                  text log: near-singularity entered/left, joint limits, divergence, end
    P/settings, P/summary     text documents (also sent as recording properties)

Several recorders can share one recording (different prefixes) to compare runs side by side.
:func:`open_recording` makes a stream with its own recording id that saves, spawns the native
viewer, connects to a running one or serves the web viewer; :func:`show_notebook` shows a saved
recording in Jupyter, offline.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import uuid
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from zdpin.control import RESIDUAL_NAMES, Event, RunInfo, RunResult, Sink, StepBlock
from zdpin.errors import ConfigError, StateError, ZdpinWarning
from zdpin.nullspace import limit_margins, limited_joints

if TYPE_CHECKING:
    from rerun.notebook import Viewer

    from zdpin.robot import Robot

__all__ = [
    "APPLICATION_ID",
    "STEP",
    "TIME",
    "Recorder",
    "View",
    "close_recording",
    "default_blueprint",
    "open_recording",
    "open_recording_from_args",
    "read_scalar_rows",
    "read_scalars",
    "run_label",
    "runs_in",
    "show_notebook",
]

Array = np.ndarray

#: Timelines every step is logged on.
TIME = "time"  # duration [s]
STEP = "step"  # sequence k = 0 … N

APPLICATION_ID = "zdpin"
_DEFAULT_GRPC = "rerun+http://127.0.0.1:9876/proxy"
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
}
_SCALAR_SERIES = (
    "error/norm",
    "error/log10_norm",
    "error/eps",
    "joints/q",
    "joints/qdot",
    "diagnostics/residuals",
    "diagnostics/conditioning",
    "diagnostics/command",
)
#: Also recorded when the arm has joints with position limits: distance to the nearest limit [rad or m].
_MARGINS = "joints/limit_margin"
_PREFIX_PART = re.compile(r"^[A-Za-z0-9_.\-]+$")
#: A 3-D view's camera: eye position and look target [m].
View = tuple[tuple[float, float, float], tuple[float, float, float]]
# runs recorded into each recording (by recording id) and their cameras, for the default blueprint
_RUNS: dict[str, dict[str, View | None]] = {}


def _check_prefix(prefix: str) -> str:
    parts = [p for p in prefix.strip().strip("/").split("/") if p]
    bad = [p for p in parts if not _PREFIX_PART.match(p)]
    if not parts or bad:
        raise ConfigError(
            f"entity prefix {prefix!r} must be one or more '/'-separated names made of letters, digits, '_', '-', '.'"
        )
    return "/".join(parts)


def run_label(prefix: str) -> str:
    """The short name of a run in legends: the last part of its prefix."""
    return prefix.rstrip("/").rsplit("/", 1)[-1]


# -- URDF joints ----------------------------------------------------------------------------------


def _quat_rpy(rpy: Sequence[float]) -> Array:
    """Quaternion (x, y, z, w) of the URDF rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def _quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a ⊗ b of quaternions (x, y, z, w) along the last axis, broadcast."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _rotate(q: Array, v: Array) -> Array:
    """Rotate the vector v (3,) by the unit quaternion q (x, y, z, w)."""
    u, w = q[:3], q[3]
    return np.asarray(v + 2.0 * np.cross(u, np.cross(u, v) + w * v))


@dataclass
class _Joint:
    """A URDF joint's parent→child transform as a function of its value."""

    name: str
    kind: str  # revolute, continuous, prismatic, fixed, ...
    parent: str  # prefixed frame names
    child: str
    xyz: Array
    quat: Array  # of the origin rotation
    axis: Array

    @property
    def moves(self) -> bool:
        return self.kind in ("revolute", "continuous", "prismatic")

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, 3) and quaternions (n, 4; xyzw) at the joint values [rad or m]."""
        t, q = _JointSet([self]).transforms(np.asarray(values, dtype=float).reshape(-1, 1))
        return t[:, 0], q[:, 0]


class _JointSet:
    """Several joints' parent→child transforms at once, for a block of joint values.

    A revolute joint at angle θ turns by q_o ⊗ (sin(θ/2) u, cos(θ/2)) = cos(θ/2) A + sin(θ/2) B,
    with q_o its origin rotation, u its axis, A = q_o and B = q_o ⊗ (u, 0); a prismatic joint at
    d moves its child by d R_o u.
    """

    def __init__(self, joints: Sequence[_Joint]) -> None:
        self.joints = list(joints)
        J = len(self.joints)
        self.xyz = np.array([j.xyz for j in joints]).reshape(J, 3)
        self.A = np.array([j.quat for j in joints]).reshape(J, 4)
        self.B = np.zeros((J, 4))
        self.slide = np.zeros((J, 3))
        self.revolute = np.zeros(J, dtype=bool)
        for i, j in enumerate(joints):
            if j.kind in ("revolute", "continuous"):
                self.B[i] = _quat_mul(j.quat, np.append(j.axis, 0.0))
                self.revolute[i] = True
            elif j.kind == "prismatic":
                self.slide[i] = _rotate(j.quat, j.axis)
        self.turns = bool(self.revolute.any())
        self.slides = bool(self.slide.any())

    def transforms(self, values: Array) -> tuple[Array, Array]:
        """Translations (n, J, 3) and quaternions (n, J, 4; xyzw) at the values (n, J)."""
        n, J = values.shape
        t = np.broadcast_to(self.xyz, (n, J, 3))
        if self.slides:
            t = t + values[:, :, None] * self.slide
        if not self.turns:
            return t, np.broadcast_to(self.A, (n, J, 4))
        half = 0.5 * values[:, :, None]
        if not self.revolute.all():
            half = np.where(self.revolute[:, None], half, 0.0)  # other joints keep q_o
        return t, np.cos(half) * self.A + np.sin(half) * self.B


def _urdf_joints(tree: rr.urdf.UrdfTree, frame_prefix: str) -> list[_Joint]:
    joints = []
    for j in tree.joints():
        axis = np.array(j.axis, dtype=float)
        norm = float(np.linalg.norm(axis))
        joints.append(
            _Joint(
                name=j.name,
                kind=j.joint_type,
                parent=frame_prefix + j.parent_link,
                child=frame_prefix + j.child_link,
                xyz=np.array(j.origin_xyz, dtype=float),
                quat=_quat_rpy(j.origin_rpy),
                axis=axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]),
            )
        )
    return joints


@contextlib.contextmanager
def _package_path(robot: Robot) -> Iterator[None]:
    """Resolve ``package://`` mesh URIs against the robot's package folders (while parsing and
    streaming a URDF: Rerun reads the meshes lazily)."""
    old = os.environ.get("ROS_PACKAGE_PATH")
    dirs = [str(d) for d in robot.package_dirs]
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([*dirs, *([old] if old else [])])
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ROS_PACKAGE_PATH", None)
        else:
            os.environ["ROS_PACKAGE_PATH"] = old


# -- the recorder ---------------------------------------------------------------------------------


class Recorder(Sink):
    """A sink that streams one run into a Rerun recording, block by block.

    Args:
        recording: The stream to log to (see :func:`open_recording`).
        prefix: Entity prefix of the run, e.g. ``runs/tdtzd-u``; ``runs/<solver name>`` by default.
            Recorders sharing a recording need distinct prefixes.
        robot: Log the robot's URDF visuals and animate its joints.
        blueprint: Send the default blueprint (covering every run of the recording) at the start.
        close: Close the recording's sinks (file, connection) when the run ends; set by
            :meth:`to_file`. Leave it ``False`` when several runs share the recording.
        path_samples: Most points of the static desired-path line strip (one per step up to this).
        flush_steps, flush_seconds: Blocks are gathered and sent once this many steps have come
            or this long [s] after the last send, whichever first (fewer, larger ``send_columns``
            calls; a connected viewer still fills in several times a second). The end of the
            run, also a failed one, sends the rest.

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
        flush_steps: int = 5000,
        flush_seconds: float = 0.2,
    ) -> None:
        if not isinstance(recording, rr.RecordingStream):
            raise ConfigError(f"recording must be a rerun.RecordingStream, got {type(recording).__name__}")
        if path_samples < 2:
            raise ConfigError(f"path_samples must be >= 2, got {path_samples!r}")
        if not (isinstance(flush_steps, int) and flush_steps >= 1):
            raise ConfigError(f"flush_steps must be an integer >= 1, got {flush_steps!r}")
        if not (math.isfinite(flush_seconds) and flush_seconds >= 0):
            raise ConfigError(f"flush_seconds must be a finite value >= 0, got {flush_seconds!r}")
        self.recording = recording
        self.prefix = _check_prefix(prefix) if prefix is not None else None
        self.log_robot = robot
        self.send_blueprint = blueprint
        self.close_at_end = close
        self.path_samples = int(path_samples)
        self.flush_steps = flush_steps
        self.flush_seconds = float(flush_seconds)
        self.steps_logged = 0  #: steps sent to the recording so far
        self._pending: list[dict[str, Array]] = []
        self._pending_k0 = 0
        self._pending_steps = 0
        self._pending_events: list[Event] = []
        self._last_send = time.perf_counter()
        self._started = False
        self._closed = False
        self._events_logged = 0
        self._frames: dict[int, tuple[pa.Array, pa.Array]] = {}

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
        runs = _RUNS.setdefault(self.recording.get_recording_id(), {})
        if self.prefix in runs:
            raise ConfigError(
                f"entity prefix {self.prefix!r} is already used in this recording; give each run its own prefix"
            )
        runs[self.prefix] = None
        self._P: str = self.prefix
        self._color = _PALETTE[(len(runs) - 1) % len(_PALETTE)]
        self._info = info
        self._robot = info.robot
        self._tau = info.options.tau
        self._coords = _task_positions(info.robot, info.q0)
        self._limited = limited_joints(info.robot)
        self._label = run_label(self._P)
        # pinv_error is only computed on request (an SVD per step)
        self._residual_names = [r for r in RESIDUAL_NAMES if r != "pinv_error" or info.options.pinv_error]
        self._log_settings(info)
        self._joints = _JointSet([])
        self._joint_columns: list[int] = []  # column of each animated joint in joint_angles(q)
        if self.log_robot:
            try:
                self._log_robot(info.robot)
            except Exception as exc:  # a URDF Rerun cannot read must not stop the run
                warnings.warn(
                    f"the robot is not drawn: Rerun could not load {info.robot.urdf_path}: {exc}",
                    ZdpinWarning,
                    stacklevel=2,
                )
                self._joint_columns = []
        path_points = self._log_path(info)
        self._log_styles(info.robot)
        runs[self._P] = view = _camera(info.robot, info.q0, path_points)
        self.recording.send_property(self._property_name("view"), rr.AnyValues(position=view[0], look_target=view[1]))
        self._last_send = time.perf_counter()
        if self.send_blueprint:
            self.recording.send_blueprint(
                default_blueprint(list(runs), views=runs), make_active=True, make_default=True
            )

    def on_block(self, block: StepBlock) -> None:
        """Take one block of steps; send what has gathered once it is ``flush_steps`` long or
        ``flush_seconds`` old (a few ``send_columns`` calls)."""
        if self._closed:
            return
        n = len(block)
        err = np.array(block.error_norm, dtype=float)
        part = {  # copies: the loop reuses its block buffers
            "t": np.array(block.t, dtype=float),
            "ee": self._coords(block.f),
            "target": self._coords(block.r_d),
            "error/norm": err,
            "error/log10_norm": np.log10(np.maximum(err, _LOG10_FLOOR)),
            "error/eps": np.array(block.eps, dtype=float),
            "joints/q": self._robot.joint_angles(block.q),  # one angle per joint
            "joints/qdot": np.array(block.qdot, dtype=float),
            "diagnostics/residuals": self._residuals(block),
            "diagnostics/conditioning": np.column_stack([block.sigma_min, block.manipulability]),
            "diagnostics/command": np.column_stack([block.scale, block.damped.astype(float), _nullspace_norm(block)]),
        }
        if self._limited:
            part[_MARGINS] = limit_margins(self._robot, block.q)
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
        """Send the gathered steps: one ``send_columns`` call per entity."""
        if not self._pending:
            return
        parts, k0, n = self._pending, self._pending_k0, self._pending_steps
        self._pending, self._pending_steps = [], 0
        data = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        P, rec = self._P, self.recording
        steps = np.arange(k0, k0 + n)
        idx = [rr.TimeColumn(STEP, sequence=steps), rr.TimeColumn(TIME, duration=data["t"])]
        if self._joint_columns:  # all moving joints in one entity: row k·J + j is joint j at step k
            J = len(self._joint_columns)
            t, q = self._joints.transforms(data["joints/q"][:, self._joint_columns])
            parent, child = self._frame_columns(n)
            cols = rr.Transform3D.columns(
                translation=t.reshape(-1, 3).astype(np.float32),
                quaternion=q.reshape(-1, 4).astype(np.float32),
                parent_frame=parent,
                child_frame=child,
            )
            rep = [
                rr.TimeColumn(STEP, sequence=np.repeat(steps, J)),
                rr.TimeColumn(TIME, duration=np.repeat(data["t"], J)),
            ]
            rec.send_columns(f"{P}/robot/joints", indexes=rep, columns=cols)
        for name in ("ee", "trace", "target"):
            positions = data["target" if name == "target" else "ee"]
            rec.send_columns(f"{P}/{name}", indexes=idx, columns=rr.Points3D.columns(positions=positions))
        for name in (*_SCALAR_SERIES, _MARGINS) if self._limited else _SCALAR_SERIES:
            cols = rr.Scalars.columns(scalars=data[name])
            rec.send_columns(f"{P}/{name}", indexes=idx, columns=cols)
        events, self._pending_events = self._pending_events, []
        self._log_events(events)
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
                self.recording.flush()

    def close(self) -> None:
        """Flush the recording and close its sinks (the file is complete afterwards)."""
        if self._closed:
            return
        self._closed = True
        close_recording(self.recording)

    # -- static content ---------------------------------------------------------------------------

    def _log_settings(self, info: RunInfo) -> None:
        settings = _jsonable(info.settings)
        text = f"# Run `{self._P}`\n\n```json\n{json.dumps(settings, indent=2)}\n```\n"
        self.recording.log(
            f"{self._P}/settings",
            rr.TextDocument(text, media_type="text/markdown"),
            static=True,
        )
        flat = {"prefix": self._P, **_flat(info.settings)}
        self.recording.send_property(self._property_name("settings"), rr.AnyValues(**flat))

    def _property_name(self, what: str) -> str:
        return f"{self._P.replace('/', '.')}.{what}"

    def _log_robot(self, robot: Robot) -> None:
        P, rec = self._P, self.recording
        with _package_path(robot):
            tree = rr.urdf.UrdfTree.from_file_path(robot.urdf_path, frame_prefix=f"{P}/")
            visuals = (  # under the run's prefix; collision geometry is left out
                c.with_entity_path(f"/{P}/robot{c.entity_path}")
                for c in tree.stream(include_joint_transforms=False)
                if "/collision_geometries" not in c.entity_path
            )
            rr.send_chunks(visuals, recording=rec)
        root = f"{P}/{tree.root_link().name}"
        # the URDF's root link is Pinocchio's world: attach it to the run's entity frame
        rec.log(
            f"{P}/robot/root",
            rr.Transform3D(parent_frame=f"tf#/{P}", child_frame=root),
            static=True,
        )
        model = robot.model
        animated = []
        for j in _urdf_joints(tree, f"{P}/"):
            if j.moves and j.name in robot.joint_names:
                animated.append(j)
                self._joint_columns.append(int(model.joints[model.getJointId(j.name)].idx_v))
                continue
            # fixed joints ignore the value; locked ones stay at theirs
            value = float(robot.locked.get(j.name, 0.0))
            t, q = j.transforms(np.array([value]))
            rec.log(
                f"{P}/robot/static/{j.name}",
                rr.Transform3D(translation=t[0], quaternion=q[0], parent_frame=j.parent, child_frame=j.child),
                static=True,
            )
        self._joints = _JointSet(animated)

    def _log_path(self, info: RunInfo) -> Array:
        duration = info.steps * info.options.tau
        samples = min(info.steps + 1, self.path_samples) if info.steps >= 1 else 2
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
            "error/norm": [f"‖ε‖ {lab}"],
            "error/log10_norm": [f"log10 ‖ε‖ {lab}"],
            "error/eps": [f"ε_{a} {lab}" for a in axes],
            "joints/q": joints,
            "joints/qdot": [f"{j} (rate)" for j in joints],
            "diagnostics/residuals": [f"{r} {lab}" for r in self._residual_names],
            "diagnostics/conditioning": [f"σ_min(J) {lab}", f"manipulability {lab}"],
            "diagnostics/command": [f"velocity scale {lab}", f"damped {lab}", f"‖(I − XJ) z‖ {lab}"],
        }
        if self._limited:
            styles[_MARGINS] = [f"{j} margin" for j in self._limited]
        for name, names in styles.items():
            single = len(names) == 1
            rec.log(
                f"{P}/{name}",
                rr.SeriesLines(names=names, colors=[color] if single else None),
                static=True,
            )

    # -- per block --------------------------------------------------------------------------------

    def _frame_columns(self, n: int) -> tuple[pa.Array, pa.Array]:
        """Parent and child frame names of the animated joints' rows, cached per block length."""
        cached = self._frames.get(n)
        if cached is None:  # blocks have one length, the last one another
            joints = self._joints.joints
            cached = (
                pa.array([j.parent for j in joints] * n),
                pa.array([j.child for j in joints] * n),
            )
            if len(self._frames) > 2:
                self._frames.clear()
            self._frames[n] = cached
        return cached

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
            indexes=[
                rr.TimeColumn(STEP, sequence=steps),
                rr.TimeColumn(TIME, duration=self._tau * steps),
            ],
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
        summary = _jsonable(raw)
        # at the last step recorded, or after a divergence at the step that failed
        last = max([self.steps_logged - 1, 0, *(int(e.step) for e in result.events)])
        level = rr.TextLogLevel.INFO if result.status == "ok" else rr.TextLogLevel.ERROR
        text = (
            f"run {result.status}: {self.steps_logged} steps recorded, "
            f"max ‖ε‖ = {result.max_error:.3g} m, "
            f"final ‖ε‖ = {result.final_error:.3g} m" + (f" ({result.error})" if result.error else "")
        )
        self.recording.send_columns(
            f"{self._P}/events",
            indexes=[
                rr.TimeColumn(STEP, sequence=[last]),
                rr.TimeColumn(TIME, duration=[self._tau * last]),
            ],
            columns=rr.TextLog.columns(text=[text], level=[level]),
        )
        body = json.dumps(summary, indent=2)
        doc = f"# Run `{self._P}`: {result.status}\n\n```json\n{body}\n```\n"
        self.recording.log(f"{self._P}/summary", rr.TextDocument(doc, media_type="text/markdown"), static=True)
        self.recording.send_property(self._property_name("summary"), rr.AnyValues(**_flat(raw)))


class _TaskPositions:
    """Task values (N, m) → 3-D points (N, 3): planar tasks at the frame's height z."""

    def __init__(self, m: int, planar: bool, z: float) -> None:
        self.m, self.planar, self.z = m, planar, z

    def __call__(self, values: Array) -> Array:
        # float32: what Points3D stores anyway, and the cheapest to hand over
        if not self.planar:
            return np.asarray(values[:, :3], dtype=np.float32)
        pts = np.empty((values.shape[0], 3), dtype=np.float32)
        pts[:, :2] = values[:, :2]
        pts[:, 2] = self.z
        return pts


def _task_positions(robot: Robot, q0: Array) -> _TaskPositions:
    z = float(robot.placement(q0).translation[2])
    return _TaskPositions(robot.m, robot.task == "planar", z)


def _flat(values: dict[str, Any]) -> dict[str, Any]:
    """Property values: numbers as floats (NaN stays NaN), text, lists and dicts as JSON; no None.

    Rerun fixes the type of an ``AnyValues`` field by its first use in a process, so a field keeps
    one type from run to run.
    """
    out: dict[str, Any] = {}
    for key, value in values.items():
        if value is None:
            continue
        if isinstance(value, (bool, np.bool_)):
            out[key] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            out[key] = float(value)
        elif isinstance(value, str):
            out[key] = value
        else:
            out[key] = json.dumps(_jsonable(value))
    return out


def _camera(robot: Robot, q0: Array, path: Array) -> View:
    """A camera that frames the arm at q0 and the whole path: from above for planar arms."""
    robot.placement(q0)  # updates every frame placement
    frames = np.array([robot.data.oMf[i].translation for i in range(robot.model.nframes)])
    pts = np.vstack([frames, path[:, :3]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    size = max(float(np.linalg.norm(hi - lo)), 0.5)
    direction = np.array([0.25, -0.8, 1.6] if robot.task == "planar" else [1.2, -1.4, 0.9])
    eye = center + 1.1 * size * direction / np.linalg.norm(direction)
    return (
        (float(eye[0]), float(eye[1]), float(eye[2])),
        (float(center[0]), float(center[1]), float(center[2])),
    )


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


# -- recordings and blueprint ---------------------------------------------------------------------


def _nullspace_norm(block: StepBlock) -> Array:
    """‖(I − XJ) z‖ per step (zeros when the run has no secondary objective)."""
    v = block.nullspace_norm
    return np.asarray(v, dtype=float) if len(v) == len(block) else np.zeros(len(block))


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


def runs_in(rrd_path: str | os.PathLike[str]) -> list[str]:
    """The entity prefixes of the runs recorded in an ``.rrd`` file, in recording order."""
    return list(_runs_and_views(rrd_path))


def read_scalars(rrd_path: str | os.PathLike[str], entity: str) -> tuple[Array, Array]:
    """A scalar series of a saved recording: the steps k (n,) and the values (n, series), by step.

    Args:
        rrd_path: An ``.rrd`` file.
        entity: Entity path, e.g. ``runs/tdtzd-u/error/norm``.
    """
    target = "/" + entity.strip("/")
    steps: list[int] = []
    values: list[list[float]] = []
    for chunk in rr.chunk.RrdReader(Path(rrd_path)).stream():
        if chunk.entity_path != target or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names or STEP not in batch.schema.names:
            continue
        steps.extend(batch.column(STEP).to_pylist())
        values.extend(batch.column("Scalars:scalars").to_pylist())
    if not steps:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0))
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps, dtype=np.int64)[order], np.array(values, dtype=float)[order]


def read_scalar_rows(rrd_path: str | os.PathLike[str], entity: str) -> int:
    """How many steps a scalar series of a saved recording holds (0 if it has none)."""
    return int(read_scalars(rrd_path, entity)[0].size)


def _runs_and_views(rrd_path: str | os.PathLike[str]) -> dict[str, View | None]:
    """Prefix → camera of its 3-D view (as recorded), for each run of a file."""
    settings, views = [], {}
    for chunk in rr.chunk.RrdReader(Path(rrd_path)).stream():
        path = chunk.entity_path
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
    runs = _runs_and_views(path)
    blueprint = default_blueprint(list(runs), views=runs) if runs else None
    for entry in reader.recordings():
        rec = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id, send_properties=False)
        viewer.add_recording(rec, blueprint=blueprint)
        rr.send_chunks(reader.stream(store=entry), recording=rec)
        rec.flush()
    if display:
        viewer.display()
    return viewer
