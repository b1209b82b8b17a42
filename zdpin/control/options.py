"""The settings of one MVN run: :class:`RunOptions`, the singularity policies, the checks they share."""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from zdpin.checks import check_choice, check_count, check_nonneg, check_positive
from zdpin.errors import ConfigError
from zdpin.noise import Noise, parse_noise

if TYPE_CHECKING:
    from zdpin.control.controller import ControlSettings
    from zdpin.solvers import Solver

SingularPolicy = Literal["damp", "continue", "stop"]
_POLICIES = ("damp", "continue", "stop")
Feedforward = Literal["rate", "displacement"]
FEEDFORWARDS: tuple[str, ...] = ("rate", "displacement")
Engine = Literal["numpy", "numba", "auto"]
#: The engines of a tick: numpy (the reference), numba (the compiled kernels), auto (numba when ready).
ENGINES: tuple[str, ...] = ("numpy", "numba", "auto")
#: The default tracking tolerance as a share of the path's size (the diagonal of its bounding box).
TOLERANCE_SHARE = 0.1
#: τ [s] of a solver made by name when no τ is given.
DEFAULT_TAU = 1e-3
#: The most steps a run takes (about 2 days at 20 µs a step): more is refused as a mistake.
MAX_STEPS = 10**10
#: A run keeping its arrays refuses to start when they would need more than this share of the free memory.
MEMORY_SHARE = 0.5


def noise_spec(noise: Noise | str | None) -> str | None:
    """A noise as its spec string (``"uniform:0.5,1"``), for settings and records; None stays None."""
    if noise is None or isinstance(noise, str):
        return noise
    if not is_dataclass(noise):
        return repr(noise)
    return f"{noise.kind}:" + ",".join(f"{getattr(noise, f.name):g}" for f in fields(noise) if f.init)


@dataclass(frozen=True)
class MeasurementNoise:
    """Noise on what the controller measures (see ``docs/theory.md#noise-and-activations``).

    Each is a noise spec of :func:`zdpin.noise.parse_noise` (``"uniform:1e-4,1"``: uniform in
    ±1e-4, seed 1; ``"constant:C"``, ``"linear:A,B"``, ``"harmonic:AMP,OMEGA[,PHASE]"``) or a
    :class:`~zdpin.noise.Noise`; every entry gets its own draw. Seeded noise restarts at every run.

    Attributes:
        q: On the joint readings: the controller is given q ⊕ δ_k (δ_k of nv entries [rad or m]);
            the arm moves from its true q, and the run's f, ε and ‖ε‖ are the true ones.
        J: On the Jacobian the solver sees: J_k + ΔJ_k (m × nv) in its estimate and its advance;
            the kinematics, the task error and the residuals use the exact J_k.
    """

    q: Noise | str | None = None
    J: Noise | str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", parse_noise(self.q))
        object.__setattr__(self, "J", parse_noise(self.J))


