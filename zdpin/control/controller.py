"""The controller: one MVN tick at a measured configuration, for your own control loop.

    θ̇ = X (ṙ_d + κ (r_d ⊖ f(θ))) + (I − X J) z,     X ≈ J⁺(θ)

:class:`Controller` is what Pink's and mink's ``solve_ik`` are to their users: call
:meth:`Controller.step` once per control tick with the configuration you *measured* (a simulator,
a driver, a state estimate) and send the returned :attr:`Command.qdot` to the arm. It does the
kinematics, the command, J̇ when the solver needs it, the solver's advance to the next tick, the
singularity guard (a damped fallback with hysteresis) and the divergence check. The measured q need
not be the one the previous command would have reached: the estimate is advanced with the Jacobian
at the q it is given (see ``docs/theory.md#mvn-loop``).

:func:`zdpin.control.run` is a loop over a controller along a known path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from zdpin.checks import check_choice, check_count, check_nonneg, check_positive
from zdpin.control.options import DEFAULT_TAU, ENGINES, SingularPolicy
from zdpin.control.records import Array, Event, Step
from zdpin.errors import ConfigError, DivergenceError, SingularityError
from zdpin.kernels import layout as L  # noqa: N812 (numba-free: the kernels' state indices)
from zdpin.noise import Noise, parse_noise
from zdpin.robot import Robot
from zdpin.solvers import Solver, make_solver

if TYPE_CHECKING:
    from zdpin.kernels import CompiledTick

_DAMPING, _REANCHORED = L.DAMPING, L.REANCHORED  # read every compiled tick

#: A secondary objective z(q, t, J) projected into the null space of the task.
NullspaceFunction = Callable[[Array, float, Array], Array]

#: With ``check_residual``, ‖J X − I‖_F is checked every this many ticks (and at every guarded tick).
RESIDUAL_EVERY = 10
JointUpdate = Literal["euler", "second-order"]
JOINT_UPDATES: tuple[str, ...] = ("euler", "second-order")


def solver_fixed_point(solver: Solver) -> str:
    """What ``solver`` converges to for a fixed J: its ``traits.fixed_point`` when it declares one.

    Else ``damped`` for a solver with a ``damping`` attribute, ``exact`` for one with no gain
    (``default_h`` NaN), ``right inverse`` otherwise (the chapter's models).
    """
    declared = getattr(getattr(solver, "traits", None), "fixed_point", None)
    if isinstance(declared, str):
        return declared
    if getattr(solver, "damping", None) is not None:
        return "damped"
    return "exact" if math.isnan(getattr(solver, "default_h", 0.3)) else "right inverse"


@lru_cache(maxsize=1)
def _kernels_ready() -> bool:
    from zdpin import kernels

    return kernels.ready()


@lru_cache(maxsize=1)
def _fill_kernels() -> str:
    """Start filling numba's cache in the background (once per process); the reason auto runs numpy."""
    from zdpin.kernels import warmup

    if warmup.fill_in_background() is not None:
        how = "a background process was started to compile them"
    elif warmup.filling():
        how = "another process is compiling them"
    else:
        how = "python -m zdpin.kernels fills it"
    return f"the compiled kernels are not in numba's cache yet ({how})"


def kernel_coverage(solver: Solver) -> str | None:
    """Why the compiled kernels cannot run ``solver`` (``None``: they can).

    Imports numba only when it is installed (``zdpin.kernels.model_for`` builds the model's table).
    """
    from zdpin import kernels

    if not kernels.available():
        return "numba is not installed (pip install numba)"
    try:
        kernels.model_for(solver)
    except ConfigError as exc:
        return str(exc)
    return None


def choose_engine(engine: str, solver: Solver, uncovered: str | None = None) -> tuple[str, str | None]:
    """The engine that runs ``solver`` for the requested one, and why it is numpy when it is.

    ``numpy`` is numpy; ``numba`` is numba or a :class:`~zdpin.errors.ConfigError` naming what the
    kernels do not cover (``uncovered``: an option of the caller's they do not have, e.g. noise);
    ``auto`` is numba when the solver is covered and numba's on-disk cache holds the compiled
    kernels (so no ~20 s compilation happens here), else numpy; with the cache not filled it also
    starts :func:`zdpin.kernels.warmup.fill_in_background` (once per process), so that a later
    process finds it filled.

    Raises:
        ConfigError: An unknown engine, or ``numba`` for a solver the kernels do not cover.
    """
    check_choice("engine", engine, ENGINES)
    if engine == "numpy":
        return "numpy", None
    reason = uncovered if uncovered is not None else kernel_coverage(solver)
    if engine == "numba":
        if reason is not None:
            raise ConfigError(
                f"engine 'numba' cannot run solver {solver.name!r}: {reason}; use engine 'numpy' or 'auto'"
            )
        return "numba", None
    if reason is None and not _kernels_ready():
        reason = _fill_kernels()
    return ("numpy", reason) if reason is not None else ("numba", None)


class Command(NamedTuple):
    """What one controller tick computes at the measured θ_k.

    Arrays are the solver's or Pinocchio's (with ``engine="numba"``: rows of the kernel's buffer,
    valid for ``block`` ticks); do not write to them.
    """

    qdot: Array  #: joint velocity command θ̇_k (nv) [rad/s or m/s]
    f: Array  #: task value f(θ_k)
    J: Array  #: task Jacobian J_k (m × nv)
    X: Array  #: the pseudoinverse estimate used (nv × m): the damped one while damped
    eps: Array  #: task error ε_k = r_d ⊖ f(θ_k)
    scale: float = 1.0  #: velocity-limit scaling applied (1: none)
    null_norm: float = 0.0  #: ‖(I − XJ) z‖ after scaling (0: no secondary objective)
    damped: bool = False  #: the damped fallback made this command
    sigma_min: float = math.nan  #: σ_min(J_k) when the guard computed it this tick (else NaN)
    events: tuple[Event, ...] = ()  #: what happened at this tick (damped start/stop, re-anchor)
    noise: Array | None = None  #: diagonal of the N_k the solver's dynamics took (None: no noise)
    q_noise: Array | None = None  #: δ_k of the joint reading q ⊕ δ_k (set by the loop that measures)
    J_noise: Array | None = None  #: diagonal of the ΔJ_k the solver saw (None: exact J)


@dataclass(frozen=True)
class SafetyPolicy:
    """What the controller does when the estimate or the arm leaves safe ground.

    Attributes:
        singular_threshold: σ_min(J) below this is a near-singularity [m/rad for position tasks].
        on_singular: ``damp`` (a damped least-squares command until σ_min(J) is back above twice the
            threshold, then restart the solver from J⁺; a singular start starts damped), ``continue``
            (nothing), ``stop`` (raise :class:`~zdpin.errors.SingularityError`, also at the start).
        damping: λ of the damped fallback Jᵀ(JJᵀ + λ²I)⁻¹.
        divergence_limit: A tick raises :class:`~zdpin.errors.DivergenceError` when ‖X‖_F or ‖θ̇‖
            exceeds this (or is not finite).
        residual_limit: ‖J X − I‖_F above this means the estimate is no longer a right inverse.
        check_residual: Check ``residual_limit`` every :data:`RESIDUAL_EVERY` ticks (one m×m product;
            never for a solver damped by design such as ``dls``); :func:`run` checks it per block instead.
        check_inputs: Check that every measured q is finite (one dot product a tick; :func:`run`, whose
            q is its own, does not).
        reanchor_every: Check every this many ticks whether a ZD estimate has drifted off J⁺
            (0: never).
        reanchor_limit: Re-anchor the estimate on J⁺ (one SVD) when σ_min(J)‖X‖_F/√m exceeds this
            (it is at most 1 for any pseudoinverse; the chapter's scenarios stay below 0.9, see
            ``docs/theory.md#re-anchoring``).
    """

    singular_threshold: float = 0.05
    on_singular: SingularPolicy = "damp"
    damping: float = 0.05
    divergence_limit: float = 1e8
    residual_limit: float = 0.5
    check_residual: bool = True
    check_inputs: bool = True
    reanchor_every: int = 50
    reanchor_limit: float = 1.3

    def __post_init__(self) -> None:
        check_nonneg("singular_threshold", self.singular_threshold)
        check_choice("on_singular", self.on_singular, ("damp", "continue", "stop"))
        for name in ("damping", "divergence_limit", "residual_limit", "reanchor_limit"):
            check_positive(name, getattr(self, name))
        check_count("reanchor_every", self.reanchor_every, 0)


@dataclass(frozen=True)
class ControlSettings:
    """The settings of the loop around the solver (not the solver's own, nor the run's length).

    Attributes:
        kappa: Position-feedback gain κ [1/s], ≥ 0.
        velocity_limit: Joint velocity limits (nv) [rad/s]: a command exceeding one is scaled down
            uniformly (``None``: no scaling).
        joint_update: ``euler`` (the chapter's: θ̇ = X(ṙ_d + κε)) or ``second-order``
            (θ̇ = X(ṙ_d + κε − ½τJ̇(θ, θ̇⁰)θ̇⁰) with θ̇⁰ the Euler command: with q ⊕ τθ̇ the task
            moves by τ(ṙ_d + κε) to O(τ³); see ``docs/theory.md#second-order-update``).
        safety: The :class:`SafetyPolicy` (singularities, divergence, drift).
    """

    kappa: float = 0.0
    velocity_limit: tuple[float, ...] | None = None
    joint_update: JointUpdate = "euler"
    safety: SafetyPolicy = field(default_factory=SafetyPolicy)

    def __post_init__(self) -> None:
        check_nonneg("kappa", self.kappa)
        check_choice("joint_update", self.joint_update, JOINT_UPDATES)
        if not isinstance(self.safety, SafetyPolicy):
            raise ConfigError(f"safety must be a SafetyPolicy, got {type(self.safety).__name__}")
        if self.velocity_limit is not None:
            v = np.asarray(self.velocity_limit, dtype=float)
            if v.ndim != 1 or not np.all(v > 0):
                raise ConfigError(f"velocity_limit must be a list of values > 0, got {self.velocity_limit!r}")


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
    second_order_tau: float | None = None,
) -> Step:
    """One MVN step, pure: f, J, X, ε and θ̇ at configuration q (no guard, no solver advance).

    Args:
        robot: The arm.
        X_of: Gives the estimate X_k from J_k (a solver's ``estimate``).
        q: θ_k (nq).
        r_d: r_d(t_k) (m).
        rdot_d: ṙ_d(t_k) (m), or the feed-forward rate in its place.
        kappa: κ [1/s].
        nullspace: Optional secondary objective z(q, t, J) (nv); adds (I − XJ) z.
        t: t_k [s] (for the secondary objective).
        velocity_limit: Optional joint velocity limits (nv): the command is scaled uniformly so
            that no joint exceeds its limit.
        second_order_tau: τ [s] of the second-order joint update θ̇ = X(v − ½τJ̇(θ, θ̇⁰)θ̇⁰),
            θ̇⁰ = Xv (``None``: the Euler command θ̇ = Xv); see ``docs/theory.md#second-order-update``.
    """
    f, J = robot.kinematics(q)
    eps = robot.task_error(r_d, f)
    X = X_of(J)
    v = rdot_d + eps * kappa if kappa else rdot_d
    # ndarray.dot, not @: on 3×7 operands matmul's ufunc dispatch costs ~0.7 µs more per call
    qdot = X.dot(v)
    if second_order_tau is not None:  # one correction pass: (J + ½τJ̇(θ, θ̇)) θ̇ = v to second order
        qdot = X.dot(v - (0.5 * second_order_tau) * robot.jacobian_dot(q, qdot).dot(qdot))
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


