"""Discretisation formulas as data: checks, order and stable step sizes (``docs/theory.md#zead``).

A ZeaD (Zhang et al. discretisation) formula approximates a derivative from s samples, newest
first: τẋ_k ≈ Σ_{j=0}^{s−1} c_j x_{k+1−j} (c_0 multiplies x_{k+1}). Applied to the ZD design it
gives a multi-step model (see :mod:`zdpin.solvers.zead`). Everything about a formula that a user
needs before running it is computable from its coefficients:

- consistency: Σ c_j = 0 and Σ c_j (1 − j) = 1;
- its order q: the largest q with Σ c_j (1 − j)^p = 0 for p = 2 … q (the derivative error is
  O(τ^q), the model's residual O(τ^{q+1}));
- zero-stability: the roots of P(z) = Σ c_j z^{s−1−j} other than z = 1 lie inside the unit circle;
- the stable interval of h: where the roots of P(z) + h z^{s−2} (the model linearised about its
  fixed point, e_k ~ z^k) stay inside it, found by scanning h and bisecting on the spectral radius;
- with the integral term −h₂ Σ_{i≤k} E_i: the roots of (z − 1)(P(z) + h z^{s−2}) + h₂ z^{s−1}.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache

import numpy as np

from zdpin.errors import ConfigError

__all__ = [
    "EULER",
    "FORMULAS",
    "TAYLOR",
    "ZeaDFormula",
    "backward_difference",
    "four_instant",
    "stable_interval",
]

_TOL = 1e-10
"""Relative tolerance of the moment conditions (coefficients given as floats)."""
_RADIUS_MARGIN = 1e-9
"""A root counts as inside the unit circle when its modulus is below 1 − this."""
_SCAN = np.concatenate([np.geomspace(1e-6, 1e-2, 41)[:-1], np.arange(1e-2, 4.0, 5e-3), np.arange(4.0, 40.0, 0.1)])
"""Parameter values scanned for the first unstable one (then bisection)."""


def _spectral_radius(poly: np.ndarray) -> float:
    return float(np.max(np.abs(np.roots(poly)))) if len(poly) > 1 else 0.0


def _radii(polys: np.ndarray) -> np.ndarray:
    """Spectral radii of a stack of polynomials (rows, highest degree first), from companion matrices."""
    lead = polys[:, :1]
    monic = polys[:, 1:] / lead
    d = monic.shape[1]
    if d == 0:
        return np.zeros(len(polys))
    C = np.zeros((len(polys), d, d))
    C[:, 0, :] = -monic
    if d > 1:
        C[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    return np.abs(np.linalg.eigvals(C)).max(axis=1)


def stable_interval(poly_of: Callable[[float], np.ndarray]) -> tuple[float, float]:
    """The interval (0, p_max) of a parameter p over which the roots of ``poly_of(p)`` stay inside the unit circle.

    Scans p upwards from 1e-6 (geometric to 1e-2, then steps of 5e-3 to 4 and 0.1 to 40; the spectral
    radii of the whole scan in one batched eigenvalue call) for the first p whose spectral radius
    reaches 1, then bisects to double precision. Only the first interval is reported (a family could
    turn stable again further out).

    Args:
        poly_of: p ↦ polynomial coefficients, highest degree first (``numpy.roots`` order).

    Returns:
        (0, p_max); p_max is ``inf`` when no p up to 40 is unstable.

    Raises:
        ConfigError: Already unstable at p = 1e-6.
    """
    radii = _radii(np.array([poly_of(float(p)) for p in _SCAN]))
    bad = np.flatnonzero(radii >= 1.0)
    if len(bad) == 0:
        return 0.0, math.inf
    i = int(bad[0])
    if i == 0:
        raise ConfigError("unstable for every parameter value scanned (from 1e-6)")
    lo, hi = float(_SCAN[i - 1]), float(_SCAN[i])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _spectral_radius(poly_of(mid)) >= 1.0:
            hi = mid
        else:
            lo = mid
    return 0.0, lo


def backward_difference(order: int) -> tuple[float, ...]:
    """Coefficients (newest first) of the backward difference of ``order``: τẋ_k ≈ Σ d_j x_{k−j}.

    d_0 = Σ_{i=1}^{p} 1/i and d_j = (−1)^j C(p, j)/j: order 1 is x_k − x_{k−1}, order 2
    (3, −4, 1)/2, order 3 (11, −18, 9, −2)/6, order 4 (25, −48, 36, −16, 3)/12.

    Raises:
        ConfigError: ``order`` not an integer ≥ 1.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ConfigError(f"the order of a backward difference must be an integer >= 1, got {order!r}")
    p = int(order)
    d = [sum(Fraction(1, i) for i in range(1, p + 1))]
    d += [Fraction((-1) ** j * math.comb(p, j), j) for j in range(1, p + 1)]
    return tuple(float(x) for x in d)


