"""The solver interface, its step-size record and the name registry.

A solver carries an estimate X ≈ J⁺ (n×m) of the pseudoinverse of a full-row-rank Jacobian
J (m×n, m ≤ n) along the motion. The control loop uses it in this order at every step k::

    X_k = solver.estimate(J_k)          # the estimate in force at t_k
    ...                                 # θ̇_k = X_k (...); J̇_k only if solver.needs_jdot
    solver.step(J_k, Jdot_k)            # advance to X_{k+1}, a prediction for J_{k+1}

Arrays returned by ``reset``, ``estimate`` and ``step`` are not written to again by the solver,
and the caller must not write to them either (they are its history).

Each model is one class: a :class:`SolverTraits` declaration (does it take a gain, its default and
stable h, its residual order, its fixed point, whether it needs J̇, how much history it keeps) and
one update method, :meth:`Solver._advance`. The base class's :meth:`Solver.step` checks the state
and calls it. The CLI, the sweeps, the scenarios and the tests read the traits instead of lists of
names (see ``docs/theory.md#models``).
"""

from __future__ import annotations

import inspect
import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from zdpin.checks import check_positive
from zdpin.errors import ConfigError, StateError, UnknownNameError, ZdpinWarning

FloatArray = NDArray[np.float64]

__all__ = [
    "FIXED_POINTS",
    "FloatArray",
    "History",
    "Solver",
    "SolverTraits",
    "StepSize",
    "format_solvers",
    "make_solver",
    "register",
    "solver_class",
    "solver_descriptions",
    "solver_names",
    "unregister",
]

INIT_CHOICES = ("pinv", "transpose")


@dataclass(frozen=True)
class StepSize:
    """Sampling period and ZD gain of a solver.

    Attributes:
        tau: Sampling period τ [s], finite and > 0.
        h: Step size h = τγ [-], finite and > 0 (NaN for solvers that have no gain).
    """

    tau: float
    h: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau", check_positive("tau", self.tau, " [s]"))
        if not math.isnan(self.h):
            check_positive("h", self.h)

    @property
    def gamma(self) -> float:
        """ZD gain γ = h/τ [1/s]."""
        return self.h / self.tau

    @classmethod
    def resolve(cls, tau: float, h: float | None, gamma: float | None, default_h: float) -> StepSize:
        """Build a step size from τ and at most one of h and γ.

        Args:
            tau: Sampling period τ [s].
            h: Step size h = τγ [-], or None.
            gamma: ZD gain γ [1/s], or None.
            default_h: The h used when neither h nor γ is given (NaN: no gain).

        Raises:
            ConfigError: τ, h or γ not finite and > 0, or both h and γ given.
        """
        if h is not None and gamma is not None:
            raise ConfigError(f"give either h (= tau*gamma) or gamma, not both: got h={h!r}, gamma={gamma!r}")
        if gamma is None:
            return cls(tau, default_h if h is None else check_positive("h", h))  # NaN: the model has no gain
        period = cls(tau, math.nan)  # τ checked before it multiplies γ
        return cls(period.tau, period.tau * check_positive("gamma", gamma, " [1/s]"))


FIXED_POINTS = ("right inverse", "Moore-Penrose", "exact", "damped")
"""What a model converges to for a fixed J: any right inverse (the one with the column space of
X_0), the Moore–Penrose inverse J⁺, J⁺ computed directly, or the damped least-squares inverse."""


