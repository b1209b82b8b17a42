"""The loop along a known path: :class:`Run` (and :func:`run`) over a :class:`Controller`."""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from zdpin.control import records
from zdpin.control.blocks import BlockDiagnostics, finish
from zdpin.control.controller import Command, Controller, NullspaceFunction, solver_fixed_point
from zdpin.control.interrupts import Interrupted, deferred_signals
from zdpin.control.options import MEMORY_SHARE, TOLERANCE_SHARE, RunOptions, noise_spec
from zdpin.control.records import (
    Array,
    Event,
    RunInfo,
    RunResult,
    RunStatus,
    Sink,
    StepBlock,
    empty_result,
    residual_names,
)
from zdpin.errors import ConfigError, DivergenceError, SingularityError, ZdpinWarning
from zdpin.noise import parse_noise
from zdpin.paths import DesiredPath
from zdpin.robot import Robot
from zdpin.solvers import Solver, make_solver


class _Progress(Sink):
    """A tqdm progress bar over steps, shown once the steps have taken a second.

    It starts with the first block, after the start-up (a first compilation of the kernels shows
    its own bar then), so that its rate is the steps'.
    """

    def on_start(self, info: RunInfo) -> None:
        self.total, self.desc = info.steps + 1, info.settings["solver"]
        self.bar: Any = None  # a tqdm bar from the first block on

    def on_block(self, block: StepBlock) -> None:
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, delay=1.0, unit="step", desc=self.desc, leave=False)
        self.bar.update(len(block))

    def on_end(self, result: RunResult) -> None:
        if self.bar is not None:
            self.bar.close()


def run_settings(robot: Robot, path: DesiredPath, solver: Solver, opts: RunOptions, q0: Array) -> dict[str, Any]:
    """The settings record of a run (its JSON ``settings``), for every engine."""
    return {
        "robot": robot.name,
        "urdf": str(robot.urdf_path),
        "frame": robot.frame,
        "task": robot.task,
        "locked": dict(robot.locked),
        "solver": solver.name,
        "tau": opts.period,
        "h": getattr(solver, "h", None),
        "gamma": getattr(solver, "gamma", None),
        "kappa": opts.kappa,
        "duration": opts.steps * opts.period,
        "steps": opts.steps,
        "q0": q0.tolist(),
        "joint_names": list(robot.joint_names),  # so an export names its columns after the joints
        "coordinate_names": list(robot.coordinate_names),
        "path": path.describe(),
        "on_singular": opts.on_singular,
        "singular_threshold": opts.singular_threshold,
        "joint_update": opts.joint_update,
        "feedforward": opts.feedforward,
        **_noise_settings(solver, opts),
    }


def _noise_settings(solver: Solver, opts: RunOptions) -> dict[str, Any]:
    """The ZD options and the noises of a run (a noise's key names the series that records it)."""
    zd = getattr(solver, "options", None)
    activation = getattr(zd, "activation", getattr(solver, "activation", None))
    measured = opts.measurement_noise
    return {
        "activation": None if activation is None else str(activation),
        "integral": getattr(zd, "integral", None),
        "noise": noise_spec(getattr(zd, "noise", None)),
        "q_noise": noise_spec(measured.q) if measured else None,
        "J_noise": noise_spec(measured.J) if measured else None,
    }


def _warn_settings(robot: Robot, path: DesiredPath, solver: Solver, opts: RunOptions, q0: Array) -> None:
    if path.dim != robot.m:
        raise ConfigError(
            f"the path has dimension {path.dim} but the {robot.task} task has m = {robot.m}; "
            "use a 2-D path for planar tasks, 3-D for position tasks, a PosePath for pose tasks"
        )
    if robot.m > robot.nv:
        raise ConfigError(f"the task has m = {robot.m} rows but the arm only nv = {robot.nv} joints")
    if abs(opts.steps * opts.period - opts.duration) > 1e-9 * max(opts.duration, 1.0):
        warnings.warn(
            f"duration {opts.duration} s is not a multiple of tau {opts.period} s: running N = {opts.steps} steps "
            f"to T = {opts.steps * opts.period:.9g} s",
            ZdpinWarning,
            stacklevel=3,
        )
    gamma = getattr(solver, "gamma", None)
    if opts.kappa > 0 and gamma is not None and gamma < 10 * opts.kappa:
        warnings.warn(
            f"gamma = h/tau = {gamma:g} 1/s is not much larger than kappa = {opts.kappa:g} 1/s: the cascade "
            "of the MVN loop needs the inner (pseudoinverse) loop much faster than the outer one (gamma >= 10 kappa)",
            ZdpinWarning,
            stacklevel=3,
        )
    outside = robot.limit_violations(q0) > 0
    if np.any(outside):
        idx = np.flatnonzero(outside)
        warnings.warn(f"q0 lies outside the joint limits at coordinates {idx.tolist()}", ZdpinWarning, stacklevel=3)


