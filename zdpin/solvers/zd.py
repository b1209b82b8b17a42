"""The chapter's zeroing-dynamics (ZD) pseudoinverse models (see ``docs/theory.md#models``).

All of them zero the residual X J X − X of the Getz–Marsden dynamics

    Ẋ = −X J̇ X − γ (X J X − X),

whose fixed set, for a fixed full-row-rank J, is the set of right inverses (J X = I). They keep
X a right inverse of J but need not keep it the Moore–Penrose one.

Every rule here (the ODE too: Ẋ = X (γI − (J̇ + γJ) X)) has the form X_{k+1} = Σ_j X_j M_j with
m×m factors M_j, so X keeps the column space of X_0: started from J_0⁺ (or αJ_0ᵀ) it stays in the
row space of J_0 and follows the oblique right inverse J_0ᵀ (J_k J_0ᵀ)⁻¹, not J_k⁺. The min-norm
residual ‖X J Jᵀ − Jᵀ‖ therefore grows as J turns away from J_0, and X blows up where J_k J_0ᵀ
turns singular even if J_k itself is well conditioned. (``zd-mp-k``/``zd-mp-u`` track J⁺ itself.)
The m×m middle factor also makes each step two small products.

Stable step sizes (linearised about a right inverse, where X ↦ X J X − X has eigenvalues 1 and 0):
- Euler rules: e_{k+1} = (1 − h) e_k, stable for 0 < h < 2.
- Taylor rules: 2 z³ − (3 − 2h) z² + 2 z − 1 = 0. Its roots lie inside the unit circle exactly for
  0 < h < 1 (at h = 1 it factors as (2z − 1)(z² + 1), roots ±i); the spectral radius is smallest,
  about 0.794, near h ≈ 0.24 (0.815 at h = 0.3, 0.92 at h = 2/3). In the directions along the
  right inverses (h-term zero) the roots are 1 and (1 ± i√7)/4, so those are only carried along.
"""

from __future__ import annotations

import math
import warnings
from abc import abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from zdpin.activations import Activation, parse_activation
from zdpin.checks import check_count
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.noise import Noise
from zdpin.solvers.base import FloatArray, Solver, SolverTraits, register
from zdpin.solvers.formulas import EULER, TAYLOR, ZeaDFormula
from zdpin.solvers.options import check_zd_options, zd_options

__all__ = ["CTZD", "EDTZDKnown", "EDTZDUnknown", "Newton", "TDTZDKnown", "TDTZDUnknown"]

RK4_REAL_STABILITY = 2.785
"""RK4 is stable for real λΔt in (−2.785, 0); a substep covers h/substeps of it here."""


class KnownGain:
    """G = h J_k + τ J̇_k of the J̇-known rules, in one product over preallocated buffers."""

    def __init__(self, shape: tuple[int, int], h: float, tau: float) -> None:
        m, n = shape
        self._H = np.zeros((2, m, n))  # [J_k, J̇_k]
        self._H2 = self._H.reshape(2, m * n)
        self._g = np.empty(m * n)
        self._G = self._g.reshape(m, n)
        self._coef = np.array([h, tau])

    def __call__(self, J: FloatArray, Jdot: FloatArray) -> FloatArray:
        """G for this step; the returned array is overwritten by the next call."""
        self._H[0] = J
        self._H[1] = Jdot
        self._coef.dot(self._H2, out=self._g)
        return self._G


