"""The pseudoinverse models as data for the kernels: :class:`KernelModel` and :func:`model_for`.

Every discrete ZD model of the library is one rule with coefficients (``docs/theory.md#zead``):
a ZeaD formula τẊ_k ≈ Σ_j c_j X_{k+1−j} (c_0 multiplies X_{k+1}) applied to the ZD design
τẊ_k = −X_k G_k X_k + h X_k gives

    X_{k+1} = (X_k (h I − G_k X_k) − Σ_{j≥1} c_j X_{k+1−j}) / c_0,   G_k = Σ_j g_j J_{k−j} + w τJ̇_k,

so that J̇ known (w = 1, g = [h]), J̇ by a backward difference (w = 0, g = h e_0 + difference)
and the Newton start (c = [1, −1], h = 1, g = [1]) are rows of one table. A model is a list of
rows: row r applies at step r, the last row from then on. Euler is c = [1, −1], the chapter's
Taylor rule c = [1, −3/2, 1, −1/2], and any other ZeaD formula is its coefficients.

``gd``, ``zd-mp-k/-u``, ``ctzd``, ``pinv`` and ``dls`` have kernels of their own (their
:attr:`KernelModel.kind`); ``zd-mp`` uses the rows for its D = τJ̇ (or a difference).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from zdpin.errors import ConfigError
from zdpin.kernels import layout as L  # noqa: N812 (the index constants read as L.NAME)


@dataclass(frozen=True)
class Row:
    """One step's coefficients of the ZeaD rule (see the module docstring).

    Attributes:
        h: Step size h of this step (the diagonal term X_k h).
        c: ZeaD coefficients, newest first (c_0 multiplies X_{k+1}); c_0 ≠ 0.
        g: Coefficients of J_k, J_{k−1}, … in G_k (h folded into g_0).
        w: Coefficient of τJ̇_k in G_k (1: J̇ known, 0: not used).
    """

    h: float
    c: tuple[float, ...]
    g: tuple[float, ...]
    w: float = 0.0


def _newton_row() -> Row:
    return Row(1.0, (1.0, -1.0), (1.0,))


@dataclass(frozen=True)
class KernelModel:
    """What the kernels need to know about a pseudoinverse model.

    Attributes:
        name: The solver's registry name (for messages).
        kind: One of the kinds in :mod:`zdpin.kernels.layout` (ZEAD, GD, ZDMP, CTZD, PINV, DLS).
        rows: The ZeaD rows (ZEAD, and the D rows of ZDMP); empty for the other kinds.
        h: Step size (GD, CTZD, ZDMP).
        par: substeps (CTZD), 1/0 for normalize (GD), λ (DLS); unused otherwise.
        needs_jdot: Whether the update uses J̇_k.
    """

    name: str
    kind: int
    rows: tuple[Row, ...] = field(default_factory=tuple)
    h: float = math.nan
    par: float = 0.0
    needs_jdot: bool = False

    @property
    def x_history(self) -> int:
        """X slots kept: X_k … X_{k−s+2} for the longest formula (at least 1)."""
        return max([len(r.c) - 1 for r in self.rows] + [1])

    @property
    def j_history(self) -> int:
        """J slots kept: J_k … J_{k−d+1} for the longest difference (at least 1)."""
        return max([len(r.g) for r in self.rows] + [1])

    @classmethod
    def zead(
        cls,
        name: str,
        c: Sequence[float],
        h: float,
        *,
        jdot: str = "known",
        difference: Sequence[float] = (),
        startup: Sequence[Row] = (),
    ) -> KernelModel:
        """A ZeaD model from its coefficients (newest first).

        Args:
            name: The model's name.
            c: ZeaD coefficients c_0, c_1, … (c_0 multiplies X_{k+1}).
            h: Step size h = τγ.
            jdot: ``"known"`` (τJ̇_k from Pinocchio) or ``"difference"`` (τJ̇_k ≈ Σ d_j J_{k−j}).
            difference: The backward-difference coefficients d_0, d_1, … for ``"difference"``.
            startup: Rows for the first steps (e.g. Newton or Euler steps until the history exists).

        Raises:
            ConfigError: c_0 = 0, an unknown ``jdot``, or a difference without coefficients.
        """
        if not c or c[0] == 0.0:
            raise ConfigError(f"the ZeaD coefficients must start with c_0 != 0, got {list(c)!r}")
        if jdot == "known":
            row = Row(h, tuple(c), (h,), 1.0)
        elif jdot == "difference":
            if not difference:
                raise ConfigError("jdot='difference' needs the difference coefficients")
            g = [float(d) for d in difference]
            g[0] += h
            row = Row(h, tuple(c), tuple(g))
        else:
            raise ConfigError(f"jdot must be 'known' or 'difference', got {jdot!r}")
        return cls(name, L.ZEAD, (*startup, row), h=h, needs_jdot=jdot == "known" or any(r.w for r in startup))

    def table(self) -> np.ndarray:
        """The rows as a (rows, 2 + s + d) array: [h, w, c_0 … c_{s−1}, g_0 … g_{d−1}] (zero-padded)."""
        s, d = self.x_history + 1, self.j_history
        tab = np.zeros((max(len(self.rows), 1), 2 + s + d))
        tab[0, 0] = self.h  # the models without rows (gd, ctzd) read h here
        for i, r in enumerate(self.rows):
            tab[i, 0], tab[i, 1] = r.h, r.w
            tab[i, 2 : 2 + len(r.c)] = r.c
            tab[i, 2 + s : 2 + s + len(r.g)] = r.g
        return tab


EULER = (1.0, -1.0)
TAYLOR = (1.0, -1.5, 1.0, -0.5)
TAYLOR_DIFFERENCE = (11.0 / 6.0, -3.0, 1.5, -1.0 / 3.0)


def model_for(solver: object) -> KernelModel:
    """The kernel model of a solver object of the registry.

    Args:
        solver: A :class:`zdpin.solvers.Solver` (its ``name``, ``h``, ``tau`` and options are read).

    Raises:
        ConfigError: A solver the kernels do not know (the message lists those they do), or one with
            an activation, an integral term or noise (the kernels have the plain models only).
    """
    name = str(getattr(solver, "name", type(solver).__name__))
    h = float(getattr(solver, "h", math.nan))
    options = getattr(solver, "options", None)
    activation = getattr(solver, "activation", None)
    if (options is not None and not getattr(options, "plain", True)) or (
        activation is not None and not getattr(activation, "is_linear", True)
    ):
        raise ConfigError(
            f"solver {name!r} has an activation, integral term or noise: the kernels have the plain models only"
        )
    formula = getattr(solver, "zead", None)
    if formula is not None and hasattr(formula, "coefficients"):
        return _zead_model(solver, name, h, formula)
    if name == "edtzd-k":
        return KernelModel.zead(name, EULER, h)
    if name == "edtzd-u":
        return KernelModel.zead(name, EULER, h, jdot="difference", difference=(1.0, -1.0))
    if name == "newton":
        return KernelModel(name, L.ZEAD, (_newton_row(),), h=1.0)
    if name == "tdtzd-k":
        return KernelModel.zead(name, TAYLOR, h, startup=(_newton_row(), _newton_row()))
    if name == "tdtzd-u":
        second = Row(h, TAYLOR, (1.0 + h, -1.0))  # k = 2: τJ̇_2 ≈ J_2 − J_1
        return KernelModel.zead(
            name,
            TAYLOR,
            h,
            jdot="difference",
            difference=TAYLOR_DIFFERENCE,
            startup=(_newton_row(), _newton_row(), second),
        )
    if name == "gd":
        return KernelModel(name, L.GD, h=h, par=1.0 if getattr(solver, "normalize", True) else 0.0)
    if name == "zd-mp-k":
        return KernelModel(name, L.ZDMP, (Row(h, EULER, (0.0,), 1.0),), h=h, needs_jdot=True)
    if name == "zd-mp-u":
        return KernelModel(name, L.ZDMP, (Row(h, EULER, (1.0, -1.0)),), h=h)
    if name == "ctzd":
        return KernelModel(name, L.CTZD, h=h, par=float(getattr(solver, "substeps", 2)), needs_jdot=True)
    if name == "pinv":
        return KernelModel(name, L.PINV)
    if name == "dls":
        return KernelModel(name, L.DLS, par=float(getattr(solver, "damping", 1e-2)))
    known = ("ctzd", "dls", "edtzd-k", "edtzd-u", "gd", "newton", "pinv", "tdtzd-k", "tdtzd-u", "zd-mp-k", "zd-mp-u")
    raise ConfigError(f"no compiled kernel for solver {name!r}; the kernels cover: {', '.join(known)}")


def _zead_model(solver: object, name: str, h: float, formula: object) -> KernelModel:
    """The kernel model of a ZeaD solver object (a formula ``zead.coefficients``, ``start``, ``difference``).

    Its schedule: before the formula has its history (k < s − 2) Euler or Newton steps (``start``);
    J̇ known, or by the difference ``difference`` once J_{k−p} exists and J_k − J_{k−1} before.

    """
    c = tuple(float(x) for x in formula.coefficients)  # type: ignore[attr-defined]
    known = bool(getattr(solver, "jdot_known", True))
    newton = getattr(solver, "start", "euler") == "newton"
    first = len(c) - 2  # the formula runs from k = s − 2
    if known:
        full: tuple[float, ...] = (h,)
        early = full
        full_from = 0
    else:
        d = [float(x) for x in getattr(solver, "difference", (1.0, -1.0))]
        full = (d[0] + h, *d[1:])
        early = (1.0 + h, -1.0)
        full_from = len(d) - 1  # J_{k−p} exists from k = p
    w = 1.0 if known else 0.0
    rows = []
    for k in range(max(first, full_from) + 1):
        g = full if k >= full_from else early
        if k < first:
            rows.append(_newton_row() if newton else Row(h, EULER, g, w))
        else:
            rows.append(Row(h, c, g, w))
    return KernelModel(name, L.ZEAD, tuple(rows), h=h, needs_jdot=known)
