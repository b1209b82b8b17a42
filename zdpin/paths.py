"""Desired end-effector paths r_d(t) with analytic velocity ṙ_d(t) (docs/theory.md#paths).

Every path is placed relative to the arm's start: it begins at ``start`` (the initial
end-effector position) and moves in the plane spanned by two unit vectors ``u``, ``w``
(the x–y plane by default; 2-D paths for planar tasks, 3-D for spatial ones).
:meth:`DesiredPath.evaluate` is vectorised over a block of times, so the loop evaluates a whole
block of steps in one call.

For pose tasks (m = 6) wrap a position path in :class:`PosePath`: the orientation is held at its
start value unless a constant angular velocity is given.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from zdpin.checks import check_positive
from zdpin.errors import ConfigError, UnknownNameError

Array = np.ndarray
PathFunction = Callable[[float], tuple[Any, Any]]


def _vector(name: str, value: Sequence[float] | Array, dim: int | None = None) -> Array:
    v = np.asarray(value, dtype=float).reshape(-1)
    if dim is not None and v.shape != (dim,):
        raise ConfigError(f"{name} must have {dim} values, got {v.size}")
    if v.size not in (2, 3) and dim is None:
        raise ConfigError(f"{name} must be a 2-D or 3-D point, got {v.size} values")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name} must be finite, got {v.tolist()}")
    return v


PLANES = {"xy": ((1, 0, 0), (0, 1, 0)), "xz": ((1, 0, 0), (0, 0, 1)), "yz": ((0, 1, 0), (0, 0, 1))}


def _plane(dim: int, plane: str | tuple[Sequence[float], Sequence[float]]) -> tuple[Array, Array]:
    if isinstance(plane, str):
        if plane not in PLANES:
            raise UnknownNameError(f"unknown plane {plane!r}; choose one of: {', '.join(PLANES)}")
        if dim == 2 and plane != "xy":
            raise ConfigError(f"a 2-D path lies in the xy plane, got plane {plane!r}")
        u, w = (np.array(a, dtype=float)[:dim] for a in PLANES[plane])
        return u, w
    u = _vector("plane axis u", plane[0], dim)
    w = _vector("plane axis w", plane[1], dim)
    nu, nw = np.linalg.norm(u), np.linalg.norm(w)
    if nu == 0 or nw == 0 or abs(float(u @ w)) > 1e-9 * nu * nw:
        raise ConfigError("plane axes u and w must be non-zero and orthogonal")
    return u / nu, w / nw


class DesiredPath(ABC):
    """A desired task-space path r_d(t) with its analytic velocity ṙ_d(t).

    Attributes:
        dim: Dimension of r_d (2, 3 or 6).
        name: Short name used in records and plots.
        period: r_d(t + period) = r_d(t) for every t ≥ 0 [s], or None for a path that does not
            repeat (a recording draws a periodic path's first lap only: the later ones retrace it).
    """

    dim: int
    name: str = "path"
    period: float | None = None

    @abstractmethod
    def evaluate(self, t: Array) -> tuple[Array, Array]:
        """r_d and ṙ_d at the times ``t`` (shape (N,)) [s]: two arrays of shape (N, dim)."""

    def __call__(self, t: float) -> tuple[Array, Array]:
        """r_d(t), ṙ_d(t) at one time [s]."""
        r, v = self.evaluate(np.array([float(t)]))
        return r[0], v[0]

    def describe(self) -> dict[str, Any]:
        """The path's parameters as a JSON-ready dict."""
        return {"name": self.name, "dim": self.dim}

    def polyline(self, duration: float, samples: int = 1000) -> Array:
        """Sampled positions (samples, 3) over [0, duration], padded with z = 0 for 2-D paths."""
        r, _ = self.evaluate(np.linspace(0.0, duration, samples))
        pts = r[:, : min(self.dim, 3)]
        return np.pad(pts, ((0, 0), (0, 3 - pts.shape[1]))) if pts.shape[1] < 3 else pts


class PlanarShape(DesiredPath):
    """A shape s(t) = (s_u, s_w) with s(0) = 0, embedded as r_d = start + s_u u + s_w w, repeating with ``period``."""

    period: float

    def __init__(self, start: Sequence[float] | Array, plane: Any = "xy") -> None:
        self.start = _vector("start", start)
        self.dim = self.start.size
        self.u, self.w = _plane(self.dim, plane)

    @abstractmethod
    def shape(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """(s_u, s_w, ṡ_u, ṡ_w) at the times t (an array), or at one time (a float: four scalars)."""

    def evaluate(self, t: Array) -> tuple[Array, Array]:
        t = np.asarray(t, dtype=float)
        su, sw, vu, vw = self.shape(t)
        r = self.start + np.outer(su, self.u) + np.outer(sw, self.w)
        v = np.outer(vu, self.u) + np.outer(vw, self.w)
        return r, v

    def __call__(self, t: float) -> tuple[Array, Array]:
        """r_d(t), ṙ_d(t) at one time [s]: :meth:`evaluate`'s numbers, bit for bit.

        :meth:`shape` takes the one time as a float (the same formulas on numpy scalars) and the
        embedding is two scaled vectors, not outer products of one-element arrays: a loop that
        asks for a sample a tick, as a :class:`~zdpin.control.Controller`'s does, paid 20-25 µs a
        call for those arrays. A subclass whose ``shape`` takes arrays only gets the array version.
        """
        try:
            su, sw, vu, vw = self.shape(float(t))  # type: ignore[arg-type]
        except Exception:  # a shape written for arrays only: evaluate raises what is really wrong
            return super().__call__(t)
        return self.start + su * self.u + sw * self.w, vu * self.u + vw * self.w

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "start": self.start.tolist()}


class Square(PlanarShape):
    """The chapter's square (docs/theory.md#paths).

    The start is the square's top-right corner; the path runs counterclockwise, first −u, then
    −w, then +u, then +w, each side in ``period``/4 at constant speed, and repeats with that period.
    """

    name = "square"

    def __init__(self, start: Sequence[float] | Array, side: float, period: float, plane: Any = "xy") -> None:
        super().__init__(start, plane)
        self.side = check_positive("side", side)
        self.period = check_positive("period", period)

    def shape(self, t: Array) -> tuple[Array, Array, Array, Array]:
        a, quarter = self.side, self.period / 4
        phase = np.mod(t, self.period)
        k = np.minimum((phase // quarter).astype(int), 3)
        s = (phase - k * quarter) / quarter * a  # distance along the current side
        speed = a / quarter
        # corners relative to the start: (0,0) → (−a,0) → (−a,−a) → (0,−a) → (0,0)
        cu = np.array([0.0, -a, -a, 0.0])[k]
        cw = np.array([0.0, 0.0, -a, -a])[k]
        du = np.array([-1.0, 0.0, 1.0, 0.0])[k]
        dw = np.array([0.0, -1.0, 0.0, 1.0])[k]
        return cu + du * s, cw + dw * s, du * speed, dw * speed

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "side": self.side, "period": self.period}


class Circle(PlanarShape):
    """A circle through the start, counterclockwise; its centre is ``start − radius·u``."""

    name = "circle"

    def __init__(self, start: Sequence[float] | Array, radius: float, period: float, plane: Any = "xy") -> None:
        super().__init__(start, plane)
        self.radius = check_positive("radius", radius)
        self.period = check_positive("period", period)

    def shape(self, t: Array) -> tuple[Array, Array, Array, Array]:
        om = 2 * math.pi / self.period
        c, s = np.cos(om * t), np.sin(om * t)
        R = self.radius
        return R * (c - 1), R * s, -R * om * s, R * om * c

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "radius": self.radius, "period": self.period}


class Lissajous(PlanarShape):
    """A Lissajous curve through the start: s_u = a sin(p ω t), s_w = b (sin(q ω t + δ) − sin δ).

    The default (p, q) = (1, 2), δ = 0 is a figure-eight.
    """

    name = "lissajous"

    def __init__(
        self,
        start: Sequence[float] | Array,
        a: float,
        b: float,
        period: float,
        p: int = 1,
        q: int = 2,
        delta: float = 0.0,
        plane: Any = "xy",
    ) -> None:
        super().__init__(start, plane)
        self.a = check_positive("a", a)
        self.b = check_positive("b", b)
        self.period = check_positive("period", period)
        self.p, self.q = int(check_positive("p", p)), int(check_positive("q", q))
        if not math.isfinite(delta):
            raise ConfigError(f"delta must be finite, got {delta!r}")
        self.delta = float(delta)

    def shape(self, t: Array) -> tuple[Array, Array, Array, Array]:
        om = 2 * math.pi / self.period
        pu, qw = self.p * om, self.q * om
        su = self.a * np.sin(pu * t)
        sw = self.b * (np.sin(qw * t + self.delta) - math.sin(self.delta))
        return su, sw, self.a * pu * np.cos(pu * t), self.b * qw * np.cos(qw * t + self.delta)

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            **{"a": self.a, "b": self.b, "period": self.period, "p": self.p, "q": self.q, "delta": self.delta},
        }


