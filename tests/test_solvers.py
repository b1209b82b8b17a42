"""Tests of zdpin.solvers: one contract over every registered solver, then each model's rule.

The smooth test Jacobian is J(t) = A + B sin ωt + C cos ωt with seeded random A and small
B, C (so that J(t) J_0ᵀ stays well conditioned: the chapter's models keep X in the row space
of J_0, see ``test_chapter_models_stay_in_row_space_of_J0``).
"""

from __future__ import annotations

import functools
import inspect
import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from zdpin.errors import ConfigError, StateError, UnknownNameError, ZdpinWarning
from zdpin.solvers import (
    Solver,
    SolverTraits,
    make_solver,
    register,
    solver_class,
    solver_descriptions,
    solver_names,
    unregister,
)

Array = np.ndarray

# The chapter's models and the library's own: the registry holds at least these. Everything the
# contract below checks is derived from each model's traits, never from this list.
CHAPTER_ZD = ["ctzd", "edtzd-k", "edtzd-u", "newton", "tdtzd-k", "tdtzd-u"]
EXPECTED = sorted([*CHAPTER_ZD, "dls", "gd", "pinv", "zd-mp-k", "zd-mp-u"])


def traits(name: str) -> SolverTraits:
    return solver_class(name).traits


def tracking_bound(t: SolverTraits) -> float:
    """Steady-state ‖J_k X_k − I‖ a model must reach at τ = 1e-3 on the test J, from its traits
    (measured values in brackets, 2×5 / 3×7)."""
    if t.order is not None:
        return 1e-4 if t.order >= 2 else 5e-3  # newton's O(τ) lag [1.1e-3 / 8.5e-4]
    return {
        "exact": 1e-12,  # pinv
        "damped": 1e-3,  # λ²/σ_min² with λ = 1e-2 [2.1e-4 / 7.8e-5]
    }.get(t.fixed_point, 0.5)  # no order: no J̇ term, lags (gd [0.17 / 0.07])


# -- test data -------------------------------------------------------------------------------


def smooth_jacobian(
    m: int, n: int, *, omega: float = 4.0, amp: float = 0.1, seed: int = 0
) -> tuple[Callable[[Array], Array], Callable[[Array], Array]]:
    """J(t) = A + B sin ωt + C cos ωt and its analytic J̇(t), vectorised over t."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((m, n))
    B = amp * rng.standard_normal((m, n))
    C = amp * rng.standard_normal((m, n))

    def J(t: Array) -> Array:
        s = np.asarray(t, dtype=float)[..., None, None]
        return A + B * np.sin(omega * s) + C * np.cos(omega * s)

    def Jdot(t: Array) -> Array:
        s = np.asarray(t, dtype=float)[..., None, None]
        return omega * (B * np.cos(omega * s) - C * np.sin(omega * s))

    return J, Jdot


@functools.lru_cache(maxsize=16)
def samples(m: int, n: int, tau: float, span: float) -> tuple[Array, Array]:
    """J_k and J̇_k at t_k = kτ, k = 0 … span/τ (cached; treat as read-only)."""
    J, Jdot = smooth_jacobian(m, n)
    t = np.arange(round(span / tau) + 1) * tau
    return J(t), Jdot(t)


def run_loop(s: Solver, Js: Array, Jds: Array) -> Array:
    """The control loop's order: X_k = estimate(J_k), then step(J_k, J̇_k). Returns all X_k."""
    K, m, n = Js.shape
    Xs = np.empty((K, n, m))
    s.reset(Js[0])
    needs = s.needs_jdot
    for k in range(K):
        Xs[k] = s.estimate(Js[k])
        s.step(Js[k], Jds[k] if needs else None)
    return Xs


def fro(A: Array) -> Array:
    return np.linalg.norm(A, axis=(-2, -1))


def right_inverse_residual(Js: Array, Xs: Array) -> Array:
    return fro(Js @ Xs - np.eye(Js.shape[-2]))


def min_norm_residual(Js: Array, Xs: Array) -> Array:
    JT = np.swapaxes(Js, -1, -2)
    return fro(Xs @ Js @ JT - JT)


