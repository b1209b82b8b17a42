"""Additive noise N(t) in a ZD model's dynamics, Ė = −γE + N (``docs/theory.md#noise-and-activations``).

A discrete model takes τN_k in its update (N_k = N(kτ), t counted from the solver's reset); the
solver exposes the N_k it applied as ``solver.last_noise``. The kinds the ZNN literature uses:

| spec | N(t), every entry |
|---|---|
| ``constant:C`` | C |
| ``linear:A,B`` | A + B t |
| ``uniform:BOUND[,SEED]`` | independent draws, uniform in [−BOUND, BOUND], seeded (default seed 0) |
| ``harmonic:AMP,OMEGA[,PHASE]`` | AMP sin(OMEGA t + PHASE), OMEGA [rad/s] |

>>> parse_noise("constant:0.5")
Constant(value=0.5)
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from zdpin.errors import ConfigError, UnknownNameError

__all__ = ["NOISE_KINDS", "Constant", "Harmonic", "Linear", "Noise", "Uniform", "parse_noise"]

FloatArray = NDArray[np.float64]


def _finite(name: str, x: object) -> float:
    try:
        if isinstance(x, bool):
            raise TypeError
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(f"noise {name} must be a finite number, got {x!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"noise {name} must be a finite number, got {x!r}")
    return v


class Noise(ABC):
    """A noise source: N(t) as an array of a given shape."""

    kind: str

    def reset(self) -> None:  # noqa: B027
        """Start again (the seeded kinds redraw the same sequence)."""

    @abstractmethod
    def sample(self, t: float, shape: tuple[int, ...]) -> FloatArray:
        """N(t) [units of the model's error per second], a new array of ``shape``."""


@dataclass(frozen=True)
class Constant(Noise):
    """N(t) = value in every entry."""

    value: float
    kind = "constant"

    def __post_init__(self) -> None:
        _finite("value", self.value)

    def sample(self, t: float, shape: tuple[int, ...]) -> FloatArray:
        """The constant."""
        return np.full(shape, float(self.value))


@dataclass(frozen=True)
class Linear(Noise):
    """N(t) = a + b t in every entry."""

    a: float
    b: float
    kind = "linear"

    def __post_init__(self) -> None:
        _finite("a", self.a)
        _finite("b", self.b)

    def sample(self, t: float, shape: tuple[int, ...]) -> FloatArray:
        """The value a + b t."""
        return np.full(shape, self.a + self.b * t)


@dataclass(frozen=True)
class Harmonic(Noise):
    """N(t) = amplitude sin(ω t + phase) in every entry, ω [rad/s]."""

    amplitude: float
    omega: float
    phase: float = 0.0
    kind = "harmonic"

    def __post_init__(self) -> None:
        _finite("amplitude", self.amplitude)
        _finite("omega", self.omega)
        _finite("phase", self.phase)

    def sample(self, t: float, shape: tuple[int, ...]) -> FloatArray:
        """The value amplitude · sin(ω t + phase)."""
        return np.full(shape, self.amplitude * math.sin(self.omega * t + self.phase))


@dataclass
class Uniform(Noise):
    """Independent draws uniform in [−bound, bound] for every entry and step, from ``seed``.

    The same seed gives the same sequence after every :meth:`reset` (a solver resets its noise
    when it is reset).
    """

    bound: float
    seed: int = 0
    kind = "uniform"
    _rng: np.random.Generator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        b = _finite("bound", self.bound)
        if b < 0:
            raise ConfigError(f"uniform noise bound must be >= 0, got {self.bound!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"uniform noise seed must be an integer >= 0, got {self.seed!r}")
        self.reset()

    def reset(self) -> None:
        """Restart the draws from the seed."""
        self._rng = np.random.default_rng(int(self.seed))

    def sample(self, t: float, shape: tuple[int, ...]) -> FloatArray:
        """The next draw (``t`` is not used)."""
        return self._rng.uniform(-self.bound, self.bound, size=shape)


NOISE_KINDS: dict[str, tuple[str, ...]] = {
    "constant": ("C",),
    "linear": ("A", "B"),
    "uniform": ("BOUND", "SEED"),
    "harmonic": ("AMP", "OMEGA", "PHASE"),
}
"""Every noise kind and its parameters in the spec's order (the last of uniform/harmonic optional)."""


def parse_noise(spec: str | Noise | None) -> Noise | None:
    """A noise source from ``KIND:P1[,P2...]`` (the CLI's ``--noise``), an object, or None (no noise).

    Raises:
        UnknownNameError: An unknown kind (the message lists the forms).
        ConfigError: A wrong number of parameters or a value that is not a finite number.
    """
    if spec is None or isinstance(spec, Noise):
        return spec
    if not isinstance(spec, str):
        raise ConfigError(f"a noise is KIND:P1[,P2...], got {spec!r}")
    kind, _, rest = spec.strip().partition(":")
    kind = kind.strip()
    forms = ", ".join(f"{k}:{','.join(v)}" for k, v in NOISE_KINDS.items())
    if kind not in NOISE_KINDS:
        raise UnknownNameError(f"unknown noise kind {kind!r}; forms: {forms}")
    parts = [p.strip() for p in rest.split(",")] if rest.strip() else []
    names = NOISE_KINDS[kind]
    required = 1 if kind == "constant" else 2 if kind in ("linear", "harmonic") else 1
    if not required <= len(parts) <= len(names):
        raise ConfigError(f"noise {spec!r}: {kind} takes {kind}:{','.join(names)}")
    values = [_finite(n, p) for n, p in zip(names, parts, strict=False)]
    if kind == "constant":
        return Constant(values[0])
    if kind == "linear":
        return Linear(values[0], values[1])
    if kind == "harmonic":
        return Harmonic(*values)
    seed = values[1] if len(values) > 1 else 0.0
    if seed != int(seed):
        raise ConfigError(f"noise {spec!r}: the seed must be an integer >= 0, got {parts[1]!r}")
    return Uniform(values[0], int(seed))
