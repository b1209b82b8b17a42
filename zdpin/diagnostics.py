"""Residual and conditioning diagnostics of a pseudoinverse estimate (docs/theory.md#diagnostics).

Every function takes one step (J of shape (m, n), X of shape (n, m)) or a stack of steps
(J of shape (..., m, n), X of shape (..., n, m)) and works on the whole stack with batched
numpy calls, so a block of ~1000 steps costs a handful of calls. All norms are Frobenius
norms; results have the stack's leading shape (numpy scalars for one step).

The chapter's models keep X a right inverse of J (``right_inverse`` → 0, and with it
``penrose1`` and ``zd``/``penrose2``), but not necessarily the Moore–Penrose inverse:
``min_norm`` and ``penrose4`` show how far X is from that.
"""

from __future__ import annotations

from typing import NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zdpin.errors import ConfigError

FloatArray = NDArray[np.float64]

__all__ = [
    "Conditioning",
    "Residuals",
    "conditioning",
    "manipulability",
    "residuals",
    "sigma_min",
    "singular_values",
]


class Residuals(NamedTuple):
    """Residuals of an estimate X ≈ J⁺ (Frobenius norms, one value per step).

    Attributes:
        right_inverse: ‖J X − I‖, what task-space tracking depends on.
        zd: ‖X J X − X‖, the residual the chapter's ZD models zero (equals ``penrose2``).
        min_norm: ‖X J Jᵀ − Jᵀ‖, zero iff X = J⁺ (for full-row-rank J).
        penrose1: ‖J X J − J‖.
        penrose2: ‖X J X − X‖.
        penrose3: ‖(J X)ᵀ − J X‖.
        penrose4: ‖(X J)ᵀ − X J‖.
        pinv_error: ‖X − J⁺‖ with J⁺ by SVD, or None when not asked for.
    """

    right_inverse: FloatArray
    zd: FloatArray
    min_norm: FloatArray
    penrose1: FloatArray
    penrose2: FloatArray
    penrose3: FloatArray
    penrose4: FloatArray
    pinv_error: FloatArray | None


class Conditioning(NamedTuple):
    """Conditioning of J (one value per step).

    Attributes:
        sigma_min: Smallest singular value σ_min(J) [units of J].
        sigma_max: Largest singular value σ_max(J) [units of J].
        manipulability: √det(J Jᵀ) = Π σ_i (0 when m > n).
    """

    sigma_min: FloatArray
    sigma_max: FloatArray
    manipulability: FloatArray


def _frobenius(A: FloatArray) -> FloatArray:
    return np.sqrt(np.einsum("...ij,...ij->...", A, A))


def _as_stack(J: ArrayLike, name: str = "J") -> FloatArray:
    A = np.asarray(J, dtype=np.float64)
    if A.ndim < 2:
        raise ConfigError(f"{name} must have shape (..., m, n), got {A.shape}")
    return A


def residuals(J: ArrayLike, X: ArrayLike, *, pinv_error: bool = False) -> Residuals:
    """All residuals of X as a pseudoinverse of J, for one step or a stack of steps.

    Args:
        J: Jacobian(s), shape (..., m, n).
        X: Estimate(s), shape (..., n, m); leading shapes broadcast against J's.
        pinv_error: Also compute ‖X − J⁺‖ (one batched SVD); otherwise that field is None.

    Returns:
        The residuals, each of the broadcast leading shape.

    Raises:
        ConfigError: Shapes that do not fit.
    """
    Ja = _as_stack(J)
    Xa = _as_stack(X, "X")
    m, n = Ja.shape[-2:]
    if Xa.shape[-2:] != (n, m):
        raise ConfigError(f"X must have shape (..., n, m) = (..., {n}, {m}) for J of shape {Ja.shape}, got {Xa.shape}")
    JT = np.swapaxes(Ja, -1, -2)
    JX = Ja @ Xa
    XJ = Xa @ Ja
    JX_I = JX - np.eye(m)
    zd = _frobenius(Xa @ JX_I)  # X J X − X
    return Residuals(
        right_inverse=_frobenius(JX_I),
        zd=zd,
        min_norm=_frobenius(XJ @ JT - JT),
        penrose1=_frobenius(JX_I @ Ja),  # J X J − J
        penrose2=zd,
        penrose3=_frobenius(np.swapaxes(JX, -1, -2) - JX),
        penrose4=_frobenius(np.swapaxes(XJ, -1, -2) - XJ),
        pinv_error=_frobenius(Xa - np.linalg.pinv(Ja)) if pinv_error else None,
    )


def singular_values(J: ArrayLike) -> FloatArray:
    """Singular values of J, shape (..., min(m, n)), in descending order (batched SVD)."""
    return cast(FloatArray, np.linalg.svd(_as_stack(J), compute_uv=False))


def sigma_min(J: ArrayLike) -> FloatArray:
    """Smallest singular value σ_min(J), shape (...)."""
    return singular_values(J)[..., -1]


def manipulability(J: ArrayLike) -> FloatArray:
    """Yoshikawa's manipulability √det(J Jᵀ) = Π σ_i, shape (...); 0 when m > n."""
    return conditioning(J).manipulability


def gram_conditioning(J: ArrayLike) -> Conditioning:
    """:func:`conditioning` from the eigenvalues of the Gram matrix J Jᵀ (m×m), 2–20× cheaper.

    σ_i = √λ_i(J Jᵀ) (closed form for m = 2, one batched ``eigvalsh`` otherwise) has a
    relative error of about ε κ(J)²; steps with κ(J) > 1e4 are redone by SVD, so every value is
    within ~1e-8 (relative) of :func:`conditioning`'s. Used by the MVN loop on every block.
    """
    Ja = _as_stack(J)
    m, n = Ja.shape[-2:]
    if m > n or Ja.ndim != 3:
        return conditioning(Ja)
    if m == 2:
        r0, r1 = Ja[:, 0, :], Ja[:, 1, :]
        a, b, c = (np.einsum("kj,kj->k", x, y) for x, y in ((r0, r0), (r0, r1), (r1, r1)))
        half = 0.5 * (a + c)
        d = np.hypot(0.5 * (a - c), b)
        lo, hi = np.sqrt(np.maximum(half - d, 0.0)), np.sqrt(half + d)
        manip = lo * hi
    else:
        lam = np.linalg.eigvalsh(Ja @ np.swapaxes(Ja, -1, -2))  # ascending
        s = np.sqrt(np.maximum(lam, 0.0))
        lo, hi, manip = s[:, 0], s[:, -1], np.prod(s, axis=-1)
    ill = lo < 1e-4 * hi
    if np.any(ill):  # ill-conditioned steps (rare): exact singular values
        exact = conditioning(Ja[ill])
        lo[ill], hi[ill], manip[ill] = exact
    return Conditioning(sigma_min=lo, sigma_max=hi, manipulability=manip)


def conditioning(J: ArrayLike) -> Conditioning:
    """σ_min, σ_max and manipulability of J from one batched SVD."""
    Ja = _as_stack(J)
    s = singular_values(Ja)
    m, n = Ja.shape[-2:]
    manip = np.prod(s, axis=-1) if m <= n else np.zeros(s.shape[:-1])
    return Conditioning(sigma_min=s[..., -1], sigma_max=s[..., 0], manipulability=manip)