@register
class CTZD(Solver):
    """Getz–Marsden continuous ZD, integrated by RK4 between samples.

    Over [t_k, t_{k+1}] the Jacobian is taken as J(s) = J_k + s J̇_k and
    Ẋ = −X J̇_k X − γ (X J(s) X − X) is integrated with ``substeps`` classical RK4 steps.
    Any h > 0 is stable for the ODE; RK4 itself needs h/substeps < 2.785 (warned otherwise).
    Because J is linearised over the interval, the residual ‖J_{k+1} X_{k+1} − I‖ is O(τ²).

    Args:
        tau: Sampling period τ [s].
        h: Step size h = τγ [-] (default 0.3).
        gamma: ZD gain γ [1/s] instead of h.
        substeps: RK4 steps per sampling period, an integer ≥ 1 (default 2; for h ≤ 1 one to
            ten substeps give the same residual to four digits, the linearised J dominates).
        activation: φ in Ẋ = −X J̇ X − γ X φ(J X − I), e.g. ``"sinh:1"`` (default linear, the
            fused fast path). The continuous model takes no integral term or noise (use a
            discrete model for those).
    """

    name = "ctzd"
    description = "Getz-Marsden continuous ZD, RK4 substeps between samples, Jdot known (chapter)"
    traits = SolverTraits(stable_h=None, order=2.0, needs_jdot=True)

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        substeps: int = 2,
        activation: str | Activation | None = None,
    ) -> None:
        substeps = check_count("substeps", substeps, 1)
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.substeps = substeps
        self.activation = parse_activation(activation)
        slope = self.activation.slope_at_zero
        h_eff = self.h * (slope if 0.0 < slope < math.inf else 1.0)
        if h_eff / self.substeps >= RK4_REAL_STABILITY:
            warnings.warn(
                f"h/substeps = {h_eff / self.substeps:g} >= {RK4_REAL_STABILITY} leaves RK4's "
                f"stability region; use substeps > {math.floor(h_eff / RK4_REAL_STABILITY)}",
                ZdpinWarning,
                stacklevel=2,
            )

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._aI = np.eye(J0.shape[0]) * (self.h / self.substeps)
        self._I = np.eye(J0.shape[0])

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """Advance X by one sampling period with RK4 substeps (see the class docstring)."""
        assert Jdot is not None  # checked by step
        if not self.activation.is_linear:
            return self._advance_activation(X, J, Jdot)
        N = self.substeps
        d = self.tau / N
        a = self.h / N
        aI = self._aI
        # d·(J̇ + γ J(s)) at s = j d/2, j = 0 … 2N: G_0 + j C.
        G = Jdot * d
        G += J * a
        C = Jdot * (0.5 * a * d)
        for _ in range(N):
            Gm = G + C
            G1 = Gm + C
            K1 = X.dot(aI - G.dot(X))
            Y = K1 * 0.5
            Y += X
            K2 = Y.dot(aI - Gm.dot(Y))
            Y = K2 * 0.5
            Y += X
            K3 = Y.dot(aI - Gm.dot(Y))
            Y = X + K3
            K4 = Y.dot(aI - G1.dot(Y))
            K2 += K3
            K2 *= 2.0
            K2 += K1
            K2 += K4
            K2 *= 1.0 / 6.0
            X = X + K2
            G = G1
        return X

    def _advance_activation(self, X: FloatArray, J: FloatArray, Jdot: FloatArray) -> FloatArray:
        """RK4 of Ẋ = −X J̇_k X − γ X φ(J(s) X − I) over [t_k, t_{k+1}], J(s) = J_k + s J̇_k."""
        N = self.substeps
        d = self.tau / N
        a = self.h / N
        phi = self.activation
        eye = self._I

        def f(Y: FloatArray, s: float) -> FloatArray:
            R = (J + s * Jdot).dot(Y)
            R -= eye
            out: FloatArray = -d * Y.dot(Jdot.dot(Y)) - a * Y.dot(phi(R))
            return out

        s0 = 0.0
        for _ in range(N):
            K1 = f(X, s0)
            K2 = f(X + 0.5 * K1, s0 + 0.5 * d)
            K3 = f(X + 0.5 * K2, s0 + 0.5 * d)
            K4 = f(X + K3, s0 + d)
            X = X + (K1 + 2.0 * (K2 + K3) + K4) / 6.0
            s0 += d
        return X