@dataclass(frozen=True)
class ZeaDFormula:
    """A derivative formula τẋ_k ≈ Σ_j c_j x_{k+1−j}, checked on construction.

    Args:
        coefficients: c_0 … c_{s−1}, newest first (c_0 multiplies x_{k+1}); s ≥ 2.
        label: A name for messages.

    Attributes:
        order: q, the order of the derivative approximation (the model's residual is O(τ^{q+1})).
        stable_h: The open interval of h over which the linearised ZD model is stable.

    Raises:
        ConfigError: Fewer than two coefficients, non-finite values, c_0 = 0, or the formula fails
            consistency or zero-stability (the message names the failed condition and its value).
    """

    coefficients: tuple[float, ...]
    label: str = "user formula"
    order: int = field(init=False)
    stable_h: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        try:
            c = tuple(float(x) for x in self.coefficients)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.label}: coefficients must be numbers, got {self.coefficients!r}") from None
        object.__setattr__(self, "coefficients", c)
        if len(c) < 2 or not all(math.isfinite(x) for x in c):
            raise ConfigError(f"{self.label}: need at least two finite coefficients (newest first), got {c!r}")
        if c[0] == 0.0:
            raise ConfigError(f"{self.label}: c_0 (the coefficient of x_(k+1)) must not be 0")
        scale = sum(abs(x) for x in c)
        total = math.fsum(c)
        if abs(total) > _TOL * scale:
            raise ConfigError(f"{self.label}: not consistent: sum c_j must be 0, got {total:.6g} for c = {c!r}")
        first = math.fsum(cj * (1 - j) for j, cj in enumerate(c))
        if abs(first - 1.0) > _TOL * scale:
            raise ConfigError(f"{self.label}: not consistent: sum c_j (1 - j) must be 1, got {first:.6g} for c = {c!r}")
        object.__setattr__(self, "order", _order(c))
        others = _deflated_roots(c)
        if len(others) and np.max(np.abs(others)) >= 1.0 - _RADIUS_MARGIN:
            worst = others[np.argmax(np.abs(others))]
            raise ConfigError(
                f"{self.label}: not zero-stable: the root {complex(worst):.4g} of sum c_j z^(s-1-j) "
                f"(|z| = {abs(worst):.6g}) is not strictly inside the unit circle"
            )
        object.__setattr__(self, "stable_h", _stable_h(c))

    @property
    def instants(self) -> int:
        """s, the number of samples the formula uses."""
        return len(self.coefficients)

    def characteristic(self, h: float, h2: float = 0.0) -> np.ndarray:
        """Coefficients (highest degree first) of P(z) + h z^{s−2}, times (z − 1) plus h₂ z^{s−1} when h₂ ≠ 0."""
        p = np.array(self.coefficients)
        p[1] += h
        if h2 == 0.0:
            return p
        q = np.polymul([1.0, -1.0], p)
        q[1] += h2
        return q

    def spectral_radius(self, h: float, h2: float = 0.0) -> float:
        """Largest root modulus of :meth:`characteristic` (< 1: the linearised model is stable)."""
        return _spectral_radius(self.characteristic(h, h2))

    def integral_range(self, h: float) -> tuple[float, float]:
        """The open interval of h₂ (integral gain) over which the model at ``h`` is stable.

        Raises:
            ConfigError: ``h`` itself outside :attr:`stable_h`.
        """
        lo, hi = self.stable_h
        if not lo < h < hi:
            raise ConfigError(f"{self.label}: h={h:g} is outside the stable interval {lo:g} < h < {hi:.6g}")
        return _integral_range(self.coefficients, float(h))


def _order(c: tuple[float, ...]) -> int:
    scale = sum(abs(x) for x in c)
    q = 1
    for p in range(2, len(c)):
        moment = math.fsum(cj * (1 - j) ** p for j, cj in enumerate(c))
        if abs(moment) > _TOL * scale * max(1, (len(c) - 2) ** p):
            break
        q = p
    return q


def _deflated_roots(c: tuple[float, ...]) -> np.ndarray:
    quotient, _ = np.polydiv(np.array(c), np.array([1.0, -1.0]))
    return np.roots(quotient) if len(quotient) > 1 else np.array([])


@lru_cache(maxsize=64)
def _stable_h(c: tuple[float, ...]) -> tuple[float, float]:
    def poly(h: float) -> np.ndarray:
        p = np.array(c)
        p[1] += h
        return p

    return stable_interval(poly)


@lru_cache(maxsize=256)
def _integral_range(c: tuple[float, ...], h: float) -> tuple[float, float]:
    p = np.array(c)
    p[1] += h
    base = np.polymul([1.0, -1.0], p)

    def poly(h2: float) -> np.ndarray:
        q = base.copy()
        q[1] += h2
        return q

    return stable_interval(poly)


def four_instant(a: float) -> ZeaDFormula:
    """The 4-instant family c = [1/2 + a, −3a, 3a − 1/2, −a] (order 2 for every a ≠ 1/6 …).

    a = 1/2 is the chapter's Taylor rule (stable for h < 1), a = 1/4 ``zead4`` (h < 2).
    """
    return ZeaDFormula((0.5 + a, -3.0 * a, 3.0 * a - 0.5, -a), f"4-instant formula a={a:g}")


def as_formula(c: Sequence[float] | ZeaDFormula, label: str = "user formula") -> ZeaDFormula:
    return c if isinstance(c, ZeaDFormula) else ZeaDFormula(tuple(c), label)


EULER = ZeaDFormula((1.0, -1.0), "Euler")
TAYLOR = ZeaDFormula((1.0, -1.5, 1.0, -0.5), "Taylor (4-instant, a = 1/2)")
FORMULAS: dict[str, ZeaDFormula] = {
    "zead4": ZeaDFormula((0.75, -0.75, 0.25, -0.25), "zead4"),
    "zead5": ZeaDFormula(tuple(x / 18.0 for x in (8.0, 1.0, -6.0, -5.0, 2.0)), "zead5"),
    "zead6": ZeaDFormula((13.0 / 24.0, -0.25, -1.0 / 12.0, -1.0 / 6.0, -0.125, 1.0 / 12.0), "zead6"),
    "zead7": ZeaDFormula(tuple(x / 240.0 for x in (93.0, 47.0, -90.0, -90.0, 25.0, 27.0, -12.0)), "zead7"),
}
"""The named formulas of ``docs/theory.md#zead``, newest coefficient first."""
