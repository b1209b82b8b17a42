"""The frame Jacobian of a revolute/prismatic chain and its time variation inside the kernels.

For a chain whose joints all integrate as q + v (:func:`~zdpin.kernels.engine.additive_chain`), the
tick's Pinocchio calls ``computeFrameJacobian(model, data, q, frame, LOCAL_WORLD_ALIGNED)`` and
(for the J̇-known models and the second-order update) ``getFrameJacobianTimeVariation`` are done
here instead, so that a whole block of ticks runs in one compiled call (:func:`run_block`, used by
:meth:`~zdpin.kernels.CompiledTick.run_ticks` for position tasks without a null-space objective).

The Jacobian's arithmetic follows Pinocchio's, operation by operation: per joint of the frame's
support, ``liMi = jointPlacement · M(q)`` (an axis-aligned joint's rotation from cos and sin alone,
an unaligned axis by Pinocchio's ``toRotationMatrix``), ``oMi = oMparent · liMi`` (``R₁R₂``,
``R₁p₂ + p₁``), then the frame ``oMf = oMi · placement`` and each joint's column in the frame's
origin (ω = R a, v = (p − p_f) × ω; a prismatic joint v = R a, ω = 0). The rotation products sum
in the order Eigen's vectorised product does (rows 0 and 1 left to right, row 2 the last two
first). Measured against pin 4.1 here: bit for bit on the Panda, UR3/5/10, z1, TALOS's arm and the
planar arms; within a few units in the last place on the xArm7 and SO-101 (Pinocchio's liMi of a
joint there rounds otherwise). J̇ (:func:`frame_jacobian_dot`) is the time derivative of those
columns, to rounding (Pinocchio computes it by another recursion); the tests hold both to 1e-14.

This module imports nothing beyond numpy and numba (the wheel's build hook compiles the kernels
with those alone). The chain is packed into one float64 vector (:func:`pack`): a header, then per
support joint its parent's position in the support (−1: the world), its kind, its velocity index,
its placement (R row-major, p) and its axis; then the frame's placement; then room for each joint's oMi.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from zdpin.errors import ConfigError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)
from zdpin.kernels._jit import inner, njit
from zdpin.kernels.tick import advance, correct, tick

#: Joint kinds: revolute about x, y, z, about another axis; prismatic along x, y, z, another axis.
RX, RY, RZ, RU, PX, PY, PZ, PU = range(8)
_KINDS = {
    "JointModelRX": RX,
    "JointModelRY": RY,
    "JointModelRZ": RZ,
    "JointModelRevoluteUnaligned": RU,
    "JointModelPX": PX,
    "JointModelPY": PY,
    "JointModelPZ": PZ,
    "JointModelPrismaticUnaligned": PU,
}
#: Header: number of support joints, nv; then per joint :data:`_JOINT` floats.
_HEAD = 2
_JOINT = 18  # parent, kind, v index, R (9), p (3), axis (3)
_SE3 = 12  # R (9), p (3)


def pack(model: Any, frame_id: int) -> np.ndarray:
    """The chain from the world to frame ``frame_id`` of the Pinocchio ``model``, as :func:`frame_jacobian` reads it.

    Raises:
        ConfigError: A joint of the frame's support that is not revolute or prismatic about one axis,
            or whose q and v indices differ (other joints in the model).
    """
    parent = int(model.frames[frame_id].parentJoint)
    support = [int(j) for j in model.supports[parent] if int(j) > 0]
    at = {j: s for s, j in enumerate(support)}
    n = len(support)
    C = np.zeros(_HEAD + n * _JOINT + _SE3 + n * _SE3)
    C[0], C[1] = n, model.nv
    for s, j in enumerate(support):
        joint = model.joints[j]
        kind = _KINDS.get(joint.shortname())
        if kind is None:
            raise ConfigError(
                f"joint {model.names[j]!r} is a {joint.shortname()}: the kernel's chain takes only "
                f"revolute and prismatic joints about one axis"
            )
        if joint.idx_q != joint.idx_v:  # a joint of more coordinates (continuous, ...) comes before it
            raise ConfigError(
                f"joint {model.names[j]!r} has q index {joint.idx_q} and v index {joint.idx_v}: the kernel's "
                f"chain needs a model whose joints are all revolute or prismatic about one axis"
            )
        data = joint.createData()
        joint.calc(data, np.zeros(joint.nq))  # a revolute or prismatic joint's axis at q = 0
        motion = np.asarray(data.S).ravel()  # (linear, angular) of the joint's one axis
        axis = motion[3:] if kind <= RU else motion[:3]
        placement = model.jointPlacements[j]
        o = _HEAD + s * _JOINT
        C[o] = at.get(int(model.parents[j]), -1)
        C[o + 1] = kind
        C[o + 2] = joint.idx_v
        C[o + 3 : o + 12] = np.asarray(placement.rotation).ravel()
        C[o + 12 : o + 15] = placement.translation
        C[o + 15 : o + 18] = axis
    o = _HEAD + n * _JOINT
    frame = model.frames[frame_id].placement
    C[o : o + 9] = np.asarray(frame.rotation).ravel()
    C[o + 9 : o + 12] = frame.translation
    return C


@inner
def _rot_entry(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, row: int) -> float:
    """(R₁R₂)ᵢⱼ from row i of R₁ and column j of R₂, summed in the order of Pinocchio's Eigen product.

    Rows 0 and 1 as (a₀b₀ + a₁b₁) + a₂b₂ (its vectorised rows), row 2 as a₀b₀ + (a₁b₁ + a₂b₂).
    """
    if row < 2:
        return (a0 * b0 + a1 * b1) + a2 * b2
    return a0 * b0 + (a1 * b1 + a2 * b2)


@inner
def _se3_mul(A: np.ndarray, a: int, B: np.ndarray, b: int, out: np.ndarray, o: int) -> None:
    """out[o:o+12] = (R_a R_b, R_a p_b + p_a) for SE3s stored (R row-major, p) at A[a:], B[b:]."""
    for i in range(3):
        r0, r1, r2 = A[a + 3 * i], A[a + 3 * i + 1], A[a + 3 * i + 2]
        for j in range(3):
            out[o + 3 * i + j] = _rot_entry(r0, r1, r2, B[b + j], B[b + 3 + j], B[b + 6 + j], i)
    for i in range(3):
        r0, r1, r2 = A[a + 3 * i], A[a + 3 * i + 1], A[a + 3 * i + 2]
        out[o + 9 + i] = (r0 * B[b + 9] + r1 * B[b + 10] + r2 * B[b + 11]) + A[a + 9 + i]


@inner
def _local(C: np.ndarray, oj: int, x: float, out: np.ndarray, o: int) -> None:
    """The joint's liMi = placement · M(x) (the joint packed at C[oj:]), into out[o:o+12]."""
    kind = int(C[oj + 1])
    P = oj + 3  # the placement's R, then p
    if kind >= PX:  # M = (I, x a): R = R_p, p = R_p (x a) + p_p
        ax, ay, az = C[oj + 15] * x, C[oj + 16] * x, C[oj + 17] * x
        for i in range(9):
            out[o + i] = C[P + i]
        for i in range(3):
            out[o + 9 + i] = (C[P + 3 * i] * ax + C[P + 3 * i + 1] * ay + C[P + 3 * i + 2] * az) + C[P + 9 + i]
        return
    s, c = math.sin(x), math.cos(x)
    # R_p · R(x): for an axis-aligned joint only two columns change
    if kind == RX:
        for i in range(3):
            r0, r1, r2 = C[P + 3 * i], C[P + 3 * i + 1], C[P + 3 * i + 2]
            out[o + 3 * i], out[o + 3 * i + 1], out[o + 3 * i + 2] = r0, r1 * c + r2 * s, r2 * c - r1 * s
    elif kind == RY:
        for i in range(3):
            r0, r1, r2 = C[P + 3 * i], C[P + 3 * i + 1], C[P + 3 * i + 2]
            out[o + 3 * i], out[o + 3 * i + 1], out[o + 3 * i + 2] = r0 * c - r2 * s, r1, r0 * s + r2 * c
    elif kind == RZ:
        for i in range(3):
            r0, r1, r2 = C[P + 3 * i], C[P + 3 * i + 1], C[P + 3 * i + 2]
            out[o + 3 * i], out[o + 3 * i + 1], out[o + 3 * i + 2] = r0 * c + r1 * s, r1 * c - r0 * s, r2
    else:  # Pinocchio's toRotationMatrix(axis, cos, sin), then R_p times it
        a0, a1, a2 = C[oj + 15], C[oj + 16], C[oj + 17]
        c1 = 1.0 - c
        t01, t02, t12 = c1 * a0 * a1, c1 * a0 * a2, c1 * a1 * a2
        s0, s1, s2 = s * a0, s * a1, s * a2
        m00, m11, m22 = c1 * a0 * a0 + c, c1 * a1 * a1 + c, c1 * a2 * a2 + c
        m01, m10, m02, m20, m12, m21 = t01 - s2, t01 + s2, t02 + s1, t02 - s1, t12 - s0, t12 + s0
        for i in range(3):
            r0, r1, r2 = C[P + 3 * i], C[P + 3 * i + 1], C[P + 3 * i + 2]
            out[o + 3 * i] = r0 * m00 + r1 * m10 + r2 * m20
            out[o + 3 * i + 1] = r0 * m01 + r1 * m11 + r2 * m21
            out[o + 3 * i + 2] = r0 * m02 + r1 * m12 + r2 * m22
    for i in range(3):
        out[o + 9 + i] = C[P + 9 + i]


