"""The compiled updates X_k → X_{k+1} of every model, and the direct estimates (pinv, DLS).

Each function reads its settings and history from the packed state ``S``
(:mod:`zdpin.kernels.layout`) and works in its scratch space, by offsets: nothing is allocated
and no array view is made per step. J_k is at ``S[O_JK]`` (the tick copies it there). The
formulas are those of :mod:`zdpin.solvers` (``docs/theory.md#models``), with each sum grouped
as the numpy code groups it, so both round alike.
"""

from __future__ import annotations

import numpy as np

from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels._jit import inner, njit
from zdpin.kernels.linalg import gram, mul, pinv, solve

# -- offsets into S -------------------------------------------------------------------------------------------


@inner
def nm_at(S: np.ndarray, i: int) -> int:
    """Offset of scratch block i (n·m floats: an n×m or an m×n matrix)."""
    return int(S[L.O_SCR]) + i * int(S[L.NV]) * int(S[L.M])


@inner
def mm_at(S: np.ndarray, i: int) -> int:
    """Offset of scratch block i of m·m floats."""
    nv, m = int(S[L.NV]), int(S[L.M])
    return int(S[L.O_SCR]) + L.SCRATCH_NM * nv * m + i * m * m


@inner
def vec_at(S: np.ndarray, i: int) -> int:
    """Offset of scratch vector i (max(n, m) floats)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    return int(S[L.O_SCR]) + L.SCRATCH_NM * nv * m + L.SCRATCH_MM * m * m + i * max(nv, m)


@inner
def x_at(S: np.ndarray, slot: int) -> int:
    """Offset of X history slot ``slot`` (n×m)."""
    return int(S[L.O_X]) + slot * int(S[L.NV]) * int(S[L.M])


@inner
def j_at(S: np.ndarray, slot: int) -> int:
    """Offset of J history slot ``slot`` (m×n)."""
    return int(S[L.O_J]) + slot * int(S[L.NV]) * int(S[L.M])


@inner
def current_x_at(S: np.ndarray) -> int:
    """Offset of the model's X_k (its newest history slot)."""
    return x_at(S, int(S[L.KM]) % int(S[L.SH]))


@inner
def copy(S: np.ndarray, src: int, dst: int, size: int) -> None:
    """S[dst : dst + size] = S[src : src + size]."""
    for i in range(size):
        S[dst + i] = S[src + i]


# -- estimates and re-anchoring ---------------------------------------------------------------------------


@inner
def pinv_into(S: np.ndarray, oX: int) -> None:
    """X = J_k⁺ by the Jacobi SVD (scratch: nm 10, mm 4, vec 1)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oB = nm_at(S, 10)
    copy(S, int(S[L.O_JK]), oB, m * nv)
    pinv(S, oB, mm_at(S, 4), vec_at(S, 1), oX, m, nv)


@inner
def dls_into(S: np.ndarray, lam: float, oX: int) -> None:
    """X = J_kᵀ (J_k J_kᵀ + λ² I)⁻¹ by one m×m LU solve (scratch: mm 0, nm 2)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oJ = int(S[L.O_JK])
    oA = mm_at(S, 0)
    gram(S, oJ, S, oA, m, nv)
    l2 = lam**2
    for i in range(m):
        S[oA + i * m + i] += l2
    oY = nm_at(S, 2)
    copy(S, oJ, oY, m * nv)
    solve(S, oA, oY, m, nv)
    for i in range(nv):
        for j in range(m):
            S[oX + i * m + j] = S[oY + j * nv + i]


@njit
def reanchor(S: np.ndarray) -> None:
    """Restart the model at J_k: X_0 = J_k⁺, every J slot = J_k, step counter 0."""
    nv, m = int(S[L.NV]), int(S[L.M])
    S[L.KM] = 0.0
    pinv_into(S, x_at(S, 0))
    for s in range(int(S[L.DH])):
        copy(S, int(S[L.O_JK]), j_at(S, s), m * nv)


# -- updates ---------------------------------------------------------------------------------------------


