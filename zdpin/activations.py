r"""Activation functions φ of the ZD design Ė = −γ φ(E) (``docs/theory.md#noise-and-activations``).

Applied elementwise to the model's error E; a discrete ZD model then has h φ(E_k) where the
linear design has h E_k. Each is odd, monotone increasing, φ(0) = 0:

| name | φ(e) | parameters (default) |
|---|---|---|
| ``linear`` | e | |
| ``power`` | e^p | p odd ≥ 3 (3) |
| ``sigmoid`` (bipolar) | (1 − e^{−ξe}) / (1 + e^{−ξe}) = tanh(ξe/2) | ξ > 0 (4) |
| ``power-sigmoid`` | e^p for \|e\| ≥ 1, else coth(ξ/2) (1 − e^{−ξe})/(1 + e^{−ξe}) | p odd ≥ 3 (3), ξ > 0 (4) |
| ``sinh`` (hyperbolic sine) | e^{ξe} − e^{−ξe} | ξ > 0 (1) |
| ``sign-bi-power`` | ½ (\|e\|^r + \|e\|^{1/r}) sgn e | 0 < r < 1 (0.5) |

The slope φ'(0) sets the step the linearised discrete model takes near E = 0: h φ'(0) must lie in
the model's stable interval of h. ``power`` (φ'(0) = 0) and ``sign-bi-power`` (φ'(0) = ∞) have
no such linear regime: the discrete model loses its exponential convergence and its order
(it creeps, or chatters, near E = 0); the solvers warn about it.

>>> parse_activation("power:3")
Activation(name='power', params=(3.0,))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from zdpin.checks import check_positive
from zdpin.errors import ConfigError, UnknownNameError

__all__ = ["ACTIVATIONS", "LINEAR", "Activation", "parse_activation"]

FloatArray = NDArray[np.float64]

ACTIVATIONS: dict[str, tuple[tuple[str, float], ...]] = {
    "linear": (),
    "power": (("p", 3.0),),
    "sigmoid": (("xi", 4.0),),
    "power-sigmoid": (("p", 3.0), ("xi", 4.0)),
    "sinh": (("xi", 1.0),),
    "sign-bi-power": (("r", 0.5),),
}
"""Every activation name and its parameters with their defaults, in order."""


def _odd_power(p: float) -> None:
    if not (math.isfinite(p) and p == int(p) and p >= 3 and int(p) % 2 == 1):
        raise ConfigError(f"the power p must be an odd integer >= 3, got {p:g}")


@dataclass(frozen=True)
class Activation:
    """An activation function φ, applied elementwise (see the module docstring).

    Args:
        name: One of :data:`ACTIVATIONS`.
        params: Its parameters in order; missing ones take their defaults.

    Raises:
        UnknownNameError: An unknown name (the message lists them).
        ConfigError: A parameter outside its range, or too many parameters.
    """

    name: str = "linear"
    params: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.name not in ACTIVATIONS:
            raise UnknownNameError(f"unknown activation {self.name!r}; available: {', '.join(ACTIVATIONS)}")
        spec = ACTIVATIONS[self.name]
        if len(self.params) > len(spec):
            names = ", ".join(n for n, _ in spec) or "none"
            raise ConfigError(f"activation {self.name!r} takes parameters ({names}), got {self.params!r}")
        try:
            given = tuple(float(x) for x in self.params)
        except (TypeError, ValueError):
            raise ConfigError(f"activation {self.name!r}: parameters must be numbers, got {self.params!r}") from None
        full = given + tuple(default for _, default in spec[len(given) :])
        object.__setattr__(self, "params", full)
        for (pname, _), value in zip(spec, full, strict=True):
            if pname == "p":
                _odd_power(value)
            elif pname == "xi":
                check_positive("xi", value)
            elif pname == "r" and not (0.0 < value < 1.0):
                raise ConfigError(f"the sign-bi-power exponent r must lie in (0, 1), got {value:g}")

    @property
    def is_linear(self) -> bool:
        """Whether φ(e) = e (the models keep their fast path and their numbers)."""
        return self.name == "linear"

    @property
    def slope_at_zero(self) -> float:
        """φ'(0): 1 linear, 0 power, ξ/2 sigmoid, coth(ξ/2) ξ/2 power-sigmoid, 2ξ sinh, ∞ sign-bi-power."""
        n, p = self.name, self.params
        if n == "linear":
            return 1.0
        if n == "power":
            return 0.0
        if n == "sigmoid":
            return p[0] / 2.0
        if n == "power-sigmoid":
            xi = p[1]
            return (1.0 + math.exp(-xi)) / (1.0 - math.exp(-xi)) * xi / 2.0
        if n == "sinh":
            return 2.0 * p[0]
        return math.inf  # sign-bi-power

    def __call__(self, E: FloatArray) -> FloatArray:
        """φ applied elementwise to ``E`` (a new array)."""
        n, p = self.name, self.params
        if n == "linear":
            return np.array(E, dtype=np.float64)
        if n == "power":
            return _odd_power_of(E, int(p[0]))
        if n == "sigmoid":
            return np.tanh(0.5 * p[0] * E)
        if n == "power-sigmoid":
            xi = p[1]
            scale = (1.0 + math.exp(-xi)) / (1.0 - math.exp(-xi))
            return np.where(np.abs(E) >= 1.0, _odd_power_of(E, int(p[0])), scale * np.tanh(0.5 * xi * E))
        if n == "sinh":
            return 2.0 * np.sinh(p[0] * E)
        r = p[0]
        a = np.abs(E)
        return 0.5 * (a**r + a ** (1.0 / r)) * np.sign(E)

    def __str__(self) -> str:
        if not self.params:
            return self.name
        return f"{self.name}:{','.join(f'{x:g}' for x in self.params)}"


def _odd_power_of(E: FloatArray, p: int) -> FloatArray:
    """E^p for odd p as E (E²)^((p−1)/2): exactly odd in floating point."""
    out: FloatArray = E * np.power(E * E, (p - 1) // 2)
    return out


LINEAR = Activation()


def parse_activation(spec: str | Activation | None) -> Activation:
    """An activation from ``NAME[:P1[,P2]]`` (the CLI's ``--activation``), an object, or None (linear).

    Examples: ``"linear"``, ``"power:5"``, ``"sigmoid:4"``, ``"power-sigmoid:3,4"``, ``"sinh:1"``,
    ``"sign-bi-power:0.5"``.

    Raises:
        UnknownNameError: An unknown name.
        ConfigError: A parameter that is not a number or is outside its range.
    """
    if spec is None:
        return LINEAR
    if isinstance(spec, Activation):
        return spec
    if not isinstance(spec, str):
        raise ConfigError(f"an activation is NAME[:PARAM[,PARAM]], got {spec!r}")
    name, _, rest = spec.strip().partition(":")
    values: list[float] = []
    for part in filter(None, (x.strip() for x in rest.split(","))):
        try:
            values.append(float(part))
        except ValueError:
            raise ConfigError(f"activation {spec!r}: parameter {part!r} is not a number") from None
    return Activation(name.strip(), tuple(values))