def steady_max(r: Array) -> float:
    return float(r[len(r) // 2 :].max())


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


# -- registry ----------------------------------------------------------------------------------


def test_registry_lists_every_model() -> None:
    assert set(EXPECTED) <= set(solver_names()) and solver_names() == sorted(solver_names())
    descriptions = solver_descriptions()
    assert list(descriptions) == solver_names()
    for name, text in descriptions.items():
        assert text and "\n" not in text and len(text) <= 90, name
    for name in ["dls", "gd", "zd-mp-k", "zd-mp-u"]:
        assert "beyond the chapter" in descriptions[name]


def test_unknown_name_lists_every_name() -> None:
    with pytest.raises(UnknownNameError) as info:
        make_solver("foo", tau=1e-3)
    message = str(info.value)
    assert message.startswith("unknown solver 'foo'; available: ")
    for name in solver_names():
        assert name in message
    assert isinstance(info.value, LookupError)


def test_make_solver_rejects_unknown_and_missing_options() -> None:
    with pytest.raises(ConfigError, match=r"substeps.*its options: tau, h, gamma"):
        make_solver("newton", tau=1e-3, substeps=3)
    with pytest.raises(ConfigError, match=r"needs option.*tau"):
        make_solver("edtzd-u", h=0.3)


# -- the contract, over every registered solver ---------------------------------------------


@pytest.mark.parametrize("shape", [(2, 5), (3, 7)])
@pytest.mark.parametrize("name", solver_names())
def test_contract_tracks_smooth_time_varying_jacobian(name: str, shape: tuple[int, int]) -> None:
    m, n = shape
    Js, Jds = samples(m, n, 1e-3, 0.5)
    s = make_solver(name, tau=1e-3)
    Xs = run_loop(s, Js, Jds)
    r = right_inverse_residual(Js, Xs)
    assert np.all(np.isfinite(r))
    assert steady_max(r) < tracking_bound(s.traits)


@pytest.mark.parametrize("name", solver_names())
def test_contract_shapes_types_and_history(name: str) -> None:
    Js, Jds = samples(3, 7, 1e-3, 0.5)
    s = make_solver(name, tau=1e-3)
    assert isinstance(s, Solver) and s.name == name
    assert isinstance(s.needs_jdot, bool)
    assert s.tau == 1e-3
    X0 = s.reset(Js[0])
    assert X0.shape == (7, 3) and X0.dtype == np.float64
    np.testing.assert_allclose(X0, np.linalg.pinv(Js[0]), atol=1e-14)
    assert s.steps == 0
    kept = []
    for k in range(12):
        X = s.estimate(Js[k])
        assert X.shape == (7, 3)
        Xn = s.step(Js[k], Jds[k] if s.needs_jdot else None)
        assert Xn.shape == (7, 3) and Xn.dtype == np.float64
        kept.append((Xn, Xn.copy()))
    assert s.steps == 12
    for Xn, copy in kept:  # the solver never writes into arrays it handed out
        np.testing.assert_array_equal(Xn, copy)
    with pytest.raises(ValueError):
        s.X[0, 0] = 1.0  # read-only view


@pytest.mark.parametrize("name", solver_names())
def test_contract_reset_clears_history(name: str) -> None:
    Js, Jds = samples(2, 5, 1e-3, 0.5)
    s = make_solver(name, tau=1e-3)
    first = run_loop(s, Js[:40], Jds[:40])
    second = run_loop(s, Js[:40], Jds[:40])
    fresh = run_loop(make_solver(name, tau=1e-3), Js[:40], Jds[:40])
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, fresh)


@pytest.mark.parametrize("name", solver_names())
def test_contract_jdot(name: str) -> None:
    Js, Jds = samples(2, 5, 1e-3, 0.5)
    s = make_solver(name, tau=1e-3)
    if s.needs_jdot:
        s.reset(Js[0])
        with pytest.raises(ConfigError, match="needs Jdot"):
            for k in range(5):
                s.step(Js[k], None)
    else:  # J̇-unknown solvers never look at Jdot
        with_none = run_loop(s, Js[:20], np.full_like(Jds[:20], np.nan))
        s.reset(Js[0])
        for k in range(20):
            np.testing.assert_array_equal(s.estimate(Js[k]), with_none[k])
            s.step(Js[k], None)


@pytest.mark.parametrize("name", solver_names())
def test_contract_step_before_reset_raises(name: str) -> None:
    s = make_solver(name, tau=1e-3)
    J = np.eye(2, 4)
    with pytest.raises(StateError, match="reset"):
        s.step(J, np.zeros_like(J))
    with pytest.raises(StateError):
        _ = s.X


@pytest.mark.parametrize("name", solver_names())
def test_contract_gain_properties(name: str) -> None:
    s = make_solver(name, tau=2e-3)
    t = s.traits
    if math.isnan(t.default_h):  # no gain at all (direct solvers)
        assert not t.has_gain and math.isnan(s.h) and math.isnan(s.gamma)
    else:
        assert s.h == t.default_h and s.gamma == pytest.approx(s.h / 2e-3)
    if t.has_gain:
        assert s.h == t.default_h and (t.stable_h is None or t.stable_h[0] < s.h < t.stable_h[1])
        other = t.default_h * 0.9
        assert make_solver(name, tau=2e-3, h=other).h == other


# -- convergence orders ------------------------------------------------------------------------


def ordered() -> list[str]:
    return [n for n in solver_names() if traits(n).order is not None]


def order_band(order: float) -> tuple[tuple[float, ...], float, float]:
    """The τ values, run length [s] and slope tolerance for a model of residual order ``order``.

    Up to τ³ the slope is fitted over τ = 1e-2 … 1e-4 on 1 s (±0.3). Higher orders reach roundoff
    there, and at τ = 1e-2 their small stable h leaves start-up transients in a short run: τ = 5e-3 …
    1e-3 on 2 s (±0.4), see ``docs/theory.md#zead``."""
    if order <= 3:
        return (1e-2, 1e-3, 1e-4), 1.0, 0.3
    return (5e-3, 2.5e-3, 1e-3), 2.0, 0.4


def loglog_slope(taus: tuple[float, ...], values: list[float]) -> float:
    return float(np.polyfit(np.log10(taus), np.log10(values), 1)[0])


def measured_slopes(name: str, taus: tuple[float, ...], span: float) -> tuple[float, float, list[float]]:
    """Slopes of max steady-state ‖J_k X_k − I‖ and ‖X J Jᵀ − Jᵀ‖ over the second half of a run
    of ``span`` seconds at the model's default h, and the residuals."""
    residual, min_norm = [], []
    for tau in taus:
        Js, Jds = samples(2, 5, tau, span)
        Xs = run_loop(make_solver(name, tau=tau), Js, Jds)
        residual.append(steady_max(right_inverse_residual(Js, Xs)))
        min_norm.append(steady_max(min_norm_residual(Js, Xs)))
    return loglog_slope(taus, residual), loglog_slope(taus, min_norm), residual


@pytest.mark.parametrize("name", ordered())
def test_convergence_order(name: str) -> None:
    """The residual scales as τ^order (the model's trait)."""
    t = traits(name)
    assert t.order is not None
    taus, span, tol = order_band(t.order)
    slope, min_norm_slope, residual = measured_slopes(name, taus, span)
    assert min(residual) > 1e-12  # well above roundoff, so the slope is honest
    assert slope == pytest.approx(t.order, abs=tol)
    if t.fixed_point == "Moore-Penrose":  # it tracks J⁺ itself: the min-norm residual falls too
        assert min_norm_slope == pytest.approx(t.order, abs=tol)


def right_inverse_models() -> list[str]:
    return [n for n in solver_names() if traits(n).fixed_point == "right inverse"]


@pytest.mark.parametrize("name", right_inverse_models())
def test_chapter_models_stay_in_row_space_of_J0(name: str) -> None:
    """Every chapter rule has the form X_{k+1} = Σ X_j M_j, so X_k keeps the column space of
    X_0 = J_0⁺: X_k → J_0ᵀ (J_k J_0ᵀ)⁻¹, a right inverse, not J_k⁺ (min-norm residual stays)."""
    Js, Jds = samples(2, 5, 1e-3, 0.5)
    Xs = run_loop(make_solver(name, tau=1e-3), Js, Jds)
    J0 = Js[0]
    off_row_space = np.eye(5) - np.linalg.pinv(J0) @ J0
    assert fro(off_row_space @ Xs).max() < 1e-12
    oblique = J0.T @ np.linalg.inv(Js @ J0.T)
    assert steady_max(fro(Xs - oblique)) < 10 * tracking_bound(traits(name))
    assert steady_max(min_norm_residual(Js, Xs)) > 0.1


# -- each rule pinned by hand on fixed random matrices --------------------------------------


@pytest.fixture
def sequence(rng: np.random.Generator) -> tuple[list[Array], list[Array], Array]:
    """J_0 … J_9 (a random walk), J̇_0 … J̇_9 and a start X_0 = J_0⁺ + perturbation."""
    J = [rng.standard_normal((3, 6))]
    for _ in range(9):
        J.append(J[-1] + 0.05 * rng.standard_normal((3, 6)))
    Jd = [rng.standard_normal((3, 6)) for _ in range(10)]
    X0 = np.linalg.pinv(J[0]) + 0.05 * rng.standard_normal((6, 3))
    return J, Jd, X0


def run_steps(name: str, J: list[Array], Jd: list[Array], X0: Array, **kw: float) -> list[Array]:
    s = make_solver(name, **kw)
    X = [s.reset(J[0], X0=X0)]
    for k in range(len(J)):
        X.append(s.step(J[k], Jd[k]))
    return X


def assert_close(actual: Array, expected: Array) -> None:
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-14 * np.abs(expected).max())