def _min_jerk(x: Array) -> tuple[Array, Array]:
    """Quintic time scaling σ(x) = 10x³ − 15x⁴ + 6x⁵ on [0, 1] and its derivative dσ/dx."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2), 30 * x**2 * (1 - x) ** 2


class Waypoints(DesiredPath):
    """Straight segments through waypoints, each with a smooth (minimum-jerk) time scaling.

    The path rests at every waypoint (zero velocity) and holds the last one after the last time.

    Args:
        points: (K, dim) waypoints; with ``relative=True`` they are offsets from ``start``, which is
            prepended as the first waypoint at time 0.
        times: K increasing arrival times [s] (K + 1 with the start when relative, the start's being 0
            and omitted), or a single segment duration used for every segment.
    """

    name = "waypoints"

    def __init__(
        self,
        points: Sequence[Sequence[float]] | Array,
        times: Sequence[float] | float,
        start: Sequence[float] | Array | None = None,
    ) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 1 or pts.shape[1] not in (2, 3):
            raise ConfigError(f"waypoints must be a (K, 2) or (K, 3) array, got shape {pts.shape}")
        if start is not None:
            s = _vector("start", start, pts.shape[1])
            pts = np.vstack([s, s + pts])
        if pts.shape[0] < 2:
            raise ConfigError("waypoints need at least two points (or one offset and a start)")
        if not np.all(np.isfinite(pts)):
            raise ConfigError("waypoints must be finite")
        if np.ndim(times) == 0:
            seg = check_positive("segment duration", float(times))  # type: ignore[arg-type]
            tk = seg * np.arange(pts.shape[0])
        else:
            tk = np.asarray(times, dtype=float)
            if start is not None and tk.size == pts.shape[0] - 1:
                tk = np.concatenate([[0.0], tk])
            if tk.shape != (pts.shape[0],) or tk[0] != 0 or np.any(np.diff(tk) <= 0):
                raise ConfigError(
                    f"waypoint times must start at 0 and increase, one per waypoint ({pts.shape[0]}), got {list(tk)}"
                )
        self.points, self.times, self.dim = pts, tk, pts.shape[1]

    def evaluate(self, t: Array) -> tuple[Array, Array]:
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        sig, dsig = _min_jerk((t - t0) / (t1 - t0))
        d = self.points[i + 1] - self.points[i]
        r = self.points[i] + sig[:, None] * d
        v = (dsig / (t1 - t0))[:, None] * d
        return r, v

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "points": self.points.tolist(), "times": self.times.tolist()}


class Line(Waypoints):
    """From the start to ``start + offset`` in ``duration`` with a minimum-jerk time scaling."""

    name = "line"

    def __init__(self, start: Sequence[float] | Array, offset: Sequence[float] | Array, duration: float) -> None:
        super().__init__(np.asarray([offset], dtype=float), [check_positive("duration", duration)], start=start)


class CallablePath(DesiredPath):
    """Any user function ``fn(t) -> (r_d, ṙ_d)``, checked for shape and finite values when evaluated."""

    name = "callable"

    def __init__(self, fn: PathFunction, dim: int | None = None) -> None:
        if not callable(fn):
            raise ConfigError(f"a path function must be callable, got {type(fn).__name__}")
        self.fn = fn
        r, _v = self._call(0.0, dim)
        self.dim = r.size

    def _call(self, t: float, dim: int | None) -> tuple[Array, Array]:
        try:
            out = self.fn(t)
            r, v = (np.asarray(x, dtype=float).reshape(-1) for x in out)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"path function must return (r_d, rdot_d) at t={t}: {exc}") from exc
        expected = dim if dim is not None else r.size
        if r.size != expected or v.size != expected:
            raise ConfigError(
                f"path function returned r_d of size {r.size} and rdot_d of size {v.size} at t={t}; expected {expected}"
            )
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(v))):
            raise ConfigError(f"path function returned a non-finite value at t={t}: r_d={r}, rdot_d={v}")
        return r, v

    def evaluate(self, t: Array) -> tuple[Array, Array]:
        t = np.asarray(t, dtype=float)
        R, V = np.empty((t.size, self.dim)), np.empty((t.size, self.dim))
        for i, ti in enumerate(t):
            R[i], V[i] = self._call(float(ti), self.dim)
        return R, V


class PosePath(DesiredPath):
    """A pose path (m = 6): a position path plus an orientation ``[p, log3(R_d)]``.

    The orientation starts at ``rotation`` (a 3×3 matrix or a rotation vector) and turns at the
    constant world angular velocity ``omega`` [rad/s] (zero: held at its start value).
    """

    name = "pose"

    def __init__(
        self,
        position: DesiredPath,
        rotation: Array,
        omega: Sequence[float] | Array = (0.0, 0.0, 0.0),
    ) -> None:
        import pinocchio as pin

        if position.dim != 3:
            raise ConfigError(f"a pose path needs a 3-D position path, got dim {position.dim}")
        R = np.asarray(rotation, dtype=float)
        self.R0 = pin.exp3(R) if R.shape == (3,) else R
        if self.R0.shape != (3, 3):
            raise ConfigError(f"rotation must be a 3×3 matrix or a rotation vector, got shape {R.shape}")
        self.position = position
        self.omega = _vector("omega", omega, 3)
        self.dim = 6
        self.name = f"{position.name}+pose"
        self.period = None if np.any(self.omega) else position.period  # a turning orientation does not repeat

    def evaluate(self, t: Array) -> tuple[Array, Array]:
        import pinocchio as pin

        t = np.asarray(t, dtype=float)
        p, v = self.position.evaluate(t)
        if not np.any(self.omega):
            rot = np.broadcast_to(pin.log3(self.R0), (t.size, 3))
        else:
            rot = np.array([pin.log3(pin.exp3(self.omega * ti) @ self.R0) for ti in t])
        return np.hstack([p, rot]), np.hstack([v, np.broadcast_to(self.omega, (t.size, 3))])

    def __call__(self, t: float) -> tuple[Array, Array]:
        """One sample, :meth:`evaluate`'s bit for bit: the position path's own sample and the orientation."""
        import pinocchio as pin

        p, v = self.position(t)
        R = pin.exp3(self.omega * float(t)) @ self.R0 if np.any(self.omega) else self.R0
        return np.concatenate([p, pin.log3(R)]), np.concatenate([v, self.omega])

    def describe(self) -> dict[str, Any]:
        return {**self.position.describe(), "name": self.name, "dim": 6, "omega": self.omega.tolist()}


PATH_KINDS = ("square", "circle", "line", "lissajous", "figure8")


def make_path(
    kind: str,
    start: Sequence[float] | Array,
    duration: float,
    size: float | None = None,
    plane: Any = "xy",
    period: float | None = None,
) -> DesiredPath:
    """A path by name, placed at ``start``; used by the CLI and the sweeps.

    Args:
        kind: One of :data:`PATH_KINDS`.
        start: The initial end-effector position (2-D or 3-D).
        duration: Run duration [s]; the default period of periodic paths and the line's duration.
        size: The square's side, the circle's radius, the line's length (along u), the Lissajous
            amplitude [m]; a default suited to a metre-sized arm when ``None``.
        plane: ``xy``, ``xz``, ``yz`` or two axes (3-D only).
        period: Period of the square, circle and Lissajous curve [s] (default: ``duration``).
    """
    period = duration if period is None else period
    if kind == "square":
        return Square(start, 0.5 if size is None else size, period, plane)
    if kind == "circle":
        return Circle(start, 0.1 if size is None else size, period, plane)
    if kind in ("lissajous", "figure8"):
        a = 0.1 if size is None else size
        return Lissajous(start, a, a, period, plane=plane)
    if kind == "line":
        u, _ = _plane(_vector("start", start).size, plane)
        return Line(start, (0.2 if size is None else size) * u, duration)
    raise UnknownNameError(f"unknown path {kind!r}; choose one of: {', '.join(PATH_KINDS)}")