@dataclass(frozen=True)
class SolverTraits:
    """What a model is, in one declaration per class (read by the CLI, sweeps, scenarios, tests).

    Attributes:
        has_gain: Whether h (or γ) is a free parameter. False for ``newton`` (h = 1 fixed) and the
            direct solvers (no gain at all).
        default_h: The h used when neither h nor γ is given (NaN: the model has no gain).
        stable_h: Open interval of h for which the linearised model is stable; None: no bound.
        order: The residual order p of the model, max ‖J_k X_k − I‖ = O(τ^p) at fixed h; None when
            the model has no such order (direct solvers, the lagging gradient dynamics).
        fixed_point: One of :data:`FIXED_POINTS`.
        needs_jdot: Whether :meth:`Solver.step` uses J̇_k (the loop computes J̇ only then).
        history: Past samples (X_{k−1}, …, or J_{k−1}, …) the rule keeps, at most.
        zd_options: Whether the model takes the ZD options ``activation``, ``integral`` and
            ``noise`` (see ``docs/theory.md#noise-and-activations``).
    """

    has_gain: bool = True
    default_h: float = 0.3
    stable_h: tuple[float, float] | None = (0.0, 2.0)
    order: float | None = None
    fixed_point: str = "right inverse"
    needs_jdot: bool = False
    history: int = 0
    zd_options: bool = False

    def __post_init__(self) -> None:
        if self.fixed_point not in FIXED_POINTS:
            raise ConfigError(f"fixed_point must be one of {', '.join(FIXED_POINTS)}, got {self.fixed_point!r}")
        if self.has_gain and math.isnan(self.default_h):
            raise ConfigError("a model with a gain needs a default_h, got NaN")
        if self.stable_h is not None and not 0.0 <= self.stable_h[0] < self.stable_h[1]:
            raise ConfigError(f"stable_h must be an interval (lo, hi) with 0 <= lo < hi, got {self.stable_h!r}")
        if self.history < 0:
            raise ConfigError(f"history must be >= 0, got {self.history!r}")


class History:
    """The last ``length`` matrices of one shape, for multi-step rules (past X's or past J's).

    ``history[j]`` is the j-th newest matrix (``history[0]`` the last pushed). The matrices sit
    side by side as column blocks of one r × (length·c) array, so that a combination
    Σ_j history[j] W_j (W_j = c_j I, or any c×c matrix in the newest block) is one product with a
    precomputed right factor (:meth:`weights`, :meth:`combine`).

    Args:
        length: How many matrices are kept, ≥ 1.
        shape: Their shape (r, c).
    """

    def __init__(self, length: int, shape: tuple[int, int]) -> None:
        if length < 1:
            raise ConfigError(f"a history keeps at least one array, got length {length!r}")
        self.length = length
        r, c = shape
        self._c = c
        self._buf = np.zeros((r, length, c))
        self._ring = self._buf.reshape(r, length * c)
        self._head = length - 1  # slot of the newest matrix
        self.count = 0
        """How many matrices were pushed since the last :meth:`clear` (may exceed ``length``)."""

    def clear(self) -> None:
        """Forget every matrix."""
        self._head = self.length - 1
        self.count = 0

    def push(self, A: FloatArray) -> None:
        """Add ``A`` (copied) as the newest matrix; the oldest falls out once ``length`` are kept."""
        self._head = (self._head + 1) % self.length
        self._buf[:, self._head, :] = A
        self.count += 1

    def fill(self, A: FloatArray) -> None:
        """Set every slot to ``A`` (e.g. J_{−1} = J_0), as if ``length`` copies had been pushed."""
        self._buf[...] = A[:, None, :]
        self._head = self.length - 1
        self.count = self.length

    def __getitem__(self, j: int) -> FloatArray:
        """The j-th newest matrix (a view into the buffer, overwritten as the history moves on)."""
        if not 0 <= j < min(self.count, self.length):
            raise IndexError(f"history holds {min(self.count, self.length)} arrays, asked for the {j}-th newest")
        return self._buf[:, (self._head - j) % self.length, :]

    def weights(self, coefficients: ArrayLike) -> list[FloatArray]:
        """Right factors for :meth:`combine`: c_j I for the j-th newest (at most ``length`` coefficients)."""
        given = np.asarray(coefficients, dtype=np.float64)
        if given.ndim != 1 or len(given) > self.length:
            raise ConfigError(f"at most {self.length} coefficients for this history, got {given.shape}")
        c, L = self._c, self.length
        eye = np.eye(c)
        out = []
        for head in range(L):  # the j-th newest sits in slot (head − j) mod L
            R = np.zeros((L * c, c))
            for j, w in enumerate(given):
                slot = (head - j) % L
                R[slot * c : (slot + 1) * c] = w * eye
            out.append(R)
        return out

    def newest_block(self, weights: list[FloatArray]) -> FloatArray:
        """The block of the current right factor that multiplies ``history[0]``, to write a matrix into."""
        c = self._c
        return weights[self._head][self._head * c : (self._head + 1) * c]

    def combine(self, weights: list[FloatArray]) -> FloatArray:
        """Σ_j history[j] W_j for right factors from :meth:`weights` (a new array)."""
        out: FloatArray = self._ring.dot(weights[self._head])
        return out