def zd_residual(X: Array, J: Array) -> Array:
    return X @ J @ X - X


def test_newton_rule(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    X = run_steps("newton", J, Jd, X0, tau=1e-2)
    for k in range(len(J)):
        assert_close(X[k + 1], 2 * X[k] - X[k] @ J[k] @ X[k])


def test_euler_known_rule(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    tau, h = 1e-2, 0.4
    X = run_steps("edtzd-k", J, Jd, X0, tau=tau, h=h)
    for k in range(len(J)):
        expected = X[k] - tau * X[k] @ Jd[k] @ X[k] - h * zd_residual(X[k], J[k])
        assert_close(X[k + 1], expected)


def test_euler_unknown_rule_starts_with_J_minus_1_equal_J0(
    sequence: tuple[list[Array], list[Array], Array],
) -> None:
    J, Jd, X0 = sequence
    h = 0.4
    X = run_steps("edtzd-u", J, Jd, X0, tau=1e-2, h=h)
    assert_close(X[1], X0 - h * zd_residual(X0, J[0]))  # J_{−1} = J_0: no difference term
    for k in range(1, len(J)):
        expected = X[k] - X[k] @ (J[k] - J[k - 1]) @ X[k] - h * zd_residual(X[k], J[k])
        assert_close(X[k + 1], expected)


def taylor_expected(J: list[Array], tauJd: Callable[[int], Array], X0: Array, h: float) -> list[Array]:
    """The SPEC's Taylor rule with its start, written out term by term."""
    X = [X0]
    X.append(2 * X[0] - X[0] @ J[0] @ X[0])  # X_1: Newton
    X.append(2 * X[1] - X[1] @ J[1] @ X[1])  # X_2: Newton
    for k in range(2, len(J)):
        X.append(
            -X[k] @ tauJd(k) @ X[k]
            - h * zd_residual(X[k], J[k])  # h-term: X J X − X (the chapter misprints it)
            + 1.5 * X[k]
            - X[k - 1]
            + 0.5 * X[k - 2]
        )
    return X


def test_taylor_known_rule_and_start(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    tau, h = 1e-2, 0.3
    X = run_steps("tdtzd-k", J, Jd, X0, tau=tau, h=h)
    expected = taylor_expected(J, lambda k: tau * Jd[k], X0, h)
    for actual, want in zip(X, expected, strict=True):
        assert_close(actual, want)
    # The data discriminate: the misprinted h-term (J̇ in place of J) gives another X_3.
    k = 2
    misprint = -tau * X[k] @ Jd[k] @ X[k] - h * zd_residual(X[k], Jd[k]) + 1.5 * X[k] - X[k - 1] + 0.5 * X[k - 2]
    assert fro(misprint - X[3]) > 1e-3


def test_taylor_unknown_rule_and_start(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    h = 0.3

    def tauJd(k: int) -> Array:
        if k == 2:  # J_{k−3} does not exist yet
            return J[2] - J[1]
        return (11 * J[k] - 18 * J[k - 1] + 9 * J[k - 2] - 2 * J[k - 3]) / 6

    X = run_steps("tdtzd-u", J, [np.full_like(j, np.nan) for j in Jd], X0, tau=1e-2, h=h)
    expected = taylor_expected(J, tauJd, X0, h)
    for actual, want in zip(X, expected, strict=True):  # 10 steps: the J ring turns twice
        assert_close(actual, want)


def zd_mp_expected(X: Array, J: Array, D: Array, h: float) -> Array:
    """X + τẊ with Ẋ J Jᵀ = J̇ᵀ − X (J̇ Jᵀ + J J̇ᵀ) − γ (X J Jᵀ − Jᵀ), D = τJ̇."""
    A = J @ J.T
    rhs = D.T - X @ (D @ J.T + J @ D.T) - h * (X @ A - J.T)
    return X + rhs @ np.linalg.inv(A)


def test_zd_mp_rules(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    tau, h = 1e-2, 0.5
    Xk = run_steps("zd-mp-k", J, Jd, X0, tau=tau, h=h)
    Xu = run_steps("zd-mp-u", J, Jd, X0, tau=tau, h=h)
    for k in range(len(J)):
        np.testing.assert_allclose(Xk[k + 1], zd_mp_expected(Xk[k], J[k], tau * Jd[k], h), atol=1e-12)
        D = J[k] - J[k - 1] if k else np.zeros_like(J[0])  # J_{−1} = J_0
        np.testing.assert_allclose(Xu[k + 1], zd_mp_expected(Xu[k], J[k], D, h), atol=1e-12)


def test_gd_rule(sequence: tuple[list[Array], list[Array], Array]) -> None:
    J, Jd, X0 = sequence
    h = 0.7
    X = run_steps("gd", J, Jd, X0, tau=1e-2, h=h)
    Xraw = run_steps("gd", J, Jd, X0, tau=1e-2, h=1e-3, normalize=False)
    for k in range(len(J)):
        A = J[k] @ J[k].T
        step = (X[k] @ A - J[k].T) @ A
        assert_close(X[k + 1], X[k] - h / np.sum(A * A) * step)
        assert_close(Xraw[k + 1], Xraw[k] - 1e-3 * (Xraw[k] @ A - J[k].T) @ A)


def test_ctzd_matches_fine_integration(sequence: tuple[list[Array], list[Array], Array]) -> None:
    """One ctzd sample is RK4 (4th order in substeps) of Getz–Marsden over J_k + s J̇_k."""
    J, Jd, X0 = sequence
    tau, h = 1e-2, 0.8
    gamma, N = h / tau, 20000
    dt = tau / N
    X = X0.copy()
    for i in range(N):  # midpoint rule, independent of the solver's RK4
        Jm = J[0] + (i + 0.5) * dt * Jd[0]
        Xm = X + 0.5 * dt * (-X @ Jd[0] @ X - gamma * (X @ Jm @ X - X))
        X = X + dt * (-Xm @ Jd[0] @ Xm - gamma * (Xm @ Jm @ Xm - Xm))
    errors = []
    for substeps in (8, 16, 32):
        s = make_solver("ctzd", tau=tau, h=h, substeps=substeps)
        s.reset(J[0], X0=X0)
        errors.append(np.abs(s.step(J[0], Jd[0]) - X).max())
    assert errors[2] < 1e-9
    assert errors[0] / errors[1] > 12 and errors[1] / errors[2] > 12  # ≈ 2⁴


def test_direct_solvers(rng: np.random.Generator) -> None:
    J = rng.standard_normal((3, 7))
    pinv = make_solver("pinv", tau=1e-3)
    pinv.reset(J)
    np.testing.assert_allclose(pinv.estimate(J), np.linalg.pinv(J), atol=1e-14)
    X = pinv.estimate(J)
    assert pinv.step(J) is X  # step is a no-op for direct solvers
    for damping, tol in [(1e-2, 1e-3), (1e-4, 1e-7), (1e-7, 1e-12)]:
        dls = make_solver("dls", tau=1e-3, damping=damping)
        dls.reset(J)
        X = dls.estimate(J)
        np.testing.assert_allclose(X, J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(3)))
        assert fro(X - np.linalg.pinv(J)) < tol


# -- fixed J -------------------------------------------------------------------------------------

FIXED_KW: dict[str, dict[str, float]] = {"dls": {"damping": 1e-8}}


@pytest.mark.parametrize("init", ["perturbed", "transpose"])
@pytest.mark.parametrize("name", solver_names())
def test_fixed_jacobian_converges_to_a_right_inverse(name: str, init: str, rng: np.random.Generator) -> None:
    J = rng.standard_normal((3, 7))
    Jdot = np.zeros_like(J)
    s = make_solver(name, tau=1e-3, **FIXED_KW.get(name, {}))
    if init == "perturbed":
        X0 = s.reset(J, X0=np.linalg.pinv(J) + 0.05 * rng.standard_normal((7, 3)))
    else:
        X0 = s.reset(J, init="transpose")
        np.testing.assert_allclose(X0, J.T / np.linalg.norm(J @ J.T))
    for _ in range(3000):
        X = s.estimate(J)
        s.step(J, Jdot)
    X = s.estimate(J)
    assert fro(J @ X - np.eye(3)) < 1e-10
    if s.traits.fixed_point == "right inverse":  # the one with the column space of X_0
        np.testing.assert_allclose(X, X0 @ np.linalg.inv(J @ X0), atol=1e-10)
    else:  # pinv, dls (λ → 0), gd, zd-mp: the Moore–Penrose inverse itself
        np.testing.assert_allclose(X, np.linalg.pinv(J), atol=1e-10)


def bounded_models() -> list[str]:
    return [n for n in solver_names() if traits(n).has_gain and traits(n).stable_h is not None]


def make_unchecked(name: str, h: float, tau: float = 1e-3) -> Solver:
    """The model at an h outside its stable range: warned (chapter) or refused unless asked."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        try:
            return make_solver(name, tau=tau, h=h)
        except ConfigError as exc:
            assert "stable" in str(exc)
            return make_solver(name, tau=tau, h=h, check_h=False)


@pytest.mark.parametrize("name", bounded_models())
def test_documented_stable_range(name: str, rng: np.random.Generator) -> None:
    """Just inside the model's stable interval of h (its trait) it converges, just outside not."""
    t = traits(name)
    assert t.stable_h is not None
    hi = t.stable_h[1]
    J = rng.standard_normal((2, 5))
    X0 = np.linalg.pinv(J) + 1e-3 * rng.standard_normal((5, 2))
    for h, converges in [(0.95 * hi, True), (1.05 * hi, False)]:
        s = make_unchecked(name, h)
        s.reset(J, X0=X0)
        with np.errstate(all="ignore"):
            for _ in range(4000):
                X = s.step(J, np.zeros_like(J))
            r = fro(J @ X - np.eye(2))
        assert (r < 1e-8) if converges else not (r < 1e-3), (h, r)


# -- the contract picks up a new model ----------------------------------------------------------


def _contract() -> list[tuple[Callable[..., None], Callable[[str], bool]]]:
    """Every test above that is parametrized over the registry, with the trait test that selects
    its models (the same selection the parametrization makes)."""
    everyone: Callable[[str], bool] = lambda name: True  # noqa: E731
    return [
        (test_contract_tracks_smooth_time_varying_jacobian, everyone),
        (test_contract_shapes_types_and_history, everyone),
        (test_contract_reset_clears_history, everyone),
        (test_contract_jdot, everyone),
        (test_contract_step_before_reset_raises, everyone),
        (test_contract_gain_properties, everyone),
        (test_convergence_order, lambda name: name in ordered()),
        (test_chapter_models_stay_in_row_space_of_J0, lambda name: name in right_inverse_models()),
        (test_fixed_jacobian_converges_to_a_right_inverse, everyone),
        (test_documented_stable_range, lambda name: name in bounded_models()),
        (test_unstable_h_warns_or_is_refused, lambda name: name in bounded_models()),
    ]


def run_contract(name: str) -> int:
    """Run every contract test that selects ``name``, over its other parameters; return how many."""
    done = 0
    for fn, selects in _contract():
        if not selects(name):
            continue
        grids = [m.args for m in getattr(fn, "pytestmark", []) if m.name == "parametrize" and m.args[0] != "name"]
        wants_rng = "rng" in inspect.signature(fn).parameters
        for combo in itertools.product(*[values for _, values in grids]):
            kwargs = {argname: value for (argname, _), value in zip(grids, combo, strict=True)}
            if wants_rng:
                kwargs["rng"] = np.random.default_rng(1234)
            fn(name=name, **kwargs)
            done += 1
    return done


class ThrowawayEuler(Solver):
    """The Euler J̇-unknown rule written from scratch in one class: traits and one update."""

    name = "throwaway-euler"
    description = "a throwaway model for the contract test"
    traits = SolverTraits(stable_h=(0.0, 2.0), order=2.0, history=1)

    def _reset_state(self, J0: Array, X0: Array) -> None:
        self._Jprev = J0.copy()

    def _advance(self, X: Array, J: Array, Jdot: Array | None) -> Array:
        D, self._Jprev = J - self._Jprev, J.copy()
        out: Array = X - X @ D @ X - self.h * (X @ J @ X - X)
        return out


class ThrowawayLiar(ThrowawayEuler):
    """The same rule claiming an order it does not have."""

    name = "throwaway-liar"
    traits = replace(ThrowawayEuler.traits, order=3.0)


def test_contract_suite_picks_up_a_new_model() -> None:
    register(ThrowawayEuler)
    try:
        assert "throwaway-euler" in solver_names()
        # 11 contract tests; tracking (2 shapes) and the fixed-J test (2 starts) run twice
        assert run_contract("throwaway-euler") == 13
    finally:
        unregister("throwaway-euler")
    assert "throwaway-euler" not in solver_names()
    register(ThrowawayLiar)  # the suite is not vacuous: a wrong trait fails it
    try:
        with pytest.raises(AssertionError):
            test_convergence_order("throwaway-liar")
    finally:
        unregister("throwaway-liar")


# -- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.0, -1e-3, math.nan, math.inf, "fast"])
@pytest.mark.parametrize("name", ["edtzd-u", "newton", "pinv"])
def test_bad_tau(name: str, tau: object) -> None:
    with pytest.raises(ConfigError, match=r"tau must be a finite number > 0 \[s\], got") as info:
        make_solver(name, tau=tau)
    assert repr(tau) in str(info.value)


@pytest.mark.parametrize("h", [0.0, -0.3, math.nan, math.inf])
def test_bad_h_and_gamma(h: float) -> None:
    with pytest.raises(ConfigError, match="h must be a finite number > 0") as info:
        make_solver("tdtzd-u", tau=1e-3, h=h)
    assert repr(h) in str(info.value)
    with pytest.raises(ConfigError, match="gamma must be a finite number > 0"):
        make_solver("tdtzd-u", tau=1e-3, gamma=h)


def test_h_or_gamma_not_both() -> None:
    with pytest.raises(ConfigError, match=r"not both.*h=0\.3, gamma=300\.0"):
        make_solver("tdtzd-u", tau=1e-3, h=0.3, gamma=300.0)
    s = make_solver("tdtzd-u", tau=1e-3, gamma=300.0)
    assert s.h == pytest.approx(0.3) and s.gamma == pytest.approx(300.0)
    assert make_solver("edtzd-u", tau=1e-3).h == 0.3  # the default


@pytest.mark.parametrize("name", bounded_models())
def test_unstable_h_warns_or_is_refused(name: str) -> None:
    t = traits(name)
    assert t.stable_h is not None
    hi = t.stable_h[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_solver(name, tau=1e-3, h=0.9 * hi)
    for h_bad in (hi, 1.2 * hi):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ZdpinWarning)
            try:
                make_solver(name, tau=1e-3, h=h_bad)
            except ConfigError as exc:  # the ZeaD models refuse it, giving the interval
                assert f"h={h_bad:g}" in str(exc) and f"{hi:.4g}" in str(exc)
                continue
        assert any(f"h={h_bad:g} is outside the stable range" in str(w.message) for w in caught)


def test_newton_has_h_one() -> None:
    assert make_solver("newton", tau=1e-3).h == 1.0
    assert make_solver("newton", tau=1e-3, h=1.0).gamma == pytest.approx(1e3)
    make_solver("newton", tau=1e-3, gamma=1e3)
    with pytest.raises(ConfigError, match=r"h = 1 fixed; got h=0\.5"):
        make_solver("newton", tau=1e-3, h=0.5)
    with pytest.raises(ConfigError, match=r"gamma=300\.0"):
        make_solver("newton", tau=1e-3, gamma=300.0)


def test_model_options() -> None:
    for bad in [0, 1.5, True]:
        with pytest.raises(ConfigError, match="substeps must be an integer >= 1"):
            make_solver("ctzd", tau=1e-3, substeps=bad)
    with pytest.warns(ZdpinWarning, match="RK4"):
        make_solver("ctzd", tau=1e-3, h=6.0, substeps=2)
    with pytest.raises(ConfigError, match=r"damping must be a finite number > 0, got -0\.1"):
        make_solver("dls", tau=1e-3, damping=-0.1)
    with pytest.raises(ConfigError, match="normalize must be True or False"):
        make_solver("gd", tau=1e-3, normalize="yes")
    s = make_solver("gd", tau=1e-3, h=1.0, normalize=False)
    with pytest.warns(ZdpinWarning, match="sigma_max"):
        s.reset(3 * np.eye(2, 4))


def test_reset_validation() -> None:
    s = make_solver("edtzd-u", tau=1e-3)
    J = np.arange(10.0).reshape(2, 5) + np.eye(2, 5)
    with pytest.raises(ConfigError, match=r"J0 must have shape \(m, n\) with 1 <= m <= n"):
        s.reset(J.T)
    with pytest.raises(ConfigError, match="J0 must have shape"):
        s.reset(np.ones(5))
    with pytest.raises(ConfigError, match="non-finite"):
        s.reset(np.where(J > 3, np.nan, J))
    with pytest.raises(ConfigError, match=r"X0 must have shape \(n, m\) = \(5, 2\), got \(2, 5\)"):
        s.reset(J, X0=J)
    with pytest.raises(ConfigError, match="unknown init 'svd'; choose one of pinv, transpose"):
        s.reset(J, init="svd")
    with pytest.raises(ConfigError, match="not both"):
        s.reset(J, init="pinv", X0=J.T)
    with pytest.raises(ConfigError, match="alpha applies"):
        s.reset(J, alpha=0.1)
    with pytest.raises(ConfigError, match="alpha must be a finite number > 0"):
        s.reset(J, init="transpose", alpha=-1.0)
    np.testing.assert_allclose(s.reset(J, init="transpose", alpha=0.1), 0.1 * J.T)


# -- the history object and the trait table ----------------------------------------------------


def test_history_ring() -> None:
    from zdpin.solvers import History

    h = History(3, (2, 2))
    assert h.count == 0
    with pytest.raises(IndexError, match="holds 0 arrays"):
        h[0]
    for k in range(5):
        h.push(np.full((2, 2), float(k)))
    assert h.count == 5 and [h[j][0, 0] for j in range(3)] == [4.0, 3.0, 2.0]
    w = h.weights([1.0, -2.0, 0.5])
    np.testing.assert_array_equal(h.combine(w), np.full((2, 2), 4.0 - 6.0 + 1.0))
    h.push(np.full((2, 2), 5.0))  # the ring turns: weights follow the newest
    np.testing.assert_array_equal(h.combine(w), np.full((2, 2), 5.0 - 8.0 + 1.5))
    h.fill(np.ones((2, 2)))
    assert h.count == 3 and h.combine(h.weights([1.0, 1.0, 1.0]))[0, 0] == 3.0
    h.clear()
    assert h.count == 0
    with pytest.raises(ConfigError, match="at most 3 coefficients"):
        h.weights([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ConfigError, match="at least one array"):
        History(0, (2,))


def test_trait_table_and_trait_validation() -> None:
    from zdpin.solvers import format_solvers

    lines = format_solvers().splitlines()
    assert lines[0].split()[:5] == ["name", "h", "stable", "h", "order"]
    rows = {line.split()[0]: line for line in lines[1:]}
    assert set(rows) == set(solver_names())
    assert "(0, 0.2808)" in rows["zead5-u"] and "tau^4" in rows["zead5-u"] and "1 fixed" in rows["newton"]
    assert "Moore-Penrose" in rows["zd-mp-k"] and "exact" in rows["pinv"] and "damped" in rows["dls"]
    with pytest.raises(ConfigError, match="fixed_point must be one of right inverse, Moore-Penrose"):
        SolverTraits(fixed_point="left inverse")
    with pytest.raises(ConfigError, match="needs a default_h"):
        SolverTraits(default_h=math.nan)
    with pytest.raises(ConfigError, match="stable_h must be an interval"):
        SolverTraits(stable_h=(1.0, 0.5))
