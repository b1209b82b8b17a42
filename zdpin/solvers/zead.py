"""The ZeaD family: higher-order discrete ZD models built from a formula (``docs/theory.md#zead``).

With a formula τẋ_k ≈ Σ_j c_j x_{k+1−j} (:class:`~zdpin.solvers.formulas.ZeaDFormula`) the ZD
design τẊ_k = −τ X_k J̇_k X_k − h (X_k J_k X_k − X_k) =: F_k gives

    X_{k+1} = (F_k − Σ_{j≥1} c_j X_{k+1−j}) / c_0
            = X_k ((h − c_1)/c_0 I − G_k X_k / c_0) − Σ_{j≥2} (c_j/c_0) X_{k+1−j},   G_k = τJ̇_k + h J_k.

- J̇ known (``-k``): τJ̇_k from the loop. J̇ unknown (``-u``): τJ̇_k from the backward difference
  of the formula's order q (so that the residual keeps its order τ^{q+1}); until J_{k−q} exists,
  J_k − J_{k−1} (with J_{−1} = J_0).
- Start-up: until the s − 1 estimates the formula reads exist (k < s − 2), Euler steps with the
  same h and J̇ (``start="euler"``), or the chapter's Newton steps X_{k+1} = X_k (2I − J_k X_k)
  (``start="newton"``, with which the a = 1/2 member is the chapter's ``tdtzd-k``/``tdtzd-u``).
- An h outside the formula's stable interval is refused (``check_h=False`` allows it, for
  stability studies).
- The ZD options (:mod:`zdpin.solvers.options`): activation φ, integral gain h₂, noise N; the
  general update is X_{k+1} = X_k (M_k − c_1 I)/c_0 − Σ_{j≥2} (c_j/c_0) X_{k+1−j} with
  M_k = −τJ̇_k X_k − h φ(R_k) − h₂ Σ_{i≤k} R_i + τN_k, R_k = J_k X_k − I. The Euler start steps
  take the options too (X_{k+1} = X_k (I + M_k)); the Newton start steps do not.

Registered: ``zead4-k/-u``, ``zead5-k/-u``, ``zead6-k/-u``, ``zead7-k/-u``. Any other formula:
``ZeaDKnown(coefficients=[...], tau=..., h=...)`` or :class:`ZeaDUnknown`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from typing import ClassVar

import numpy as np

from zdpin.activations import Activation
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.noise import Noise
from zdpin.solvers.base import FloatArray, History, Solver, SolverTraits, register
from zdpin.solvers.formulas import FORMULAS, ZeaDFormula, as_formula, backward_difference
from zdpin.solvers.options import check_zd_options, zd_options
from zdpin.solvers.zd import KnownGain

__all__ = [
    "ZeaD",
    "ZeaD4Known",
    "ZeaD4Unknown",
    "ZeaD5Known",
    "ZeaD5Unknown",
    "ZeaD6Known",
    "ZeaD6Unknown",
    "ZeaD7Known",
    "ZeaD7Unknown",
    "ZeaDKnown",
    "ZeaDUnknown",
    "zead_traits",
]

STARTS = ("euler", "newton")


def zead_traits(formula: ZeaDFormula, jdot_known: bool, default_h: float | None = None) -> SolverTraits:
    """The traits of a ZeaD model: residual order q + 1, the formula's stable h, its history.

    Args:
        formula: The checked formula.
        jdot_known: J̇ from the loop (True) or by backward difference (False).
        default_h: The default h; None: 0.3, or half the stable bound when that is below 0.6.
    """
    hi = formula.stable_h[1]
    h = default_h if default_h is not None else (0.3 if hi > 0.6 else float(f"{hi / 2:.2g}"))
    x_history = formula.instants - 2
    j_history = 0 if jdot_known else formula.order
    return SolverTraits(
        default_h=h,
        stable_h=formula.stable_h,
        order=float(formula.order + 1),
        needs_jdot=jdot_known,
        history=max(x_history, j_history),
        zd_options=True,
    )


class ZeaD(Solver):
    """A ZeaD model from a formula (see the module docstring); use :class:`ZeaDKnown` or :class:`ZeaDUnknown`.

    Args:
        tau: Sampling period τ [s].
        h: Step size h = τγ [-], inside the formula's stable interval. Default: the model's.
        gamma: ZD gain γ [1/s] instead of h.
        coefficients: The formula c_0 … c_{s−1}, newest first (or a
            :class:`~zdpin.solvers.formulas.ZeaDFormula`); only for the unnamed classes.
        start: ``"euler"`` (default) or ``"newton"``: the steps before the formula has its history.
        difference_order: Order of the J̇ backward difference of the ``-u`` variants (default: the
            formula's order q; the chapter's ``tdtzd-u`` uses 3 with the Taylor rule's q = 2).
        check_h: Refuse an h (and an h₂) outside its stable interval (default True; False warns).
        activation: φ applied to the error, e.g. ``"power:3"`` (default linear); see
            :mod:`zdpin.activations`.
        integral: h₂ of the integration-enhanced term (default 0: off), inside its computed
            stable interval.
        noise: Additive noise in the dynamics, e.g. ``"constant:0.5"``; see :mod:`zdpin.noise`.

    Raises:
        ConfigError: A bad formula (the failed condition), an h (or h φ'(0)) outside the stable
            interval (the interval), an h₂ outside its interval, an unknown ``start``, or
            coefficients given to a named model.
    """

    formula: ClassVar[ZeaDFormula | None] = None
    """The formula of a named model (None: given to the constructor)."""
    jdot_known: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if cls.formula is not None and "traits" not in cls.__dict__:
            cls.traits = zead_traits(cls.formula, cls.jdot_known)

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        coefficients: Sequence[float] | ZeaDFormula | None = None,
        start: str = "euler",
        difference_order: int | None = None,
        check_h: bool = True,
        activation: str | Activation | None = None,
        integral: float | None = None,
        noise: str | Noise | None = None,
    ) -> None:
        named = type(self).formula
        if named is not None:
            if coefficients is not None:
                raise ConfigError(f"solver {self.name!r} has its own coefficients; for others: ZeaDKnown/ZeaDUnknown")
            self.zead = named
        else:
            if coefficients is None:
                raise ConfigError(f"{type(self).__name__} needs coefficients (c_0 ... c_(s-1), newest first)")
            self.zead = as_formula(coefficients)
            self.traits = zead_traits(self.zead, self.jdot_known)
        if start not in STARTS:
            raise ConfigError(f"start must be one of {', '.join(STARTS)}, got {start!r}")
        if not isinstance(check_h, (bool, np.bool_)):
            raise ConfigError(f"check_h must be True or False, got {check_h!r}")
        self.start = start
        self.check_h = bool(check_h)
        q = self.zead.order if difference_order is None else difference_order
        self.difference = backward_difference(q)
        if self.jdot_known and difference_order is not None:
            raise ConfigError(f"difference_order applies to the J-dot-unknown models, not to '{self.name}'")
        if not self.jdot_known and difference_order is not None:
            self.traits = replace(self.traits, history=max(self.zead.instants - 2, len(self.difference) - 1))
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.options = zd_options(activation, integral, noise)
        check_zd_options(self.name, self.zead, self.h, self.options, refuse=self.check_h, refuse_integral=self.check_h)
        self._plain = self.options.plain

    def _check_stability(self, h: float) -> None:
        lo, hi = self.zead.stable_h
        if lo < h < hi:
            return
        text = (
            f"h={h:g} is outside the stable interval {lo:g} < h < {hi:.4g} of solver '{self.name}' ({self.zead.label})"
        )
        if self.check_h:
            raise ConfigError(f"{text}; pass check_h=False (on the command line --allow-unstable) to run it anyway")
        warnings.warn(f"{text}; the estimate may diverge", ZdpinWarning, stacklevel=4)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        m, n = J0.shape
        c = self.zead.coefficients
        s = len(c)
        h = self.h
        self._Xh = History(max(s - 1, 1), (n, m))
        self._Xh.push(X0)
        self._first = s - 2  # the formula runs from k = s − 2
        self._cI = np.eye(m) * ((h - c[1]) / c[0])
        self._inv_c0 = 1.0 / c[0]
        # X_{k+1} = [X_k … X_{k+2−s}] [M_k; −c_2/c_0 I; …] with M_k written into the newest block
        self._right = self._Xh.weights([0.0, *(-cj / c[0] for cj in c[2:])])
        self._eulerI = np.eye(m) * (1.0 + h)
        self._2I = np.eye(m) * 2.0
        self._I = np.eye(m)
        self._c1I = np.eye(m) * c[1]
        self._S = np.zeros((m, m))  # Σ_{i≤k} R_i
        self.last_noise = None
        if self.options.noise is not None:
            self.options.noise.reset()
        if self.jdot_known:
            self._gain = KnownGain(J0.shape, h, self.tau)
        else:
            d = self.difference
            self._Jh = History(len(d), (m, n))
            self._Jh.fill(J0)  # J_{−1} = J_0
            self._w_full = self._Jh.weights([d[0] + h, *d[1:]])
            self._w_first = self._Jh.weights([1.0 + h, -1.0])
            self._full_from = len(d) - 1  # J_{k−p} exists from k = p

    def _G(self, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """G_k = τJ̇_k + h J_k, J̇_k given or by backward difference (overwritten by the next call)."""
        if self.jdot_known:
            assert Jdot is not None  # checked by step
            return self._gain(J, Jdot)
        self._Jh.push(J)
        return self._Jh.combine(self._w_full if self._k >= self._full_from else self._w_first)

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        G = self._G(J, Jdot)
        if not self._plain:
            return self._advance_with_options(X, J, G)
        if self._k < self._first:
            Xn = X.dot(self._2I - J.dot(X)) if self.start == "newton" else X.dot(self._eulerI - G.dot(X))
        else:
            M = self._Xh.newest_block(self._right)
            np.multiply(G.dot(X), -self._inv_c0, out=M)
            M += self._cI
            Xn = self._Xh.combine(self._right)
        self._Xh.push(Xn)
        return Xn

    def _advance_with_options(self, X: FloatArray, J: FloatArray, G: FloatArray) -> FloatArray:
        """The update with activation, integral term and noise (see the module docstring)."""
        opts = self.options
        h = self.h
        R = J.dot(X)
        R -= self._I
        M = G.dot(X)  # τJ̇ X + h J X = τJ̇ X + h (R + I)
        M *= -1.0
        M += self._I * h
        if not opts.activation.is_linear:
            M += h * (R - opts.activation(R))
        if opts.integral:
            self._S += R
            M -= opts.integral * self._S
        newton = self._k < self._first and self.start == "newton"
        if opts.noise is not None:
            N = opts.noise.sample(self._k * self.tau, R.shape)
            self.last_noise = np.zeros_like(N) if newton else N
            M += self.tau * N
        if newton:
            Xn = X.dot(self._2I - J.dot(X))
        elif self._k < self._first:
            M += self._I
            Xn = X.dot(M)
        else:
            M -= self._c1I
            np.multiply(M, self._inv_c0, out=self._Xh.newest_block(self._right))
            Xn = self._Xh.combine(self._right)
        self._Xh.push(Xn)
        return Xn


class ZeaDKnown(ZeaD):
    """A ZeaD model with J̇ known, from user coefficients (see :class:`ZeaD`)."""

    name = "zead-k"
    jdot_known = True
    traits = SolverTraits(needs_jdot=True, zd_options=True)
    description = "ZeaD model from user coefficients, Jdot known (beyond the chapter)"


class ZeaDUnknown(ZeaD):
    """A ZeaD model with J̇ by backward difference, from user coefficients (see :class:`ZeaD`)."""

    name = "zead-u"
    jdot_known = False
    traits = SolverTraits(zd_options=True)
    description = "ZeaD model from user coefficients, Jdot by backward difference (beyond the chapter)"


def _describe(key: str, known: bool) -> str:
    f = FORMULAS[key]
    jd = "Jdot known" if known else f"Jdot by {f.order + 1}-point difference"
    return f"ZeaD {f.instants}-instant formula (order {f.order}), {jd} (beyond the chapter)"


@register
class ZeaD4Known(ZeaDKnown):
    """``zead4-k``: the 4-instant formula with a = 1/4, q = 2, stable for 0 < h < 2."""

    name = "zead4-k"
    formula = FORMULAS["zead4"]
    description = _describe("zead4", True)


@register
class ZeaD4Unknown(ZeaDUnknown):
    """``zead4-u``: as ``zead4-k`` with τJ̇ by the 3-point difference."""

    name = "zead4-u"
    formula = FORMULAS["zead4"]
    description = _describe("zead4", False)


@register
class ZeaD5Known(ZeaDKnown):
    """``zead5-k``: the 5-instant formula ("5-IFD"), q = 3, stable for 0 < h < (√17 − 3)/4."""

    name = "zead5-k"
    formula = FORMULAS["zead5"]
    description = _describe("zead5", True)


@register
class ZeaD5Unknown(ZeaDUnknown):
    """``zead5-u``: as ``zead5-k`` with τJ̇ by the 4-point difference."""

    name = "zead5-u"
    formula = FORMULAS["zead5"]
    description = _describe("zead5", False)


@register
class ZeaD6Known(ZeaDKnown):
    """``zead6-k``: a 6-instant formula, q = 3, stable for 0 < h < 2/3."""

    name = "zead6-k"
    formula = FORMULAS["zead6"]
    description = _describe("zead6", True)


@register
class ZeaD6Unknown(ZeaDUnknown):
    """``zead6-u``: as ``zead6-k`` with τJ̇ by the 4-point difference."""

    name = "zead6-u"
    formula = FORMULAS["zead6"]
    description = _describe("zead6", False)


@register
class ZeaD7Known(ZeaDKnown):
    """``zead7-k``: a 7-instant formula, q = 4, stable for 0 < h < 0.133."""

    name = "zead7-k"
    formula = FORMULAS["zead7"]
    description = _describe("zead7", True)


@register
class ZeaD7Unknown(ZeaDUnknown):
    """``zead7-u``: as ``zead7-k`` with τJ̇ by the 5-point difference."""

    name = "zead7-u"
    formula = FORMULAS["zead7"]
    description = _describe("zead7", False)
