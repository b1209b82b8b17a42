"""Small dense linear algebra for the kernels, on flat arrays with offsets.

Sizes here are a task Jacobian (m ≤ 6 rows, n ≲ 10 columns): explicit loops beat a BLAS call,
whose dispatch alone costs more than the arithmetic. Matrices are row-major blocks of a 1-D
array addressed by an offset (making a 2-D view costs numba ~45 ns, more than a 3×7 product),
and nothing is allocated.
"""

from __future__ import annotations

import math

import numpy as np

from zdpin.kernels._jit import inner

JACOBI_SWEEPS = 40
"""Upper bound on one-sided Jacobi sweeps; 3×7 and 6×7 Jacobians converge in 4 to 7."""


@inner
def mul(A: np.ndarray, oa: int, B: np.ndarray, ob: int, C: np.ndarray, oc: int, r: int, s: int, c: int) -> None:
    """C = A B for A (r×s) at ``oa``, B (s×c) at ``ob``, C (r×c) at ``oc`` (C must not overlap A or B)."""
    for i in range(r):
        for j in range(c):
            acc = 0.0
            for p in range(s):
                acc += A[oa + i * s + p] * B[ob + p * c + j]
            C[oc + i * c + j] = acc


@inner
def gram(A: np.ndarray, oa: int, C: np.ndarray, oc: int, m: int, n: int) -> None:
    """C = A Aᵀ (m×m, symmetric by construction) for A (m×n)."""
    for i in range(m):
        for j in range(i, m):
            acc = 0.0
            for p in range(n):
                acc += A[oa + i * n + p] * A[oa + j * n + p]
            C[oc + i * m + j] = acc
            C[oc + j * m + i] = acc


@inner
def jacobi(S: np.ndarray, oB: int, oQ: int, osig: int, m: int, n: int, warm: bool = False) -> None:
    """One-sided (Hestenes) Jacobi SVD of the m×n matrix (m ≤ n) held at ``oB``, by row rotations.

    On entry B (at ``oB``) holds J (``warm``: B = Q₀ J for an orthogonal Q₀ already at ``oQ``, e.g.
    the previous step's, which leaves one or two sweeps to do); on return B = Q J has orthogonal
    rows, Q (m×m, at ``oQ``) is orthogonal and ``S[osig + i] = ‖B_i‖`` are the singular values
    (unsorted). They come out to high relative accuracy, unlike those of the Gram matrix J Jᵀ
    (relative error ~ ε κ(J)²).
    """
    if not warm:
        for i in range(m):
            for j in range(m):
                S[oQ + i * m + j] = 1.0 if i == j else 0.0
    for _ in range(JACOBI_SWEEPS):
        rotated = False
        for p in range(m - 1):
            bp0 = oB + p * n
            for q in range(p + 1, m):
                bq0 = oB + q * n
                a = 0.0
                b = 0.0
                g = 0.0
                for j in range(n):
                    x = S[bp0 + j]
                    y = S[bq0 + j]
                    a += x * x
                    b += y * y
                    g += x * y
                if g == 0.0 or abs(g) <= 1e-15 * math.sqrt(a * b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * g)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for j in range(n):
                    x = S[bp0 + j]
                    y = S[bq0 + j]
                    S[bp0 + j] = c * x - s * y
                    S[bq0 + j] = s * x + c * y
                for j in range(m):
                    x = S[oQ + p * m + j]
                    y = S[oQ + q * m + j]
                    S[oQ + p * m + j] = c * x - s * y
                    S[oQ + q * m + j] = s * x + c * y
        if not rotated:
            break
    for i in range(m):
        acc = 0.0
        for j in range(n):
            x = S[oB + i * n + j]
            acc += x * x
        S[osig + i] = math.sqrt(acc)


@inner
def sigma_range(
    S: np.ndarray, oB: int, oQ: int, osig: int, m: int, n: int, warm: bool = False
) -> tuple[float, float, float]:
    """(σ_min, σ_max, Π σ_i) by :func:`jacobi` of the matrix at ``oB`` (overwritten; ``warm`` as there)."""
    jacobi(S, oB, oQ, osig, m, n, warm)
    lo = math.inf
    hi = 0.0
    prod = 1.0
    for i in range(m):
        s = S[osig + i]
        lo = min(lo, s)
        hi = max(hi, s)
        prod *= s
    return lo, hi, prod


@inner
def pinv(S: np.ndarray, oB: int, oQ: int, osig: int, oX: int, m: int, n: int) -> None:
    """X = J⁺ (n×m at ``oX``) for J held at ``oB`` (overwritten): J = Qᵀ B, so J⁺ = Σ_i b_i q_iᵀ / σ_i².

    Singular values below 1e-15 σ_max are dropped, as ``numpy.linalg.pinv`` does.
    """
    jacobi(S, oB, oQ, osig, m, n)
    hi = 0.0
    for i in range(m):
        hi = max(hi, S[osig + i])
    cut = 1e-15 * hi
    for r in range(n * m):
        S[oX + r] = 0.0
    for i in range(m):
        s = S[osig + i]
        if s <= cut:
            continue
        w = 1.0 / (s * s)
        for r in range(n):
            br = S[oB + i * n + r] * w
            for c in range(m):
                S[oX + r * m + c] += br * S[oQ + i * m + c]


@inner
def solve(S: np.ndarray, oA: int, oY: int, m: int, c: int) -> None:
    """Y ← A⁻¹ Y in place for A (m×m at ``oA``, overwritten by its LU factors) and Y (m×c at ``oY``).

    LU with partial pivoting, as LAPACK's gesv; a zero pivot gives inf/NaN in Y.
    """
    for k in range(m):
        p = k
        big = abs(S[oA + k * m + k])
        for i in range(k + 1, m):
            v = abs(S[oA + i * m + k])
            if v > big:
                big = v
                p = i
        if p != k:
            for j in range(m):
                tmp = S[oA + k * m + j]
                S[oA + k * m + j] = S[oA + p * m + j]
                S[oA + p * m + j] = tmp
            for j in range(c):
                tmp = S[oY + k * c + j]
                S[oY + k * c + j] = S[oY + p * c + j]
                S[oY + p * c + j] = tmp
        d = S[oA + k * m + k]
        for i in range(k + 1, m):
            f = S[oA + i * m + k] / d
            S[oA + i * m + k] = f
            for j in range(k + 1, m):
                S[oA + i * m + j] -= f * S[oA + k * m + j]
            for j in range(c):
                S[oY + i * c + j] -= f * S[oY + k * c + j]
    for k in range(m - 1, -1, -1):
        d = S[oA + k * m + k]
        for j in range(c):
            acc = S[oY + k * c + j]
            for i in range(k + 1, m):
                acc -= S[oA + k * m + i] * S[oY + i * c + j]
            S[oY + k * c + j] = acc / d