def _tolerance(path: DesiredPath, opts: RunOptions) -> float:
    """The tracking tolerance: the given one, or a share of the path's size (at least 1 mm)."""
    if opts.tolerance is not None:
        return opts.tolerance
    pts = np.asarray(path.polyline(opts.steps * opts.period, samples=200), dtype=float)[:, :3]
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if pts.size else 0.0
    return max(TOLERANCE_SHARE * size, 1e-3)


def _check_memory(opts: RunOptions, nq: int, nv: int, m: int, residuals: int) -> None:
    """ConfigError when the result's arrays would not fit in memory (streaming needs none)."""
    if not opts.keep_arrays:
        return
    per_step = 8 * (nq + nv + 4 * m + 6 + residuals) + 1
    need = (opts.steps + 1) * per_step
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not on Linux: only refuse the absurd
        free = 1 << 40
    if need > MEMORY_SHARE * free:
        raise ConfigError(
            f"a run of {opts.steps} steps keeping its arrays needs {need / 2**30:.3g} GiB, more than "
            f"{MEMORY_SHARE:.0%} of the {free / 2**30:.3g} GiB free: shorten it, raise tau, or stream it "
            "(keep_arrays=False; the CLI streams unless --export or --plots need the arrays)"
        )


_STATUS_OF: dict[type[BaseException], RunStatus] = {
    DivergenceError: "diverged",
    SingularityError: "singular",
    KeyboardInterrupt: "interrupted",
    Interrupted: "interrupted",
}