class Solver(ABC):
    """Base class of the pseudoinverse models: a template around one update method.

    A subclass declares :attr:`name`, :attr:`description` and :attr:`traits`, implements
    :meth:`_advance` (the update X_k → X_{k+1}) and, when it keeps history, :meth:`_reset_state`.
    :meth:`step` checks that :meth:`reset` was called and that J̇ is given when the model needs
    it, then calls :meth:`_advance`. The constructor validates every parameter; the update
    validates nothing.

    Args:
        tau: Sampling period τ [s], finite and > 0.
        h: Step size h = τγ [-], finite and > 0. Default: ``traits.default_h``.
        gamma: ZD gain γ [1/s] instead of h.

    Raises:
        ConfigError: A parameter outside its range, or both h and gamma given.

    Warns:
        ZdpinWarning: h outside the model's stable range ``traits.stable_h``.
    """

    name: ClassVar[str]
    """Registry name, e.g. ``"tdtzd-u"``."""
    description: ClassVar[str]
    """One line for ``zdpin solvers``."""
    traits: SolverTraits = SolverTraits()
    """The model's traits (a class attribute; a model built from data may set its own)."""
    last_noise: FloatArray | None = None
    """The noise N_k the last :meth:`step` injected into the dynamics (None: the model has none)."""

    def __init__(self, *, tau: float, h: float | None = None, gamma: float | None = None) -> None:
        self.step_size = StepSize.resolve(tau, h, gamma, self.traits.default_h)
        self._check_stability(self.step_size.h)
        self._X: FloatArray | None = None
        self._k = 0

    def _check_stability(self, h: float) -> None:
        bounds = self.traits.stable_h
        if bounds is not None and not bounds[0] < h < bounds[1]:
            warnings.warn(
                f"h={h:g} is outside the stable range {bounds[0]:g} < h < {bounds[1]:g} "
                f"of solver '{self.name}'; the estimate may diverge",
                ZdpinWarning,
                stacklevel=3,
            )

    # -- parameters -------------------------------------------------------------------------

    @property
    def needs_jdot(self) -> bool:
        """Whether :meth:`step` uses J̇_k (the loop computes J̇ only then)."""
        return self.traits.needs_jdot

    @property
    def tau(self) -> float:
        """Sampling period τ [s]."""
        return self.step_size.tau

    @property
    def h(self) -> float:
        """Step size h = τγ [-] (NaN for solvers without a gain)."""
        return self.step_size.h

    @property
    def gamma(self) -> float:
        """ZD gain γ = h/τ [1/s] (NaN for solvers without a gain)."""
        return self.step_size.gamma

    @property
    def steps(self) -> int:
        """Number of :meth:`step` calls since the last :meth:`reset`."""
        return self._k

    @property
    def X(self) -> FloatArray:
        """The current estimate (a read-only view).

        Raises:
            StateError: Before :meth:`reset`.
        """
        X = self._X
        if X is None:
            raise self._not_reset()
        view = X.view()
        view.flags.writeable = False
        return view

    def __repr__(self) -> str:
        return f"{type(self).__name__}(tau={self.tau:g}, h={self.h:g})"

    # -- the interface ----------------------------------------------------------------------

    def reset(
        self,
        J0: ArrayLike,
        init: str | None = None,
        *,
        X0: ArrayLike | None = None,
        alpha: float | None = None,
    ) -> FloatArray:
        """Start (again) from J_0, clearing all history.

        Args:
            J0: Jacobian J_0 at t_0, shape (m, n), m ≤ n, full row rank.
            init: ``"pinv"`` (default): X_0 = J_0⁺ by SVD; ``"transpose"``: X_0 = αJ_0ᵀ, no
                inversion.
            X0: An explicit X_0, shape (n, m), instead of ``init``.
            alpha: α for ``init="transpose"``. Default 1/‖J_0 J_0ᵀ‖_F, which is at most
                1/σ_max(J_0)², so all eigenvalues of J_0 X_0 lie in (0, 1].

        Returns:
            X_0 (a new array).

        Raises:
            ConfigError: Bad shapes, non-finite values, an unknown ``init``, or options that do
                not go together.
        """
        J = _as_jacobian(J0)
        m, n = J.shape
        if X0 is not None:
            if init is not None:
                raise ConfigError(f"give either init={init!r} or X0, not both")
            if alpha is not None:
                raise ConfigError("alpha applies to init='transpose' only, not to X0")
            X = np.array(X0, dtype=np.float64, order="C")
            if X.shape != (n, m):
                raise ConfigError(f"X0 must have shape (n, m) = {(n, m)}, got {X.shape}")
            if not np.all(np.isfinite(X)):
                raise ConfigError("X0 contains non-finite values")
        else:
            choice = "pinv" if init is None else init
            if choice == "pinv":
                if alpha is not None:
                    raise ConfigError("alpha applies to init='transpose' only")
                X = np.ascontiguousarray(np.linalg.pinv(J))
            elif choice == "transpose":
                a = 1.0 / float(np.linalg.norm(J @ J.T)) if alpha is None else check_positive("alpha", alpha)
                X = np.ascontiguousarray(a * J.T)
            else:
                raise ConfigError(f"unknown init {choice!r}; choose one of {', '.join(INIT_CHOICES)} or pass X0")
        self._k = 0
        self._X = X
        self._reset_state(J, X)
        return X

    def estimate(self, J: FloatArray) -> FloatArray:
        """The estimate X_k in force at step k.

        For the ZD models this is the stored X_k (``J`` is ignored); for direct solvers
        (``pinv``, ``dls``) it is computed from J_k.

        Args:
            J: The Jacobian J_k, shape (m, n).

        Raises:
            StateError: Before :meth:`reset`.
        """
        X = self._X
        if X is None:
            raise self._not_reset()
        return X

    def step(self, J: FloatArray, Jdot: FloatArray | None = None) -> FloatArray:
        """Advance the estimate from X_k to X_{k+1}.

        Args:
            J: The Jacobian J_k at t_k, shape (m, n), float64.
            Jdot: Its time derivative J̇_k [1/s], shape (m, n); used only if
                :attr:`needs_jdot`, may be None otherwise.

        Returns:
            X_{k+1} (a new array).

        Raises:
            StateError: Before :meth:`reset`.
            ConfigError: ``Jdot`` is None and the model needs it.
        """
        X = self._X
        if X is None:
            raise self._not_reset()
        if Jdot is None and self.traits.needs_jdot:
            raise self._no_jdot()
        Xn = self._advance(X, J, Jdot)
        self._X = Xn
        self._k += 1
        return Xn

    # -- for subclasses ---------------------------------------------------------------------

    @abstractmethod
    def _advance(self, X: FloatArray, J: FloatArray, Jdot: FloatArray | None) -> FloatArray:
        """The model's update: X_{k+1} from X_k, J_k and J̇_k (:attr:`steps` is still k).

        Called by :meth:`step` after its checks; returns a new array (or X_k itself for the
        direct solvers) and must not write into X_k.
        """

    def _reset_state(self, J0: FloatArray, X0: FloatArray) -> None:  # noqa: B027
        """Set up history and buffers after :meth:`reset` set ``_X`` (default: nothing)."""

    def _not_reset(self) -> StateError:
        return StateError(f"solver '{self.name}' has no estimate yet; call reset(J0) first")

    def _no_jdot(self) -> ConfigError:
        return ConfigError(f"solver '{self.name}' needs Jdot (the time derivative of J), got None")


