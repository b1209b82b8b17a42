"""Robot arms from URDF through Pinocchio: task map f(q), Jacobian J, its time derivative J̇.

A :class:`Robot` holds one Pinocchio model and data (fixed base, chosen joints locked), the task
frame and the task kind, and offers what the MVN loop needs at each step: f(q), J(q) in
``LOCAL_WORLD_ALIGNED`` rows, J̇(q, v), the configuration step q ⊕ v·dt, limits, singular values.

Tasks (SPEC §3):

- ``planar``: the frame origin's (x, y), m = 2;
- ``position``: the frame origin's (x, y, z), m = 3;
- ``pose``: position and orientation, m = 6. The task value is ``[p, log3(R)]``; the error is
  ``[p_d − p, log3(R_d Rᵀ)]`` (world frame), whose rate is the frame's world angular velocity.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotFileError, RobotModelError, UnknownNameError, ZdpinWarning

TASKS: dict[str, tuple[int, ...]] = {
    "planar": (0, 1),
    "position": (0, 1, 2),
    "pose": (0, 1, 2, 3, 4, 5),
}
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_FLOATING = {"JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical", "JointModelSphericalZYX"}


@dataclass(frozen=True)
class KnownRobot:
    """A named arm: where its URDF is and how to use it by default.

    Attributes:
        urdf: Path of the URDF, relative to the robot directory of its source.
        source: ``"zdpin"`` (shipped in ``robots/``) or ``"example-robot-data"``.
        frame: Default task frame.
        task: Default task kind.
        lock: Joints locked by default (their value comes from the reference configuration).
        srdf: SRDF with a reference configuration, relative like ``urdf`` (or ``None``).
        reference: Name of the SRDF group state used as reference configuration.
        q_reference: Explicit reference configuration of the unlocked joints (overrides SRDF).
    """

    urdf: str
    source: str
    frame: str
    task: str = "position"
    lock: tuple[str, ...] = ()
    srdf: str | None = None
    reference: str = "default"
    q_reference: tuple[float, ...] | None = None


def _cs(angle: float) -> tuple[float, float]:
    """(cos, sin) coordinates of a continuous joint at ``angle`` [rad]."""
    return (math.cos(angle), math.sin(angle))


_S1_Q0 = (math.pi / 4, math.pi / 12, math.pi / 4, math.pi / 12, math.pi / 4)
_S2_Q0 = (math.pi / 6, math.pi / 6, math.pi / 6)

KNOWN_ROBOTS: dict[str, KnownRobot] = {
    "planar5": KnownRobot("planar5.urdf", "zdpin", "end_effector", "planar", q_reference=_S1_Q0),
    "planar3": KnownRobot("planar3.urdf", "zdpin", "end_effector", "planar", q_reference=_S2_Q0),
    "panda": KnownRobot(
        "panda_description/urdf/panda.urdf",
        "example-robot-data",
        "panda_hand_tcp",
        lock=("panda_finger_joint1", "panda_finger_joint2"),
        srdf="panda_description/srdf/panda.srdf",
    ),
    "ur3": KnownRobot(
        "ur_description/urdf/ur3_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "ur5": KnownRobot(
        "ur_description/urdf/ur5_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "ur10": KnownRobot(
        "ur_description/urdf/ur10_robot.urdf",
        "example-robot-data",
        "tool0",
        q_reference=(0.0, -1.2, 1.5, -1.9, -1.57, 0.0),
    ),
    "kinova": KnownRobot(
        "kinova_description/robots/kinova.urdf",
        "example-robot-data",
        "j2s6s200_end_effector",
        # the SRDF's "arm_up" state lies outside joint 3's limits; continuous joints are (cos, sin)
        q_reference=(*_cs(0.21), 3.43, 1.5, *_cs(3.10), 4.43, *_cs(2.96)),
    ),
    "xarm7": KnownRobot(
        "xarm_description/urdf/xarm7.urdf",
        "example-robot-data",
        "link_eef",
        q_reference=(0.0, -0.4, 0.0, 0.6, 0.0, 1.0, 0.0),
    ),
    "z1": KnownRobot(
        "z1_description/urdf/z1.urdf",
        "example-robot-data",
        "gripperStator",
        lock=("jointGripper",),
        q_reference=(0.0, 1.0, -1.2, 0.3, 0.0, 0.0),
    ),
    "so101": KnownRobot(
        "so_arm_description/urdf/so101.urdf",
        "example-robot-data",
        "gripper_frame_link",
        lock=("gripper",),
        q_reference=(0.0, -0.8, 0.8, 0.6, 0.0),
    ),
    "talos_left_arm": KnownRobot(
        "talos_data/robots/talos_left_arm.urdf",
        "example-robot-data",
        "gripper_left_base_link",
        lock=("gripper_left_joint",),
        q_reference=(1.54, 1.42, -1.88, -0.63, -0.32, -0.38),
    ),
}


def robot_names() -> list[str]:
    """Names accepted by :func:`load_robot`, shipped arms first."""
    return list(KNOWN_ROBOTS)


def shipped_robots_dir() -> Path:
    """Folder of the shipped planar URDFs: inside the installed package, else the source tree."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "robots", here.parent / "robots"):
        if (candidate / "planar5.urdf").is_file():
            return candidate
    raise RobotFileError(f"the shipped robots are missing: looked in {here / 'robots'} and {here.parent / 'robots'}")


