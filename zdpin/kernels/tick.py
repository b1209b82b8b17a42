"""One compiled tick: estimate, command, screens, buffer row, and the model's update.

Per step the caller (the loop or a controller) does only what Pinocchio must do::

    J6 = pin.computeFrameJacobian(model, data, q, frame_id, LOCAL_WORLD_ALIGNED)
    code = tick(S, J6, f, q)               # f: the frame position (a live view), or [p, log3(R)] for poses
    while code == NEED_CORRECTION:         # second-order update only: J̇(θ_k, θ̇⁰), θ̇⁰ in S's "v"
        code = correct(S, J̇6, q)
    if code == NEED_JDOT:                  # J̇-known models: J̇ at (θ_k, θ̇_k), θ̇_k in S's "v" region
        advance(S, J̇6, q)
    q = pin.integrate(model, q, dq)        # dq = τθ̇_k, S's "dq" region (or in the kernel: settings.integrate)

:func:`zdpin.kernels.chain.run_block` runs this loop itself for a block of ticks where the kernels
compute J6, f and J̇ too (a position task on a revolute/prismatic chain, no null-space objective),
returning to the caller only at the ticks that report something.

``tick`` and ``correct`` return :data:`~zdpin.kernels.layout.OK`, ``NEED_JDOT``,
``NEED_CORRECTION`` (at most twice a step: the command, and the damped one if the fallback starts),
``LAST_STEP`` (the last sample: no update), ``DIVERGED`` (‖X‖_F or ‖θ̇‖ over the limit; nothing
written) or ``SINGULAR`` (σ_min below the threshold under the ``stop`` policy). The loop's semantics are those of
:func:`zdpin.control.run` (``docs/theory.md#mvn-loop``): the pre-screen ‖X‖_F² > 1/thr² (which
‖X‖_F ≥ 1/σ_min makes safe), the damped fallback until σ_min > 2 thr, then a restart from J⁺.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zdpin.checks import check_choice, check_count, check_nonneg, check_positive
from zdpin.errors import ConfigError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels._jit import inner, njit
from zdpin.kernels.linalg import mul, sigma_range
from zdpin.kernels.models import KernelModel
from zdpin.kernels.so3 import exp3, log3
from zdpin.kernels.update import copy, current_x_at, dls_into, mm_at, nm_at, pinv_into, reanchor, update, vec_at

_POLICIES = {"damp": L.POLICY_DAMP, "continue": L.POLICY_CONTINUE, "stop": L.POLICY_STOP}


@dataclass(frozen=True)
class TickSettings:
    """The loop settings a tick reads (the fields of :class:`zdpin.control.RunOptions` it needs).

    Attributes:
        tau: Sampling period τ [s].
        steps: N; the tick at k = N writes its row and does not update.
        kappa: κ [1/s].
        singular_threshold: σ_min threshold (0: no screen).
        on_singular: ``damp``, ``continue`` or ``stop``.
        damping: λ of the damped fallback.
        divergence_limit: Limit on ‖X‖_F and ‖θ̇‖.
        velocity_limit: Joint velocity limits (nv) or None.
        nullspace: Whether a null-space vector z is passed.
        eps_given: A pose task: the caller passes f = [p, pin.log3(R)] and the tick computes ε.
        integrate: Whether the tick itself steps q ← q + τθ̇ (revolute/prismatic chains only; the
            flag lives in ``S[INTEG]``: :class:`~zdpin.kernels.CompiledTick` sets it only inside
            ``run_ticks`` and refuses settings with it).
        second_order: The second-order joint update: :func:`tick` returns NEED_CORRECTION with
            θ̇⁰ in "v", the caller passes J̇(θ_k, θ̇⁰) to :func:`correct` (``docs/theory.md#second-order-update``).
        residual_every: Check ‖J X − I‖_F ≤ ``residual_limit`` at every tick k with k % this == 0
            (and at every screened, undamped tick), returning LOST otherwise, as the controller does
            (0: no check in the tick; ``zdpin.run`` checks every row per block).
        reanchor_every: After the update, every this many ticks (k % n == n − 1) or when ‖X_k‖_F²
            exceeds the bound at the last check, restart the model from J_k⁺ if σ_min(J_k)‖X_{k+1}‖_F/√m
            > ``reanchor_limit`` (``S[REANCHORED]`` = 1 for that tick; 0: never; see
            ``docs/theory.md#re-anchoring``).
    """

    tau: float
    steps: int
    kappa: float = 0.0
    singular_threshold: float = 0.05
    on_singular: str = "damp"
    damping: float = 0.05
    divergence_limit: float = 1e8
    velocity_limit: tuple[float, ...] | None = None
    nullspace: bool = False
    eps_given: bool = False
    integrate: bool = False
    second_order: bool = False
    residual_every: int = 0
    residual_limit: float = 0.5
    reanchor_every: int = 0
    reanchor_limit: float = 1.3

    def __post_init__(self) -> None:
        for name in ("tau", "damping", "divergence_limit", "residual_limit", "reanchor_limit"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name), " [s]" if name == "tau" else ""))
        for name in ("kappa", "singular_threshold"):
            object.__setattr__(self, name, check_nonneg(name, getattr(self, name)))
        for name in ("steps", "residual_every", "reanchor_every"):
            check_count(name, getattr(self, name), 0)
        check_choice("on_singular", self.on_singular, tuple(_POLICIES))
        if self.velocity_limit is not None and not all(v > 0 for v in self.velocity_limit):
            raise ConfigError(f"velocity_limit must be values > 0, got {self.velocity_limit!r}")


def allocate(model: KernelModel, layout: L.BufferLayout, s: TickSettings, block: int = 1) -> np.ndarray:
    """The packed state vector S for ``model`` with a buffer of ``block`` rows (history empty: call :func:`start`).

    Raises:
        ConfigError: ``block`` < 1, or velocity limits of the wrong length.
    """
    check_count("block", block, 1)
    nq, nv, m = layout.nq, layout.nv, layout.m
    tab = model.table()
    sizes = [
        (L.O_TAB, tab.size),
        (L.O_X, model.x_history * nv * m),
        (L.O_J, model.j_history * m * nv),
        (L.O_XC, nv * m),
        (L.O_VLIM, nv),
        (L.O_V, nv),
        (L.O_DQ, nv),
        (L.O_Q, nq),
        (L.O_JK, m * nv),
        (L.O_Z, nv),
        (L.O_SCR, L.scratch_size(nv, m)),
        (L.O_BUF, block * layout.width),
    ]
    S = np.zeros(L.HEADER + sum(size for _, size in sizes))
    at = L.HEADER
    for idx, size in sizes:
        S[idx] = at
        at += size
    o = int(S[L.O_TAB])
    S[o : o + tab.size] = tab.ravel()
    S[L.KIND], S[L.NV], S[L.M], S[L.NQ] = model.kind, nv, m, nq
    S[L.TAU], S[L.KAPPA], S[L.PAR] = s.tau, s.kappa, model.par
    S[L.NROWS], S[L.ROWW], S[L.SH], S[L.DH] = tab.shape[0], tab.shape[1], model.x_history, model.j_history
    S[L.LAST] = s.steps
    S[L.LAMBDA] = s.damping
    S[L.LIMIT2] = s.divergence_limit**2
    thr = s.singular_threshold
    S[L.THR] = thr
    S[L.SCREEN] = (1.0 / thr) ** 2 if thr > 0 and s.on_singular != "continue" else math.inf
    S[L.POLICY] = _POLICIES[s.on_singular]
    if s.velocity_limit is not None:
        if len(s.velocity_limit) != nv:
            raise ConfigError(f"velocity_limit must have nv = {nv} values, got {len(s.velocity_limit)}")
        S[L.HASV] = 1.0
        o = int(S[L.O_VLIM])
        S[o : o + nv] = s.velocity_limit
    S[L.HASZ] = float(s.nullspace)
    S[L.EPSIN] = float(s.eps_given)
    S[L.NEEDJDOT] = float(model.needs_jdot)
    S[L.INTEG] = float(s.integrate)
    S[L.SECOND] = float(s.second_order)
    S[L.RESEVERY], S[L.RESLIMIT] = s.residual_every, s.residual_limit
    S[L.REEVERY], S[L.RELIMIT], S[L.REXX] = s.reanchor_every, s.reanchor_limit, math.inf
    layout.write_header(S)
    return S


def view(S: np.ndarray, at: int, size: int) -> np.ndarray:
    """The region at header offset index ``at`` (e.g. ``L.O_V``: θ̇_k, ``L.O_DQ``: τθ̇_k, ``L.O_Q``)."""
    o = int(S[at])
    return S[o : o + size]


def buffer(S: np.ndarray) -> np.ndarray:
    """The block buffer inside S, as a (block, width) view."""
    width = int(S[L.B_W])
    o = int(S[L.O_BUF])
    return S[o:].reshape(-1, width)


def start(S: np.ndarray, X0: np.ndarray, J0: np.ndarray) -> None:
    """Begin a run (or a :meth:`reset`) at X_0, J_0: history cleared, counters at 0."""
    nv, m = int(S[L.NV]), int(S[L.M])
    S[L.KM] = 0.0
    S[L.STEP] = 0.0
    S[L.ROW] = 0.0
    S[L.DAMPING] = 0.0
    S[L.REANCHORED] = 0.0
    sig = float(np.linalg.svd(np.asarray(J0, dtype=float), compute_uv=False)[-1]) if S[L.REEVERY] else 0.0
    S[L.REXX] = S[L.RELIMIT] ** 2 * m / sig**2 if sig > 0 else math.inf
    o = int(S[L.O_X])
    S[o : o + nv * m] = np.asarray(X0, dtype=float).ravel()
    o = int(S[L.O_J])
    for s in range(int(S[L.DH])):
        S[o + s * m * nv : o + (s + 1) * m * nv] = np.asarray(J0, dtype=float).ravel()


def estimate(S: np.ndarray) -> np.ndarray:
    """A copy of the model's current X (for direct solvers: the last command's X)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    kind = int(S[L.KIND])
    if kind in (L.PINV, L.DLS) or S[L.DAMPING]:
        return view(S, L.O_XC, nv * m).reshape(nv, m).copy()
    slot = int(S[L.KM]) % int(S[L.SH])
    o = int(S[L.O_X]) + slot * nv * m
    return S[o : o + nv * m].reshape(nv, m).copy()


# -- the compiled part -------------------------------------------------------------------------------------


@inner
def _estimate(S: np.ndarray) -> int:
    """Offset of X_k: the model's newest slot, or the command slot filled by pinv/DLS/the fallback."""
    kind = int(S[L.KIND])
    if S[L.DAMPING] != 0.0 or kind == L.PINV or kind == L.DLS:
        oX = int(S[L.O_XC])
        if S[L.DAMPING] != 0.0:
            dls_into(S, S[L.LAMBDA], oX)
        elif kind == L.PINV:
            pinv_into(S, oX)
        else:
            dls_into(S, S[L.PAR], oX)
        return oX
    return current_x_at(S)


@inner
def _row_at(S: np.ndarray) -> int:
    """Offset of this step's buffer row."""
    return int(S[L.O_BUF]) + int(S[L.ROW]) * int(S[L.B_W])


@inner
def _begin(S: np.ndarray, oX: int, ob: int) -> None:
    """The Euler command: u = ṙ_d + κε (scratch vector 5) and θ̇⁰ = X u (S's "v" region)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    kappa = S[L.KAPPA]
    be, bv = ob + int(S[L.B_E]), ob + int(S[L.B_V])
    ou = vec_at(S, 5)
    if kappa != 0.0:
        for i in range(m):
            S[ou + i] = S[bv + i] + S[be + i] * kappa
    else:
        for i in range(m):
            S[ou + i] = S[bv + i]
    mul(S, oX, S, ou, S, int(S[L.O_V]), nv, m, 1)


@inner
def _corrected(S: np.ndarray, oX: int, Jdot6: np.ndarray) -> None:
    """The second-order command θ̇ = X (u − ½τ J̇(θ, θ̇⁰) θ̇⁰) from θ̇⁰ in "v" (``docs/theory.md#second-order-update``)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    ov, ou, ow = int(S[L.O_V]), vec_at(S, 5), vec_at(S, 2)
    half = 0.5 * S[L.TAU]
    for i in range(m):
        acc = 0.0
        for j in range(nv):
            acc += Jdot6[i, j] * S[ov + j]
        S[ow + i] = S[ou + i] - half * acc
    mul(S, oX, S, ow, S, ov, nv, m, 1)


@inner
def _finish(S: np.ndarray, oX: int) -> None:
    """Add (I − XJ) z to θ̇, then scale it uniformly under the velocity limits; scale and ‖(I − XJ) z‖ to the header."""
    nv, m = int(S[L.NV]), int(S[L.M])
    ov = int(S[L.O_V])
    null = 0.0
    if S[L.HASZ] != 0.0:
        oz = int(S[L.O_Z])
        oJ = int(S[L.O_JK])
        oJz = vec_at(S, 3)
        for i in range(m):
            acc = 0.0
            for j in range(nv):
                acc += S[oJ + i * nv + j] * S[oz + j]
            S[oJz + i] = acc
        oXJz = vec_at(S, 4)
        mul(S, oX, S, oJz, S, oXJz, nv, m, 1)
        acc = 0.0
        for i in range(nv):
            qn = S[oz + i] - S[oXJz + i]
            S[ov + i] = S[ov + i] + qn
            acc += qn * qn
        null = math.sqrt(acc)
    scale = 1.0
    if S[L.HASV] != 0.0:
        ol = int(S[L.O_VLIM])
        ratio = 0.0
        for i in range(nv):
            ratio = max(ratio, abs(S[ov + i]) / S[ol + i])
        if ratio > 1.0:
            scale = 1.0 / ratio
            for i in range(nv):
                S[ov + i] = S[ov + i] * scale
            null *= scale
    S[L.SC] = scale
    S[L.NU] = null


@inner
def sigma_min(S: np.ndarray) -> float:
    """σ_min(J_k) by the Jacobi SVD (scratch nm 10, mm 4, vec 1)."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oB = nm_at(S, 10)
    copy(S, int(S[L.O_JK]), oB, m * nv)
    return sigma_range(S, oB, mm_at(S, 4), vec_at(S, 1), m, nv)[0]


@inner
def _residual_lost(S: np.ndarray) -> bool:
    """‖J_k X_k − I‖_F > the residual limit (the value to S[RES])."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oJ, oX = int(S[L.O_JK]), int(S[L.OXCUR])
    acc = 0.0
    for i in range(m):
        for j in range(m):
            r = 0.0
            for p in range(nv):
                r += S[oJ + i * nv + p] * S[oX + p * m + j]
            if i == j:
                r -= 1.0
            acc += r * r
    res = math.sqrt(acc)
    S[L.RES] = res
    return not res <= S[L.RESLIMIT]


@inner
def _drift_check(S: np.ndarray, k: int, xx: float) -> None:
    """Re-anchor on J_k⁺ when σ_min(J_k)‖X_{k+1}‖_F/√m exceeds the limit (see TickSettings)."""
    every = int(S[L.REEVERY])
    if every == 0 or not (xx > S[L.REXX] or k % every == every - 1):
        return
    nv, m = int(S[L.NV]), int(S[L.M])
    sig = sigma_min(S)
    oX = current_x_at(S)
    x2 = 0.0
    for r in range(nv * m):
        x2 += S[oX + r] * S[oX + r]
    limit = S[L.RELIMIT]
    sig2 = sig * sig
    S[L.REXX] = limit**2 * m / sig2 if sig2 > 0 else math.inf
    if math.sqrt(sig2 * x2 / m) > limit:
        reanchor(S)
        S[L.REANCHORED] = 1.0


@inner
def _record(S: np.ndarray, q: np.ndarray, J6: np.ndarray) -> int:
    """Buffer row, then the model's update (or NEED_JDOT) and the kernel's integrate (J6: any (≥m)×n array)."""
    nv, m, nq = int(S[L.NV]), int(S[L.M]), int(S[L.NQ])
    ob = _row_at(S)
    oX, ov, oJ = int(S[L.OXCUR]), int(S[L.O_V]), int(S[L.O_JK])
    damping = S[L.DAMPING] != 0.0
    o = ob + int(S[L.B_Q])
    for i in range(nq):
        S[o + i] = q[i]
    copy(S, ov, ob + int(S[L.B_QD]), nv)
    copy(S, oJ, ob + int(S[L.B_J]), m * nv)
    copy(S, oX, ob + int(S[L.B_X]), nv * m)
    S[ob + int(S[L.B_SC])] = S[L.SC]
    S[ob + int(S[L.B_NU])] = S[L.NU]
    S[ob + int(S[L.B_DA])] = 1.0 if damping else 0.0
    k = int(S[L.STEP])
    S[L.ROW] += 1.0
    S[L.STEP] = k + 1
    if k >= int(S[L.LAST]):
        return L.LAST_STEP
    tau = S[L.TAU]
    od = int(S[L.O_DQ])
    for i in range(nv):
        S[od + i] = S[ov + i] * tau
    if not damping:
        if S[L.NEEDJDOT] != 0.0:
            return L.NEED_JDOT
        update(S, J6)  # a model without J̇ does not read it
        _drift_check(S, k, S[L.XX])
    if S[L.INTEG] != 0.0:
        for i in range(nv):
            q[i] = q[i] + S[od + i]
    return L.OK


@inner
def _screen(S: np.ndarray, q: np.ndarray, J6: np.ndarray) -> int:
    """The divergence screen, the singularity pre-screen and the damped fallback, then :func:`_record`."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oX, ov = int(S[L.OXCUR]), int(S[L.O_V])
    xx = 0.0
    for r in range(nv * m):
        xx += S[oX + r] * S[oX + r]
    qq = 0.0
    for i in range(nv):
        qq += S[ov + i] * S[ov + i]
    S[L.XX] = xx
    S[L.QQ] = qq
    if not (xx < S[L.LIMIT2] and qq < S[L.LIMIT2]):
        return L.DIVERGED
    damping = S[L.DAMPING] != 0.0
    if xx > S[L.SCREEN] or damping:  # ‖X‖_F ≥ 1/σ_min: σ_min is computed only here
        sig = sigma_min(S)
        S[L.SIG] = sig
        thr = S[L.THR]
        if sig < thr:
            if int(S[L.POLICY]) == L.POLICY_STOP:
                return L.SINGULAR
            if not damping:  # the damped command, with the null-space term and the limits
                S[L.DAMPING] = 1.0
                oX = _estimate(S)
                S[L.OXCUR] = oX
                _begin(S, oX, _row_at(S))
                if S[L.SECOND] != 0.0:
                    S[L.PHASE] = 2.0
                    return L.NEED_CORRECTION
                _finish(S, oX)
        elif damping and sig > 2.0 * thr:  # hysteresis: leave well clear of the region
            S[L.DAMPING] = 0.0
            reanchor(S)
        elif S[L.RESEVERY] != 0.0 and not damping and _residual_lost(S):
            return L.LOST
    elif S[L.RESEVERY] != 0.0 and int(S[L.STEP]) % int(S[L.RESEVERY]) == 0 and _residual_lost(S):
        return L.LOST
    return _record(S, q, J6)


@njit
def tick(S: np.ndarray, J6: np.ndarray, fe: np.ndarray, q: np.ndarray) -> int:
    """One step at θ_k = q with Pinocchio's J6 (6×nv, rows 0…m−1 are the task's); see the module docstring."""
    nv, m = int(S[L.NV]), int(S[L.M])
    oJ = int(S[L.O_JK])
    for i in range(m):
        for j in range(nv):
            S[oJ + i * nv + j] = J6[i, j]
    S[L.REANCHORED] = 0.0
    ob = _row_at(S)
    bf, be, br = ob + int(S[L.B_F]), ob + int(S[L.B_E]), ob + int(S[L.B_R])
    if S[L.EPSIN] != 0.0:  # pose: f = [p, log3(R)], ε = [p_d − p, log3(exp3(r_d) exp3(f)ᵀ)] as Robot.task_error
        for i in range(6):
            S[bf + i] = fe[i]
        for i in range(3):
            S[be + i] = S[br + i] - fe[i]
        oRd, oR, oE = mm_at(S, 5), mm_at(S, 6), mm_at(S, 7)
        exp3(S, br + 3, S, oRd)
        exp3(fe, 3, S, oR)
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for p in range(3):
                    acc += S[oRd + 3 * i + p] * S[oR + 3 * j + p]
                S[oE + 3 * i + j] = acc
        log3(S, oE, S, be + 3)
    else:
        for i in range(m):
            S[bf + i] = fe[i]
            S[be + i] = S[br + i] - fe[i]
    oX = _estimate(S)
    S[L.OXCUR] = oX
    _begin(S, oX, ob)
    if S[L.SECOND] != 0.0:
        S[L.PHASE] = 1.0
        return L.NEED_CORRECTION
    _finish(S, oX)
    return _screen(S, q, J6)


@njit
def tick_at(S: np.ndarray, J6: np.ndarray, fe: np.ndarray, q: np.ndarray, r_d: np.ndarray, v: np.ndarray) -> int:
    """:func:`tick` with this step's r_d and feed-forward v passed in (a controller's live target)."""
    m = int(S[L.M])
    ob = _row_at(S)
    br, bv = ob + int(S[L.B_R]), ob + int(S[L.B_V])
    for i in range(m):
        S[br + i] = r_d[i]
        S[bv + i] = v[i]
    return tick(S, J6, fe, q)


@njit
def correct(S: np.ndarray, Jdot6: np.ndarray, q: np.ndarray) -> int:
    """The second-order correction after NEED_CORRECTION, J̇6 = Pinocchio's J̇(θ_k, θ̇⁰) with θ̇⁰ in "v"."""
    oX = int(S[L.OXCUR])
    _corrected(S, oX, Jdot6)
    _finish(S, oX)
    if S[L.PHASE] == 1.0:
        return _screen(S, q, Jdot6)
    return _record(S, q, Jdot6)  # the damped command: the screens were passed


@njit
def advance(S: np.ndarray, Jdot6: np.ndarray, q: np.ndarray) -> None:
    """The update of a J̇-known model after :func:`tick` returned NEED_JDOT (J̇6: Pinocchio's 6×nv)."""
    update(S, Jdot6)
    _drift_check(S, int(S[L.STEP]) - 1, S[L.XX])
    if S[L.INTEG] != 0.0:
        od = int(S[L.O_DQ])
        for i in range(int(S[L.NV])):
            q[i] = q[i] + S[od + i]