@inner
def _gain(S: np.ndarray, orow: int, km: int, Jdot: np.ndarray, oG: int) -> None:
    """G = Σ_j g_j J_{k−j} + w τJ̇_k (m×n at ``oG``) from the row at ``orow`` and the J history."""
    nv, m = int(S[L.NV]), int(S[L.M])
    sh, dh = int(S[L.SH]), int(S[L.DH])
    og = orow + 2 + sh + 1
    w = S[orow + 1]
    oJ = j_at(S, km % dh)
    a0 = S[og]
    if w != 0.0:
        wt = w * S[L.TAU]
        for i in range(m):
            for j in range(nv):
                S[oG + i * nv + j] = a0 * S[oJ + i * nv + j] + wt * Jdot[i, j]
    else:
        for r in range(m * nv):
            S[oG + r] = a0 * S[oJ + r]
    for d in range(1, dh):
        a = S[og + d]
        if a == 0.0:
            continue
        oJd = j_at(S, (km - d) % dh)
        for r in range(m * nv):
            S[oG + r] += a * S[oJd + r]


@inner
def _row_at(S: np.ndarray, km: int) -> int:
    return int(S[L.O_TAB]) + min(km, int(S[L.NROWS]) - 1) * int(S[L.ROWW])


@inner
def _zead(S: np.ndarray, Jdot: np.ndarray) -> None:
    nv, m = int(S[L.NV]), int(S[L.M])
    km = int(S[L.KM])
    sh, dh = int(S[L.SH]), int(S[L.DH])
    orow = _row_at(S, km)
    copy(S, int(S[L.O_JK]), j_at(S, km % dh), m * nv)
    oG = nm_at(S, 0)
    _gain(S, orow, km, Jdot, oG)
    oX = x_at(S, km % sh)
    oT = mm_at(S, 0)
    mul(S, oG, S, oX, S, oT, m, nv, m)
    h, c0, c1 = S[orow], S[orow + 2], S[orow + 3]
    diag = (h - c1) / c0
    for r in range(m * m):
        S[oT + r] = -S[oT + r] if c0 == 1.0 else -S[oT + r] / c0
    for i in range(m):
        S[oT + i * m + i] += diag
    oXn = nm_at(S, 1)
    mul(S, oX, S, oT, S, oXn, nv, m, m)
    for jj in range(2, sh + 1):
        cj = S[orow + 2 + jj]
        if cj == 0.0:
            continue
        a = cj / c0
        oXj = x_at(S, (km + 1 - jj) % sh)
        for r in range(nv * m):
            S[oXn + r] -= a * S[oXj + r]
    copy(S, oXn, x_at(S, (km + 1) % sh), nv * m)


@inner
def _gd(S: np.ndarray) -> None:
    nv, m = int(S[L.NV]), int(S[L.M])
    oX = current_x_at(S)
    oJ = int(S[L.O_JK])
    oA = mm_at(S, 0)
    gram(S, oJ, S, oA, m, nv)
    oE = nm_at(S, 0)
    mul(S, oX, S, oA, S, oE, nv, m, m)
    for i in range(nv):
        for j in range(m):
            S[oE + i * m + j] -= S[oJ + j * nv + i]
    oEA = nm_at(S, 1)
    mul(S, oE, S, oA, S, oEA, nv, m, m)
    h = S[int(S[L.O_TAB])]
    if S[L.PAR] != 0.0:
        acc = 0.0
        for r in range(m * m):
            acc += S[oA + r] * S[oA + r]
        h = h / acc
    for r in range(nv * m):
        S[oX + r] = S[oX + r] - S[oEA + r] * h