@dataclass(frozen=True)
class RunOptions:
    """Settings of one MVN run along a path.

    Numbers may be Python or numpy scalars; they are stored as Python numbers.

    Attributes:
        tau: Sampling period τ [s], > 0, of a solver given to the run by name (``None``:
            :data:`DEFAULT_TAU`). τ has one owner, the solver's step size: a solver object brings its
            own, and a run given one with ``tau`` also set here is refused (there is nothing to
            reconcile). The options a run keeps (``Run.options``, ``RunInfo.options``) carry the
            solver's τ.
        duration: Duration T [s], > 0; the run has N = round(T/τ) steps (a warning says so when T is
            not a multiple of τ).
        kappa: Position-feedback gain κ [1/s], ≥ 0.
        singular_threshold: σ_min(J) below this is a near-singularity event [m/rad for position
            tasks]. The default 0.05 suits metre-sized arms; ZD estimates lose track of J⁺ once its
            change per step is comparable to J⁺ itself (about σ_min² ≲ τ‖ṙ_d + κε‖), so a threshold
            much below that lets a damped fallback start too late.
        on_singular: ``damp`` (default: command a damped least-squares solution until σ_min(J) is back
            above twice the threshold, then restart the solver from J⁺; a singular start starts
            damped), ``continue`` (only report), ``stop`` (raise
            :class:`~zdpin.errors.SingularityError`, also at a singular start).
        damping: λ of the damped fallback Jᵀ(JJᵀ + λ²I)⁻¹.
        divergence_limit: A run stops with :class:`~zdpin.errors.DivergenceError` when ‖X‖_F or ‖θ̇‖
            exceeds this (or is not finite).
        residual_limit: A run stops with :class:`~zdpin.errors.DivergenceError` at the first
            (undamped) step whose right-inverse residual ‖J X − I‖_F exceeds this: the estimate has
            left the basin where the models return to J⁺ (e.g. an Euler model with h ≥ 2 settles on a
            wrong fixed point of X J X = X instead of blowing up).
        velocity_limit: Joint velocity limits (nv) [rad/s]: a command exceeding one is scaled down
            uniformly (``None``: no scaling).
        joint_update: ``euler`` (the chapter's θ_{k+1} = θ_k ⊕ τθ̇_k with θ̇_k = X(ṙ_d + κε)) or
            ``second-order`` (θ̇_k = X(ṙ_d + κε − ½τJ̇θ̇⁰), per-step error O(τ³); see
            ``docs/theory.md#second-order-update``).
        feedforward: ``rate`` (ṙ_d(t_k), the chapter's) or ``displacement`` ((r_d(t_{k+1}) ⊖ r_d(t_k))/τ,
            which removes the ½τ²r̈_d per step of the rate).
        tolerance: Tracking tolerance [task units]: a run whose ‖ε‖ exceeds it ends with status
            ``tracking-lost``. ``None``: :data:`TOLERANCE_SHARE` of the path's size (the diagonal of
            the bounding box of its positions), at least 1 mm.
        reanchor: Re-anchor a ZD estimate on J⁺ when it drifts off the minimum-norm solutions (the
            chapter's scenarios never trigger it).
        block: Steps per block (diagnostics, sinks).
        keep_arrays: Keep every step's arrays in the result; ``False`` is the streaming mode for long
            runs (sinks still see every block, the result keeps the summary and the events).
        pinv_error: Also compute ‖X − J⁺‖ per step (an SVD per step).
        engine: ``numpy`` (the reference engine), ``numba`` (the compiled kernels of :mod:`zdpin.kernels` for
            the tick; a solver or option they do not cover is a :class:`~zdpin.errors.ConfigError`;
            ``pip install .`` compiles them into the package, else the first use with an empty numba
            cache compiles for ~20 s) or ``auto`` (numba when its on-disk cache is filled and the solver
            is covered, else numpy; when the cache is not filled, it also starts one detached,
            lowest-priority process that fills it, so a later run uses the kernels;
            ``ZDPIN_BACKGROUND_COMPILE=0`` switches that off; the settings record which engine ran and
            why).
        progress: Show a progress bar when the run takes longer than a second (``None``: only when
            the output is a terminal — tqdm's default).
        measurement_noise: Noise on the joint readings and on the Jacobian the solver sees
            (:class:`MeasurementNoise`; ``None``: exact measurements).
    """

    tau: float | None = None
    duration: float = 10.0
    kappa: float = 0.0
    singular_threshold: float = 0.05
    on_singular: SingularPolicy = "damp"
    damping: float = 0.05
    divergence_limit: float = 1e8
    residual_limit: float = 0.5
    velocity_limit: tuple[float, ...] | None = None
    joint_update: Literal["euler", "second-order"] = "euler"
    feedforward: Feedforward = "rate"
    tolerance: float | None = None
    reanchor: bool = True
    block: int = 1000
    keep_arrays: bool = True
    pinv_error: bool = False
    progress: bool | None = True
    engine: Engine = "numpy"
    measurement_noise: MeasurementNoise | None = None

    def __post_init__(self) -> None:
        def store(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        if self.measurement_noise is not None and not isinstance(self.measurement_noise, MeasurementNoise):
            raise ConfigError(
                f"measurement_noise must be a MeasurementNoise(q=..., J=...), got {self.measurement_noise!r}"
            )

        if self.tau is not None:
            store("tau", check_positive("tau", self.tau, " [s]"))
        for name in ("duration", "damping", "divergence_limit", "residual_limit"):
            store(name, check_positive(name, getattr(self, name)))
        store("kappa", check_nonneg("kappa", self.kappa))
        store("singular_threshold", check_nonneg("singular_threshold", self.singular_threshold))
        if self.tolerance is not None:
            store("tolerance", check_positive("tolerance", self.tolerance))
        check_choice("on_singular", self.on_singular, _POLICIES)
        check_choice("joint_update", self.joint_update, ("euler", "second-order"))
        check_choice("feedforward", self.feedforward, FEEDFORWARDS)
        check_choice("engine", self.engine, ENGINES)
        store("block", check_count("block", self.block, 1))
        ratio = self.duration / self.period
        if not ratio <= MAX_STEPS:
            raise ConfigError(
                f"duration {self.duration:g} s at tau {self.period:g} s is {ratio:.3g} steps, more than the "
                f"{MAX_STEPS:.0e} a run may take: shorten it or raise tau"
            )
        if self.velocity_limit is not None:
            v = np.asarray(self.velocity_limit, dtype=float)
            if v.ndim != 1 or not np.all(v > 0):
                raise ConfigError(f"velocity_limit must be a list of values > 0, got {self.velocity_limit!r}")
            store("velocity_limit", tuple(float(x) for x in v))

    @property
    def period(self) -> float:
        """τ [s]: :attr:`tau`, or :data:`DEFAULT_TAU` when it is unset."""
        return DEFAULT_TAU if self.tau is None else self.tau

    @property
    def steps(self) -> int:
        """N, the number of steps at :attr:`period`; the run holds N + 1 samples t_0 … t_N."""
        return max(1, round(self.duration / self.period))

    def for_solver(self, solver: Solver) -> RunOptions:
        """These options with the solver's τ, the one the run keeps.

        Raises:
            ConfigError: ``tau`` is set here as well: τ belongs to the solver object.
        """
        if self.tau is not None:
            raise ConfigError(
                f"tau is given twice: the solver object {solver!r} was made with tau = {solver.tau:g} s and "
                f"RunOptions has tau = {self.tau:g} s; a solver object brings its own tau, leave RunOptions.tau "
                "unset (or give the solver by name)"
            )
        return replace(self, tau=solver.tau)

    def control(self, check_residual: bool = False) -> ControlSettings:
        """The settings of the controller the run drives (the residual is checked per block)."""
        from zdpin.control.controller import ControlSettings, SafetyPolicy

        return ControlSettings(
            kappa=self.kappa,
            velocity_limit=self.velocity_limit,
            joint_update=self.joint_update,
            safety=SafetyPolicy(
                singular_threshold=self.singular_threshold,
                on_singular=self.on_singular,
                damping=self.damping,
                divergence_limit=self.divergence_limit,
                residual_limit=self.residual_limit,
                check_residual=check_residual,
                check_inputs=False,
                reanchor_every=50 if self.reanchor else 0,
            ),
        )