def _as_jacobian(J0: ArrayLike) -> FloatArray:
    J = np.array(J0, dtype=np.float64, order="C")
    if J.ndim != 2 or J.shape[0] < 1 or J.shape[0] > J.shape[1]:
        raise ConfigError(f"J0 must have shape (m, n) with 1 <= m <= n, got {J.shape}")
    if not np.all(np.isfinite(J)):
        raise ConfigError("J0 contains non-finite values")
    return J


# -- registry -----------------------------------------------------------------------------

_REGISTRY: dict[str, type[Solver]] = {}

S = TypeVar("S", bound=type[Solver])


def register(cls: S) -> S:
    """Class decorator: add a :class:`Solver` subclass to the registry under ``cls.name``.

    Raises:
        ConfigError: The name is taken by another class.
    """
    name = cls.name
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise ConfigError(f"solver name {name!r} is already registered by {_REGISTRY[name]!r}")
    _REGISTRY[name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove ``name`` from the registry (for throwaway models in tests and notebooks).

    Raises:
        UnknownNameError: No such solver.
    """
    solver_class(name)
    del _REGISTRY[name]


def solver_names() -> list[str]:
    """The registered solver names, sorted."""
    return sorted(_REGISTRY)


def solver_descriptions() -> dict[str, str]:
    """Map of every registered solver name (sorted) to its one-line description."""
    return {name: _REGISTRY[name].description for name in solver_names()}


def format_solvers() -> str:
    """The registry as a text table: every model's traits and description (``zdpin solvers``)."""
    rows = [("name", "h", "stable h", "order", "fixed point", "Jdot", "description")]
    for name in solver_names():
        cls = _REGISTRY[name]
        t = cls.traits
        h = f"{t.default_h:g}" if t.has_gain else ("1 fixed" if not math.isnan(t.default_h) else "-")
        stable = "-" if t.stable_h is None else f"({t.stable_h[0]:g}, {t.stable_h[1]:.4g})"
        order = "-" if t.order is None else f"tau^{t.order:g}"
        jdot = "known" if t.needs_jdot else "-"
        rows.append((name, h, stable, order, t.fixed_point, jdot, cls.description))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1] for r in rows)