@njit
def frame_jacobian(C: np.ndarray, q: np.ndarray, J6: np.ndarray, fe: np.ndarray) -> None:
    """J6 (6 × nv) = the frame's Jacobian in LOCAL_WORLD_ALIGNED (linear rows first), fe[0:3] = its position.

    ``C`` is :func:`pack`'s vector (its tail is overwritten: the joints' oMi).
    """
    n, nv = int(C[0]), int(C[1])
    of = _HEAD + n * _JOINT  # the frame's placement
    ow = of + _SE3  # oMi of support joint s at ow + s * 12
    for r in range(6):
        for j in range(nv):
            J6[r, j] = 0.0
    for s in range(n):
        oj = _HEAD + s * _JOINT
        om = ow + s * _SE3
        parent = int(C[oj])
        x = q[int(C[oj + 2])]
        if parent < 0:
            _local(C, oj, x, C, om)
        else:
            _local(C, oj, x, fe, 0)  # liMi in fe (12 floats), then oMparent · liMi
            _se3_mul(C, ow + parent * _SE3, fe, 0, C, om)
    last = ow + (n - 1) * _SE3
    if n > 0:
        _se3_mul(C, last, C, of, fe, 0)  # oMf into fe[0:12]
    else:
        for i in range(12):
            fe[i] = C[of + i]
    pf0, pf1, pf2 = fe[9], fe[10], fe[11]
    for s in range(n):
        oj = _HEAD + s * _JOINT
        om = ow + s * _SE3
        kind = int(C[oj + 1])
        col = int(C[oj + 2])
        a0, a1, a2 = C[oj + 15], C[oj + 16], C[oj + 17]
        axis = kind % 4  # x, y, z or another axis: ω (v of a prismatic joint) is R's column or R a
        if axis < 3:
            d0, d1, d2 = C[om + axis], C[om + 3 + axis], C[om + 6 + axis]
        else:
            d0 = C[om] * a0 + C[om + 1] * a1 + C[om + 2] * a2
            d1 = C[om + 3] * a0 + C[om + 4] * a1 + C[om + 5] * a2
            d2 = C[om + 6] * a0 + C[om + 7] * a1 + C[om + 8] * a2
        if kind >= PX:  # a prismatic column: v = R a, ω = 0
            J6[0, col], J6[1, col], J6[2, col] = d0, d1, d2
            continue
        r0, r1, r2 = C[om + 9] - pf0, C[om + 10] - pf1, C[om + 11] - pf2
        J6[0, col] = r1 * d2 - r2 * d1  # LOCAL_WORLD_ALIGNED: (p − p_f) × ω
        J6[1, col] = r2 * d0 - r0 * d2
        J6[2, col] = r0 * d1 - r1 * d0
        J6[3, col], J6[4, col], J6[5, col] = d0, d1, d2
    fe[0], fe[1], fe[2] = pf0, pf1, pf2


