"""The pseudoinverse-based minimum-velocity-norm (MVN) loop with position feedback (SPEC §1).

    θ̇ = X (ṙ_d + κ (r_d − f(θ))) + (I − X J) z,     X ≈ J⁺(θ)

At t_k = kτ the loop reads θ_k, computes J_k (and J̇_k when the solver needs it), uses the
solver's X_k, commands θ̇_k, steps θ_{k+1} = θ_k ⊕ τθ̇_k and lets the solver produce X_{k+1}.

:func:`mvn_step` is the pure step; :func:`run` is the loop over it. The loop buffers steps in
blocks; at the end of each block it computes the diagnostics of the whole block at once
(batched residuals, σ_min, manipulability, events) and hands the block to its sinks (recording,
progress, early stopping), which it never imports.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from zdpin import diagnostics
from zdpin.errors import ConfigError, DivergenceError, SingularityError, ZdpinWarning
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver, make_solver

Array = np.ndarray
#: A secondary objective z(q, t, J) projected into the null space of the task.
NullspaceFunction = Callable[[Array, float, Array], Array]

SingularPolicy = Literal["damp", "continue", "stop"]
_POLICIES = ("damp", "continue", "stop")
RESIDUAL_NAMES = diagnostics.Residuals._fields


#: The per-step series a StepBlock and a RunResult share (besides the residuals).
_SERIES = (
    "t",
    "q",
    "qdot",
    "f",
    "r_d",
    "rdot_d",
    "eps",
    "error_norm",
    "sigma_min",
    "manipulability",
    "scale",
    "damped",
    "nullspace_norm",
)


def residual_names(pinv_error: bool = False) -> tuple[str, ...]:
    """The residual series a run records (``pinv_error`` only when asked for)."""
    return tuple(n for n in RESIDUAL_NAMES if pinv_error or n != "pinv_error")


@dataclass(frozen=True)
class RunOptions:
    """Settings of one MVN run.

    Attributes:
        tau: Sampling period τ [s], > 0.
        duration: Duration T [s], > 0; the run has N = round(T/τ) steps (a warning says so when T is
            not a multiple of τ).
        kappa: Position-feedback gain κ [1/s], ≥ 0.
        singular_threshold: σ_min(J) below this is a near-singularity event [m/rad for position
            tasks]. The default 0.05 suits metre-sized arms; ZD estimates lose track of J⁺ once its
            change per step is comparable to J⁺ itself (about σ_min² ≲ τ‖ṙ_d + κε‖), so a threshold
            much below that lets a damped fallback start too late.
        on_singular: ``damp`` (default: command a damped least-squares solution until σ_min(J) is back
            above twice the threshold, then restart the solver from J⁺), ``continue`` (only report),
            ``stop`` (raise
            :class:`~zdpin.errors.SingularityError`).
        damping: λ of the damped fallback Jᵀ(JJᵀ + λ²I)⁻¹.
        divergence_limit: A run stops with :class:`~zdpin.errors.DivergenceError` when ‖X‖_F or ‖θ̇‖
            exceeds this (or is not finite).
        residual_limit: A run stops with :class:`~zdpin.errors.DivergenceError` at the first
            (undamped) step whose right-inverse residual ‖J X − I‖_F exceeds this: the estimate has
            left the basin where the models return to J⁺ (e.g. an Euler model with h ≥ 2 settles on a
            wrong fixed point of X J X = X instead of blowing up).
        velocity_limit: Joint velocity limits (nv) [rad/s]: a command exceeding one is scaled down
            uniformly (``None``: no scaling).
        block: Steps per block (diagnostics, sinks).
        keep_arrays: Keep every step's arrays in the result; ``False`` is the streaming mode for long
            runs (sinks still see every block, the result keeps the summary and the events).
        pinv_error: Also compute ‖X − J⁺‖ per step (an SVD per step).
        progress: Show a progress bar when the run takes longer than a second (``None``: only when
            the output is a terminal — tqdm's default).
    """

    tau: float = 1e-3
    duration: float = 10.0
    kappa: float = 0.0
    singular_threshold: float = 0.05
    on_singular: SingularPolicy = "damp"
    damping: float = 0.05
    divergence_limit: float = 1e8
    residual_limit: float = 0.5
    velocity_limit: tuple[float, ...] | None = None
    block: int = 1000
    keep_arrays: bool = True
    pinv_error: bool = False
    progress: bool | None = True

    def __post_init__(self) -> None:
        for name in ("tau", "duration", "damping", "divergence_limit", "residual_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a finite value > 0, got {v!r}")
        if not (math.isfinite(self.kappa) and self.kappa >= 0):
            raise ConfigError(f"kappa must be a finite value >= 0, got {self.kappa!r}")
        if not (math.isfinite(self.singular_threshold) and self.singular_threshold >= 0):
            raise ConfigError(f"singular_threshold must be finite and >= 0, got {self.singular_threshold!r}")
        if self.on_singular not in _POLICIES:
            raise ConfigError(f"on_singular must be one of {', '.join(_POLICIES)}, got {self.on_singular!r}")
        if not (isinstance(self.block, int) and self.block >= 1):
            raise ConfigError(f"block must be an integer >= 1, got {self.block!r}")
        if self.velocity_limit is not None:
            v = np.asarray(self.velocity_limit, dtype=float)
            if v.ndim != 1 or not np.all(v > 0):
                raise ConfigError(f"velocity_limit must be a list of values > 0, got {self.velocity_limit!r}")

    @property
    def steps(self) -> int:
        """N, the number of steps; the run holds N + 1 samples t_0 … t_N."""
        return max(1, round(self.duration / self.tau))


class Step(NamedTuple):
    """What one MVN step computes at θ_k."""

    f: Array  #: task value f(θ_k)
    J: Array  #: task Jacobian J_k (m × nv)
    X: Array  #: the pseudoinverse estimate used (nv × m)
    eps: Array  #: task error ε_k = r_d ⊖ f
    qdot: Array  #: commanded joint velocity θ̇_k (nv)
    scale: float  #: velocity-limit scaling applied (1: none)
    null_norm: float = 0.0  #: ‖(I − XJ) z‖, the null-space part of θ̇_k after scaling (0: none)


def mvn_step(
    robot: Robot,
    X_of: Callable[[Array], Array],
    q: Array,
    r_d: Array,
    rdot_d: Array,
    kappa: float,
    nullspace: NullspaceFunction | None = None,
    t: float = 0.0,
    velocity_limit: Array | None = None,
) -> Step:
    """One MVN step: f, J, X, ε and θ̇ at configuration q.

    Args:
        robot: The arm.
        X_of: Gives the estimate X_k from J_k (a solver's ``estimate``).
        q: θ_k (nq).
        r_d, rdot_d: r_d(t_k), ṙ_d(t_k) (m).
        kappa: κ [1/s].
        nullspace: Optional secondary objective z(q, t, J) (nv); adds (I − XJ) z.
        t: t_k [s] (for the secondary objective).
        velocity_limit: Optional joint velocity limits (nv): the command is scaled uniformly so
            that no joint exceeds its limit.
    """
    f, J = robot.kinematics(q)
    eps = robot.task_error(r_d, f)
    X = X_of(J)
    # ndarray.dot, not @: on 3×7 operands matmul's ufunc dispatch costs ~0.7 µs more per call
    qdot = X.dot(rdot_d + eps * kappa) if kappa else X.dot(rdot_d)
    null_norm = 0.0
    if nullspace is not None:
        z = nullspace(q, t, J)
        qdot_null = z - X.dot(J.dot(z))
        qdot = qdot + qdot_null
        null_norm = float(np.linalg.norm(qdot_null))
    scale = 1.0
    if velocity_limit is not None:
        ratio = float(np.max(np.abs(qdot) / velocity_limit))
        if ratio > 1.0:
            scale = 1.0 / ratio
            qdot = qdot * scale
            null_norm *= scale
    return Step(f, J, X, eps, qdot, scale, null_norm)


@dataclass(frozen=True)
class Event:
    """Something that happened during a run, at a step."""

    step: int
    t: float
    kind: str  #: singular-enter, singular-exit, limit-exit, limit-enter, velocity-scaled, divergence, ...
    message: str


@dataclass
class StepBlock:
    """A block of consecutive steps k0 … k0 + len − 1, as handed to the sinks.

    Arrays have one row per step; ``residuals`` maps each name of
    :class:`zdpin.diagnostics.Residuals` to its (len,) array.
    """

    k0: int
    t: Array
    q: Array
    qdot: Array
    f: Array
    r_d: Array
    rdot_d: Array
    eps: Array
    error_norm: Array
    residuals: dict[str, Array]
    sigma_min: Array
    manipulability: Array
    scale: Array
    damped: Array
    events: list[Event]
    nullspace_norm: Array = field(default_factory=lambda: np.zeros(0))  #: ‖(I − XJ) z‖ per step

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class RunInfo:
    """What a sink learns when a run starts."""

    robot: Robot
    path: DesiredPath
    solver: Solver
    options: RunOptions
    q0: Array
    steps: int
    settings: dict[str, Any]


class Sink:
    """Receives a run block by block. Subclass and override what you need.

    A sink may raise to stop the run; the loop still hands the finished part to every sink's
    :meth:`on_end` and attaches the partial result to the exception (``exc.result``).
    """

    def on_start(self, info: RunInfo) -> None:
        """Called once before the first step."""

    def on_block(self, block: StepBlock) -> None:
        """Called after every block of steps."""

    def on_end(self, result: RunResult) -> None:
        """Called once at the end, also after a failure (with the partial result)."""


@dataclass
class RunResult:
    """A run: every step's arrays (unless streamed), settings, events and summary figures.

    Arrays have N + 1 rows (k = 0 … N) for a complete run, fewer for a run that stopped.
    """

    settings: dict[str, Any]
    t: Array
    q: Array
    qdot: Array
    f: Array
    r_d: Array
    rdot_d: Array
    eps: Array
    error_norm: Array
    residuals: dict[str, Array]
    sigma_min: Array
    manipulability: Array
    scale: Array
    damped: Array
    events: list[Event] = field(default_factory=list)
    steps_done: int = 0
    max_error: float = math.nan
    final_error: float = math.nan
    wall_time_s: float = 0.0
    status: str = "ok"  #: ok, diverged, singular, interrupted, failed
    error: str | None = None
    limit_violations: dict[str, dict[str, float]] = field(default_factory=dict)
    singular_steps: int = 0
    damped_steps: int = 0
    scaled_steps: int = 0
    max_residual: dict[str, float] = field(default_factory=dict)
    min_sigma: float = math.nan
    nullspace_norm: Array = field(default_factory=lambda: np.zeros(0))  #: ‖(I − XJ) z‖ per step

    @property
    def steps(self) -> int:
        """N: the number of steps taken (samples − 1)."""
        return max(self.steps_done - 1, 0)

    def event_count(self, kind: str) -> int:
        """How many events of one kind happened."""
        return sum(e.kind == kind for e in self.events)

    def summary(self) -> dict[str, Any]:
        """Summary figures as a JSON-ready dict."""
        return {
            "status": self.status,
            "error": self.error,
            "steps": self.steps,
            "max_error": self.max_error,
            "final_error": self.final_error,
            "wall_time_s": self.wall_time_s,
            "time_per_step_us": 1e6 * self.wall_time_s / max(self.steps_done, 1),
            "max_residual": dict(self.max_residual),
            "min_sigma": self.min_sigma,
            "singular_steps": self.singular_steps,
            "damped_steps": self.damped_steps,
            "scaled_steps": self.scaled_steps,
            "limit_violations": self.limit_violations,
            "events": [asdict(e) for e in self.events],
        }

    def to_record(self, **extra: Any) -> dict[str, Any]:
        """The run's record: settings and summary, plus ``extra`` keys (JSON-ready)."""
        s = self.settings
        return {
            "solver": s["solver"],
            "tau": s["tau"],
            "h": s["h"],
            "kappa": s["kappa"],
            "duration": s["duration"],
            **extra,
            **self.summary(),
            "settings": s,
        }


class _Buffers:
    """Preallocated block buffers."""

    def __init__(self, B: int, nq: int, nv: int, m: int) -> None:
        self.q = np.empty((B, nq))
        self.qdot = np.empty((B, nv))
        self.f = np.empty((B, m))
        self.eps = np.empty((B, m))
        self.J = np.empty((B, m, nv))
        self.X = np.empty((B, nv, m))
        self.scale = np.ones(B)
        self.damped = np.zeros(B, dtype=bool)
        self.null_norm = np.zeros(B)


def _empty_result(settings: dict[str, Any], n: int, nq: int, nv: int, m: int, names: tuple[str, ...]) -> RunResult:
    def z(*shape: int) -> Array:
        return np.full(shape, np.nan)

    return RunResult(
        settings=settings,
        t=z(n),
        q=z(n, nq),
        qdot=z(n, nv),
        f=z(n, m),
        r_d=z(n, m),
        rdot_d=z(n, m),
        eps=z(n, m),
        error_norm=z(n),
        residuals={k: z(n) for k in names},
        sigma_min=z(n),
        manipulability=z(n),
        scale=np.ones(n),
        damped=np.zeros(n, dtype=bool),
        nullspace_norm=np.zeros(n),
    )


class _Progress(Sink):
    """A tqdm progress bar over steps, shown once a run has taken a second."""

    def on_start(self, info: RunInfo) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=info.steps + 1, delay=1.0, unit="step", desc=info.settings["solver"], leave=False)

    def on_block(self, block: StepBlock) -> None:
        self.bar.update(len(block))

    def on_end(self, result: RunResult) -> None:
        self.bar.close()


def _settings(robot: Robot, path: DesiredPath, solver: Solver, opts: RunOptions, q0: Array) -> dict[str, Any]:
    return {
        "robot": robot.name,
        "urdf": str(robot.urdf_path),
        "frame": robot.frame,
        "task": robot.task,
        "locked": dict(robot.locked),
        "solver": solver.name,
        "tau": opts.tau,
        "h": getattr(solver, "h", None),
        "gamma": getattr(solver, "gamma", None),
        "kappa": opts.kappa,
        "duration": opts.steps * opts.tau,
        "steps": opts.steps,
        "q0": q0.tolist(),
        "path": path.describe(),
        "on_singular": opts.on_singular,
        "singular_threshold": opts.singular_threshold,
    }


def _warn_settings(robot: Robot, path: DesiredPath, solver: Solver, opts: RunOptions, q0: Array) -> None:
    if path.dim != robot.m:
        raise ConfigError(
            f"the path has dimension {path.dim} but the {robot.task} task has m = {robot.m}; "
            "use a 2-D path for planar tasks, 3-D for position tasks, a PosePath for pose tasks"
        )
    if robot.m > robot.nv:
        raise ConfigError(f"the task has m = {robot.m} rows but the arm only nv = {robot.nv} joints")
    if abs(opts.steps * opts.tau - opts.duration) > 1e-9 * max(opts.duration, 1.0):
        warnings.warn(
            f"duration {opts.duration} s is not a multiple of tau {opts.tau} s: running N = {opts.steps} steps "
            f"to T = {opts.steps * opts.tau:.9g} s",
            ZdpinWarning,
            stacklevel=3,
        )
    gamma = getattr(solver, "gamma", None)
    if opts.kappa > 0 and gamma is not None and gamma < 10 * opts.kappa:
        warnings.warn(
            f"gamma = h/tau = {gamma:g} 1/s is not much larger than kappa = {opts.kappa:g} 1/s: the cascade "
            "of SPEC §1 needs the inner (pseudoinverse) loop much faster than the outer one (gamma >= 10 kappa)",
            ZdpinWarning,
            stacklevel=3,
        )
    outside = robot.limit_violations(q0) > 0
    if np.any(outside):
        idx = np.flatnonzero(outside)
        warnings.warn(f"q0 lies outside the joint limits at coordinates {idx.tolist()}", ZdpinWarning, stacklevel=3)


def _dls(J: Array, lam: float) -> Array:
    """Damped least-squares inverse Jᵀ(JJᵀ + λ²I)⁻¹."""
    A = J @ J.T
    A.flat[:: A.shape[0] + 1] += lam * lam
    return np.linalg.solve(A, J).T


def run(
    robot: Robot,
    path: DesiredPath,
    solver: Solver | str,
    q0: Sequence[float] | Array | None = None,
    options: RunOptions | None = None,
    sinks: Sequence[Sink] = (),
    nullspace: NullspaceFunction | None = None,
    **solver_options: Any,
) -> RunResult:
    """Run the MVN scheme of SPEC §1 along ``path``.

    Args:
        robot: The arm (its task sets m).
        path: Desired path with ``dim == robot.m``.
        solver: A solver object, or a solver name (made with ``tau`` and ``solver_options``, e.g.
            ``h=0.3``).
        q0: Start configuration (nq); the robot's reference configuration by default.
        options: :class:`RunOptions` (τ, T, κ, singularity policy, ...).
        sinks: Receivers of the run's blocks (recording, custom logging, early stopping).
        nullspace: Optional secondary objective z(q, t, J), projected by (I − XJ).
        **solver_options: Passed to :func:`zdpin.solvers.make_solver` when ``solver`` is a name.

    Returns:
        The :class:`RunResult`.

    Raises:
        DivergenceError: the estimate or the command blew up; ``exc.result`` holds the steps before.
        SingularityError: with ``on_singular="stop"``; ``exc.result`` likewise.
        Any exception a sink raises, or KeyboardInterrupt, with ``exc.result`` attached.
    """
    opts = options or RunOptions()
    if isinstance(solver, str):
        solver = make_solver(solver, tau=opts.tau, **solver_options)
    elif solver_options:
        raise ConfigError(f"solver options {sorted(solver_options)} given with a solver object")
    elif not math.isclose(solver.tau, opts.tau):
        raise ConfigError(f"the solver was made with tau = {solver.tau} but the run has tau = {opts.tau}")
    q = robot.check_q(robot.q_reference if q0 is None else q0, "q0")  # type: ignore[arg-type]
    _warn_settings(robot, path, solver, opts, q)
    vlim = None if opts.velocity_limit is None else np.asarray(opts.velocity_limit, dtype=float)
    if vlim is not None and vlim.shape != (robot.nv,):  # +inf allowed: a joint without a limit
        raise ConfigError(f"velocity_limit must have nv = {robot.nv} values, got {vlim.size}")

    N, tau, kappa, B = opts.steps, opts.tau, opts.kappa, opts.block
    n_total = N + 1
    nq, nv, m = robot.nq, robot.nv, robot.m
    settings = _settings(robot, path, solver, opts, q)
    result = _empty_result(settings, n_total if opts.keep_arrays else 0, nq, nv, m, residual_names(opts.pinv_error))
    info = RunInfo(robot, path, solver, opts, q.copy(), N, settings)
    all_sinks = [*sinks]
    if opts.progress is not False:
        all_sinks.append(_Progress())
    buf = _Buffers(B, nq, nv, m)
    state = _FlushState(robot, opts, solver.name)
    needs_jdot = solver.needs_jdot
    thr = opts.singular_threshold
    screen = (1.0 / thr) ** 2 if thr > 0 and opts.on_singular != "continue" else math.inf
    limit2 = opts.divergence_limit**2

    for s in all_sinks:
        s.on_start(info)
    t_start = time.perf_counter()
    k = 0
    filled = 0
    in_sink = False
    damping_active = False
    try:
        _, J0 = robot.kinematics(q)
        solver.reset(J0)
        estimate: Callable[[Array], Array] = solver.estimate
        solver_step, integrate = solver.step, robot.integrate
        bq, bqdot, bf, beps, bJ, bX = buf.q, buf.qdot, buf.f, buf.eps, buf.J, buf.X
        for k0 in range(0, n_total, B):
            count = min(B, n_total - k0)
            t_blk = tau * np.arange(k0, k0 + count)
            R, V = path.evaluate(t_blk)
            if not (np.all(np.isfinite(R)) and np.all(np.isfinite(V))):
                bad = int(np.flatnonzero(~(np.isfinite(R).all(1) & np.isfinite(V).all(1)))[0])
                raise ConfigError(f"the path gave a non-finite r_d or rdot_d at t = {t_blk[bad]:g} s")
            filled = 0
            buf.scale[:count] = 1.0
            buf.null_norm[:count] = 0.0
            buf.damped[:count] = False
            for i in range(count):
                k = k0 + i
                st = mvn_step(robot, estimate, q, R[i], V[i], kappa, nullspace, t_blk[i], vlim)
                X, qdot = st.X, st.qdot
                xx = float(np.vdot(X, X))
                if not (xx < limit2 and qdot.dot(qdot) < limit2):
                    raise DivergenceError(
                        f"solver {solver.name!r} diverged at step {k} (t = {k * tau:g} s): "
                        f"||X||_F = {math.sqrt(xx) if math.isfinite(xx) else xx:.3g}, "
                        f"||qdot|| = {float(np.linalg.norm(qdot)):.3g}",
                        step=k,
                        solver=solver.name,
                    )
                if xx > screen or damping_active:  # ‖X‖_F ≥ 1/σ_min: check σ_min exactly only here
                    sig = float(np.linalg.svd(st.J, compute_uv=False)[-1])
                    if sig < thr:
                        if opts.on_singular == "stop":
                            raise SingularityError(
                                f"sigma_min(J) = {sig:.3g} < {thr:g} at step {k} (t = {k * tau:g} s)", step=k
                            )
                        if not damping_active:
                            damping_active = True
                            estimate = _damped(opts.damping)
                            # the damped step keeps the null-space term and the velocity limit
                            st = mvn_step(robot, estimate, q, R[i], V[i], kappa, nullspace, t_blk[i], vlim)
                            X, qdot = st.X, st.qdot
                    elif damping_active and sig > 2.0 * thr:  # hysteresis: leave well clear of the region
                        damping_active = False
                        estimate = solver.estimate
                        solver.reset(st.J)
                bq[i] = q
                bqdot[i] = qdot
                bf[i] = st.f
                beps[i] = st.eps
                bJ[i] = st.J
                bX[i] = X
                if st.scale != 1.0:  # the defaults were written once per block
                    buf.scale[i] = st.scale
                if st.null_norm:
                    buf.null_norm[i] = st.null_norm
                if damping_active:
                    buf.damped[i] = True
                filled = i + 1
                if k == N:
                    break
                if not damping_active:
                    solver_step(st.J, robot.jacobian_dot(q, qdot) if needs_jdot else None)
                q = integrate(q, qdot, tau)
            in_sink = True
            state.flush(result, buf, k0, filled, t_blk, R, V, all_sinks)
            in_sink = False
            filled = 0
    except BaseException as first:
        exc = first
        if not in_sink and filled:
            try:
                state.flush(result, buf, k0, filled, t_blk, R, V, all_sinks)
            except DivergenceError as earlier:  # the estimate was lost before this failure
                exc = earlier
            except Exception:  # a sink failing on the partial block must not hide the first error
                pass
        result.status = {
            DivergenceError: "diverged",
            SingularityError: "singular",
            KeyboardInterrupt: "interrupted",
        }.get(type(exc), "failed")
        result.error = str(exc) or type(exc).__name__
        if isinstance(exc, DivergenceError):
            state.events.append(Event(exc.step, exc.step * tau, "divergence", str(exc)))
        _finish(result, state, time.perf_counter() - t_start, all_sinks)
        exc.result = result  # type: ignore[attr-defined]
        if exc is first:
            raise
        raise exc from first
    _finish(result, state, time.perf_counter() - t_start, all_sinks)
    return result


def _damped(lam: float) -> Callable[[Array], Array]:
    return lambda J: _dls(J, lam)


class _FlushState:
    """What the loop carries from block to block: event state, running summary."""

    def __init__(self, robot: Robot, opts: RunOptions, solver: str) -> None:
        self.robot = robot
        self.opts = opts
        self.solver = solver
        self.lower, self.upper = robot.lower, robot.upper
        self.coord_names = _coordinate_names(robot)
        self.outside = np.zeros(robot.nq, dtype=bool)
        self.worst = np.zeros(robot.nq)
        self.count = np.zeros(robot.nq, dtype=int)
        self.singular = False
        self.scaling = False
        self.events: list[Event] = []
        self.done = 0
        self.max_error = -math.inf
        self.final_error = math.nan
        self.singular_steps = 0
        self.damped_steps = 0
        self.scaled_steps = 0
        self.min_sigma = math.inf
        self.names = residual_names(opts.pinv_error)
        self.max_residual = dict.fromkeys(self.names, -math.inf)
        self.warned_limits = False

    def flush(
        self,
        result: RunResult,
        buf: _Buffers,
        k0: int,
        n: int,
        t: Array,
        R: Array,
        V: Array,
        sinks: Sequence[Sink],
    ) -> None:
        if n == 0:
            return
        J, X = buf.J[:n], buf.X[:n]
        res = diagnostics.residuals(J, X, pinv_error=self.opts.pinv_error)
        residuals = {name: np.asarray(getattr(res, name)) for name in self.names}
        lost = ~(residuals["right_inverse"] <= self.opts.residual_limit) & ~buf.damped[:n]
        failure: DivergenceError | None = None
        if np.any(lost):  # the estimate is no longer a right inverse: keep only the steps before
            i = int(np.flatnonzero(lost)[0])
            k = k0 + i
            failure = DivergenceError(
                f"solver {self.solver!r} diverged at step {k} (t = {t[i]:g} s): it lost the pseudoinverse, "
                f"||J X - I||_F = {residuals['right_inverse'][i]:.3g} > {self.opts.residual_limit:g}",
                step=k,
                solver=self.solver,
            )
            if i == 0:
                raise failure
            n = i
            J, X = J[:n], X[:n]
            residuals = {name: v[:n] for name, v in residuals.items()}
        cond = diagnostics.gram_conditioning(J)
        sig, manip = cond.sigma_min, cond.manipulability
        err = np.linalg.norm(buf.eps[:n], axis=1)
        events = self._events(k0, t[:n], buf.q[:n], sig, buf.scale[:n])
        block = StepBlock(
            k0=k0,
            t=t[:n],
            q=buf.q[:n],
            qdot=buf.qdot[:n],
            f=buf.f[:n],
            r_d=R[:n],
            rdot_d=V[:n],
            eps=buf.eps[:n],
            error_norm=err,
            residuals=residuals,
            sigma_min=sig,
            manipulability=manip,
            scale=buf.scale[:n],
            damped=buf.damped[:n],
            events=events,
            nullspace_norm=buf.null_norm[:n],
        )
        if self.opts.keep_arrays:
            sl = slice(k0, k0 + n)
            for name in _SERIES:
                getattr(result, name)[sl] = getattr(block, name)
            for name, values in residuals.items():
                result.residuals[name][sl] = values
        self.done = k0 + n
        self.max_error = max(self.max_error, float(np.max(err)))
        self.final_error = float(err[-1])
        self.singular_steps += int(np.count_nonzero(sig < self.opts.singular_threshold))
        self.damped_steps += int(np.count_nonzero(buf.damped[:n]))
        self.scaled_steps += int(np.count_nonzero(buf.scale[:n] < 1.0))
        self.min_sigma = min(self.min_sigma, float(np.min(sig)))
        for name, values in residuals.items():
            self.max_residual[name] = max(self.max_residual[name], float(np.max(values)))
        for s in sinks:
            s.on_block(block)
        if failure is not None:
            raise failure

    def _events(self, k0: int, t: Array, Q: Array, sig: Array, scale: Array) -> list[Event]:
        events: list[Event] = []
        thr = self.opts.singular_threshold
        # near-singularity entered / left
        below = sig < thr
        for i in _transitions(self.singular, below):
            entering = bool(below[i])
            events.append(
                Event(
                    k0 + i,
                    float(t[i]),
                    "singular-enter" if entering else "singular-exit",
                    f"sigma_min(J) = {sig[i]:.3g} {'<' if entering else '>='} {thr:g}",
                )
            )
        self.singular = bool(below[-1])
        # velocity scaling started / stopped
        scaled = scale < 1.0
        for i in _transitions(self.scaling, scaled):
            kind = "velocity-scaled" if scaled[i] else "velocity-unscaled"
            events.append(Event(k0 + i, float(t[i]), kind, f"joint velocity command scaled by {scale[i]:.3g}"))
        self.scaling = bool(scaled[-1])
        # joint limits left / re-entered
        excess = np.maximum(self.lower - Q, 0.0) + np.maximum(Q - self.upper, 0.0)
        out = excess > 0
        if np.any(out) or np.any(self.outside):
            self.count += np.count_nonzero(out, axis=0)
            self.worst = np.maximum(self.worst, excess.max(axis=0))
            for j in np.flatnonzero(np.any(out, axis=0) | self.outside):
                name = self.coord_names[j]
                for i in _transitions(bool(self.outside[j]), out[:, j]):
                    kind = "limit-exit" if out[i, j] else "limit-enter"
                    verb = "left" if out[i, j] else "returned within"
                    events.append(Event(k0 + i, float(t[i]), kind, f"joint {name} {verb} its limits"))
                    if out[i, j] and not self.warned_limits:
                        self.warned_limits = True
                        warnings.warn(
                            f"joint {name} left its URDF limits [{self.lower[j]:.4g}, {self.upper[j]:.4g}] "
                            f"at t = {t[i]:g} s",
                            ZdpinWarning,
                            stacklevel=4,
                        )
            self.outside = out[-1].copy()
        if any(e.kind == "singular-enter" for e in events) and not any(e.kind == "singular-enter" for e in self.events):
            warnings.warn(
                f"near singularity: sigma_min(J) fell below {thr:g} at t = "
                f"{next(e.t for e in events if e.kind == 'singular-enter'):g} s ({self.opts.on_singular})",
                ZdpinWarning,
                stacklevel=4,
            )
        self.events.extend(events)
        return events


def _transitions(previous: bool, flags: Array) -> Array:
    """Indices where a boolean series changes value, given its value before the series."""
    padded = np.concatenate([[previous], flags])
    return np.flatnonzero(padded[1:] != padded[:-1])


def _coordinate_names(robot: Robot) -> list[str]:
    names = [""] * robot.nq
    for j in range(1, robot.model.njoints):
        joint = robot.model.joints[j]
        for c in range(joint.nq):
            names[joint.idx_q + c] = robot.model.names[j] + (f"[{c}]" if joint.nq > 1 else "")
    return names


def _finish(result: RunResult, state: _FlushState, wall: float, sinks: Sequence[Sink]) -> None:
    n = state.done
    if result.t.size and n < result.t.size:  # a run that stopped: keep only the steps done
        for name in _SERIES:
            setattr(result, name, getattr(result, name)[:n])
        result.residuals = {k: v[:n] for k, v in result.residuals.items()}
    result.steps_done = n
    result.events = state.events
    result.max_error = state.max_error if n else math.nan
    result.final_error = state.final_error
    result.wall_time_s = wall
    result.singular_steps = state.singular_steps
    result.damped_steps = state.damped_steps
    result.scaled_steps = state.scaled_steps
    result.min_sigma = state.min_sigma if n else math.nan
    result.max_residual = {k: (v if n else math.nan) for k, v in state.max_residual.items()}
    result.limit_violations = {
        state.coord_names[j]: {"count": int(state.count[j]), "worst_excess": float(state.worst[j])}
        for j in np.flatnonzero(state.count)
    }
    first_error: BaseException | None = None
    for s in sinks:
        try:
            s.on_end(result)
        except Exception as exc:  # every sink gets to close; the first failure is raised after
            first_error = first_error or exc
    if first_error is not None and result.status == "ok":
        raise first_error
