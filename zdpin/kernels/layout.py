"""The packed state of a compiled tick: one float64 vector, its header and its regions.

A numba call costs about 0.16 µs with one argument and 40 ns more per extra argument, so the
whole persistent state of a tick (settings, counters, the model's coefficient table, the X and
J histories, the command, scratch space) lives in one flat ``float64`` vector ``S``. Its first
:data:`HEADER` entries hold scalars and the offsets of the regions after them; the kernels read
them by the index constants below (numba folds module-level integers into the machine code).

The block buffer (B × width, the last region of S) holds one row per step: q, θ̇, f, ε, J, X, scale, the
null-space norm, the damped flag, r_d and ṙ_d (the last two written once per block).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# -- header: scalars -------------------------------------------------------------------------------
KIND, NV, M, NQ, TAU, KAPPA, PAR, NROWS, SH, DH, ROWW = range(11)
KM, STEP, LAST, ROW, DAMPING, LAMBDA, LIMIT2, SCREEN, THR, POLICY = range(11, 21)
HASV, EPSIN, NEEDJDOT, INTEG, XX, QQ, SIG, HASZ, SECOND, PHASE, OXCUR = range(21, 32)
SC, NU = 44, 45  # the step's velocity scale and null-space norm
# the controller's policies: residual check every RESEVERY ticks, drift re-anchoring every REEVERY
RESEVERY, RESLIMIT, RES, REEVERY, RELIMIT, REXX, REANCHORED = range(64, 71)
# -- header: offsets of the regions in S ----------------------------------------------------------------
O_TAB, O_X, O_J, O_XC, O_VLIM, O_V, O_DQ, O_Q, O_JK, O_SCR, O_Z, O_BUF = range(32, 44)
# -- header: column offsets in the block buffer ----------------------------------------------------------
B_Q, B_QD, B_F, B_E, B_J, B_X, B_SC, B_NU, B_DA, B_R, B_V, B_W = range(48, 60)
HEADER = 80

# model kinds
ZEAD, GD, ZDMP, CTZD, PINV, DLS = range(6)
# singularity policies
POLICY_DAMP, POLICY_CONTINUE, POLICY_STOP = range(3)
# tick return codes
OK, NEED_JDOT, LAST_STEP, DIVERGED, SINGULAR, NEED_CORRECTION, LOST = range(7)

#: Scratch space in S, in units of (n·m, m·m, n, m) blocks: see :func:`scratch_size`.
SCRATCH_NM, SCRATCH_MM, SCRATCH_VEC = 12, 8, 8


def scratch_size(nv: int, m: int) -> int:
    """Floats of scratch the kernels carve into n×m, m×m and vector views."""
    return SCRATCH_NM * nv * m + SCRATCH_MM * m * m + SCRATCH_VEC * max(nv, m) + nv * nv


@dataclass(frozen=True)
class BufferLayout:
    """Column offsets of the block buffer's fields, and its width."""

    nq: int
    nv: int
    m: int

    @property
    def columns(self) -> dict[str, tuple[int, int]]:
        """Field name → (first column, number of columns), in buffer order."""
        sizes = {
            "q": self.nq,
            "qdot": self.nv,
            "f": self.m,
            "eps": self.m,
            "J": self.m * self.nv,
            "X": self.nv * self.m,
            "scale": 1,
            "nullspace_norm": 1,
            "damped": 1,
            "r_d": self.m,
            "rdot_d": self.m,
        }
        out: dict[str, tuple[int, int]] = {}
        at = 0
        for name, size in sizes.items():
            out[name] = (at, size)
            at += size
        return out

    @property
    def width(self) -> int:
        """Columns of one buffer row."""
        first, size = self.columns["rdot_d"]
        return first + size

    def write_header(self, S: np.ndarray) -> None:
        """Store the column offsets in the header of S."""
        cols = self.columns
        for idx, name in zip(
            (B_Q, B_QD, B_F, B_E, B_J, B_X, B_SC, B_NU, B_DA, B_R, B_V),
            ("q", "qdot", "f", "eps", "J", "X", "scale", "nullspace_norm", "damped", "r_d", "rdot_d"),
            strict=True,
        ):
            S[idx] = cols[name][0]
        S[B_W] = self.width

    def view(self, buf: np.ndarray, name: str, n: int) -> np.ndarray:
        """The first n rows of one field (J as (n, m, nv), X as (n, nv, m), scalars as (n,))."""
        first, size = self.columns[name]
        block = buf[:n, first : first + size]
        if name == "J":
            return block.reshape(n, self.m, self.nv)
        if name == "X":
            return block.reshape(n, self.nv, self.m)
        if size == 1:
            return block[:, 0]
        return block
