"""Secondary objectives in the null space of the task, velocity limits and limit margins.

The MVN loop (:func:`zdpin.control.run`) commands

    θ̇ = X (ṙ_d + κ ε) + (I − X J) z,      z = z(q, t, J) ∈ R^nv

(I − XJ) annihilates the task for any right inverse X of J (J (I − XJ) = J − (JX) J = 0 when
JX = I), so the secondary objective leaves the task alone with every ZD model, not only with
``pinv``. Each objective here is a scalar criterion w(q) to be increased: ``value(q)`` is w,
``gradient(q)`` is ∂w/∂v (nv; the tangent coordinates, so continuous joints with (cos, sin)
coordinates work), and calling it gives z = weight · ∂w/∂v, the gradient-ascent direction.

>>> from zdpin.nullspace import JointCentring, Manipulability, make_nullspace
>>> z = JointCentring(robot, 1.0) + Manipulability(robot, 0.5)   # doctest: +SKIP
>>> z = make_nullspace(["centring", "manipulability:0.5"], robot)  # the same  # doctest: +SKIP
>>> run(robot, path, "tdtzd-u", nullspace=z)                      # doctest: +SKIP

With a ZD model, X need not be J⁺: the chapter's rules keep the column space of X at that of X_0
(every update multiplies X_k on the left of something), so (I − XJ) is an oblique projector. The
task is still untouched, but a z inside range(X_0) is annihilated (a posture target equal to the
start does nothing), and (I − XJ)∇w is an ascent direction for sure only with ``pinv``.

Costs per call on the Panda (Python): centring ≈ 2 µs, posture ≈ 1.5 µs, limits ≈ 6 µs;
manipulability needs J and ∂J/∂q from Pinocchio's kinematic Hessian (one pass) and an m×m solve,
≈ 20-30 µs, the only one that is not negligible beside a step.

Only coordinates with finite limits enter the limit criteria (continuous joints have none).
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from zdpin.checks import check_nonneg, check_positive
from zdpin.errors import ConfigError, UnknownNameError, ZdpinWarning
from zdpin.robot import Robot

Array = np.ndarray
#: What :func:`zdpin.control.run` accepts as ``nullspace``: z(q, t, J) (nv).
NullspaceFunction = Callable[[Array, float, Array], Array]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _reference(robot: Robot) -> Array:
    return robot.neutral() if robot.q_reference is None else robot.q_reference


def _weight(value: float, what: str = "weight") -> float:
    return check_nonneg(what, value)


def limited_joints(robot: Robot) -> list[str]:
    """Names of the joints with finite position limits (:attr:`Robot.limited`), in model order."""
    return robot.limited.names


def limit_margins(robot: Robot, Q: Array, relative: bool = False) -> Array:
    """Distance of each limited joint to its nearest position limit: :meth:`Robot.limit_margins`."""
    return robot.limit_margins(Q, relative)


def velocity_limits(robot: Robot, on: bool = True) -> tuple[float, ...] | None:
    """Joint velocity limits for :class:`zdpin.control.RunOptions` (``velocity_limit``).

    Args:
        robot: The arm.
        on: ``False`` gives ``None`` (no scaling).

    Returns:
        The URDF's limits (nv) [rad/s or m/s], +inf for joints without one; ``None`` when ``on`` is
        false or no joint has a limit.
    """
    if not on:
        return None
    v = robot.velocity_limit
    return tuple(float(x) for x in v) if np.any(np.isfinite(v)) else None


# -- objectives ------------------------------------------------------------------------------------


class Objective(ABC):
    """A scalar criterion w(q) whose gradient, times ``weight``, is the null-space velocity z.

    Subclasses implement :meth:`value` and :meth:`gradient`. Calling the objective as
    ``obj(q, t, J)`` returns z = weight · ∂w/∂v (nv) [rad/s or m/s], the argument
    :func:`zdpin.control.run` takes as ``nullspace``. Objectives add: ``a + b`` is a
    :class:`Combined`.

    Attributes:
        name: Short name (``centring``, ``limits``, ...).
        weight: Gain on the gradient, ≥ 0.
    """

    name: str = "objective"

    def __init__(self, robot: Robot, weight: float) -> None:
        self.robot = robot
        self.weight = _weight(weight)
        self.nv = robot.nv

    @abstractmethod
    def value(self, q: Array) -> float:
        """w(q), the criterion the objective increases."""

    @abstractmethod
    def gradient(self, q: Array) -> Array:
        """∂w/∂v at q (nv): the derivative along q ⊕ v."""

    def __call__(self, q: Array, t: float, J: Array) -> Array:
        return self.weight * self.gradient(q)

    def __add__(self, other: Objective | Combined) -> Combined:
        return Combined([self, other])

    def __repr__(self) -> str:
        return f"{type(self).__name__}(weight={self.weight:g})"


class JointCentring(Objective):
    """Joint centring (Liégeois): pull each limited joint towards the middle of its range.

    w(q) = −½ Σ_i ((q_i − c_i)/ρ_i)²,  c_i the middle of [l_i, u_i], ρ_i = (u_i − l_i)/2;
    z_i = −weight (q_i − c_i)/ρ_i². w = 0 at the middle, −½ per joint at a limit.
    ``weight`` [rad²/s]: on a joint with ρ = 1.5 rad, weight 1 gives z = −0.44 (q − c) rad/s.
    """

    name = "centring"

    def __init__(self, robot: Robot, weight: float = 1.0) -> None:
        super().__init__(robot, weight)
        lim = robot.limited
        self._iq, self._iv, self._c = lim.iq, lim.iv, lim.centre
        self._inv_rho2 = 1.0 / lim.half_range**2

    def value(self, q: Array) -> float:
        d = q[self._iq] - self._c
        return -0.5 * float(d * d @ self._inv_rho2)

    def gradient(self, q: Array) -> Array:
        g = np.zeros(self.nv)
        g[self._iv] = -(q[self._iq] - self._c) * self._inv_rho2
        return g


class JointLimitAvoidance(Objective):
    """Joint-limit avoidance: a barrier that grows without bound towards the limits (Zghal et al.).

    H(q) = Σ_i ρ_i² / ((u_i − q_i)(q_i − l_i)), which is 1 per joint at the middle and → ∞ at a
    limit; w = −H. Within ``clip``·2ρ_i of a limit (and beyond it) H is continued linearly, so the
    gradient stays finite and still points back inside. ``weight`` [rad²/s].
    Compared with :class:`JointCentring` it hardly acts mid-range and strongly near a limit.
    """

    name = "limits"

    def __init__(self, robot: Robot, weight: float = 0.1, clip: float = 0.01) -> None:
        super().__init__(robot, weight)
        if not (math.isfinite(clip) and 0 < clip < 0.5):
            raise ConfigError(f"clip must lie in (0, 0.5), got {clip!r}")
        lim = robot.limited
        self._iq, self._iv = lim.iq, lim.iv
        self._lo, self._hi, self._c = lim.lower, lim.upper, lim.centre
        self._rho2 = lim.half_range**2
        delta = clip * 2.0 * lim.half_range
        self._a, self._b = lim.lower + delta, lim.upper - delta

    def _terms(self, q: Array) -> tuple[Array, Array, Array]:
        """x − s (the part beyond the clip), H and ∂H/∂q at s = x clipped."""
        x = q[self._iq]
        s = np.clip(x, self._a, self._b)
        du, dl = self._hi - s, s - self._lo
        h = self._rho2 / (du * dl)
        return x - s, h, h * (1.0 / du - 1.0 / dl)

    def value(self, q: Array) -> float:
        beyond, h, dh = self._terms(q)
        return -float(np.sum(h + dh * beyond))

    def gradient(self, q: Array) -> Array:
        _, _, dh = self._terms(q)
        g = np.zeros(self.nv)
        g[self._iv] = -dh
        return g


class PostureTarget(Objective):
    """Move towards a target posture: w(q) = −½ ‖q ⊖ q_target‖², z = −weight (q ⊖ q_target).

    ``q ⊖ q_target`` is Pinocchio's ``difference`` (continuous joints by the shortest angle).
    ``weight`` [1/s]. The target defaults to ``robot.q_reference``.
    """

    name = "posture"

    def __init__(self, robot: Robot, q_target: Sequence[float] | Array | None = None, weight: float = 1.0) -> None:
        super().__init__(robot, weight)
        target = _reference(robot) if q_target is None else q_target
        self.q_target = robot.check_q(target, "q_target")
        self._model = robot.model

    def value(self, q: Array) -> float:
        d = pin.difference(self._model, self.q_target, q)
        return -0.5 * float(d @ d)

    def gradient(self, q: Array) -> Array:
        return -np.asarray(pin.difference(self._model, self.q_target, q))


class Manipulability(Objective):
    """Increase Yoshikawa's manipulability √det(J Jᵀ) of the task Jacobian.

    w(q) = √det(J Jᵀ) / w_0, with w_0 = √det(J Jᵀ) at the reference configuration (``scale``;
    the raw manipulability has the task's units, m^m for a position task, and differs a
    thousandfold between arms; dividing by w_0 lets one weight suit every arm).
    ∂w/∂v_i = w · tr((J Jᵀ)⁻¹ J (∂J/∂v_i)ᵀ), with ∂J/∂v_i from Pinocchio's kinematic Hessian
    (``computeJointKinematicHessians``, exact, one pass). It keeps σ_min(J) away from zero.
    ``weight`` [rad²/s].

    Cost: the most expensive objective: Pinocchio's Jacobians and Hessian (≈ 4 µs on the Panda),
    an m×m solve and an nv²·m contraction, ≈ 20 µs a call in Python. It keeps its own Pinocchio
    data, so it never disturbs the robot's.

    Args:
        robot: The arm (its task rows and frame).
        weight: Gain on the gradient, ≥ 0.
        scale: w_0; ``None``: √det(J Jᵀ) at ``robot.q_reference`` (1, with a warning, where J is
            rank-deficient there); 1 gives the raw √det(J Jᵀ).
    """

    name = "manipulability"

    def __init__(self, robot: Robot, weight: float = 1.0, scale: float | None = None) -> None:
        super().__init__(robot, weight)
        self._model = robot.model
        self._data = robot.model.createData()
        self._fid = robot.frame_id
        self._rows = robot.rows
        self._layout = self._hessian_layout()
        self.scale = 1.0
        if scale is not None:
            self.scale = check_positive("manipulability scale", scale)
            return
        w0 = self.value(_reference(robot))
        if w0 > 1e-12:
            self.scale = w0
        else:
            warnings.warn(
                "J is rank-deficient at the reference configuration: the manipulability objective "
                "uses the raw sqrt(det(J J^T)) (give scale= to normalise it)",
                ZdpinWarning,
                stacklevel=2,
            )

    def _jacobian(self, q: Array) -> Array:
        pin.computeJointJacobians(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        J6 = pin.getFrameJacobian(self._model, self._data, self._fid, _LWA)
        return np.asarray(J6)[self._rows]

    def _hessian_time_variation(self, q: Array) -> Array:
        """∂J_kc/∂v_i as D[i, c, k], from J̇ along v = e_i (nv Pinocchio passes: slow but sure)."""
        model, data = self._model, self._data
        out = np.empty((self.nv, self.nv, self._rows.size))
        for i, e in enumerate(np.eye(self.nv)):
            pin.computeJointJacobiansTimeVariation(model, data, q, e)
            pin.updateFramePlacements(model, data)
            dJ = pin.getFrameJacobianTimeVariation(model, data, self._fid, _LWA)
            out[i] = np.asarray(dJ)[self._rows].T
        return out

    def _hessian_layout(self) -> str:
        """How Pinocchio's Python binding lays out the kinematic Hessian, checked once.

        pin 4.1 returns the (6, nv, nv) tensor T[k, c, i] = ∂J_kc/∂v_i with its column-major buffer
        labelled row-major (``F``); a binding that returns it as it should (``C``) works too. The
        check against J̇ along each e_i picks the reading that is right (``tv``: neither is, so use
        the time variation).
        """
        rng = np.random.default_rng(0)
        q = self.robot.integrate(_reference(self.robot), rng.uniform(-0.3, 0.3, self.nv), 1.0)
        reference = self._hessian_time_variation(q)
        scale = max(1.0, float(np.max(np.abs(reference))))
        for layout in ("F", "C"):
            self._layout = layout
            self._jacobian(q)
            if np.max(np.abs(self._dJ(q) - reference)) < 1e-8 * scale:
                return layout
        return "tv"

    def _dJ(self, q: Array) -> Array:
        """D[i, c, k] = ∂J_kc/∂v_i (nv, nv, m); call after :meth:`_jacobian` at the same q."""
        if self._layout == "tv":
            return self._hessian_time_variation(q)
        pin.computeJointKinematicHessians(self._model, self._data)
        H = np.asarray(pin.getFrameKinematicHessian(self._model, self._data, self._fid, _LWA))
        nv = self.nv
        D = H.reshape(nv, nv, 6) if self._layout == "F" else np.transpose(H, (2, 1, 0))
        return D[:, :, self._rows]

    def value(self, q: Array) -> float:
        J = self._jacobian(q)
        return math.sqrt(max(float(np.linalg.det(J @ J.T)), 0.0)) / self.scale

    def gradient(self, q: Array) -> Array:
        J = self._jacobian(q)
        A = J @ J.T
        det = float(np.linalg.det(A))
        if not det > 0:  # rank-deficient J: w = 0 is a minimum, no direction to prefer
            return np.zeros(self.nv)
        P = np.linalg.solve(A, J)  # (J Jᵀ)⁻¹ J
        return math.sqrt(det) / self.scale * np.einsum("ick,kc->i", self._dJ(q), P)


class CallableObjective:
    """A user's null-space velocity z(q, t) (nv), optionally scaled by ``weight``.

    It has no scalar criterion; use it alone or in a :class:`Combined` (whose ``value`` and
    ``gradient`` are then unavailable).
    """

    name = "callable"

    def __init__(self, fn: Callable[[Array, float], Any], weight: float = 1.0, nv: int | None = None) -> None:
        if not callable(fn):
            raise ConfigError(f"the null-space objective must be callable z(q, t), got {fn!r}")
        self.fn = fn
        self.weight = _weight(weight)
        self.nv = nv

    def __call__(self, q: Array, t: float, J: Array) -> Array:
        z = np.asarray(self.fn(q, t), dtype=float)
        nv = self.nv if self.nv is not None else J.shape[1]
        if z.shape != (nv,):
            raise ConfigError(f"the null-space callable must return {nv} values, got shape {z.shape}")
        return self.weight * z

    def __add__(self, other: Objective | CallableObjective | Combined) -> Combined:
        return Combined([self, other])

    def __repr__(self) -> str:
        return f"CallableObjective({getattr(self.fn, '__name__', 'fn')}, weight={self.weight:g})"


Term = Objective | CallableObjective


class Combined:
    """A sum of objectives: z = Σ_k z_k, and (when every term has one) w = Σ_k weight_k w_k."""

    name = "combined"

    def __init__(self, terms: Sequence[Term | Combined]) -> None:
        flat: list[Term] = []
        for term in terms:
            if isinstance(term, Combined):
                flat.extend(term.terms)
            elif isinstance(term, (Objective, CallableObjective)):
                flat.append(term)
            else:
                raise ConfigError(f"a Combined objective takes Objective or CallableObjective terms, got {term!r}")
        if not flat:
            raise ConfigError("a Combined objective needs at least one term")
        self.terms: tuple[Term, ...] = tuple(flat)

    def _objectives(self) -> list[Objective]:
        bad = [t for t in self.terms if not isinstance(t, Objective)]
        if bad:
            raise ConfigError(f"{bad[0]!r} has no scalar criterion, so this sum has no value or gradient")
        return [t for t in self.terms if isinstance(t, Objective)]

    def value(self, q: Array) -> float:
        """Σ weight_k w_k(q)."""
        return sum(t.weight * t.value(q) for t in self._objectives())

    def gradient(self, q: Array) -> Array:
        """Σ weight_k ∂w_k/∂v (nv): the z this sum commands."""
        terms = self._objectives()
        g = terms[0].weight * terms[0].gradient(q)
        for t in terms[1:]:
            g = g + t.weight * t.gradient(q)
        return g

    def __call__(self, q: Array, t: float, J: Array) -> Array:
        z = self.terms[0](q, t, J)
        for term in self.terms[1:]:
            z = z + term(q, t, J)
        return z

    def __add__(self, other: Term | Combined) -> Combined:
        return Combined([self, other])

    def __repr__(self) -> str:
        return " + ".join(repr(t) for t in self.terms)


# -- by name (CLI) ---------------------------------------------------------------------------------

#: Objectives by name: class, and what it does (the default weight is the class's).
OBJECTIVES: dict[str, tuple[Callable[..., Objective], str]] = {
    "centring": (JointCentring, "pull joints towards the middle of their URDF limits"),
    "limits": (JointLimitAvoidance, "barrier that grows near the joint limits"),
    "manipulability": (Manipulability, "increase sqrt(det(J J^T)), away from singularities"),
    "posture": (PostureTarget, "move towards the reference configuration"),
}
_ALIASES = {"centering": "centring", "joint-limits": "limits", "manip": "manipulability"}


def nullspace_names() -> list[str]:
    """Names :func:`make_nullspace` accepts."""
    return list(OBJECTIVES)


def make_objective(name: str, robot: Robot, weight: float | None = None) -> Objective:
    """One objective by name (:data:`OBJECTIVES`), with its default weight unless given."""
    key = _ALIASES.get(name, name)
    if key not in OBJECTIVES:
        raise UnknownNameError(
            f"unknown null-space objective {name!r}; choose from: {', '.join(OBJECTIVES)} (optionally name:weight)"
        )
    cls = OBJECTIVES[key][0]
    return cls(robot) if weight is None else cls(robot, weight=weight)


def make_nullspace(specs: Sequence[str], robot: Robot) -> Objective | Combined | None:
    """The null-space objective from CLI specs ``name[:weight]``, e.g. ``limits:0.1``.

    Returns ``None`` for no specs, the objective itself for one, a :class:`Combined` for several.

    Raises:
        UnknownNameError: a name not in :data:`OBJECTIVES` (the message lists them).
        ConfigError: a weight that is not a number ≥ 0, or a name given twice.
    """
    if isinstance(specs, str):
        specs = [specs]
    terms: list[Objective] = []
    seen: set[str] = set()
    for spec in specs:
        name, sep, w = spec.strip().partition(":")
        name = name.strip().lower()
        weight: float | None = None
        if sep:
            try:
                weight = _weight(float(w), f"weight of null-space objective {name!r}")
            except ValueError as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise ConfigError(f"weight of null-space objective {spec!r} must be a number, got {w!r}") from exc
        objective = make_objective(name, robot, weight)
        if objective.name in seen:
            raise ConfigError(f"null-space objective {objective.name!r} given twice; give it once with a weight")
        seen.add(objective.name)
        terms.append(objective)
    if not terms:
        return None
    return terms[0] if len(terms) == 1 else Combined(terms)