@inner
def _axis(C: np.ndarray, oj: int, col: int, J6: np.ndarray) -> tuple[float, float, float]:
    """A support joint's axis in the world, from :func:`frame_jacobian`'s J6 (ω, or v of a prismatic column)."""
    r = 0 if int(C[oj + 1]) >= PX else 3
    return J6[r, col], J6[r + 1, col], J6[r + 2, col]


@inner
def _velocity(
    C: np.ndarray, v: np.ndarray, J6: np.ndarray, upto: int, x: float, y: float, z: float
) -> tuple[float, float, float]:
    """The velocity of the point (x, y, z) carried by the link after the first ``upto`` support joints.

    Σ over those joints of ω_t × (point − p_t) q̇_t (revolute) or a_t q̇_t (prismatic).
    """
    ow = _HEAD + int(C[0]) * _JOINT + _SE3
    vx = vy = vz = 0.0
    for t in range(upto):
        oj = _HEAD + t * _JOINT
        col = int(C[oj + 2])
        a0, a1, a2 = _axis(C, oj, col, J6)
        qd = v[col]
        if int(C[oj + 1]) >= PX:
            vx, vy, vz = vx + a0 * qd, vy + a1 * qd, vz + a2 * qd
            continue
        om = ow + t * _SE3
        d0, d1, d2 = x - C[om + 9], y - C[om + 10], z - C[om + 11]
        vx += (a1 * d2 - a2 * d1) * qd
        vy += (a2 * d0 - a0 * d2) * qd
        vz += (a0 * d1 - a1 * d0) * qd
    return vx, vy, vz


