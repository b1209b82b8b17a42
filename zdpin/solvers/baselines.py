"""Baselines and the library's own models (beyond the chapter, docs/theory.md#models).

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

from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.solvers.base import FloatArray, Solver, _positive_finite, register

__all__ = ["DLS", "GD", "Pinv", "ZDMPKnown", "ZDMPUnknown"]


class _Direct(Solver):
    """A solver that computes X_k from J_k alone in :meth:`estimate`; ``step`` is a no-op.

    τ is required like everywhere; h and γ are accepted (and validated) for a uniform call
    signature but have no effect, and default to NaN.
    """

    default_h = math.nan
    stable_h = None

    def step(self, J: FloatArray, Jdot: FloatArray | None = None) -> FloatArray:
        """No-op: returns the current estimate (the one from the last :meth:`estimate`)."""
        X = self._X
        if X is None:
            raise self._not_reset()
        self._k += 1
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

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        damping: float = 1e-2,
    ) -> None:
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.damping = _positive_finite("damping", damping)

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
    stable_h = (0.0, 2.0)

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

    def step(self, J: FloatArray, Jdot: FloatArray | None = None) -> FloatArray:
        """One gradient step; ``Jdot`` is ignored."""
        X = self._X
        if X is None:
            raise self._not_reset()
        A = J.dot(J.T)
        E = X.dot(A)
        E -= J.T
        EA = E.dot(A)
        h = self.step_size.h
        if self.normalize:
            h = h / float(np.vdot(A, A))
        EA *= h
        X = X - EA
        self._X = X
        self._k += 1
        return X


class _ZDMP(Solver):
    """ZD on E = X J Jᵀ − Jᵀ (n×m), the Moore–Penrose condition (beyond the chapter).

    Ė = −γE gives Ẋ J Jᵀ = J̇ᵀ − X (J̇ Jᵀ + J J̇ᵀ) − γE; one Euler step with D = τJ̇_k reads

        X_{k+1} J Jᵀ = X_k S + (D + h J)ᵀ,   S = (1 − h) J Jᵀ − D Jᵀ − J Dᵀ,

    solved as (J Jᵀ) X_{k+1}ᵀ = S X_kᵀ + D + h J (one m×m solve, S symmetric). Then
    E_{k+1} ≈ (1 − h) E_k: stable for 0 < h < 2; both ‖X J Jᵀ − Jᵀ‖ and ‖J X − I‖ are O(τ²),
    and for fixed J it converges to J⁺ itself.
    """

    stable_h = (0.0, 2.0)

    def _mp_step(self, X: FloatArray, J: FloatArray, D: FloatArray) -> FloatArray:
        A = J.dot(J.T)
        M = D.dot(J.T)
        S = A * (1.0 - self.step_size.h)
        S -= M
        S -= M.T
        R = S.dot(X.T)
        R += D
        R += J * self.step_size.h
        Xn: FloatArray = np.linalg.solve(A, R).T
        self._X = Xn
        self._k += 1
        return Xn


@register
class ZDMPKnown(_ZDMP):
    """Moore–Penrose-tracking ZD with J̇ known (see :class:`_ZDMP`)."""

    name = "zd-mp-k"
    description = "ZD on E = X J J^T - J^T, tracks J^+, Jdot known (beyond the chapter)"
    needs_jdot = True

    def step(self, J: FloatArray, Jdot: FloatArray | None = None) -> FloatArray:
        """One Euler step of the E-dynamics with D = τJ̇_k."""
        X = self._X
        if X is None:
            raise self._not_reset()
        if Jdot is None:
            raise self._no_jdot()
        return self._mp_step(X, J, Jdot * self.step_size.tau)


@register
class ZDMPUnknown(_ZDMP):
    """Moore–Penrose-tracking ZD with τJ̇_k ≈ J_k − J_{k−1}, J_{−1} = J_0 (see :class:`_ZDMP`)."""

    name = "zd-mp-u"
    description = "ZD on E = X J J^T - J^T, tracks J^+, Jdot by difference (beyond the chapter)"

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._Jprev = J0.copy()

    def step(self, J: FloatArray, Jdot: FloatArray | None = None) -> FloatArray:
        """One Euler step of the E-dynamics with D = J_k − J_{k−1}; ``Jdot`` is ignored."""
        X = self._X
        if X is None:
            raise self._not_reset()
        D = J - self._Jprev
        self._Jprev = J.copy()
        return self._mp_step(X, J, D)