class Controller:
    """The MVN loop's tick at a measured configuration: one call per control period.

    Args:
        robot: The arm (its task sets m).
        solver: A solver object, or a solver name made with ``tau`` and ``solver_options``.
        settings: :class:`ControlSettings` (κ, velocity limits, joint update, and its
            :class:`SafetyPolicy`); keyword arguments of either may be given instead, e.g.
            ``kappa=10, on_singular="stop"``.
        nullspace: Optional secondary objective z(q, t, J), projected by (I − XJ).
        tau: Sampling period τ [s] when ``solver`` is a name (default 1 ms; a solver object brings its own).
        engine: ``numpy`` (the reference), ``numba`` (the compiled tick of :mod:`zdpin.kernels`: the
            same commands to rounding; a solver it does not cover is a ConfigError) or ``auto``
            (numba when covered and compiled in numba's cache, else numpy); :attr:`engine` says
            which runs, :attr:`engine_reason` why numpy when ``auto`` chose it.
        block: With the numba engine, the ticks a :class:`Command`'s arrays stay valid (its buffer's rows).
        preload: With the numba engine, the first :meth:`reset` loads the kernels :meth:`step`
            calls, so that the first tick is on time; a :func:`~zdpin.control.run`, which calls its
            block kernels instead and loads them itself, passes False.
        jacobian_noise: Measurement noise ΔJ_k on the Jacobian the solver sees (its estimate and its
            advance take J_k + ΔJ_k; the kinematics and the task error stay exact): a spec such as
            ``"uniform:1e-3,2"`` or a :class:`~zdpin.noise.Noise`, restarted at every :meth:`reset`.
        **options: Fields of :class:`ControlSettings` and :class:`SafetyPolicy`, then solver options
            (e.g. ``h=0.3``).

    Example:
        >>> ctrl = Controller(robot, "tdtzd-u", tau=1e-3, kappa=10.0)  # doctest: +SKIP
        >>> ctrl.reset(q_measured)  # doctest: +SKIP
        >>> cmd = ctrl.step(q_measured, r_d, rdot_d, t)  # doctest: +SKIP
        >>> driver.send_velocity(cmd.qdot)  # doctest: +SKIP

    Raises:
        ConfigError: A setting outside its range, solver options with a solver object.
    """

    def __init__(
        self,
        robot: Robot,
        solver: Solver | str = "tdtzd-u",
        settings: ControlSettings | None = None,
        *,
        nullspace: NullspaceFunction | None = None,
        tau: float | None = None,
        jacobian_noise: Noise | str | None = None,
        engine: str = "numpy",
        block: int = 1000,
        preload: bool = True,
        **options: Any,
    ) -> None:
        loop = {k: options.pop(k) for k in list(options) if k in ControlSettings.__dataclass_fields__}
        safety = {k: options.pop(k) for k in list(options) if k in SafetyPolicy.__dataclass_fields__}
        if settings is None:
            if safety and "safety" not in loop:
                loop["safety"] = SafetyPolicy(**safety)
            elif safety:
                raise ConfigError(f"settings {sorted(safety)} given with a SafetyPolicy object")
            settings = ControlSettings(**loop)
        elif loop or safety:
            raise ConfigError(f"settings {sorted(loop) + sorted(safety)} given with a ControlSettings object")
        if isinstance(solver, str):
            solver = make_solver(solver, tau=DEFAULT_TAU if tau is None else tau, **options)
        elif options:
            raise ConfigError(f"solver options {sorted(options)} given with a solver object")
        elif tau is not None:
            raise ConfigError(
                f"tau is given twice: the solver object {solver!r} brings its own (tau = {solver.tau:g} s); "
                "give tau only with a solver name"
            )
        vlim = None if settings.velocity_limit is None else np.asarray(settings.velocity_limit, dtype=float)
        if vlim is not None and vlim.shape != (robot.nv,):  # +inf allowed: a joint without a limit
            raise ConfigError(f"velocity_limit must have nv = {robot.nv} values, got {vlim.size}")
        self.robot = robot
        self.solver = solver
        self.settings = settings
        self.safety = safety_ = settings.safety
        self.nullspace = nullspace
        self._vlim = vlim
        self._damped_solver = make_solver("dls", tau=solver.tau, damping=safety_.damping)
        self._check_q = safety_.check_inputs
        fixed_point = solver_fixed_point(solver)
        # a solver that is damped by design is never "lost" for not being an exact right inverse
        self._check_residual = safety_.check_residual and fixed_point != "damped"
        # only a model whose fixed point is *a* right inverse drifts to an oblique one
        self._reanchor_every = safety_.reanchor_every if fixed_point == "right inverse" else 0
        thr = safety_.singular_threshold
        # ‖X‖_F ≥ 1/σ_min: σ_min is computed exactly only when ‖X‖_F² exceeds this
        self._screen = (1.0 / thr) ** 2 if thr > 0 and safety_.on_singular != "continue" else math.inf
        self._limit2 = safety_.divergence_limit**2
        self._reanchor_xx = math.inf  # ‖X‖_F² that calls for a drift check before the next due one
        self._second_order_tau = solver.tau if settings.joint_update == "second-order" else None
        self._k = -1
        self._damping = False
        self._estimate: Callable[[Array], Array] = solver.estimate
        self._J_noise = parse_noise(jacobian_noise)
        self._dJ: Array | None = None  # this tick's ΔJ_k
        # the solver's own dynamics noise, read after each advance
        self._solver_noise = getattr(getattr(solver, "options", None), "noise", None) is not None
        #: The engine that runs the tick (``numpy`` or ``numba``), and why numpy if ``auto`` chose it.
        self.engine, self.engine_reason = choose_engine(
            engine, solver, "measurement noise (jacobian_noise) is not in the kernels" if self._J_noise else None
        )
        self._tick: CompiledTick | None = None
        self._loaded = not preload  # whether the kernels step calls are loaded (else at the first reset)
        if self.engine == "numba":
            self._compiled(block)

    def _compiled(self, block: int) -> None:
        """Build the compiled tick with this controller's settings and its per-row views."""
        from zdpin.kernels import CompiledTick, TickSettings

        st, s = self.settings, self.safety
        vlim = None if self._vlim is None else tuple(float(v) for v in self._vlim)
        tick_settings = TickSettings(
            tau=float(self.solver.tau),
            steps=10**15,  # no last sample: a controller runs until its caller stops
            kappa=float(st.kappa),
            singular_threshold=float(s.singular_threshold),
            on_singular=s.on_singular,
            damping=float(s.damping),
            divergence_limit=float(s.divergence_limit),
            velocity_limit=vlim,
            nullspace=self.nullspace is not None,
            eps_given=self.robot.task == "pose",
            second_order=st.joint_update == "second-order",
            residual_every=RESIDUAL_EVERY if self._check_residual else 0,
            residual_limit=float(s.residual_limit),
            reanchor_every=int(self._reanchor_every),
            reanchor_limit=float(s.reanchor_limit),
        )
        self._tick = tick = CompiledTick(self.robot, self.solver, tick_settings, block=block)
        self._rows: tuple[list[Array], ...] | None = None
        self._S = tick.S
        self._tick_step = tick.step

    # -- state -----------------------------------------------------------------------------------

    @property
    def tau(self) -> float:
        """Sampling period τ [s] (the solver's)."""
        return self.solver.tau

    @property
    def ticks(self) -> int:
        """Ticks since the last :meth:`reset`."""
        return self._k + 1

    @property
    def compiled_tick(self) -> CompiledTick | None:
        """The numba engine's :class:`~zdpin.kernels.CompiledTick` (its state and block buffer), else None."""
        return self._tick

    @property
    def damping_active(self) -> bool:
        """Whether the damped fallback is commanding (until σ_min(J) recovers)."""
        return self._damping if self._tick is None else self._tick.damping

    def reset(self, q: Sequence[float] | Array) -> tuple[Event, ...]:
        """Start (again) at the measured configuration q: the solver restarts from J(q)⁺.

        A singular or near-singular start is handled by the singularity policy from the first
        tick: ``damp`` starts damped, ``stop`` raises, ``continue`` starts from J⁺ regardless.
        With the numba engine the first reset also loads the kernels a tick calls (0.1–0.2 s in a
        new process; 20–50 s where numba's cache lacks them, under a progress bar on a terminal),
        so that the first :meth:`step` runs as fast as the others.

        Returns:
            The events of the start (``singular-start`` when it starts damped).

        Raises:
            SingularityError: ``on_singular="stop"`` and σ_min(J(q)) below the threshold.
        """
        q = self.robot.check_q(q, "q")
        _, J = self.robot.kinematics(q)
        self._k = -1
        self._damping = False
        self._estimate = self.solver.estimate
        self._damped_solver.reset(J)
        if self._J_noise is not None:
            self._J_noise.reset()
        s = self.safety
        sig = float(np.linalg.svd(J, compute_uv=False)[-1])
        self._reanchor_xx = s.reanchor_limit**2 * J.shape[0] / sig**2 if sig > 0 else math.inf
        if sig < s.singular_threshold and s.on_singular != "continue":
            if s.on_singular == "stop":
                raise SingularityError(
                    f"singular start: sigma_min(J) = {sig:.3g} < {s.singular_threshold:g} at q0", step=0
                )
            self._damping = True
            self._estimate = self._damped_solver.estimate
            if self._tick is not None:
                self._reset_compiled(q, damped=True)
            return (Event(0, 0.0, "singular-start", f"sigma_min(J) = {sig:.3g}: starting damped"),)
        if self._tick is not None:
            self._reset_compiled(q, damped=False)
            return ()
        self.solver.reset(J)
        return ()

    def _reset_compiled(self, q: Array, damped: bool) -> None:
        tick = self._tick
        assert tick is not None
        if not self._loaded:  # what the first step needs, now: it is then on time
            tick.load(None, stepping=True)  # the kernels a tick calls; a compilation shows its bar on a terminal
            self._rows = self._row_views(tick)  # 3 ms on the Panda
            self._loaded = True
        tick.reset(q)
        tick.S[L.DAMPING] = 1.0 if damped else 0.0

    # -- the tick --------------------------------------------------------------------------------

    def step(self, q: Array, r_d: Array, rdot_d: Array, t: float = 0.0) -> Command:
        """One tick at the measured θ_k: the command θ̇_k, and the solver advanced to t_{k+1}.

        Args:
            q: The measured configuration θ_k (nq), e.g. from a driver; need not be the one the
                last command aimed for.
            r_d: Desired task value r_d(t_k) (m) [m].
            rdot_d: Its rate ṙ_d(t_k) (m) [m/s], or the feed-forward in its place.
            t: t_k [s], for the secondary objective and the events.

        Raises:
            DivergenceError: ‖X‖_F or ‖θ̇‖ above the divergence limit or not finite, or (with
                ``check_residual``) ‖J X − I‖_F above the residual limit.
            SingularityError: ``on_singular="stop"`` and σ_min(J) below the threshold.
            StateError: Before :meth:`reset`.
        """
        if self._tick is not None:
            return self._step_compiled(q, r_d, rdot_d, t)
        self._k += 1
        if self._check_q and not math.isfinite(q.dot(q)):  # a measurement may be NaN (0.3 µs)
            self._check_inputs(q, r_d, rdot_d)
        dJ = None
        if self._J_noise is not None:  # measurement noise on J: the solver sees J_k + ΔJ_k
            self._dJ = dJ = self._J_noise.sample(t, (self.robot.m, self.robot.nv))
        cmd = self._command(q, r_d, rdot_d, t, self._estimate)
        X, qdot = cmd.X, cmd.qdot
        xx = float(np.vdot(X, X))
        if not (xx < self._limit2 and qdot.dot(qdot) < self._limit2):
            self._check_inputs(q, r_d, rdot_d)  # only now: a NaN measurement is not the solver's fault
            raise self._diverged(xx, qdot, t)
        if xx > self._screen or self._damping:  # rare: near a singularity, or damped
            cmd = self._guard(cmd, q, r_d, rdot_d, t)
        elif self._check_residual and self._k % RESIDUAL_EVERY == 0:
            self._check_right_inverse(cmd)
        if not self._damping:
            J_seen = cmd.J if dJ is None else cmd.J + dJ
            self.solver.step(J_seen, self.robot.jacobian_dot(q, cmd.qdot) if self.solver.needs_jdot else None)
            if self._solver_noise:
                noise = self.solver.last_noise
                if noise is not None:
                    cmd = cmd._replace(noise=np.diagonal(noise).copy())
            every = self._reanchor_every
            # ‖X‖_F² against the σ_min(J)² of the last check: one comparison per tick
            if every and (xx > self._reanchor_xx or self._k % every == every - 1):
                event = self._reanchor_if_drifted(cmd.J, t)
                if event is not None:
                    cmd = cmd._replace(events=(*cmd.events, event))
        if dJ is not None:
            cmd = cmd._replace(J_noise=np.diagonal(dJ).copy())
        return cmd

    @staticmethod
    def _row_views(tick: CompiledTick) -> tuple[list[Array], ...]:
        """Views of every buffer row of the fields a :class:`Command` holds."""
        return tuple(tick.rows_of(name) for name in ("qdot", "f", "J", "X", "eps"))

    def _step_compiled(self, q: Array, r_d: Array, rdot_d: Array, t: float) -> Command:
        """:meth:`step` on the compiled tick: the same command, events and errors as numpy's."""
        S, tick = self._S, self._tick
        assert tick is not None
        if S[L.ROW] >= tick.block:  # Commands stay valid for a block of ticks
            tick.new_block()
        before = S[L.DAMPING] != 0.0
        events = self.advance_compiled(q, r_d, rdot_d, t)
        i = int(S[L.ROW]) - 1
        if self._rows is None:  # made at the first reset, unless a run loaded the kernels itself
            self._rows = self._row_views(tick)
        qd, f, J, X, eps = self._rows
        sig = float(S[L.SIG]) if before or S[L.XX] > S[L.SCREEN] else math.nan
        damped = before or S[L.DAMPING] != 0.0
        return Command(qd[i], f[i], J[i], X[i], eps[i], float(S[L.SC]), float(S[L.NU]), damped, sig, events)

    def advance_compiled(self, q: Array, r_d: Array, rdot_d: Array, t: float) -> tuple[Event, ...]:
        """The numba engine's tick without a :class:`Command`: the tick's events (the rest is in its buffer).

        For a loop that reads the kernel's block buffer itself (:class:`zdpin.control.Run`, which
        starts a new block of the buffer for each of its blocks).

        Raises:
            As :meth:`step`.
        """
        self._k += 1
        if self._check_q and not math.isfinite(q.dot(q)):  # a measurement may be NaN (0.3 µs)
            self._check_inputs(q, r_d, rdot_d)
        S = self._S
        before = S[_DAMPING]
        code = self._tick_step(q, r_d, rdot_d, self.nullspace, t)
        if code or S[_DAMPING] != before or S[_REANCHORED]:  # the common tick: nothing happened
            return self.follow_compiled(code, before, q, r_d, rdot_d, t, self._k)
        return ()

    def follow_compiled(
        self, code: int, before: float, q: Array, r_d: Array, rdot_d: Array, t: float, k: int
    ) -> tuple[Event, ...]:
        """The error or the events of compiled tick k (its code; ``before``: the damping flag before it).

        For a loop that calls :attr:`compiled_tick` itself, only when the code is not OK, the
        damping flag changed or the tick re-anchored.

        Raises:
            As :meth:`step`.
        """
        self._k = k
        S = self._S
        if code:  # not OK: an error
            self._raise_compiled(code, q, r_d, rdot_d, t)
        events: tuple[Event, ...] = ()
        if S[_DAMPING] != before:
            sig = float(S[L.SIG])
            events = (
                (Event(k, t, "damped-start", f"sigma_min(J) = {sig:.3g}: damped fallback"),)
                if S[_DAMPING]
                else (Event(k, t, "damped-stop", f"sigma_min(J) = {sig:.3g}: solver restarted from J+"),)
            )
        if S[_REANCHORED]:
            events = (
                *events,
                Event(
                    k + 1,
                    t + self.tau,
                    "reanchor",
                    f"sigma_min(J) ||X||_F / sqrt(m) > {self.safety.reanchor_limit:g}: estimate restarted from J+",
                ),
            )
        return events

    def _raise_compiled(self, code: int, q: Array, r_d: Array, rdot_d: Array, t: float) -> None:
        """The error of a compiled tick that returned ``code`` (DIVERGED, SINGULAR or LOST)."""
        S, k, s = self._S, self._k, self.safety
        if code == L.DIVERGED:
            self._check_inputs(q, r_d, rdot_d)
            raise self._diverged(float(S[L.XX]), self._tick.qdot, t)  # type: ignore[union-attr]
        if code == L.SINGULAR:
            raise SingularityError(
                f"sigma_min(J) = {S[L.SIG]:.3g} < {s.singular_threshold:g} at step {k} (t = {t:g} s)", step=k
            )
        if code == L.LOST:
            raise DivergenceError(
                f"solver {self.solver.name!r} diverged at step {k}: it lost the pseudoinverse, "
                f"||J X - I||_F = {S[L.RES]:.3g} > {s.residual_limit:g}",
                step=k,
                solver=self.solver.name,
            )

    def _command(self, q: Array, r_d: Array, rdot_d: Array, t: float, estimate: Callable[[Array], Array]) -> Command:
        if self._J_noise is not None and self._dJ is not None:
            dJ, seen = self._dJ, estimate

            def estimate(J: Array) -> Array:
                return seen(J + dJ)

        st = mvn_step(
            self.robot,
            estimate,
            q,
            r_d,
            rdot_d,
            self.settings.kappa,
            self.nullspace,
            t,
            self._vlim,
            self._second_order_tau,
        )
        return Command(st.qdot, st.f, st.J, st.X, st.eps, st.scale, st.null_norm, self._damping)

    def _guard(self, cmd: Command, q: Array, r_d: Array, rdot_d: Array, t: float) -> Command:
        """The singularity guard: σ_min(J) exactly, the damped fallback in and out (hysteresis)."""
        s = self.safety
        sig = float(np.linalg.svd(cmd.J, compute_uv=False)[-1])
        events: tuple[Event, ...] = ()
        if sig < s.singular_threshold:
            if s.on_singular == "stop":
                raise SingularityError(
                    f"sigma_min(J) = {sig:.3g} < {s.singular_threshold:g} at step {self._k} (t = {t:g} s)",
                    step=self._k,
                )
            if not self._damping:
                self._damping = True
                self._estimate = self._damped_solver.estimate
                # the damped command keeps the null-space term and the velocity limit
                cmd = self._command(q, r_d, rdot_d, t, self._estimate)
                events = (Event(self._k, t, "damped-start", f"sigma_min(J) = {sig:.3g}: damped fallback"),)
        elif self._damping and sig > 2.0 * s.singular_threshold:  # leave well clear of the region
            self._damping = False
            self._estimate = self.solver.estimate
            self.solver.reset(cmd.J)
            events = (Event(self._k, t, "damped-stop", f"sigma_min(J) = {sig:.3g}: solver restarted from J+"),)
        elif self._check_residual and not self._damping:
            self._check_right_inverse(cmd)
        return cmd._replace(sigma_min=sig, events=events)

    def _check_right_inverse(self, cmd: Command) -> None:
        R = cmd.J.dot(cmd.X)
        R.flat[:: R.shape[0] + 1] -= 1.0
        r = math.sqrt(float(np.vdot(R, R)))
        if not r <= self.safety.residual_limit:
            raise DivergenceError(
                f"solver {self.solver.name!r} diverged at step {self._k}: it lost the pseudoinverse, "
                f"||J X - I||_F = {r:.3g} > {self.safety.residual_limit:g}",
                step=self._k,
                solver=self.solver.name,
            )

    def _reanchor_if_drifted(self, J: Array, t: float) -> Event | None:
        """Restart the estimate from J⁺ when it has drifted to a much larger right inverse.

        A ZD estimate started at J_0⁺ stays in the row space of J_0 and follows J_0ᵀ(J_k J_0ᵀ)⁻¹,
        which grows without bound as J_k turns away from J_0 (see ``docs/theory.md#row-space-drift``).
        Every pseudoinverse has σ_min(J)‖J⁺‖_F ≤ √m; the estimate is re-anchored when σ_min(J)‖X‖_F
        exceeds ``reanchor_limit``·√m. σ_min comes from the m×m Gram matrix every ``reanchor_every``
        ticks; in between, a tick whose ‖X‖_F² exceeds the bound at the last σ_min checks at once.
        """
        X = self.solver.X  # the stored estimate X_{k+1}: nothing is computed for direct solvers
        m = J.shape[0]
        sig2 = max(float(np.linalg.eigvalsh(J.dot(J.T))[0]), 0.0)
        limit = self.safety.reanchor_limit
        ratio = math.sqrt(sig2 * float(np.vdot(X, X)) / m)
        self._reanchor_xx = limit**2 * m / sig2 if sig2 > 0 else math.inf
        if not ratio > limit:
            return None
        self.solver.reset(J)
        return Event(
            self._k + 1,
            t + self.tau,
            "reanchor",
            f"sigma_min(J) ||X||_F / sqrt(m) = {ratio:.3g} > {limit:g}: estimate restarted from J+",
        )

    def _check_inputs(self, q: Array, r_d: Array, rdot_d: Array) -> None:
        for name, value in (("q", q), ("r_d", r_d), ("rdot_d", rdot_d)):
            if not np.all(np.isfinite(value)):
                raise ConfigError(f"{name} given at tick {self._k} is not finite: {np.asarray(value).tolist()}")

    def _diverged(self, xx: float, qdot: Array, t: float) -> DivergenceError:
        k = self._k
        return DivergenceError(
            f"solver {self.solver.name!r} diverged at step {k} (t = {t:g} s): "
            f"||X||_F = {math.sqrt(xx) if math.isfinite(xx) else xx:.3g}, "
            f"||qdot|| = {float(np.linalg.norm(qdot)):.3g}",
            step=k,
            solver=self.solver.name,
        )
