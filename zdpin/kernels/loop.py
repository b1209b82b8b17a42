"""A compiled MVN run: Pinocchio for J (and f, J̇, integrate), the kernels for everything else.

:func:`run_compiled` takes the arguments of :func:`zdpin.control.run` and gives the same
:class:`~zdpin.control.RunResult` (same trajectories to rounding, same events and statuses), so
that it can be benchmarked against it end to end and wired in as the loop's ``engine="numba"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from zdpin.control import Event, RunInfo, RunOptions, RunResult, Sink, StepBlock, residual_names
from zdpin.errors import ConfigError, DivergenceError, SingularityError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels.diagnostics import COLUMNS, block_diagnostics
from zdpin.kernels.models import model_for
from zdpin.kernels.results import EventTracker, empty_result, settings_of
from zdpin.kernels.tick import TickSettings, advance, allocate, buffer, correct, start, tick, view
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver, make_solver

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Joints for which q ⊕ v = q + v exactly as Pinocchio computes it (one coordinate each).
_ADDITIVE = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}
_INTEGRATE = ("pinocchio", "kernel")
_JOINT_UPDATES = ("euler", "second-order")
_FEEDFORWARDS = ("rate", "displacement")
_COL = {name: i for i, name in enumerate(COLUMNS)}


def additive_chain(robot: Robot) -> bool:
    """Whether every joint of the robot integrates as q + v (revolute about an axis, prismatic)."""
    return all(robot.model.joints[j].shortname() in _ADDITIVE for j in range(1, robot.model.njoints))


def run_compiled(
    robot: Robot,
    path: DesiredPath,
    solver: Solver | str,
    q0: Sequence[float] | np.ndarray | None = None,
    options: RunOptions | None = None,
    sinks: Sequence[Sink] = (),
    nullspace: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None,
    *,
    integrate: str = "pinocchio",
    joint_update: str = "euler",
    feedforward: str = "rate",
    **solver_options: Any,
) -> RunResult:
    """:func:`zdpin.control.run` with the compiled tick (``docs/theory.md#mvn-loop``).

    Args:
        robot: The arm, as for :func:`zdpin.control.run`.
        path: Desired path with ``dim == robot.m``.
        solver: A solver object or a registry name (made with ``tau`` and ``solver_options``).
        q0: Start configuration (nq); the robot's reference configuration by default.
        options: :class:`~zdpin.control.RunOptions` (the progress bar is not shown).
        sinks: Receivers of the run's blocks.
        nullspace: Optional secondary objective z(q, t, J), projected by (I − XJ).
        **solver_options: Passed to :func:`zdpin.solvers.make_solver` when ``solver`` is a name.
        integrate: ``"pinocchio"`` (``pin.integrate`` every step) or ``"kernel"`` (q + τθ̇ in the
            tick, bit-for-bit Pinocchio's result; revolute and prismatic chains only).
        joint_update: ``"euler"`` (the chapter's θ̇ = Xv) or ``"second-order"`` (θ̇ = X(v − ½τJ̇θ̇⁰),
            ``docs/theory.md#second-order-update``).
        feedforward: ``"rate"`` (ṙ_d(t_k), the chapter's) or ``"displacement"`` ((r_d(t_{k+1}) ⊖
            r_d(t_k))/τ, which removes the rate's −½τ²r̈_d per step); the result records ṙ_d either way.

    Returns:
        The :class:`~zdpin.control.RunResult`.

    Raises:
        ConfigError: Bad settings (as :func:`zdpin.control.run`), a solver without a kernel, or
            ``integrate="kernel"`` on a chain with other joints.
        DivergenceError, SingularityError: As :func:`zdpin.control.run`, with ``exc.result``.
    """
    opts = options or RunOptions()
    if opts.measurement_noise is not None:  # noise branch: not dropped in silence
        raise ConfigError("measurement_noise: the kernels measure q and J exactly; use zdpin.control.run")
    if isinstance(solver, str):
        solver = make_solver(solver, tau=opts.period, **solver_options)
        opts = replace(opts, tau=solver.tau)
    elif solver_options:
        raise ConfigError(f"solver options {sorted(solver_options)} given with a solver object")
    else:
        opts = opts.for_solver(solver)
    if joint_update not in _JOINT_UPDATES:
        raise ConfigError(f"joint_update must be one of {', '.join(_JOINT_UPDATES)}, got {joint_update!r}")
    if feedforward not in _FEEDFORWARDS:
        raise ConfigError(f"feedforward must be one of {', '.join(_FEEDFORWARDS)}, got {feedforward!r}")
    if integrate not in _INTEGRATE:
        raise ConfigError(f"integrate must be one of {', '.join(_INTEGRATE)}, got {integrate!r}")
    if integrate == "kernel" and not additive_chain(robot):
        raise ConfigError(
            "integrate='kernel' needs a chain of revolute/prismatic joints (q + v); "
            f"{robot.name or robot.urdf_path.name} has others: use integrate='pinocchio'"
        )
    if path.dim != robot.m:
        raise ConfigError(f"the path has dimension {path.dim} but the {robot.task} task has m = {robot.m}")
    if robot.m > robot.nv:
        raise ConfigError(f"the task has m = {robot.m} rows but the arm only nv = {robot.nv} joints")
    q = robot.check_q(robot.q_reference if q0 is None else q0, "q0")  # type: ignore[arg-type]
    vlim = None if opts.velocity_limit is None else np.asarray(opts.velocity_limit, dtype=float)
    if vlim is not None and vlim.shape != (robot.nv,):
        raise ConfigError(f"velocity_limit must have nv = {robot.nv} values, got {vlim.size}")
    model = model_for(solver)
    layout = L.BufferLayout(robot.nq, robot.nv, robot.m)
    settings = TickSettings(
        tau=opts.period,
        steps=opts.steps,
        kappa=opts.kappa,
        singular_threshold=opts.singular_threshold,
        on_singular=opts.on_singular,
        damping=opts.damping,
        divergence_limit=opts.divergence_limit,
        velocity_limit=None if vlim is None else tuple(vlim.tolist()),
        nullspace=nullspace is not None,
        eps_given=robot.task == "pose",
        integrate=integrate == "kernel",
        second_order=joint_update == "second-order",
    )
    run = _Run(robot, path, solver, model, layout, settings, opts, q, list(sinks), nullspace)
    run.displacement = feedforward == "displacement"
    run.settings_dict["feedforward"] = feedforward
    return run.go()


class _Run:
    """The state of one compiled run (the loop, the block flush, the summary)."""

    def __init__(
        self,
        robot: Robot,
        path: DesiredPath,
        solver: Solver,
        model: Any,
        layout: L.BufferLayout,
        settings: TickSettings,
        opts: RunOptions,
        q: np.ndarray,
        sinks: list[Sink],
        nullspace: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None,
    ) -> None:
        self.robot, self.path, self.solver, self.model = robot, path, solver, model
        self.layout, self.settings, self.opts, self.q0 = layout, settings, opts, q
        self.sinks, self.nullspace = sinks, nullspace
        self.S = allocate(model, layout, settings, opts.block)
        self.buf = buffer(self.S)
        self.diag = np.zeros((opts.block, len(COLUMNS)))
        self.names = residual_names(opts.pinv_error)
        n_total = opts.steps + 1
        self.settings_dict = settings_of(robot, path, solver, opts, q)
        self.settings_dict["joint_update"] = "second-order" if settings.second_order else "euler"
        self.result = empty_result(self.settings_dict, n_total if opts.keep_arrays else 0, robot, self.names)
        self.displacement = False
        self.tracker = EventTracker(robot, opts.singular_threshold, opts.on_singular)
        self.events = self.tracker.events
        self.done = 0
        self.max_error, self.final_error, self.min_sigma = -math.inf, math.nan, math.inf
        self.singular_steps = self.damped_steps = self.scaled_steps = 0
        self.max_residual = dict.fromkeys(self.names, -math.inf)

    # -- the loop ----------------------------------------------------------------------------------------

    def go(self) -> RunResult:
        robot, opts, S, buf, layout = self.robot, self.opts, self.S, self.buf, self.layout
        model, data, fid, m, nq, nv = robot.model, robot.data, robot.frame_id, robot.m, robot.nq, robot.nv
        tau, N, B = opts.period, opts.steps, opts.block
        info = RunInfo(robot, self.path, self.solver, opts, self.q0.copy(), N, self.settings_dict)
        for s in self.sinks:
            s.on_start(info)
        t_start = time.perf_counter()
        jac, integ = pin.computeFrameJacobian, pin.integrate
        jtv, ufp, gjtv = (
            pin.computeJointJacobiansTimeVariation,
            pin.updateFramePlacement,
            pin.getFrameJacobianTimeVariation,
        )
        pose = robot.task == "pose"
        position = data.oMf[fid].translation  # live views into data, refreshed by every jac call
        rotation = data.oMf[fid].rotation
        concat, log3 = np.concatenate, pin.log3
        nullspace = self.nullspace
        plain = not pose and nullspace is None
        NEED_CORRECTION, NEED_JDOT, LAST_STEP = L.NEED_CORRECTION, L.NEED_JDOT, L.LAST_STEP
        z = view(S, L.O_Z, nv)
        v, dq = view(S, L.O_V, nv), view(S, L.O_DQ, nv)
        in_kernel = self.settings.integrate
        if in_kernel:
            q = view(S, L.O_Q, nq)
            q[:] = self.q0
        else:
            q = self.q0.copy()
        r0, _ = layout.columns["r_d"]
        v0, _ = layout.columns["rdot_d"]
        n_total = N + 1
        k0 = 0
        filled = 0
        in_sink = False
        t_blk: np.ndarray = np.zeros(0)
        R = V = t_blk
        try:
            J0 = jac(model, data, q, fid, _LWA)[:m]
            start(S, self.solver.reset(J0), J0)
            for k0 in range(0, n_total, B):
                count = min(B, n_total - k0)
                t_blk = tau * np.arange(k0, k0 + count + self.displacement)
                R, V = self.path.evaluate(t_blk)
                if not (np.all(np.isfinite(R)) and np.all(np.isfinite(V))):
                    bad = int(np.flatnonzero(~(np.isfinite(R).all(1) & np.isfinite(V).all(1)))[0])
                    raise ConfigError(f"the path gave a non-finite r_d or rdot_d at t = {t_blk[bad]:g} s")
                F = self._displacement(R) if self.displacement else V
                t_blk, R, V = t_blk[:count], R[:count], V[:count]
                buf[:count, r0 : r0 + m] = R
                buf[:count, v0 : v0 + m] = F[:count]  # what the command uses; the result keeps ṙ_d
                S[L.ROW] = 0.0
                filled = 0
                for i in range(count):
                    J6 = jac(model, data, q, fid, _LWA)
                    if plain:  # position task, no null space: the common case, nothing else per step
                        code = tick(S, J6, position, q)
                    else:
                        fe = concat((position, log3(rotation))) if pose else position
                        if nullspace is not None:
                            z[:] = nullspace(q, float(t_blk[i]), J6[:m])
                        code = tick(S, J6, fe, q)
                    if code:
                        while code == NEED_CORRECTION:
                            jtv(model, data, q, v)
                            ufp(model, data, fid)
                            code = correct(S, gjtv(model, data, fid, _LWA), q)
                        if code == NEED_JDOT:
                            jtv(model, data, q, v)
                            ufp(model, data, fid)
                            advance(S, gjtv(model, data, fid, _LWA), q)
                        elif code == LAST_STEP:
                            break
                        elif code:
                            raise self._failure(code, k0 + i)
                    if not in_kernel:
                        q = integ(model, q, dq)
                filled = int(S[L.ROW])
                in_sink = True
                self._flush(k0, filled, t_blk, R, V)
                in_sink = False
                filled = 0
        except BaseException as first:
            exc = first
            filled = int(S[L.ROW])
            if not in_sink and filled:
                try:
                    self._flush(k0, filled, t_blk, R, V)
                except DivergenceError as earlier:
                    exc = earlier
                except Exception:
                    pass
            status: Any = {  # Any: RunResult.status may be a closed Literal of these names
                DivergenceError: "diverged",
                SingularityError: "singular",
                KeyboardInterrupt: "interrupted",
            }.get(type(exc), "failed")
            self.result.status = status
            self.result.error = str(exc) or type(exc).__name__
            if isinstance(exc, DivergenceError):
                self.events.append(Event(exc.step, exc.step * tau, "divergence", str(exc)))
            self._finish(time.perf_counter() - t_start)
            exc.result = self.result  # type: ignore[attr-defined]
            if exc is first:
                raise
            raise exc from first
        self._finish(time.perf_counter() - t_start)
        return self.result

    def _displacement(self, R: np.ndarray) -> np.ndarray:
        """(r_d(t_{k+1}) ⊖ r_d(t_k))/τ per row (rotations by log3, as the numpy loop)."""
        tau = self.opts.period
        if self.robot.task != "pose":
            return np.diff(R, axis=0) / tau
        error = self.robot.task_error
        return np.array([error(R[i + 1], R[i]) for i in range(R.shape[0] - 1)]) / tau

    def _failure(self, code: int, k: int) -> Exception:
        S, tau, name = self.S, self.opts.period, self.solver.name
        if code == L.DIVERGED:
            xx, qq = S[L.XX], S[L.QQ]
            return DivergenceError(
                f"solver {name!r} diverged at step {k} (t = {k * tau:g} s): "
                f"||X||_F = {math.sqrt(xx) if math.isfinite(xx) else xx:.3g}, ||qdot|| = {math.sqrt(qq):.3g}",
                step=k,
                solver=name,
            )
        return SingularityError(
            f"sigma_min(J) = {S[L.SIG]:.3g} < {self.opts.singular_threshold:g} at step {k} (t = {k * tau:g} s)",
            step=k,
        )

    # -- one block ---------------------------------------------------------------------------------------

    def _flush(self, k0: int, n: int, t: np.ndarray, R: np.ndarray, V: np.ndarray) -> None:
        if n == 0:
            return
        lay, buf, opts = self.layout, self.buf, self.opts
        block_diagnostics(self.S, n, opts.pinv_error, self.diag)
        d = self.diag[:n]
        residuals = {name: d[:, _COL["zd" if name == "penrose2" else name]].copy() for name in self.names}
        damped = lay.view(buf, "damped", n) != 0.0
        lost = ~(residuals["right_inverse"] <= opts.residual_limit) & ~damped
        failure: DivergenceError | None = None
        if np.any(lost):
            i = int(np.flatnonzero(lost)[0])
            k = k0 + i
            failure = DivergenceError(
                f"solver {self.solver.name!r} diverged at step {k} (t = {t[i]:g} s): it lost the pseudoinverse, "
                f"||J X - I||_F = {residuals['right_inverse'][i]:.3g} > {opts.residual_limit:g}",
                step=k,
                solver=self.solver.name,
            )
            if i == 0:
                raise failure
            n = i
            d, damped = d[:n], damped[:n]
            residuals = {name: v[:n] for name, v in residuals.items()}
        sig, manip, err = (
            d[:, _COL["sigma_min"]].copy(),
            d[:, _COL["manipulability"]].copy(),
            d[:, _COL["error_norm"]].copy(),
        )
        Q = lay.view(buf, "q", n).copy()
        scale = lay.view(buf, "scale", n).copy()
        events = self.tracker.block(k0, t[:n], Q, sig, scale)
        block = StepBlock(
            k0=k0,
            t=t[:n],
            q=Q,
            qdot=lay.view(buf, "qdot", n).copy(),
            f=lay.view(buf, "f", n).copy(),
            r_d=R[:n],
            rdot_d=V[:n],
            eps=lay.view(buf, "eps", n).copy(),
            error_norm=err,
            residuals=residuals,
            sigma_min=sig,
            manipulability=manip,
            scale=scale,
            damped=damped.copy(),
            events=events,
            nullspace_norm=lay.view(buf, "nullspace_norm", n).copy(),
        )
        result = self.result
        if opts.keep_arrays:
            sl = slice(k0, k0 + n)
            for name in ("t", "q", "qdot", "f", "r_d", "rdot_d", "eps", "error_norm", "sigma_min", "manipulability"):
                getattr(result, name)[sl] = getattr(block, name)
            result.scale[sl], result.damped[sl], result.nullspace_norm[sl] = (
                block.scale,
                block.damped,
                block.nullspace_norm,
            )
            for name, values in residuals.items():
                result.residuals[name][sl] = values
        self.done = k0 + n
        self.max_error = max(self.max_error, float(np.max(err)))
        self.final_error = float(err[-1])
        self.singular_steps += int(np.count_nonzero(sig < opts.singular_threshold))
        self.damped_steps += int(np.count_nonzero(damped))
        self.scaled_steps += int(np.count_nonzero(scale < 1.0))
        self.min_sigma = min(self.min_sigma, float(np.min(sig)))
        for name, values in residuals.items():
            self.max_residual[name] = max(self.max_residual[name], float(np.max(values)))
        for s in self.sinks:
            s.on_block(block)
        if failure is not None:
            raise failure

    def _finish(self, wall: float) -> None:
        result, n = self.result, self.done
        if result.t.size and n < result.t.size:
            for name in (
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
            ):
                setattr(result, name, getattr(result, name)[:n])
            result.residuals = {k: v[:n] for k, v in result.residuals.items()}
        result.steps_done = n
        result.events = self.events
        result.max_error = self.max_error if n else math.nan
        result.final_error = self.final_error
        result.wall_time_s = wall
        result.singular_steps, result.damped_steps, result.scaled_steps = (
            self.singular_steps,
            self.damped_steps,
            self.scaled_steps,
        )
        result.min_sigma = self.min_sigma if n else math.nan
        result.max_residual = {k: (v if n else math.nan) for k, v in self.max_residual.items()}
        result.limit_violations = self.tracker.limit_violations()
        first_error: BaseException | None = None
        for s in self.sinks:
            try:
                s.on_end(result)
            except Exception as exc:
                first_error = first_error or exc
        if first_error is not None and result.status == "ok":
            raise first_error
