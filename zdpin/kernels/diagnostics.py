"""Compiled block diagnostics: the residuals of X as a pseudoinverse of J, σ_min, manipulability.

The same quantities as :func:`zdpin.diagnostics.residuals` and :func:`zdpin.diagnostics.conditioning`
(``docs/theory.md#diagnostics``), computed row by row from the block buffer in S in one call. The
singular values come from a one-sided Jacobi SVD warm-started from the previous step's rotation
(high relative accuracy, no Gram matrix, one or two sweeps a step).
"""

from __future__ import annotations

import math

import numpy as np

from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels._jit import njit
from zdpin.kernels.linalg import sigma_range

#: Columns of the array :func:`block_diagnostics` fills, in order.
COLUMNS = (
    "right_inverse",
    "zd",
    "min_norm",
    "penrose1",
    "penrose3",
    "penrose4",
    "sigma_min",
    "sigma_max",
    "manipulability",
    "error_norm",
    "pinv_error",
)


@njit
def block_diagnostics(S: np.ndarray, n: int, pinv_error: bool, out: np.ndarray) -> None:
    """Fill ``out[:n]`` (columns :data:`COLUMNS`) from the first n rows of the block buffer in S.

    Args:
        S: The packed state (its buffer holds J, X and ε of each step).
        n: Rows to process.
        pinv_error: Also fill ‖X − J⁺‖ (NaN otherwise).
        out: Output (≥ n rows × len(COLUMNS)).
    """
    nv, m = int(S[L.NV]), int(S[L.M])
    width = int(S[L.B_W])
    oJ0, oX0, oE0 = int(S[L.B_J]), int(S[L.B_X]), int(S[L.B_E])
    J = np.empty((m, nv))
    X = np.empty((nv, m))
    JX = np.empty((m, m))
    A = np.empty((m, m))
    W = np.empty(m * nv + m * m + m)  # Jacobi: B (m×n), Q (m×m), σ (m)
    oQ, osig = m * nv, m * nv + m * m
    for r in range(n):
        ob = int(S[L.O_BUF]) + r * width
        oJ, oX = ob + oJ0, ob + oX0
        for i in range(m):  # local copies: products on arrays that do not alias S run ~2x faster
            for j in range(nv):
                J[i, j] = S[oJ + i * nv + j]
                X[j, i] = S[oX + j * m + i]
        for i in range(m):
            for j in range(m):
                acc = 0.0
                for p in range(nv):
                    acc += J[i, p] * X[p, j]
                JX[i, j] = acc - (1.0 if i == j else 0.0)  # J X − I
        ri = 0.0
        p3 = 0.0
        for i in range(m):
            for j in range(m):
                ri += JX[i, j] * JX[i, j]
                d = JX[j, i] - JX[i, j]  # the identity cancels in (JX)ᵀ − JX
                p3 += d * d
        zd = 0.0
        for i in range(nv):
            for j in range(m):
                acc = 0.0
                for p in range(m):
                    acc += X[i, p] * JX[p, j]
                zd += acc * acc
        p1 = 0.0
        for i in range(m):
            for j in range(nv):
                acc = 0.0
                for p in range(m):
                    acc += JX[i, p] * J[p, j]
                p1 += acc * acc
        p4 = 0.0  # ‖(XJ)ᵀ − XJ‖: the entries off the diagonal, a pair at a time
        for i in range(nv):
            for j in range(i + 1, nv):
                upper = 0.0
                lower = 0.0
                for p in range(m):
                    upper += X[i, p] * J[p, j]
                    lower += X[j, p] * J[p, i]
                d = lower - upper
                p4 += 2.0 * d * d
        for i in range(m):  # A = J Jᵀ, then X J Jᵀ − Jᵀ = X A − Jᵀ (m-term sums instead of n-term)
            for j in range(i, m):
                acc = 0.0
                for p in range(nv):
                    acc += J[i, p] * J[j, p]
                A[i, j] = acc
                A[j, i] = acc
        mn = 0.0
        for i in range(nv):
            for j in range(m):
                acc = 0.0
                for p in range(m):
                    acc += X[i, p] * A[p, j]
                d = acc - J[j, i]
                mn += d * d
        if r == 0:
            for i in range(m):
                for j in range(nv):
                    W[i * nv + j] = J[i, j]
        else:  # B = Q_{r−1} J_r: nearly orthogonal rows already
            for i in range(m):
                for j in range(nv):
                    acc = 0.0
                    for p in range(m):
                        acc += W[oQ + i * m + p] * J[p, j]
                    W[i * nv + j] = acc
        lo, hi, prod = sigma_range(W, 0, oQ, osig, m, nv, r > 0)
        en = 0.0
        for i in range(m):
            e = S[ob + oE0 + i]
            en += e * e
        out[r, 0] = math.sqrt(ri)
        out[r, 1] = math.sqrt(zd)
        out[r, 2] = math.sqrt(mn)
        out[r, 3] = math.sqrt(p1)
        out[r, 4] = math.sqrt(p3)
        out[r, 5] = math.sqrt(p4)
        out[r, 6] = lo
        out[r, 7] = hi
        out[r, 8] = prod
        out[r, 9] = math.sqrt(en)
        if pinv_error:  # J = Q_rᵀ B: J⁺ = Σ_p b_p q_pᵀ / σ_p²
            cut = 1e-15 * hi
            pe = 0.0
            for i in range(nv):
                for j in range(m):
                    acc = 0.0
                    for p in range(m):
                        sp = W[osig + p]
                        if sp > cut:
                            acc += W[p * nv + i] * W[oQ + p * m + j] / (sp * sp)
                    d = X[i, j] - acc
                    pe += d * d
            out[r, 10] = math.sqrt(pe)
        else:
            out[r, 10] = math.nan