def solver_class(name: str) -> type[Solver]:
    """The class registered under ``name``.

    Raises:
        UnknownNameError: No such solver; the message lists the names that exist.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownNameError(f"unknown solver {name!r}; available: {', '.join(solver_names())}") from None


def make_solver(name: str, **options: Any) -> Solver:
    """Construct the solver registered under ``name``.

    Args:
        name: A name from :func:`solver_names`, e.g. ``"tdtzd-u"``.
        **options: Constructor options, e.g. ``tau=1e-3, h=0.3`` or ``tau=1e-3, gamma=300.0``.

    Raises:
        UnknownNameError: No such solver; the message lists the names that exist.
        ConfigError: An option the solver does not take, or a value outside its range.
    """
    cls = solver_class(name)
    accepted, required = _options_of(cls.__init__)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ConfigError(f"solver {name!r} takes no option {', '.join(unknown)}; its options: {', '.join(accepted)}")
    missing = [p for p in required if p not in options]
    if missing:
        raise ConfigError(f"solver {name!r} needs option(s) {', '.join(missing)}")
    return cls(**options)


def _options_of(init: Callable[..., None]) -> tuple[list[str], list[str]]:
    params = [p for p in inspect.signature(init).parameters.values() if p.name != "self" and p.kind is p.KEYWORD_ONLY]
    return [p.name for p in params], [p.name for p in params if p.default is p.empty]
