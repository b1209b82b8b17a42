"""SO(3) exponential and logarithm in the kernels, as Pinocchio's ``exp3`` and ``log3`` compute them.

They give the pose task's error ε = [p_d − p, log3(exp3(r_d) exp3(f)ᵀ)] inside the tick, from the
task value f = [p, log3(R)] that Pinocchio's ``log3`` gives (log3 of the frame's rotation is left
to Pinocchio: the Panda's tool frame sits within 1e-11 of a half turn, where the rotation vector
is only defined to ~1e-10 and every formula's branch choices show). The formulas follow
Pinocchio's (Rodrigues; the antisymmetric part scaled by θ/(2 sin θ), near π the diagonal
formula) and are held against ``pin.exp3``/``pin.log3`` by the tests.
"""

from __future__ import annotations

import math

import numpy as np

from zdpin.kernels._jit import inner

_EPS3 = np.finfo(np.float64).eps ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion precision<3>


@inner
def exp3(w: np.ndarray, ow: int, R: np.ndarray, oR: int) -> None:
    """R = exp([ω]×) for ω = w[ow : ow + 3] (Rodrigues), row-major at R[oR : oR + 9]."""
    x, y, z = w[ow], w[ow + 1], w[ow + 2]
    t2 = x * x + y * y + z * z
    t = math.sqrt(t2)
    if t < _EPS3:  # Taylor: sin t / t ≈ 1 − t²/6, (1 − cos t)/t² ≈ 1/2 − t²/24
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
        c = 1.0 - t2 / 2.0
    else:
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
        c = math.cos(t)
    R[oR + 0] = c + b * x * x
    R[oR + 1] = b * x * y - a * z
    R[oR + 2] = b * x * z + a * y
    R[oR + 3] = b * x * y + a * z
    R[oR + 4] = c + b * y * y
    R[oR + 5] = b * y * z - a * x
    R[oR + 6] = b * x * z - a * y
    R[oR + 7] = b * y * z + a * x
    R[oR + 8] = c + b * z * z


@inner
def log3(R: np.ndarray, oR: int, out: np.ndarray, oo: int) -> None:
    """The rotation vector ω of R (|ω| ≤ π), R row-major at R[oR : oR + 9], into out[oo : oo + 3]."""
    tr = R[oR + 0] + R[oR + 4] + R[oR + 8]
    if tr >= 3.0:
        theta = 0.0
    elif tr <= -1.0:
        theta = math.pi
    else:
        theta = math.acos((tr - 1.0) / 2.0)
    if theta >= math.pi - 1e-2:  # near π: from the diagonal, signs from the antisymmetric part
        cphi = math.cos(theta - math.pi)
        beta = theta * theta / (1.0 + cphi)
        d0 = (R[oR + 0] + cphi) * beta
        d1 = (R[oR + 4] + cphi) * beta
        d2 = (R[oR + 8] + cphi) * beta
        out[oo] = (1.0 if R[oR + 7] > R[oR + 5] else -1.0) * (math.sqrt(d0) if d0 > 0.0 else 0.0)
        out[oo + 1] = (1.0 if R[oR + 2] > R[oR + 6] else -1.0) * (math.sqrt(d1) if d1 > 0.0 else 0.0)
        out[oo + 2] = (1.0 if R[oR + 3] > R[oR + 1] else -1.0) * (math.sqrt(d2) if d2 > 0.0 else 0.0)
    else:
        s = (theta / math.sin(theta) if theta > _EPS3 else 1.0) / 2.0
        out[oo] = s * (R[oR + 7] - R[oR + 5])
        out[oo + 1] = s * (R[oR + 2] - R[oR + 6])
        out[oo + 2] = s * (R[oR + 3] - R[oR + 1])