class _WithOptions(Solver):
    """A chapter rule that also takes the ZD options (activation, integral, noise).

    Without options it runs its own update (the chapter's numbers); with them the update is the
    ZeaD engine (:mod:`zdpin.solvers.zead`) on the rule's own formula, start and J̇ difference,
    which for linear φ gives the same numbers to rounding.

    Args:
        tau: Sampling period τ [s].
        h: Step size h = τγ [-] (default 0.3).
        gamma: ZD gain γ [1/s] instead of h.
        activation: φ applied to the residual R = J X − I, e.g. ``"power:3"`` (default linear).
        integral: h₂ of the integration-enhanced term (default 0: off), inside its stable interval.
        noise: Additive noise in the dynamics, e.g. ``"constant:0.5"``.
    """

    _formula: ClassVar[ZeaDFormula]
    _start: ClassVar[str] = "euler"
    _difference: ClassVar[int | None] = None

    def __init__(
        self,
        *,
        tau: float,
        h: float | None = None,
        gamma: float | None = None,
        activation: str | Activation | None = None,
        integral: float | None = None,
        noise: str | Noise | None = None,
    ) -> None:
        super().__init__(tau=tau, h=h, gamma=gamma)
        self.options = zd_options(activation, integral, noise)
        self._engine: Solver | None = None
        if not self.options.plain:
            check_zd_options(self.name, self._formula, self.h, self.options, refuse=False)
            from zdpin.solvers.zead import ZeaDKnown, ZeaDUnknown

            engine = ZeaDKnown if self.traits.needs_jdot else ZeaDUnknown
            kw = {} if self._difference is None else {"difference_order": self._difference}
            with warnings.catch_warnings():  # checked above, as warnings of this model
                warnings.simplefilter("ignore", ZdpinWarning)
                self._engine = engine(
                    coefficients=self._formula,
                    tau=tau,
                    h=self.h,
                    start=self._start,
                    check_h=False,
                    activation=self.options.activation,
                    integral=self.options.integral,
                    noise=self.options.noise,
                    **kw,
                )

    def reset(
        self,
        J0: ArrayLike,
        init: str | None = None,
        *,
        X0: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> FloatArray:
        """Start (again) from J_0, clearing all history (see :meth:`Solver.reset`)."""
        X = super().reset(J0, init, X0=X0, alpha=alpha)
        if self._engine is not None:
            self._engine.reset(J0, X0=X)
        return X

    @property
    def last_noise(self) -> FloatArray | None:  # type: ignore[override]
        """The noise N_k the last step injected (None: no noise option)."""
        return None if self._engine is None else self._engine.last_noise

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        if self._engine is not None:
            return self._engine.step(J, Jdot)
        return self._rule(X, J, Jdot)

    @abstractmethod
    def _rule(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """The chapter's own update (no options)."""


@register
class EDTZDKnown(_WithOptions):
    """Euler-type discrete ZD with J̇ known.

    X_{k+1} = X_k − τ X_k J̇_k X_k − h (X_k J_k X_k − X_k), stable for 0 < h < 2;
    residual O(τ²).
    """

    name = "edtzd-k"
    description = "Euler-type discrete ZD, Jdot known (chapter)"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, needs_jdot=True, zd_options=True)
    _formula = EULER

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._cI = np.eye(J0.shape[0]) * (1.0 + self.h)
        self._gain = KnownGain(J0.shape, self.h, self.tau)

    def _rule(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """X_{k+1} = X_k ((1 + h) I − (τ J̇_k + h J_k) X_k)."""
        assert Jdot is not None  # checked by step
        return X.dot(self._cI - self._gain(J, Jdot).dot(X))


@register
class EDTZDUnknown(_WithOptions):
    """Euler-type discrete ZD with J̇ unknown: τJ̇_k ≈ J_k − J_{k−1}, J_{−1} = J_0.

    X_{k+1} = X_k − X_k (J_k − J_{k−1}) X_k − h (X_k J_k X_k − X_k), stable for 0 < h < 2;
    residual O(τ²).
    """

    name = "edtzd-u"
    description = "Euler-type discrete ZD, Jdot by backward difference (chapter)"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, history=1, zd_options=True)
    _formula = EULER

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._cI = np.eye(J0.shape[0]) * (1.0 + self.h)
        self._c = 1.0 + self.h
        self._Jprev = J0.copy()  # J_{−1} = J_0

    def _rule(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """X_{k+1} = X_k ((1 + h) I − ((1 + h) J_k − J_{k−1}) X_k); ``Jdot`` is ignored."""
        G = J * self._c
        G -= self._Jprev
        self._Jprev = J.copy()
        return X.dot(self._cI - G.dot(X))


@register
class Newton(Solver):
    """Newton(–Schulz) iteration, one per sample: X_{k+1} = 2 X_k − X_k J_k X_k.

    It is the ZD rule with h = 1 and no J̇ term, so it lags: residual O(τ).
    h is fixed at 1; passing h (or γ) other than 1 (1/τ) is an error.
    """

    name = "newton"
    description = "Newton iteration X <- 2X - XJX (h = 1, no Jdot; chapter)"
    traits = SolverTraits(has_gain=False, default_h=1.0, stable_h=None, order=1.0)

    def __init__(self, *, tau: float, h: float | None = None, gamma: float | None = None) -> None:
        if h is not None and h != 1.0:
            raise ConfigError(f"newton has h = 1 fixed; got h={h!r} (leave h out or give 1)")
        if gamma is not None and not (
            isinstance(gamma, (int, float)) and math.isclose(gamma * tau, 1.0, rel_tol=1e-12)
        ):
            raise ConfigError(f"newton has h = tau*gamma = 1 fixed; got gamma={gamma!r} with tau={tau!r}")
        super().__init__(tau=tau)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        self._2I = np.eye(J0.shape[0]) * 2.0

    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """X_{k+1} = X_k (2 I − J_k X_k); ``Jdot`` is ignored."""
        return X.dot(self._2I - J.dot(X))


class _Taylor(_WithOptions):
    """Shared start and history of the Taylor-type rules.

    X_{k+1} = −τ X_k J̇_k X_k − h (X_k J_k X_k − X_k) + 3/2 X_k − X_{k−1} + 1/2 X_{k−2}
            = [X_k  X_{k−1}  X_{k−2}] [M_k; −I; I/2],   M_k = (3/2 + h) I − (τ J̇_k + h J_k) X_k,

    from k = 2; X_1 and X_2 come from the Newton rule. The last three X sit in a ring of column
    blocks (n × 3m) so that the whole update is one product. Stable for 0 < h < 1 (module
    docstring); residual O(τ³).
    """

    traits = SolverTraits(stable_h=(0.0, 1.0), order=3.0, history=2, zd_options=True)
    _formula = TAYLOR
    _start = "newton"

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        m, n = J0.shape
        eye = np.eye(m)
        self._cI = eye * (1.5 + self.h)
        self._2I = eye * 2.0
        # Ring: X_j in column block j mod 3. Right factor for k mod 3 = r: block r is M_k,
        # block r − 1 (X_{k−1}) is −I, block r − 2 (X_{k−2}) is I/2.
        self._ring = np.zeros((n, 3 * m))
        self._slots = [self._ring[:, j * m : (j + 1) * m] for j in range(3)]
        self._right = []
        for r in range(3):
            R = np.zeros((3 * m, m))
            R[((r - 1) % 3) * m : ((r - 1) % 3 + 1) * m] = -eye
            R[((r - 2) % 3) * m : ((r - 2) % 3 + 1) * m] = 0.5 * eye
            self._right.append(R)
        self._middle = [self._right[r][r * m : (r + 1) * m] for r in range(3)]
        self._slots[0][...] = X0

    def _newton_start(self, X: FloatArray, J: FloatArray) -> FloatArray:
        """Steps k = 0, 1: X_{k+1} = X_k (2I − J_k X_k)."""
        Xn = X.dot(self._2I - J.dot(X))
        self._slots[(self._k + 1) % 3][...] = Xn
        return Xn

    def _taylor(self, X: FloatArray, G: FloatArray) -> FloatArray:
        """The Taylor rule given G = τJ̇_k + h J_k (or its estimate)."""
        k = self._k
        r = k % 3
        np.subtract(self._cI, G.dot(X), out=self._middle[r])
        Xn = self._ring.dot(self._right[r])
        self._slots[(k + 1) % 3][...] = Xn
        return Xn


@register
class TDTZDKnown(_Taylor):
    """Taylor-type discrete ZD with J̇ known (see :class:`_Taylor` for the rule and start)."""

    name = "tdtzd-k"
    description = "Taylor-type discrete ZD, Jdot known, Newton start (chapter)"
    traits = SolverTraits(stable_h=(0.0, 1.0), order=3.0, needs_jdot=True, history=2, zd_options=True)

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        super()._reset_state(J0, X0)
        self._gain = KnownGain(J0.shape, self.h, self.tau)

    def _rule(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """X_{k+1} by the Taylor rule with τJ̇_k from ``Jdot`` (Newton for k < 2)."""
        assert Jdot is not None  # checked by step
        if self._k < 2:
            return self._newton_start(X, J)
        return self._taylor(X, self._gain(J, Jdot))


@register
class TDTZDUnknown(_Taylor):
    """Taylor-type discrete ZD with J̇ unknown.

    τJ̇_k ≈ (11 J_k − 18 J_{k−1} + 9 J_{k−2} − 2 J_{k−3}) / 6 from k = 3; at k = 2,
    τJ̇_2 ≈ J_2 − J_1; X_1, X_2 from Newton. The last four J are kept in a ring buffer and
    combined with one product.
    """

    name = "tdtzd-u"
    description = "Taylor-type discrete ZD, Jdot by 4-point difference, Newton start (chapter)"
    traits = SolverTraits(stable_h=(0.0, 1.0), order=3.0, history=3, zd_options=True)
    _difference = 3

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:
        super()._reset_state(J0, X0)
        m, n = J0.shape
        self._H = np.zeros((4, m, n))  # J_k in slot k mod 4
        self._H2 = self._H.reshape(4, m * n)
        self._g = np.empty(m * n)
        self._G = self._g.reshape(m, n)
        # τJ̇_k + h J_k = Σ c_j J_{k−j}, c = (11/6 + h, −3, 3/2, −1/3); slot of J_{k−j} = (k−j) mod 4
        c = np.array([11.0 / 6.0 + self.h, -3.0, 1.5, -1.0 / 3.0])
        self._coef = [np.array([c[(i - s) % 4] for s in range(4)]) for i in range(4)]

    def _rule(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """X_{k+1} by the Taylor rule with the difference estimate of τJ̇_k; ``Jdot`` ignored."""
        k = self._k
        i = k & 3
        self._H[i] = J
        if k >= 3:
            self._coef[i].dot(self._H2, out=self._g)
            return self._taylor(X, self._G)
        if k == 2:
            G = J * (1.0 + self.h)
            G -= self._H[1]
            return self._taylor(X, G)
        return self._newton_start(X, J)
