"""Baselines and the library's own models (beyond the chapter; see ``docs/theory.md#models``).

- ``pinv``: X_k = J_k⁺ by SVD, the conventional baseline (chapter).
- ``dls``: damped least squares X_k = J_kᵀ (J_k J_kᵀ + λ² I)⁻¹ (beyond the chapter).
- ``gd``: gradient dynamics on ‖X J Jᵀ − Jᵀ‖²/2 (beyond the chapter); it has no J̇ term and lags.
- ``zd-mp-k``, ``zd-mp-u``: ZD on the error E = X J Jᵀ − Jᵀ, which tracks the Moore–Penrose
  inverse itself (beyond the chapter).
"""

from __future__ import annotations

import math
import warnings
from typing import cast

import numpy as np

from zdpin.activations import Activation
from zdpin.checks import check_positive
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.noise import Noise
from zdpin.solvers.base import FloatArray, Solver, SolverTraits, register
from zdpin.solvers.formulas import EULER
from zdpin.solvers.options import check_zd_options, zd_options

__all__ = ["DLS", "GD", "Pinv", "ZDMPKnown", "ZDMPUnknown"]


class _Direct(Solver):
    """A solver that computes X_k from J_k alone in :meth:`estimate`; ``step`` is a no-op.

    τ is required like everywhere; h and γ are accepted (and validated) for a uniform call
    signature but have no effect, and default to NaN.
    """

    traits = SolverTraits(has_gain=False, default_h=math.nan, stable_h=None, fixed_point="exact")

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """No-op: returns the current estimate (the one from the last :meth:`estimate`)."""
        return X


@register
class Pinv(_Direct):
    """X_k = J_k⁺ by SVD (``numpy.linalg.pinv``) at every step."""

    name = "pinv"
    description = "SVD pseudoinverse numpy.linalg.pinv(J_k) at every step (chapter's baseline)"

    def estimate(self, J: FloatArray) -> FloatArray:
        """J_k⁺ by SVD; also stored as the current estimate."""
        X = cast(FloatArray, np.linalg.pinv(J))
        self._X = X
        return X


@register
class DLS(_Direct):
    """Damped least squares X_k = J_kᵀ (J_k J_kᵀ + λ² I)⁻¹ (beyond the chapter).

    By one m×m solve, no inverse. ‖X‖₂ ≤ 1/(2λ) near singularities; away from them
    ‖J X − I‖₂ = λ²/(σ_min² + λ²).

    Args:
        tau: Sampling period τ [s].
        h: Accepted for a uniform signature; no effect.
        gamma: Accepted for a uniform signature; no effect.
        damping: λ [units of J], finite and > 0 (default 1e-2).
    """

    name = "dls"
    description = "damped least squares J^T (J J^T + damping^2 I)^-1 (beyond the chapter)"
    traits = SolverTraits(has_gain=False, default_h=math.nan, stable_h=None, fixed_point="damped")

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        damping: float = 1e-2,
    ) -> None:
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.damping = check_positive("damping", damping)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._l2I = np.eye(J0.shape[0]) * self.damping**2

    def estimate(self, J: FloatArray) -> FloatArray:
        """J_kᵀ (J_k J_kᵀ + λ² I)⁻¹, solved as (J J ᵀ + λ² I) Xᵀ = J."""
        A = J.dot(J.T)
        A += self._l2I
        X: FloatArray = np.linalg.solve(A, J).T
        self._X = X
        return X


@register
class GD(Solver):
    """Gradient dynamics X_{k+1} = X_k − h' (X_k J_k J_kᵀ − J_kᵀ) J_k J_kᵀ (beyond the chapter).

    It descends ‖X J Jᵀ − Jᵀ‖²/2, has no J̇ term and therefore lags on time-varying J
    (residual O(τ)); for fixed J it converges to J⁺ from any start. The linear map
    E ↦ E (J Jᵀ)² has eigenvalues σ_i⁴, so the raw step h' is stable only for
    h' σ_max(J)⁴ < 2 and converges at rate h' σ_min⁴.

    Args:
        tau: Sampling period τ [s].
        h: Step size [-] (default 0.3). With ``normalize`` the step used is
            h' = h / ‖J_k J_kᵀ‖_F² ≤ h / σ_max⁴, stable for 0 < h < 2 whatever the scale of J;
            without it h' = h [units of J⁻⁴], checked against J_0 at reset.
        gamma: γ = h/τ [1/s] instead of h.
        normalize: Scale the step by 1/‖J_k J_kᵀ‖_F² (default True).
    """

    name = "gd"
    description = "gradient dynamics on ||X J J^T - J^T||^2, no Jdot, lags (beyond the chapter)"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=None, fixed_point="Moore-Penrose")

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        normalize: bool = True,
    ) -> None:
        if not isinstance(normalize, (bool, np.bool_)):
            raise ConfigError(f"normalize must be True or False, got {normalize!r}")
        self.normalize = bool(normalize)
        super().__init__(tau=tau, h=h, gamma=gamma)

    def _check_stability(self, h: float) -> None:
        if self.normalize:  # otherwise the range depends on σ_max(J): checked in reset
            super()._check_stability(h)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        if not self.normalize:
            s_max = float(np.linalg.norm(J0, 2))
            if self.h * s_max**4 >= 2.0:
                warnings.warn(
                    f"gd without normalize: h*sigma_max(J0)^4 = {self.h * s_max**4:g} >= 2, "
                    f"outside the stable range; use h < {2.0 / s_max**4:g} or normalize=True",
                    ZdpinWarning,
                    stacklevel=3,
                )

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """One gradient step; ``Jdot`` is ignored."""
        A = J.dot(J.T)
        E = X.dot(A)
        E -= J.T
        EA = E.dot(A)
        h = self.step_size.h
        if self.normalize:
            h = h / float(np.vdot(A, A))
        EA *= h
        return X - EA


