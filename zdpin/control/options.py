"""The settings of one MVN run: :class:`RunOptions` and the singularity policies."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from zdpin.errors import ConfigError

SingularPolicy = Literal["damp", "continue", "stop"]
_POLICIES = ("damp", "continue", "stop")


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