@inner
def _zdmp(S: np.ndarray, Jdot: np.ndarray) -> None:
    nv, m = int(S[L.NV]), int(S[L.M])
    km = int(S[L.KM])
    dh = int(S[L.DH])
    orow = _row_at(S, km)
    oJ = int(S[L.O_JK])
    copy(S, oJ, j_at(S, km % dh), m * nv)
    oD = nm_at(S, 0)
    _gain(S, orow, km, Jdot, oD)
    oX = current_x_at(S)
    h = S[orow]
    oA = mm_at(S, 0)
    gram(S, oJ, S, oA, m, nv)
    oM = mm_at(S, 1)
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for p in range(nv):
                acc += S[oD + i * nv + p] * S[oJ + j * nv + p]
            S[oM + i * m + j] = acc
    oS = mm_at(S, 2)
    for i in range(m):
        for j in range(m):
            S[oS + i * m + j] = S[oA + i * m + j] * (1.0 - h) - S[oM + i * m + j] - S[oM + j * m + i]
    oR = nm_at(S, 1)
    for i in range(m):
        for j in range(nv):
            acc = 0.0
            for p in range(m):
                acc += S[oS + i * m + p] * S[oX + j * m + p]
            S[oR + i * nv + j] = acc + S[oD + i * nv + j] + S[oJ + i * nv + j] * h
    solve(S, oA, oR, m, nv)
    for i in range(nv):
        for j in range(m):
            S[oX + i * m + j] = S[oR + j * nv + i]


@inner
def _rk4_stage(S: np.ndarray, oY: int, oG: int, a: float, oT: int, oK: int, nv: int, m: int) -> None:
    """K = Y (aI − G Y)."""
    mul(S, oG, S, oY, S, oT, m, nv, m)
    for r in range(m * m):
        S[oT + r] = -S[oT + r]
    for i in range(m):
        S[oT + i * m + i] += a
    mul(S, oY, S, oT, S, oK, nv, m, m)


@inner
def _ctzd(S: np.ndarray, Jdot: np.ndarray) -> None:
    nv, m = int(S[L.NV]), int(S[L.M])
    oX = current_x_at(S)
    oJ = int(S[L.O_JK])
    N = int(S[L.PAR])
    d = S[L.TAU] / N
    a = S[int(S[L.O_TAB])] / N
    oG, oC, oGm, oG1 = nm_at(S, 0), nm_at(S, 1), nm_at(S, 2), nm_at(S, 3)
    for i in range(m):
        for j in range(nv):
            S[oG + i * nv + j] = Jdot[i, j] * d + S[oJ + i * nv + j] * a
            S[oC + i * nv + j] = Jdot[i, j] * (0.5 * a * d)
    oK1, oK2, oK3, oK4, oY = nm_at(S, 4), nm_at(S, 5), nm_at(S, 6), nm_at(S, 7), nm_at(S, 8)
    oT = mm_at(S, 0)
    size = nv * m
    for _ in range(N):
        for r in range(size):
            S[oGm + r] = S[oG + r] + S[oC + r]
            S[oG1 + r] = S[oGm + r] + S[oC + r]
        _rk4_stage(S, oX, oG, a, oT, oK1, nv, m)
        for r in range(size):
            S[oY + r] = S[oK1 + r] * 0.5 + S[oX + r]
        _rk4_stage(S, oY, oGm, a, oT, oK2, nv, m)
        for r in range(size):
            S[oY + r] = S[oK2 + r] * 0.5 + S[oX + r]
        _rk4_stage(S, oY, oGm, a, oT, oK3, nv, m)
        for r in range(size):
            S[oY + r] = S[oX + r] + S[oK3 + r]
        _rk4_stage(S, oY, oG1, a, oT, oK4, nv, m)
        for r in range(size):
            S[oX + r] = S[oX + r] + ((S[oK2 + r] + S[oK3 + r]) * 2.0 + S[oK1 + r] + S[oK4 + r]) * (1.0 / 6.0)
        copy(S, oG1, oG, size)


@njit
def update(S: np.ndarray, Jdot: np.ndarray) -> None:
    """Advance the model from X_k to X_{k+1} given J_k (at ``S[O_JK]``) and, when it needs it, J̇_k.

    ``Jdot`` is an (≥ m)×n array whose first m rows are J̇_k (Pinocchio's 6×n is passed as is); it
    is not read by models without J̇.
    """
    kind = int(S[L.KIND])
    if kind == L.ZEAD:
        _zead(S, Jdot)
    elif kind == L.GD:
        _gd(S)
    elif kind == L.ZDMP:
        _zdmp(S, Jdot)
    elif kind == L.CTZD:
        _ctzd(S, Jdot)
    S[L.KM] += 1.0