class _ZDMP(Solver):
    """ZD on E = X J Jᵀ − Jᵀ (n×m), the Moore–Penrose condition (beyond the chapter).

    Ė = −γE gives Ẋ J Jᵀ = J̇ᵀ − X (J̇ Jᵀ + J J̇ᵀ) − γE; one Euler step with D = τJ̇_k reads

        X_{k+1} J Jᵀ = X_k S + (D + h J)ᵀ,   S = (1 − h) J Jᵀ − D Jᵀ − J Dᵀ,

    solved as (J Jᵀ) X_{k+1}ᵀ = S X_kᵀ + D + h J (one m×m solve, S symmetric). Then
    E_{k+1} ≈ (1 − h) E_k: stable for 0 < h < 2; both ‖X J Jᵀ − Jᵀ‖ and ‖J X − I‖ are O(τ²),
    and for fixed J it converges to J⁺ itself.

    With the ZD options (:mod:`zdpin.solvers.options`) the h-term h E_k becomes
    h φ(E_k) + h₂ Σ_{i≤k} E_i − τN_k (N of shape n×m), so that E_{k+1} = E_k − h φ(E_k) − … exactly
    as in the design Ė = −γ φ(E) − λ∫E + N.

    Args:
        tau: Sampling period τ [s].
        h: Step size h = τγ [-] (default 0.3).
        gamma: ZD gain γ [1/s] instead of h.
        activation: φ applied to E, e.g. ``"power:3"`` (default linear).
        integral: h₂ of the integration-enhanced term (default 0: off), inside its stable interval.
        noise: Additive noise in the dynamics, e.g. ``"constant:0.5"``.
    """

    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, fixed_point="Moore-Penrose", zd_options=True)

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        activation: str | Activation | None = None,
        integral: float | None = None,
        noise: str | Noise | None = None,
    ) -> None:
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.options = zd_options(activation, integral, noise)
        check_zd_options(self.name, EULER, self.h, self.options, refuse=False)
        self._plain = self.options.plain

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._S = np.zeros_like(X0)  # Σ_{i≤k} E_i
        self.last_noise = None
        if self.options.noise is not None:
            self.options.noise.reset()

    def _mp_step(self, X: FloatArray, J: FloatArray, D: FloatArray) -> FloatArray:
        A = J.dot(J.T)
        M = D.dot(J.T)
        if not self._plain:
            return self._mp_step_with_options(X, J, D, A, M)
        S = A * (1.0 - self.step_size.h)
        S -= M
        S -= M.T
        R = S.dot(X.T)
        R += D
        R += J * self.step_size.h
        Xn: FloatArray = np.linalg.solve(A, R).T
        return Xn

    def _mp_step_with_options(
        self, X: FloatArray, J: FloatArray, D: FloatArray, A: FloatArray, M: FloatArray
    ) -> FloatArray:
        opts = self.options
        E = X.dot(A) - J.T
        rhs = X.dot(A - M - M.T)  # X_{k+1} A = X_k (A − D Jᵀ − J Dᵀ) + Dᵀ − h φ(E) − h₂ ΣE + τN
        rhs += D.T
        rhs -= self.step_size.h * opts.activation(E)
        if opts.integral:
            self._S += E
            rhs -= opts.integral * self._S
        if opts.noise is not None:
            N = opts.noise.sample(self._k * self.step_size.tau, E.shape)
            self.last_noise = N
            rhs += self.step_size.tau * N
        Xn: FloatArray = np.linalg.solve(A, rhs.T).T
        return Xn


@register
class ZDMPKnown(_ZDMP):
    """Moore–Penrose-tracking ZD with J̇ known (see :class:`_ZDMP`)."""

    name = "zd-mp-k"
    description = "ZD on E = X J J^T - J^T, tracks J^+, Jdot known (beyond the chapter)"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, fixed_point="Moore-Penrose", needs_jdot=True, zd_options=True)

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """One Euler step of the E-dynamics with D = τJ̇_k."""
        assert Jdot is not None  # checked by step
        return self._mp_step(X, J, Jdot * self.step_size.tau)


@register
class ZDMPUnknown(_ZDMP):
    """Moore–Penrose-tracking ZD with τJ̇_k ≈ J_k − J_{k−1}, J_{−1} = J_0 (see :class:`_ZDMP`)."""

    name = "zd-mp-u"
    description = "ZD on E = X J J^T - J^T, tracks J^+, Jdot by difference (beyond the chapter)"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, fixed_point="Moore-Penrose", history=1, zd_options=True)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        super()._reset_state(J0, X0)
        self._Jprev = J0.copy()

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """One Euler step of the E-dynamics with D = J_k − J_{k−1}; ``Jdot`` is ignored."""
        D = J - self._Jprev
        self._Jprev = J.copy()
        return self._mp_step(X, J, D)