@cache
def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data (the ``package://`` root of its meshes)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError as exc:
        raise RobotFileError("example-robot-data is not installed: pip install example-robot-data") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share"))).resolve()
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotFileError(f"example-robot-data has no robots folder under {share}")
    return share


def _robot_file(entry: KnownRobot, relative: str) -> Path:
    if entry.source == "zdpin":
        return shipped_robots_dir() / relative
    return example_robot_data_share() / "example-robot-data" / "robots" / relative


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom reports its errors there)."""
    out: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no real stderr (some notebook kernels): nothing to capture
        yield out
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace").strip())


def _check_urdf_text(path: Path) -> None:
    """Raise RobotFileError for a missing, empty or malformed URDF, with the parser's reason."""
    if not path.exists():
        raise RobotFileError(f"URDF file not found: {path}")
    if not path.is_file():
        raise RobotFileError(f"URDF path is not a file: {path}")
    text = path.read_bytes()
    if not text.strip():
        raise RobotFileError(f"URDF file is empty: {path}")
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: an unknown declared encoding
        raise RobotFileError(f"malformed URDF XML in {path}: {exc}") from exc
    if root.tag != "robot":
        raise RobotFileError(f"{path} is not a URDF: its root element is <{root.tag}>, expected <robot>")


def _build_model(path: Path) -> pin.Model:
    _check_urdf_text(path)
    with _captured_stderr() as err:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    if failure is not None:
        detail = " ".join(s for s in [*err, str(failure)] if s)
        raise RobotFileError(f"cannot build a model from URDF {path}: {detail}") from failure
    return model


def _reference_from_srdf(model: pin.Model, srdf: Path, state: str) -> np.ndarray | None:
    with _captured_stderr():
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except (ValueError, RuntimeError):
            return None
    refs = model.referenceConfigurations
    return np.array(refs[state]) if state in refs else None


def _frame_id(model: pin.Model, name: str) -> int:
    """Index of the frame called ``name``; a body frame wins where a joint frame shares its name."""
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    order = [pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT]
    return min(matches, key=lambda i: order.index(model.frames[i].type) if model.frames[i].type in order else 9)


