"""The task kinds (:data:`TASKS`) and :class:`Robot`: f(q), J(q), J̇(q, v), q ⊕ v·dt, limits, meshes."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotModelError, UnknownNameError
from zdpin.robot.meshes import MeshResolver
from zdpin.robot.urdf import UrdfText, frame_id_of, parse_q, read_urdf

TASKS: dict[str, tuple[int, ...]] = {
    "planar": (0, 1),
    "position": (0, 1, 2),
    "pose": (0, 1, 2, 3, 4, 5),
}
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_FLOATING = {"JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical", "JointModelSphericalZYX"}
MAX_NV = 256  # Pinocchio's data grows as nv³ (about 55·nv³ bytes): 256 joints take about 1 GB


class LimitedJoints:
    """The coordinates of a robot with finite position limits: their q and v indices and ranges.

    One-coordinate joints (revolute, prismatic) whose lower limit is below the upper one; a
    continuous joint has none.

    Attributes:
        iq, iv: Their indices in q and in v.
        names: Their joint names, in model order.
        lower, upper: Their limits [rad or m]; ``centre`` and ``half_range`` (u − l)/2.
    """

    def __init__(self, model: pin.Model, lower: np.ndarray, upper: np.ndarray) -> None:
        iq: list[int] = []
        iv: list[int] = []
        names: list[str] = []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nq == 1 and joint.nv == 1:
                i = joint.idx_q
                if math.isfinite(lower[i]) and math.isfinite(upper[i]) and upper[i] > lower[i]:
                    iq.append(i)
                    iv.append(joint.idx_v)
                    names.append(str(model.names[j]))
        self.iq = np.array(iq, dtype=int)
        self.iv = np.array(iv, dtype=int)
        self.names = names
        self.lower = lower[self.iq]
        self.upper = upper[self.iq]
        self.centre = 0.5 * (self.lower + self.upper)
        self.half_range = 0.5 * (self.upper - self.lower)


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
        urdf: The URDF as read (joints, mimic relations, mesh references); read from ``urdf_path`` if not given.
        reference_source: How ``q_reference`` was chosen (``zdpin inspect`` prints it).
        frame_reason: Why ``frame`` is the task frame (given, the robot's default, or chosen and why).

    Joint values in joint terms: one value per joint of :attr:`joint_names` (the moving, independent
    joints that are not locked; a continuous joint is one angle). :meth:`q_from_angles` and
    :meth:`angles` convert to and from Pinocchio's q, where a continuous joint is stored as (cos, sin).
    """

    model: pin.Model
    frame: str
    task: str
    urdf_path: Path
    package_dirs: tuple[Path, ...] = ()
    locked: Mapping[str, float] = field(default_factory=dict)
    q_reference: np.ndarray | None = None
    name: str = ""
    urdf: UrdfText | None = None
    reference_source: str = ""
    frame_reason: str = ""

    def __post_init__(self) -> None:
        if self.urdf is None:
            self.urdf = read_urdf(self.urdf_path)
        self.meshes = MeshResolver(self.urdf_path.parent, tuple(self.package_dirs))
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
        self.frame_id = frame_id_of(self.model, self.frame)
        if self.model.frames[self.frame_id].parentJoint == 0:
            raise RobotModelError(
                f"frame {self.frame!r} is attached to the base: no joint moves it, so J is identically zero"
            )
        self.rows = np.array(TASKS[self.task])
        self.m = len(self.rows)
        if self.model.nv > MAX_NV:
            gb = 55 * float(self.model.nv) ** 3 / 1e9
            raise RobotModelError(
                f"{self.urdf_path.name} has {self.model.nv} moving joints: too large. Pinocchio's data for it "
                f"would need about {gb:,.0f} GB (it grows as nv³); zdpin takes at most {MAX_NV} moving joints "
                "(lock joints to stay under)"
            )
        self._bind_data()
        self._independent = [
            j for j in range(1, self.model.njoints) if self.model.joints[j].shortname() != "JointModelMimic"
        ]
        if self.q_reference is None:
            from zdpin.robot.reference import choose_reference

            self.q_reference, how, _ = choose_reference(self)
            self.reference_source = self.reference_source or how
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
        """Names of the moving, independent, unlocked joints, in model order: one value each in
        ``--q0``, ``q_reference`` in joint terms, exports and plots (mimic followers are left out)."""
        return [str(self.model.names[j]) for j in self._independent]

    @property
    def coordinate_names(self) -> list[str]:
        """One name per entry of Pinocchio's q (nq): the joint's name, or ``NAME:cos``, ``NAME:sin`` for
        a continuous joint."""
        out: list[str] = []
        for j in self._independent:
            name, joint = str(self.model.names[j]), self.model.joints[j]
            out.extend([f"{name}:cos", f"{name}:sin"] if joint.nq == 2 else [name])
        return out

    def _continuous(self) -> list[int]:
        """idx_q of each continuous joint (stored as cos, sin)."""
        return [self.model.joints[j].idx_q for j in self._independent if self.model.joints[j].nq == 2]

    def q_from_angles(self, values: Sequence[float] | np.ndarray, what: str = "joint values") -> np.ndarray:
        """Pinocchio's q (nq) from one value per joint of :attr:`joint_names` [rad or m].

        Raises:
            ConfigError: not nv finite values.
        """
        try:
            size = np.asarray(values, dtype=float).size
        except (TypeError, ValueError):
            raise ConfigError(f"{what} must be an array of {self.nv} numbers, got {values!r}") from None
        if size != self.nv:
            raise ConfigError(
                f"{what} must have {self.nv} values, got {size} (one per joint: {', '.join(self.joint_names)})"
            )
        a = parse_q(values, self.nv, what)
        q = np.empty(self.nq)
        for j in self._independent:
            joint = self.model.joints[j]
            iq, iv = joint.idx_q, joint.idx_v
            if joint.nq == 2:
                q[iq], q[iq + 1] = math.cos(a[iv]), math.sin(a[iv])
            else:
                q[iq] = a[iv]
        return q

    def angles(self, q: np.ndarray) -> np.ndarray:
        """One value per joint of :attr:`joint_names` (nv) [rad or m] from q; stacks (N, nq) too."""
        return self.joint_angles(q)

    def angle_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits per joint of :attr:`joint_names` (nv); ±inf for continuous joints."""
        lo, hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        qlo, qhi = self._limits()
        for j in self._independent:
            joint = self.model.joints[j]
            if joint.nq == 1:
                lo[joint.idx_v], hi[joint.idx_v] = qlo[joint.idx_q], qhi[joint.idx_q]
        return lo, hi

    def urdf_joint_values(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Every moving URDF joint's value [rad or m] at q (nq, or a stack (N, nq)): the joints of
        :attr:`joint_names`, their mimic followers (multiplier · leader + offset) and the locked joints
        (and followers of locked leaders) at their locked values. What a viewer animates."""
        a = np.atleast_2d(self.joint_angles(q))
        n = a.shape[0]
        by_name = {name: a[:, i] for i, name in enumerate(self.joint_names)}
        out: dict[str, np.ndarray] = {}
        assert self.urdf is not None
        for j in self.urdf.joints:
            if not j.moves:
                continue
            if j.name in by_name:
                out[j.name] = by_name[j.name]
            elif j.name in self.locked:
                out[j.name] = np.full(n, self.locked[j.name])
            elif j.mimic is not None:
                lead = by_name.get(j.mimic[0])
                base = lead if lead is not None else np.full(n, self.locked.get(j.mimic[0], 0.0))
                out[j.name] = j.mimic[1] * base + j.mimic[2]
        if np.ndim(q) == 1:
            return {k: np.asarray(v[0]) for k, v in out.items()}
        return out

    @property
    def frame_names(self) -> list[str]:
        """Every frame of the model."""
        return [f.name for f in self.model.frames]

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits (nq) [rad or m]; −inf where a coordinate has none (continuous joints). Read-only."""
        return self._limits()[0]

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits (nq) [rad or m]; +inf where a coordinate has none. Read-only."""
        return self._limits()[1]

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint velocity limits (nv) [rad/s or m/s] from the URDF; +inf where the URDF gives none."""
        v = np.array(self.model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), computed once (read-only arrays: every run's limit checks read them)."""
        found = self.__dict__.get("_limit_arrays")
        if found is None:
            lo = np.full(self.nq, -np.inf)
            hi = np.full(self.nq, np.inf)
            lower, upper = self.model.lowerPositionLimit, self.model.upperPositionLimit
            for j in range(1, self.model.njoints):
                joint = self.model.joints[j]
                if joint.nq == 1 and joint.nv == 1:  # revolute or prismatic with limits
                    i = joint.idx_q
                    lo[i], hi[i] = lower[i], upper[i]
            lo.flags.writeable = hi.flags.writeable = False
            found = self.__dict__["_limit_arrays"] = (lo, hi)
        return found

    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration (nq)."""
        return np.asarray(pin.neutral(self.model))

    def check_q(self, q: Sequence[float] | np.ndarray, what: str = "q") -> np.ndarray:
        """Validate a configuration and return Pinocchio's q (nq).

        Accepts one value per joint of :attr:`joint_names` (nv; continuous joints as one angle) or, where
        the robot has continuous joints, Pinocchio's own q (nq, with each (cos, sin) pair on the unit circle).

        Raises:
            ConfigError: another size, NaN or inf, or a (cos, sin) pair off the unit circle.
        """
        try:
            size = np.asarray(q, dtype=float).size
        except (TypeError, ValueError):
            raise ConfigError(f"{what} must be an array of {self.nv} numbers, got {q!r}") from None
        if size == self.nv:
            return self.q_from_angles(q, what)
        if size != self.nq:
            raise ConfigError(
                f"{what} must have {self.nv} values, got {size} (one per joint: {', '.join(self.joint_names)})"
            )
        out = parse_q(q, self.nq, what)
        for i in self._continuous():
            r = math.hypot(out[i], out[i + 1])
            if abs(r - 1.0) > 1e-6:
                raise ConfigError(
                    f"{what}: the (cos, sin) pair of a continuous joint must lie on the unit circle, got "
                    f"({out[i]}, {out[i + 1]}); give one angle per joint instead ({self.nv} values)"
                )
        return out

    def check_v(self, v: Sequence[float] | np.ndarray, what: str = "v") -> np.ndarray:
        """Validate a velocity: size nv, finite."""
        return parse_q(v, self.nv, what)

    def limit_violations(self, q: np.ndarray) -> np.ndarray:
        """Amount by which each coordinate of q (or of each row of Q) lies outside its limits (0 inside)."""
        return np.maximum(self.lower - q, 0.0) + np.maximum(q - self.upper, 0.0)

    @property
    def limited(self) -> LimitedJoints:
        """The joints with finite position limits (computed once)."""
        found = self.__dict__.get("_limited")
        if found is None:
            found = self.__dict__["_limited"] = LimitedJoints(self.model, self.lower, self.upper)
        return found

    def limit_margins(self, Q: np.ndarray, relative: bool = False) -> np.ndarray:
        """Distance of each limited joint to its nearest position limit, per configuration.

        Args:
            Q: Configurations, (N, nq) (e.g. ``result.q``) or one (nq,).
            relative: Divide by the half range (u − l)/2: 1 at the middle, 0 at a limit.

        Returns:
            (N, n_limited) (or (n_limited,) for one configuration) [rad or m, or 1 if relative];
            negative outside the limits. Columns follow ``limited.names``.
        """
        lim = self.limited
        Qa = np.asarray(Q, dtype=float)
        if Qa.shape[-1] != self.nq or Qa.ndim not in (1, 2):
            raise ConfigError(f"Q must have shape (N, {self.nq}) or ({self.nq},), got {Qa.shape}")
        q = Qa[..., lim.iq]
        margin = np.minimum(q - lim.lower, lim.upper - q)
        result: np.ndarray = margin / lim.half_range if relative else margin
        return result

    # -- kinematics --------------------------------------------------------------------------------------

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task value f(q) and task Jacobian J(q) (m × nv) in one forward pass.

        The rows of J are the frame's ``LOCAL_WORLD_ALIGNED`` Jacobian rows of the task: J v is the
        velocity of the frame origin (and, for poses, its world angular velocity).
        """
        try:
            finite = math.isfinite(q.dot(q))  # one cheap call: NaN or inf anywhere makes q·q non-finite
            J6 = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, _LWA)
        except (AttributeError, TypeError, ValueError, RuntimeError):  # a list, a wrong size: say so
            q = self._as_q(q)
            finite = True
            J6 = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, _LWA)
        if not finite:
            self._as_q(q)  # raises, naming the values
        if J6.ndim == 1:  # eigenpy returns a 6 × 1 matrix as a vector (one moving joint)
            J6 = J6.reshape(6, 1)
        if self.m == 6:
            return self._task_value(), J6
        # the task rows are the first m (TASKS): a slice, not a fancy-indexed copy; f is a copy of
        # the live position view (the next forward pass overwrites the view)
        return self._position.copy(), J6[: self.m]

    def _as_q(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """q as a float array of nq, or a ConfigError saying what is wrong."""
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"q must be an array of nq = {self.nq} numbers, got {q!r}") from None
        if arr.size != self.nq:
            raise ConfigError(f"q must be an array of nq = {self.nq} numbers, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"q must be finite, got {arr.tolist()}")
        return arr

    def _task_value(self) -> np.ndarray:
        M = self._oMf[self.frame_id]
        if self.task == "pose":
            return np.concatenate([M.translation, pin.log3(M.rotation)])
        return M.translation[: self.m].copy()

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Task value f(q): position (m = 2, 3) or ``[p, log3(R)]`` (m = 6). q: an array (or sequence) of nq."""
        pin.framesForwardKinematics(self.model, self.data, self._as_q(q))
        return self._task_value()

    def placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the task frame."""
        pin.framesForwardKinematics(self.model, self.data, self._as_q(q))
        return pin.SE3(self.data.oMf[self.frame_id])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian J(q) (m × nv)."""
        return self.kinematics(self._as_q(q))[1]

    def jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Time derivative J̇ of the task Jacobian along the motion (q, v) (m × nv)."""
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, v)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        dJ = pin.getFrameJacobianTimeVariation(self.model, self.data, self.frame_id, _LWA)
        return dJ.reshape(6, -1)[self.rows]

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

    @property
    def _angles_are_q(self) -> bool:
        """Whether :meth:`joint_angles` is q itself: no joint with two coordinates per velocity (computed once)."""
        found = self.__dict__.get("_angles_q")
        if found is None:
            joints = [self.model.joints[j] for j in range(1, self.model.njoints)]
            found = self.nq == self.nv and all(j.idx_q == j.idx_v and j.nq == j.nv for j in joints)
            self.__dict__["_angles_q"] = found
        return bool(found)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """One scalar per moving joint (nv) [rad or m]: continuous joints as atan2(sin, cos).

        Accepts a single configuration (nq) or a stack (N, nq).
        """
        Q = np.atleast_2d(q)
        if self._angles_are_q:  # every joint one coordinate per velocity, in the same place: a copy
            out = np.array(Q[:, : self.nv], dtype=float)
            return out[0] if np.ndim(q) == 1 else out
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
        """Resolve a mesh URI (``package://``, ``file://``, absolute or relative to the URDF's folder) to
        a file, if it exists (:class:`~zdpin.robot.meshes.MeshResolver`, the one resolver zdpin uses)."""
        return self.meshes.resolve(uri)

    def mesh_uris(self) -> list[str]:
        """Every mesh filename of the URDF, visual and collision, each once."""
        assert self.urdf is not None
        return list(dict.fromkeys(m.uri for m in self.urdf.meshes))

    def missing_meshes(self) -> list[str]:
        """Mesh URIs of the URDF that do not resolve to a file, each once."""
        return self.meshes.missing(self.mesh_uris())

    def describe(self) -> str:
        """One line: name, DOF, task, frame."""
        locked = f", locked {', '.join(self.locked)}" if self.locked else ""
        name = self.name or self.urdf_path.stem
        return f"{name}: nq={self.nq} nv={self.nv}, {self.task} task (m={self.m}) on {self.frame!r}{locked}"
