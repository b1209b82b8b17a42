"""The task kinds (:data:`TASKS`) and :class:`Robot`: f(q), J(q), J̇(q, v), q ⊕ v·dt, limits, meshes."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotModelError, UnknownNameError
from zdpin.robot.urdf import _frame_id, _parse_q

TASKS: dict[str, tuple[int, ...]] = {
    "planar": (0, 1),
    "position": (0, 1, 2),
    "pose": (0, 1, 2, 3, 4, 5),
}
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_FLOATING = {"JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical", "JointModelSphericalZYX"}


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