def _fill_reference(full: pin.Model, q_full: np.ndarray, entry: KnownRobot) -> None:
    """Write a known robot's reference (of the joints it does not lock by default) into q_full."""
    values = np.array(entry.q_reference, dtype=float)
    i = 0
    for j in range(1, full.njoints):
        if full.names[j] in entry.lock:
            continue
        joint = full.joints[j]
        q_full[joint.idx_q : joint.idx_q + joint.nq] = values[i : i + joint.nq]
        i += joint.nq
    if i != values.size:
        raise ConfigError(f"reference of {entry.urdf} has {values.size} values, expected {i}")


def _parse_q(values: Sequence[float] | np.ndarray, size: int, what: str) -> np.ndarray:
    q = np.asarray(values, dtype=float).reshape(-1)
    if q.shape != (size,):
        raise ConfigError(f"{what} must have {size} values, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ConfigError(f"{what} must be finite, got {q.tolist()}")
    return q


@dataclass
class Robot:
    """An arm, its task frame and task kind, on a Pinocchio model with fixed base.

    Build one with :func:`load_robot` (a name or a URDF path). The model is the URDF's with the
    ``locked`` joints removed (``buildReducedModel``), so q and v hold the moving joints only.

    Attributes:
        model: Pinocchio model of the moving joints.
        data: Its data (scratch space; a Robot is not thread-safe).
        frame: Task frame name; ``frame_id`` its index.
        task: ``planar``, ``position`` or ``pose``; ``m`` the task dimension.
        urdf_path: The URDF the model came from.
        package_dirs: Folders that ``package://`` URIs resolve against.
        locked: Locked joint name → value [rad or m].
        q_reference: Default start configuration (nq).
        name: Robot name.
    """

    model: pin.Model
    frame: str
    task: str
    urdf_path: Path
    package_dirs: tuple[Path, ...] = ()
    locked: Mapping[str, float] = field(default_factory=dict)
    q_reference: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; choose one of: {', '.join(TASKS)}")
        floating = [
            self.model.names[j] for j in range(1, self.model.njoints) if self.model.joints[j].shortname() in _FLOATING
        ]
        if floating:
            raise RobotModelError(
                f"{self.urdf_path.name} has a floating-base or multi-dof free joint ({', '.join(floating)}); "
                "zdpin needs a fixed-base arm: lock that joint or use a fixed-base URDF"
            )
        if self.model.nv == 0:
            raise RobotModelError(f"{self.urdf_path.name} has no moving joint")
        if not self.model.existFrame(self.frame):
            names = ", ".join(f.name for f in self.model.frames if f.name != "universe")
            raise UnknownNameError(f"unknown frame {self.frame!r} in {self.urdf_path.name}; frames: {names}")
        self.frame_id = _frame_id(self.model, self.frame)
        if self.model.frames[self.frame_id].parentJoint == 0:
            raise RobotModelError(
                f"frame {self.frame!r} is attached to the base: no joint moves it, so J is identically zero"
            )
        self.rows = np.array(TASKS[self.task])
        self.m = len(self.rows)
        self._bind_data()
        if self.q_reference is None:
            self.q_reference = self._default_reference()
        self.q_reference = self.check_q(self.q_reference, "q_reference")
        J = self.jacobian(self.q_reference)
        if not np.any(J):
            raise RobotModelError(
                f"the {self.task} task of frame {self.frame!r} does not depend on any joint (J = 0 at q_reference)"
            )

    def _bind_data(self) -> None:
        """Create data and the cached views into it (the frame placements, the task position)."""
        self.data = self.model.createData()
        self._oMf = self.data.oMf  # the frame placements of data (one lookup, not one per step)
        # A live view of the task frame's position in data (eigenpy maps the SE3 in place; the view
        # neither owns nor keeps data alive): kinematics copies it, 1 numpy call instead of 4.
        # Valid while self.data is this object: never assign self.data, call _bind_data.
        self._position = self._oMf[self.frame_id].translation[: min(self.m, 3)]

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        for key in ("data", "_oMf", "_position"):  # views into data do not survive a copy
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind_data()

    # -- sizes, names, limits ------------------------------------------------------------------------

    @property
    def nq(self) -> int:
        """Size of the configuration vector q."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of the velocity vector v (columns of J)."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in model order."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def frame_names(self) -> list[str]:
        """Every frame of the model."""
        return [f.name for f in self.model.frames]

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits (nq) [rad or m]; −inf where a coordinate has none (continuous joints)."""
        return self._limits()[0]

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits (nq) [rad or m]; +inf where a coordinate has none."""
        return self._limits()[1]

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint velocity limits (nv) [rad/s or m/s] from the URDF; +inf where the URDF gives none."""
        v = np.array(self.model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full(self.nq, -np.inf)
        hi = np.full(self.nq, np.inf)
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            if joint.nq == 1 and joint.nv == 1:  # revolute or prismatic with limits
                i = joint.idx_q
                lo[i] = self.model.lowerPositionLimit[i]
                hi[i] = self.model.upperPositionLimit[i]
        return lo, hi

    def _default_reference(self) -> np.ndarray:
        q = pin.neutral(self.model)
        lo, hi = self._limits()
        bounded = np.isfinite(lo) & np.isfinite(hi)
        # neutral outside the limits (e.g. the Panda's joint 4): take the middle of the range
        outside = bounded & ((q < lo) | (q > hi))
        q[outside] = 0.5 * (lo[outside] + hi[outside])
        return np.asarray(q)

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration (nq)."""
        return np.asarray(pin.neutral(self.model))

    def check_q(self, q: Sequence[float] | np.ndarray, what: str = "q") -> np.ndarray:
        """Validate a configuration: size nq, finite. Returns it as a float array."""
        return _parse_q(q, self.nq, what)

    def check_v(self, v: Sequence[float] | np.ndarray, what: str = "v") -> np.ndarray:
        """Validate a velocity: size nv, finite."""
        return _parse_q(v, self.nv, what)

    def limit_violations(self, q: np.ndarray) -> np.ndarray:
        """Amount by which each coordinate of q lies outside its limits (0 inside) [rad or m]."""
        return np.maximum(self.lower - q, 0.0) + np.maximum(q - self.upper, 0.0)

    # -- kinematics --------------------------------------------------------------------------------------

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task value f(q) and task Jacobian J(q) (m × nv) in one forward pass.

        The rows of J are the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian rows of the task: J v is the
        velocity of the frame origin (and, for poses, its world angular velocity).
        """
        J6 = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, _LWA)
        if self.m == 6:
            return self._task_value(), J6
        # the task rows are the first m (TASKS): a slice, not a fancy-indexed copy; f is a copy of
        # the live position view (the next forward pass overwrites the view)
        return self._position.copy(), J6[: self.m]

    def _task_value(self) -> np.ndarray:
        M = self._oMf[self.frame_id]
        if self.task == "pose":
            return np.concatenate([M.translation, pin.log3(M.rotation)])
        return M.translation[: self.m].copy()

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Task value f(q): position (m = 2, 3) or ``[p, log3(R)]`` (m = 6)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._task_value()

    def placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the task frame."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.SE3(self.data.oMf[self.frame_id])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian J(q) (m × nv)."""
        return self.kinematics(q)[1]

    def jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Time derivative J̇ of the task Jacobian along the motion (q, v) (m × nv)."""
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, v)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        dJ = pin.getFrameJacobianTimeVariation(self.model, self.data, self.frame_id, _LWA)
        return dJ[self.rows]

    def task_error(self, r_d: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Task error ε = r_d ⊖ f: a difference for positions, ``[Δp, log3(R_d Rᵀ)]`` for poses."""
        if self.task != "pose":
            return r_d - f
        R_d = pin.exp3(r_d[3:])
        R = pin.exp3(f[3:])
        return np.concatenate([r_d[:3] - f[:3], pin.log3(R_d @ R.T)])

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """Configuration step q ⊕ v·dt (Pinocchio's ``integrate``: continuous joints stay on the circle)."""
        return pin.integrate(self.model, q, v * dt)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """One scalar per moving joint (nv) [rad or m]: continuous joints as atan2(sin, cos).

        Accepts a single configuration (nq) or a stack (N, nq).
        """
        Q = np.atleast_2d(q)
        out = np.empty((Q.shape[0], self.nv))
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            iq, iv = joint.idx_q, joint.idx_v
            if joint.nq == 2 and joint.nv == 1:
                out[:, iv] = np.arctan2(Q[:, iq + 1], Q[:, iq])
            else:
                out[:, iv : iv + joint.nv] = Q[:, iq : iq + joint.nv]
        return out[0] if np.ndim(q) == 1 else out

    # -- conditioning --------------------------------------------------------------------------------

    @staticmethod
    def singular_values(J: np.ndarray) -> np.ndarray:
        """Singular values of J, largest first."""
        return np.linalg.svd(J, compute_uv=False)

    @staticmethod
    def manipulability(J: np.ndarray) -> float:
        """Yoshikawa's manipulability √det(J Jᵀ)."""
        return float(np.prod(np.linalg.svd(J, compute_uv=False)))

    # -- meshes ------------------------------------------------------------------------------------------

    def resolve_uri(self, uri: str) -> Path | None:
        """Resolve a mesh URI (``package://``, ``file://`` or relative) to a file, if it exists."""
        if uri.startswith("package://"):
            rel = uri[len("package://") :]
            for base in self.package_dirs:
                candidate = base / rel
                if candidate.is_file():
                    return candidate
            return None
        path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        if not path.is_absolute():
            path = self.urdf_path.parent / path
        return path if path.is_file() else None

    def mesh_uris(self) -> list[str]:
        """Every mesh filename the URDF's visuals name."""
        root = ET.parse(self.urdf_path).getroot()
        return [m.get("filename", "") for m in root.iter("mesh") if m.get("filename")]

    def missing_meshes(self) -> list[str]:
        """Mesh URIs of the URDF that do not resolve to a file."""
        return [uri for uri in self.mesh_uris() if self.resolve_uri(uri) is None]

    def describe(self) -> str:
        """One line: name, DOF, task, frame."""
        locked = f", locked {', '.join(self.locked)}" if self.locked else ""
        name = self.name or self.urdf_path.stem
        return f"{name}: nq={self.nq} nv={self.nv}, {self.task} task (m={self.m}) on {self.frame!r}{locked}"


def load_robot(
    robot: str | os.PathLike[str],
    frame: str | None = None,
    task: str | None = None,
    lock: Mapping[str, float | None] | Sequence[str] | None = None,
    q_reference: Sequence[float] | np.ndarray | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
) -> Robot:
    """Load an arm by name (:data:`KNOWN_ROBOTS`) or from a URDF path.

    Args:
        robot: A known name (``planar5``, ``panda``, …) or the path of a URDF file.
        frame: Task frame; the robot's default, or for a plain URDF the last frame of the chain.
        task: ``planar`` (m = 2), ``position`` (m = 3) or ``pose`` (m = 6); default ``planar`` for the
            planar arms, ``position`` otherwise.
        lock: Joints to lock: names (at their reference value) or name → value. ``None`` keeps the
            robot's default locks (e.g. the Panda's fingers); an empty mapping locks nothing.
        q_reference: Reference configuration of the full (unlocked) model; default from the SRDF or
            the known robot's entry, else neutral clamped into the limits.
        package_dirs: Extra folders for ``package://`` URIs.

    Returns:
        The :class:`Robot`.

    Raises:
        UnknownNameError: unknown robot name, frame or joint name (the message lists those that exist).
        RobotFileError: missing, empty or malformed URDF.
        RobotModelError: floating base, or a task frame no joint moves.
        ConfigError: a configuration of the wrong size or with NaN/inf, an unknown task.
    """
    entry: KnownRobot | None = None
    name = str(robot)
    path = Path(robot)
    if isinstance(robot, str) and robot in KNOWN_ROBOTS:
        entry = KNOWN_ROBOTS[robot]
        path = _robot_file(entry, entry.urdf)
    elif isinstance(robot, str) and not (path.suffix or os.sep in robot or "/" in robot):
        raise UnknownNameError(
            f"unknown robot {robot!r}; known robots: {', '.join(KNOWN_ROBOTS)} (or give the path of a URDF file)"
        )
    else:
        name = path.stem
    full = _build_model(path)
    dirs = [Path(d) for d in package_dirs]
    if entry is None or entry.source == "example-robot-data":
        with contextlib.suppress(RobotFileError):
            dirs.append(example_robot_data_share())
    dirs.append(path.parent)

    task = task or (entry.task if entry else "position")
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    frame = frame or (entry.frame if entry else full.frames[full.nframes - 1].name)

    # reference configuration of the full model
    q_full: np.ndarray | None = None
    if q_reference is not None:
        q_full = _parse_q(q_reference, full.nq, f"q_reference of {name}")
    elif entry is not None and entry.srdf is not None:
        q_full = _reference_from_srdf(full, _robot_file(entry, entry.srdf), entry.reference)
    from_neutral = q_full is None and (entry is None or entry.q_reference is None)
    if q_full is None:
        q_full = np.asarray(pin.neutral(full))
        if entry is not None and entry.q_reference is not None:
            _fill_reference(full, q_full, entry)

    # which joints to lock
    if lock is None:
        lock_map: dict[str, float | None] = dict.fromkeys(entry.lock if entry else ())
    elif isinstance(lock, Mapping):
        lock_map = dict(lock)
    else:
        lock_map = dict.fromkeys(lock)
    joint_ids = []
    locked: dict[str, float] = {}
    moving = [str(n) for n in list(full.names)[1:]]
    for jname, value in lock_map.items():
        if not full.existJointName(jname):
            raise UnknownNameError(f"unknown joint {jname!r} to lock in {path.name}; joints: {', '.join(moving)}")
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        if value is not None:
            if joint.nq != 1:
                raise ConfigError(f"joint {jname!r} has {joint.nq} coordinates; lock it by name only")
            if not math.isfinite(float(value)):
                raise ConfigError(f"lock value of joint {jname!r} must be finite, got {value}")
            q_full[joint.idx_q] = float(value)
        joint_ids.append(jid)
        locked[jname] = float(q_full[joint.idx_q])
    if len(joint_ids) == len(moving):
        raise ConfigError(f"cannot lock every joint of {path.name}: {', '.join(moving)}")
    model = pin.buildReducedModel(full, sorted(joint_ids), q_full) if joint_ids else full

    # reference configuration of the reduced model
    q_ref: np.ndarray | None
    if from_neutral:
        q_ref = None  # Robot clamps the neutral configuration into the limits
    else:
        q_ref = np.empty(model.nq)
        for j in range(1, model.njoints):
            jf = full.getJointId(model.names[j])
            a, b = model.joints[j], full.joints[jf]
            q_ref[a.idx_q : a.idx_q + a.nq] = q_full[b.idx_q : b.idx_q + b.nq]
    robot_obj = Robot(
        model=model,
        frame=frame,
        task=task,
        urdf_path=path.resolve(),
        package_dirs=tuple(dirs),
        locked=locked,
        q_reference=q_ref,
        name=name,
    )
    missing = robot_obj.missing_meshes()
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        warnings.warn(
            f"{path.name}: {len(missing)} mesh file(s) not found ({shown}); kinematics are unaffected, "
            "viewers will not show them (add their folder with package_dirs)",
            ZdpinWarning,
            stacklevel=2,
        )
    return robot_obj
