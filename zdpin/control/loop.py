"""The pure MVN step :func:`mvn_step` and the loop :func:`run` over it."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from zdpin.control._flush import _finish, _FlushState
from zdpin.control.options import RunOptions
from zdpin.control.records import (
    Array,
    Event,
    RunInfo,
    RunResult,
    Sink,
    Step,
    StepBlock,
    _Buffers,
    _empty_result,
    residual_names,
)
from zdpin.errors import ConfigError, DivergenceError, SingularityError, ZdpinWarning
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver, make_solver

#: A secondary objective z(q, t, J) projected into the null space of the task.
NullspaceFunction = Callable[[Array, float, Array], Array]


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
            "of docs/theory.md#mvn-loop needs the inner (X) loop much faster than the outer one (gamma >= 10 kappa)",
            ZdpinWarning,
            stacklevel=3,
        )
    outside = robot.limit_violations(q0) > 0
    if np.any(outside):
        idx = np.flatnonzero(outside)
        warnings.warn(f"q0 lies outside the joint limits at coordinates {idx.tolist()}", ZdpinWarning, stacklevel=3)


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
    """Run the MVN scheme of docs/theory.md#mvn-loop along ``path``.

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
        Exception: Any exception a sink raises, or KeyboardInterrupt, with ``exc.result`` attached.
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
        damped = make_solver("dls", tau=tau, damping=opts.damping)  # the fallback near singularities
        damped.reset(J0)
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
                            estimate = damped.estimate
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