@njit
def frame_jacobian_dot(C: np.ndarray, v: np.ndarray, J6: np.ndarray, fe: np.ndarray, Jd6: np.ndarray) -> None:
    """Jd6 (6 × nv) = dJ/dt of the frame's LOCAL_WORLD_ALIGNED Jacobian at joint velocity v.

    Reads what :func:`frame_jacobian` left at this configuration (J6, the frame's position in fe,
    the joints' oMi in C). Per column: ω̇ = Ω × ω, with Ω the angular velocity of the joint's link,
    and the linear row d/dt[(p − p_f) × ω] = (ṗ − ṗ_f) × ω + (p − p_f) × ω̇ (a prismatic column: Ω × a).
    """
    n, nv = int(C[0]), int(C[1])
    ow = _HEAD + n * _JOINT + _SE3
    for r in range(6):
        for j in range(nv):
            Jd6[r, j] = 0.0
    pf0, pf1, pf2 = fe[0], fe[1], fe[2]
    vf0, vf1, vf2 = _velocity(C, v, J6, n, pf0, pf1, pf2)
    o0 = o1 = o2 = 0.0  # Ω of the link before joint s
    for s in range(n):
        oj = _HEAD + s * _JOINT
        col = int(C[oj + 2])
        a0, a1, a2 = _axis(C, oj, col, J6)
        e0, e1, e2 = o1 * a2 - o2 * a1, o2 * a0 - o0 * a2, o0 * a1 - o1 * a0  # Ω × a
        if int(C[oj + 1]) >= PX:
            Jd6[0, col], Jd6[1, col], Jd6[2, col] = e0, e1, e2
            continue
        om = ow + s * _SE3
        p0, p1, p2 = C[om + 9], C[om + 10], C[om + 11]
        u0, u1, u2 = _velocity(C, v, J6, s, p0, p1, p2)
        u0, u1, u2 = u0 - vf0, u1 - vf1, u2 - vf2
        r0, r1, r2 = p0 - pf0, p1 - pf1, p2 - pf2
        Jd6[0, col] = (u1 * a2 - u2 * a1) + (r1 * e2 - r2 * e1)
        Jd6[1, col] = (u2 * a0 - u0 * a2) + (r2 * e0 - r0 * e2)
        Jd6[2, col] = (u0 * a1 - u1 * a0) + (r0 * e1 - r1 * e0)
        Jd6[3, col], Jd6[4, col], Jd6[5, col] = e0, e1, e2
        qd = v[col]
        o0, o1, o2 = o0 + a0 * qd, o1 + a1 * qd, o2 + a2 * qd


@njit
def run_block(
    S: np.ndarray, C: np.ndarray, q: np.ndarray, i: int, count: int, J6: np.ndarray, fe: np.ndarray, Jd6: np.ndarray
) -> tuple[int, int]:
    """Ticks i … count − 1 with the chain's Jacobian (and J̇), q stepped in the tick (``S[INTEG]`` set).

    The J̇ hand-offs (the second-order correction, the J̇-known models' update) are done here with
    :func:`frame_jacobian_dot`, as the caller's loop does them with Pinocchio's. Stops at the first
    tick whose code is not OK, that changed the damping flag or that re-anchored: returns (its
    index, its code); else (count, OK). ``fe`` holds 12 floats (the frame's oMf), ``Jd6`` is 6 × nv.
    """
    damping = S[L.DAMPING]
    ov, nv = int(S[L.O_V]), int(S[L.NV])
    v = S[ov : ov + nv]  # θ̇⁰ for the correction, θ̇_k for the update (written by the tick)
    for k in range(i, count):
        frame_jacobian(C, q, J6, fe)
        code = tick(S, J6, fe, q)
        while code == L.NEED_CORRECTION:
            frame_jacobian_dot(C, v, J6, fe, Jd6)
            code = correct(S, Jd6, q)
        if code == L.NEED_JDOT:
            frame_jacobian_dot(C, v, J6, fe, Jd6)
            advance(S, Jd6, q)
            code = L.OK
        if code != L.OK or S[L.DAMPING] != damping or S[L.REANCHORED] != 0.0:
            return k, code
    return count, L.OK