class Run:
    """One MVN run along a path, as an object whose :attr:`result` exists before anything can fail.

    Build it (bad input raises :class:`~zdpin.errors.ConfigError` here, before anything starts),
    then call :meth:`execute`. Whatever stops it from then on — a divergence, a singularity, a sink's
    exception, Ctrl-C, or a signal turned into :class:`~zdpin.control.interrupts.Interrupted` — leaves
    :attr:`result` with the steps done and a status other than ``running``, and the exception
    carries it as ``exc.result``.

    Args: as :func:`run`.
    """

    def __init__(
        self,
        robot: Robot,
        path: DesiredPath,
        solver: Solver | str,
        q0: Sequence[float] | Array | None = None,
        options: RunOptions | None = None,
        sinks: Sequence[Sink] = (),
        nullspace: NullspaceFunction | None = None,
        **solver_options: Any,
    ) -> None:
        given = options or RunOptions()
        if isinstance(solver, str):
            solver = make_solver(solver, tau=given.period, **solver_options)
            opts = replace(given, tau=solver.tau)
        elif solver_options:
            raise ConfigError(f"solver options {sorted(solver_options)} given with a solver object")
        else:
            opts = given.for_solver(solver)  # τ is the solver's
        q = robot.check_q(robot.q_reference if q0 is None else q0, "q0")  # type: ignore[arg-type]
        _warn_settings(robot, path, solver, opts, q)
        measured = opts.measurement_noise
        if measured is not None and measured.q is not None and opts.engine == "numba":
            raise ConfigError(
                "engine 'numba' cannot run measurement noise on q (the kernels have exact readings only); "
                "use engine 'numpy' or 'auto'"
            )
        self.controller = Controller(
            robot,
            solver,
            opts.control(check_residual=False),
            nullspace=nullspace,
            jacobian_noise=measured.J if measured else None,
            engine="numpy"
            if measured is not None and measured.q is not None and opts.engine == "auto"
            else opts.engine,
            block=opts.block,
            preload=False,  # a run loads the kernels of its blocks itself (before its first step)
        )
        self._q_noise = parse_noise(measured.q) if measured else None  # a Noise: MeasurementNoise parsed it
        names = residual_names(opts.pinv_error)
        _check_memory(opts, robot.nq, robot.nv, robot.m, len(names))
        self.robot, self.path, self.solver, self.options, self.q0 = robot, path, solver, opts, q
        self.sinks = [*sinks] + ([_Progress()] if opts.progress is not False else [])
        settings = run_settings(robot, path, solver, opts, q)
        self.tolerance = _tolerance(path, opts)
        settings["tolerance"] = self.tolerance
        settings["engine"] = self.controller.engine
        if self.controller.engine_reason is not None:  # auto chose numpy
            settings["engine_fallback"] = self.controller.engine_reason
        elif opts.engine == "auto" and self.controller.engine == "numpy":
            settings["engine_fallback"] = "measurement noise on q is not in the kernels"
        self.info = RunInfo(robot, path, solver, opts, q.copy(), opts.steps, settings)
        #: The run's result: status ``running`` until it ends; arrays (when kept) allocated on start.
        self.result: RunResult = empty_result(settings, 0, robot.nq, robot.nv, robot.m, names)
        self.result.tolerance = self.tolerance
        self._diag = BlockDiagnostics(robot, opts, solver.name)
        self._diag.damped_solver = solver_fixed_point(solver) == "damped"  # e.g. dls
        self._diag.unused = {s.name for s in records.SERIES if s.optional and settings.get(s.name) is None}
        self._started: list[Sink] = []
        self._t_start = 0.0
        self._t_steps: float | None = None  # when the first step began (perf_counter)
        self._qs: list[Array] = []
        self._cmds: list[Command] = []
        self._block: tuple[int, Array, Array, Array] | None = None
        self._ticked: list[tuple[int, Event]] | None = None  # numba: the block's events by tick
        self._start_events: tuple[Event, ...] = ()

    def execute(self) -> RunResult:
        """Run it to the end and return :attr:`result`.

        Raises:
            Exception: DivergenceError, SingularityError, KeyboardInterrupt, Interrupted, or a sink's
                exception, each with ``exc.result`` (the partial result, also :attr:`result`).
        """
        if self.result.status != "running" or self._started:
            raise ConfigError("a Run executes once; make a new Run (or call run()) for the next one")
        t_start = self._t_start = time.perf_counter()
        try:
            self._execute(t_start)
        except KeyboardInterrupt as exc:  # also a signal that came after the last step
            if not hasattr(exc, "result"):
                exc.result = self.result  # type: ignore[attr-defined]
            raise
        return self.result

    def _execute(self, t_start: float) -> None:
        with deferred_signals() as pending:
            try:
                self._steps(pending)
                self._end_status()
            except BaseException as first:
                exc = self._fail(first)
                self._end(time.perf_counter() - t_start)
                exc.result = first.result = self.result  # type: ignore[attr-defined]
                if exc is first:
                    raise
                raise exc from first
            try:
                self._end(time.perf_counter() - t_start)
            except BaseException as exc:  # a sink failed to end: the steps are all there, an output is not
                self.result.status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
                self.result.error = f"a sink failed at the end of the run: {exc or type(exc).__name__}"
                exc.result = self.result  # type: ignore[attr-defined]
                raise

    # -- the phases ------------------------------------------------------------------------------

    def _steps(self, pending: Any) -> None:
        opts, robot = self.options, self.robot
        N, tau = opts.steps, opts.period
        n_total = N + 1
        if opts.keep_arrays:  # inside the run: an interrupt here leaves an (empty) result too
            names = tuple(self.result.residuals)
            full = empty_result(self.result.settings, n_total, robot.nq, robot.nv, robot.m, names)
            for series in records.SERIES:
                setattr(self.result, series.name, getattr(full, series.name))
            self.result.residuals = full.residuals
        for s in self.sinks:
            self._started.append(s)
            s.on_start(self.info)
        pending.check()
        ctrl = self.controller
        self._start_events = ctrl.reset(self.q0)  # handed on with the first block
        if ctrl.compiled_tick is not None:  # (no measurement noise: refused above)
            ctrl.compiled_tick.load(self.options.progress)  # here, not in the first steps: timed apart
            self._t_steps = time.perf_counter()
            self._steps_compiled(pending)
            return
        self._t_steps = time.perf_counter()
        step, integrate = ctrl.step, robot.integrate
        tick: Callable[[Array, Array, Array, float], Command] = step
        if self._q_noise is not None:  # the controller is given a noisy reading; the arm moves from its true q
            self._q_noise.reset()
            tick = self._measured_step
        q = self.q0
        for k0, t_blk, R, V, F in self._blocks():
            count = len(t_blk)
            qs, cmds = self._qs, self._cmds = [], []
            self._block = (k0, t_blk, R, V)
            for i in range(count):
                cmd = tick(q, R[i], F[i], t_blk[i])
                qs.append(q)
                cmds.append(cmd)
                if k0 + i == N:
                    break
                q = integrate(q, cmd.qdot, tau)
            self._flush()
            pending.check()

    def _blocks(self) -> Any:
        """Per block: k0, its times, r_d, ṙ_d and the feed-forward (ṙ_d or the displacement rate)."""
        opts = self.options
        N, tau, B = opts.steps, opts.period, opts.block
        displacement = opts.feedforward == "displacement"
        for k0 in range(0, N + 1, B):
            count = min(B, N + 1 - k0)
            t_blk = tau * np.arange(k0, k0 + count + displacement)
            R, V = self.path.evaluate(t_blk)
            if not (np.all(np.isfinite(R)) and np.all(np.isfinite(V))):
                bad = int(np.flatnonzero(~(np.isfinite(R).all(1) & np.isfinite(V).all(1)))[0])
                raise ConfigError(f"the path gave a non-finite r_d or rdot_d at t = {t_blk[bad]:g} s")
            F = self._displacement(R) if displacement else V
            yield k0, t_blk[:count], R[:count], V[:count], F

    def _steps_compiled(self, pending: Any) -> None:
        """The numba engine's loop: the kernel's tick, its buffer read once per block (no Command per tick)."""
        ctrl, N = self.controller, self.options.steps
        tick = ctrl.compiled_tick
        assert tick is not None
        follow, z, final_block = ctrl.follow_compiled, ctrl.nullspace, N - N % self.options.block
        integrate, model, dq = pin.integrate, self.robot.model, tick.dq  # q ⊕ τθ̇_k
        q = self.q0
        for k0, t_blk, R, V, F in self._blocks():
            count = len(t_blk)
            tick.fill_block(R, F[:count])
            ticked: list[tuple[int, Event]] = [(0, e) for e in self._start_events]
            self._start_events = ()
            self._ticked, self._block = ticked, (k0, t_blk, R, V)
            more = k0 != final_block  # integrate past the block's last tick (not past sample N)
            i = 0
            while i < count:
                q, i, code, before = tick.run_ticks(q, i, count, t_blk, more, z)
                if i == count:
                    break
                # rare: an error or an event at tick i
                ticked.extend((i, e) for e in follow(code, before, q, R[i], F[i], t_blk[i], k0 + i))
                if i < count - 1 or more:
                    q = integrate(model, q, dq)
                i += 1
            self._flush()
            pending.check()

    def _flush_compiled(self, ticked: list[tuple[int, Event]]) -> None:
        """Hand the kernel buffer's rows of the block to the diagnostics (copies: the buffer is reused)."""
        tick = self.controller.compiled_tick
        assert tick is not None
        k0, t_blk, R, V = self._block  # type: ignore[misc]
        self._block, self._ticked = None, None  # handed on once, even if a sink fails
        n = tick.rows
        if n == 0:
            return
        view, buf = tick.layout.view, tick.buf
        cols: dict[str, Array] = {}
        shapes, in_buffer = self._diag.shapes, tick.layout.columns
        for series in records.SERIES:
            if series.source and series.name in in_buffer:
                cols[series.name] = np.array(view(buf, series.name, n), dtype=series.dtype)
            elif series.source:  # an optional series the kernels never produce (noise): its fill
                cols[series.name] = np.full((n, *shapes[series.width]), series.fill, dtype=series.dtype)
        for i, e in ticked:  # the tick that leaves the damped fallback made its command damped
            if e.kind == "damped-stop":
                cols["damped"][i] = True
        computed = tick.diagnostics(self.options.pinv_error)  # residuals and σ by the block kernel
        computed["penrose2"] = computed["zd"]  # ‖X J X − X‖ under both names, as diagnostics.residuals
        self._diag.flush_columns(self.result, cols, None, None, ticked, k0, t_blk, R, V, self._started, computed)

    def _measured_step(self, q: Array, r_d: Array, rdot_d: Array, t: float) -> Command:
        """A tick at the reading q ⊕ δ_k; the command keeps the true f and ε (of the arm's q)."""
        robot = self.robot
        assert self._q_noise is not None
        delta = self._q_noise.sample(t, (robot.nv,))
        cmd = self.controller.step(robot.integrate(q, delta, 1.0), r_d, rdot_d, t)
        f = robot.fk(q)
        return cmd._replace(f=f, eps=robot.task_error(r_d, f), q_noise=delta)

    def _displacement(self, R: Array) -> Array:
        """(r_d(t_{k+1}) ⊖ r_d(t_k))/τ per row: the path's own difference (rotations by log3)."""
        tau = self.options.period
        if self.robot.task != "pose":
            return np.diff(R, axis=0) / tau
        error = self.robot.task_error
        return np.array([error(R[i + 1], R[i]) for i in range(R.shape[0] - 1)]) / tau

    def _flush(self) -> None:
        if self._block is None:
            return
        if self._ticked is not None:
            self._flush_compiled(self._ticked)
            return
        k0, t_blk, R, V = self._block
        qs, cmds = self._qs, self._cmds
        self._block, self._qs, self._cmds = None, [], []  # handed on once, even if a sink fails
        if self._start_events and cmds:
            cmds[0] = cmds[0]._replace(events=(*self._start_events, *cmds[0].events))
            self._start_events = ()
        self._diag.flush(self.result, qs, cmds, k0, t_blk, R, V, self._started)

    def _end_status(self) -> None:
        d = self._diag
        if d.done and d.max_error > self.tolerance:
            self.result.status = "tracking-lost"
            self.result.error = (
                f"tracking lost: max ||e|| = {d.max_error:.3g} at t = {d.max_error_t:g} s exceeds the "
                f"tolerance {self.tolerance:.3g}"
            )
        else:
            self.result.status = "ok"

    def _fail(self, first: BaseException) -> BaseException:
        """The exception to report (an earlier loss of the estimate wins), with the status set."""
        exc = first
        try:
            self._flush()  # the ticks of the unfinished block
        except DivergenceError as earlier:  # the estimate was lost before this failure
            exc = earlier
        except BaseException:  # a sink failing on the partial block must not hide the first error
            pass
        self.result.status = _STATUS_OF.get(type(exc), "failed")
        self.result.error = str(exc) or type(exc).__name__
        if isinstance(exc, DivergenceError):
            self._diag.events.append(Event(exc.step, exc.step * self.options.period, "divergence", str(exc)))
        return exc

    def _end(self, wall: float) -> None:
        start = self._t_steps - self._t_start if self._t_steps is not None else wall
        finish(self.result, self._diag, wall, start, self._started)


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
    """Run the MVN loop along ``path`` (see ``docs/theory.md#mvn-loop``): a :class:`Run`, executed.

    Args:
        robot: The arm (its task sets m).
        path: Desired path with ``dim == robot.m``.
        solver: A solver object, or a solver name (made with ``tau`` and ``solver_options``, e.g.
            ``h=0.3``).
        q0: Start configuration (nq); the robot's reference configuration by default.
        options: :class:`RunOptions` (τ, T, κ, singularity policy, joint update, ...).
        sinks: Receivers of the run's blocks (recording, custom logging, early stopping).
        nullspace: Optional secondary objective z(q, t, J), projected by (I − XJ).
        **solver_options: Passed to :func:`zdpin.solvers.make_solver` when ``solver`` is a name.

    Returns:
        The :class:`RunResult` (status ``ok``, or ``tracking-lost`` when ‖ε‖ exceeded the tolerance).

    Raises:
        DivergenceError: the estimate or the command blew up; ``exc.result`` holds the steps before.
        SingularityError: with ``on_singular="stop"`` (also at a singular start); ``exc.result`` likewise.
        Exception: Any exception a sink raises, or KeyboardInterrupt, with ``exc.result`` attached.
    """
    return Run(robot, path, solver, q0, options, sinks, nullspace, **solver_options).execute()
