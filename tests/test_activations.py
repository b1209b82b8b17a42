"""Tests of zdpin.activations, zdpin.noise and the ZD options of the solvers (activation, integral, noise)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from test_solvers import run_loop, samples

from zdpin.activations import ACTIVATIONS, Activation, parse_activation
from zdpin.errors import ConfigError, UnknownNameError, ZdpinWarning
from zdpin.noise import Constant, Harmonic, Linear, Uniform, parse_noise
from zdpin.solvers import ZeaDUnknown, make_solver, solver_class, solver_names
from zdpin.solvers.formulas import TAYLOR

Array = np.ndarray

_POS = np.linspace(0.005, 3.0, 600)
E = np.concatenate([-_POS[::-1], [0.0], _POS])  # exactly symmetric about 0


def option_models() -> list[str]:
    return [n for n in solver_names() if solver_class(n).traits.zd_options]


# -- activations ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "formula"),
    [
        ("linear", lambda e: e),
        ("power:3", lambda e: e**3),
        ("power:5", lambda e: e**5),
        ("sigmoid:4", lambda e: (1 - np.exp(-4 * e)) / (1 + np.exp(-4 * e))),
        (
            "power-sigmoid:3,4",
            lambda e: np.where(
                np.abs(e) >= 1,
                e**3,
                (1 + np.exp(-4.0)) / (1 - np.exp(-4.0)) * (1 - np.exp(-4 * e)) / (1 + np.exp(-4 * e)),
            ),
        ),
        ("sinh:1.5", lambda e: np.exp(1.5 * e) - np.exp(-1.5 * e)),
        ("sign-bi-power:0.5", lambda e: 0.5 * (np.abs(e) ** 0.5 + np.abs(e) ** 2) * np.sign(e)),
        ("sign-bi-power:0.3", lambda e: 0.5 * (np.abs(e) ** 0.3 + np.abs(e) ** (1 / 0.3)) * np.sign(e)),
    ],
)
def test_activation_formula_and_properties(spec: str, formula: object) -> None:
    phi = parse_activation(spec)
    np.testing.assert_allclose(phi(E), formula(E), rtol=1e-12, atol=1e-15)  # type: ignore[operator]
    assert phi(np.zeros(3)).tolist() == [0.0, 0.0, 0.0]  # φ(0) = 0
    np.testing.assert_array_equal(phi(-E), -phi(E))  # odd
    assert np.all(np.diff(phi(E)) > 0)  # strictly increasing
    M = np.array([[0.3, -2.0], [1.5, 0.0]])
    np.testing.assert_array_equal(phi(M), np.reshape(phi(M.ravel()), (2, 2)))  # elementwise
    # the slope at 0 it declares is the measured one (∞ for sign-bi-power: it grows without bound)
    d = 1e-7
    measured = (phi(np.array([d]))[0] - phi(np.array([-d]))[0]) / (2 * d)
    if math.isinf(phi.slope_at_zero):
        assert measured > 1e3
    else:
        assert measured == pytest.approx(phi.slope_at_zero, rel=1e-6, abs=1e-9)


def test_activation_parsing_and_validation() -> None:
    assert parse_activation(None).is_linear and parse_activation("linear").is_linear
    assert parse_activation("power").params == (3.0,)
    assert parse_activation("power-sigmoid:5").params == (5.0, 4.0)
    assert str(parse_activation("sign-bi-power:0.25")) == "sign-bi-power:0.25"
    assert parse_activation(Activation("sinh", (2.0,))) == Activation("sinh", (2.0,))
    assert set(ACTIVATIONS) == {"linear", "power", "sigmoid", "power-sigmoid", "sinh", "sign-bi-power"}
    with pytest.raises(UnknownNameError, match="unknown activation 'tanh'; available: linear, power"):
        parse_activation("tanh")
    for bad, message in [
        ("power:2", "odd integer >= 3, got 2"),
        ("power:1", "odd integer >= 3, got 1"),
        ("power:3.5", "odd integer >= 3"),
        ("sigmoid:0", "xi must be a finite number > 0, got 0"),
        ("sinh:-1", "xi must be a finite number > 0"),
        ("sign-bi-power:1", r"r must lie in \(0, 1\), got 1"),
        ("sign-bi-power:0", r"r must lie in \(0, 1\)"),
        ("power:x", "parameter 'x' is not a number"),
        ("linear:2", r"takes parameters \(none\)"),
        ("sigmoid:1,2", r"takes parameters \(xi\)"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_activation(bad)


# -- noise ---------------------------------------------------------------------------------------


def test_noise_kinds_and_parsing() -> None:
    assert parse_noise(None) is None
    assert parse_noise("constant:0.5") == Constant(0.5)
    assert parse_noise("linear:0.1,2") == Linear(0.1, 2.0)
    assert parse_noise("harmonic:0.5,3") == Harmonic(0.5, 3.0)
    assert parse_noise("uniform:0.2,7") == Uniform(0.2, 7)
    np.testing.assert_array_equal(Constant(0.5).sample(3.0, (2, 2)), np.full((2, 2), 0.5))
    np.testing.assert_array_equal(Linear(0.1, 2.0).sample(1.5, (2,)), [3.1, 3.1])
    assert Harmonic(0.5, 3.0, 0.2).sample(1.0, (1,))[0] == pytest.approx(0.5 * math.sin(3.2))
    u = Uniform(0.2, seed=7)
    draws = np.array([u.sample(0.0, (3, 3)) for _ in range(200)])
    assert np.abs(draws).max() <= 0.2 and draws.std() > 0.05  # bounded, not constant
    u.reset()
    np.testing.assert_array_equal(u.sample(0.0, (3, 3)), draws[0])  # seeded: same after reset
    assert not np.array_equal(Uniform(0.2, seed=8).sample(0.0, (3, 3)), draws[0])
    with pytest.raises(UnknownNameError, match="unknown noise kind 'pink'; forms: constant:C, linear:A,B"):
        parse_noise("pink:1")
    for bad, message in [
        ("constant", "constant takes constant:C"),
        ("linear:1", "linear takes linear:A,B"),
        ("constant:x", "must be a finite number, got 'x'"),
        ("constant:inf", "must be a finite number"),
        ("uniform:-1", "bound must be >= 0"),
        ("uniform:1,2.5", "seed must be an integer"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_noise(bad)


# -- the options in the solvers -------------------------------------------------------------------


@pytest.mark.parametrize("name", option_models())
def test_linear_options_path_gives_the_plain_numbers(name: str) -> None:
    """Zero noise forces the general update: linear φ there equals each model's own fast update."""
    Js, Jds = samples(2, 5, 1e-3, 0.3)
    plain = run_loop(make_solver(name, tau=1e-3), Js, Jds)
    general = run_loop(make_solver(name, tau=1e-3, noise="constant:0"), Js, Jds)
    assert np.abs(general - plain).max() <= 1e-13 * np.abs(plain).max()


def test_models_without_options_refuse_them() -> None:
    for name in [n for n in solver_names() if not solver_class(n).traits.zd_options]:
        with pytest.raises(ConfigError, match=r"takes no option (integral|noise)"):
            make_solver(name, tau=1e-3, integral=0.1, noise="constant:1")
        if name != "ctzd":  # the continuous model takes an activation only
            with pytest.raises(ConfigError, match="takes no option activation"):
                make_solver(name, tau=1e-3, activation="power:3")
    with pytest.raises(ConfigError, match=r"integral \(h2\) must be a finite number >= 0, got -0\.1"):
        make_solver("edtzd-u", tau=1e-3, integral=-0.1)


def error_of(name: str, X: Array, J: Array) -> Array:
    """The model's error matrix: E = X J Jᵀ − Jᵀ for zd-mp, R = J X − I for the others."""
    return X @ J @ J.T - J.T if name.startswith("zd-mp") else J @ X - np.eye(J.shape[0])


def run_fixed(name: str, J: Array, steps: int, **options: object) -> tuple[list[Array], list[Array | None]]:
    s = make_solver(name, tau=1e-3, **options)
    s.reset(J)
    errors, noises = [], []
    for _ in range(steps):
        X = s.step(J, np.zeros_like(J))
        errors.append(error_of(name, X, J))
        noises.append(None if s.last_noise is None else s.last_noise.copy())
    return errors, noises


# (model, h, h2) — h₂ inside each model's computed interval
NOISE_CASES = [("edtzd-u", 0.3, 0.05), ("tdtzd-u", 0.1, 0.2), ("zead5-k", 0.1, 0.05), ("zd-mp-u", 0.3, 0.05)]


@pytest.mark.parametrize(("name", "h", "h2"), NOISE_CASES)
def test_constant_noise_plain_residual_c_over_gamma_integral_rejects_it(
    name: str, h: float, h2: float, rng: np.random.Generator
) -> None:
    J = rng.standard_normal((2, 5))
    c, tau = 0.5, 1e-3
    plain, noises = run_fixed(name, J, 8000, h=h, noise=f"constant:{c}")
    enhanced, _ = run_fixed(name, J, 8000, h=h, noise=f"constant:{c}", integral=h2)
    predicted = c / (h / tau)  # c/γ in every entry
    np.testing.assert_allclose(plain[-1], predicted, rtol=1e-6)
    np.testing.assert_array_equal(noises[-1], np.full_like(plain[-1], c))  # the noise applied, recorded
    assert np.abs(enhanced[-1]).max() < 1e-3 * predicted


@pytest.mark.parametrize(("name", "h", "h2"), NOISE_CASES)
def test_linear_noise_plain_grows_integral_bounded_near_b_over_lambda(
    name: str, h: float, h2: float, rng: np.random.Generator
) -> None:
    J = rng.standard_normal((2, 5))
    b, tau = 1.0, 1e-3
    plain, _ = run_fixed(name, J, 12000, h=h, noise=f"linear:0,{b}")
    enhanced, _ = run_fixed(name, J, 12000, h=h, noise=f"linear:0,{b}", integral=h2)
    p = [np.abs(plain[k]).max() for k in (3999, 7999, 11999)]
    assert p[0] < p[1] < p[2] and p[2] > 2.5 * p[0]  # grows with t (≈ b t/γ)
    b_over_lambda = b * tau**2 / h2  # λ = h₂/τ²
    for k in (7999, 11999):
        np.testing.assert_allclose(np.abs(enhanced[k]).max(), b_over_lambda, rtol=1e-3)


def test_bounded_random_noise_stays_bounded_and_is_reproducible(rng: np.random.Generator) -> None:
    J = rng.standard_normal((2, 5))
    a, na = run_fixed("tdtzd-u", J, 3000, h=0.1, noise="uniform:0.5,3", integral=0.2)
    b, nb = run_fixed("tdtzd-u", J, 3000, h=0.1, noise="uniform:0.5,3", integral=0.2)
    np.testing.assert_array_equal(np.array(a), np.array(b))  # same seed, same run
    np.testing.assert_array_equal(np.array(na), np.array(nb))
    c, _ = run_fixed("tdtzd-u", J, 3000, h=0.1, noise="uniform:0.5,4", integral=0.2)
    assert not np.array_equal(np.array(a), np.array(c))
    assert max(np.abs(e).max() for e in a) < 0.5 / 100  # bounded well below bound/γ
    s = make_solver("tdtzd-u", tau=1e-3, h=0.1, noise="uniform:0.5,3")
    s.reset(J)  # a reset restarts the draws
    s.step(J)
    first = s.last_noise.copy()  # type: ignore[union-attr]
    s.reset(J)
    s.step(J)
    np.testing.assert_array_equal(s.last_noise, first)


def test_integral_stable_range_computed_and_enforced() -> None:
    # the Taylor rule at h = 0.1: 0 < h2 < 0.485 (docs/theory.md#noise-and-activations)
    lo, hi = TAYLOR.integral_range(0.1)
    assert lo == 0.0 and hi == pytest.approx(0.485, abs=5e-4)
    assert TAYLOR.spectral_radius(0.1, 0.99 * hi) < 1 <= TAYLOR.spectral_radius(0.1, 1.01 * hi)
    make_solver("tdtzd-u", tau=1e-3, h=0.1, integral=0.48)
    with pytest.raises(ConfigError, match=r"integral h2=0\.49 is outside the stable interval 0 < h2 < 0\.4854"):
        make_solver("tdtzd-u", tau=1e-3, h=0.1, integral=0.49)
    with pytest.raises(ConfigError, match=r"integral h2=.* 'zead5-k'"):
        make_solver("zead5-k", tau=1e-3, h=0.1, integral=0.3)
    # the computed bound is the real one: just inside converges, just outside diverges
    J = np.random.default_rng(5).standard_normal((2, 5))
    X0 = np.linalg.pinv(J) + 1e-3 * np.random.default_rng(6).standard_normal((5, 2))
    for h2, converges in [(0.97 * hi, True), (1.03 * hi, False)]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)  # check_h=False: warned, not refused
            s = ZeaDUnknown(
                coefficients=TAYLOR, tau=1e-3, h=0.1, start="newton", difference_order=3, integral=h2, check_h=False
            )
        s.reset(J, X0=X0)
        with np.errstate(all="ignore"):
            for _ in range(6000):
                X = s.step(J)
            r = np.linalg.norm(J @ X - np.eye(2))
        assert (r < 1e-8) if converges else not (r < 1e-3), (h2, r)


def test_activation_stability_checks() -> None:
    with pytest.raises(ConfigError, match=r"h\*phi'\(0\) = 0\.1\*4 = 0\.4 is outside .* 'zead5-k'; use h < 0\.07019"):
        make_solver("zead5-k", tau=1e-3, h=0.1, activation="sigmoid:8")
    with pytest.warns(ZdpinWarning, match=r"h\*phi'\(0\) = 0\.5\*4 = 2 is outside"):
        make_solver("tdtzd-u", tau=1e-3, h=0.5, activation="sigmoid:8")
    for spec in ("power:3", "sign-bi-power:0.5"):
        with pytest.warns(ZdpinWarning, match="loses its exponential convergence and its order"):
            make_solver("edtzd-u", tau=1e-3, activation=spec)
        with (
            pytest.raises(ConfigError, match="integral term needs an activation with 0 < phi'"),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore", ZdpinWarning)
            make_solver("edtzd-u", tau=1e-3, activation=spec, integral=0.05)


@pytest.mark.parametrize("spec", ["sigmoid:2", "power-sigmoid:3,2", "sinh:0.5"])
def test_activations_with_a_linear_regime_keep_the_order(spec: str) -> None:
    """With 0 < φ'(0) < ∞ the model linearises to the plain one with h φ'(0): same order (τ²)."""
    residual = []
    for tau in (1e-2, 1e-3):
        Js, Jds = samples(2, 5, tau, 1.0)
        Xs = run_loop(make_solver("edtzd-k", tau=tau, h=0.3, activation=spec), Js, Jds)
        residual.append(np.linalg.norm(Js @ Xs - np.eye(2), axis=(1, 2))[len(Js) // 2 :].max())
    assert math.log10(residual[0] / residual[1]) == pytest.approx(2.0, abs=0.3)


def test_ctzd_with_activation_matches_fine_integration(rng: np.random.Generator) -> None:
    J = rng.standard_normal((2, 5))
    Jd = 0.3 * rng.standard_normal((2, 5))
    X0 = np.linalg.pinv(J) + 0.05 * rng.standard_normal((5, 2))
    tau, h = 1e-2, 0.8
    phi = parse_activation("sinh:1")
    n = 20000
    dt = tau / n
    X = X0.copy()
    for i in range(n):  # midpoint rule on the ODE, independent of the solver's RK4

        def f(Y: Array, s: float) -> Array:
            return -Y @ Jd @ Y - h / tau * Y @ phi((J + s * Jd) @ Y - np.eye(2))

        Xm = X + 0.5 * dt * f(X, i * dt)
        X = X + dt * f(Xm, (i + 0.5) * dt)
    s = make_solver("ctzd", tau=tau, h=h, substeps=16, activation="sinh:1")
    s.reset(J, X0=X0)
    assert np.abs(s.step(J, Jd) - X).max() < 1e-8
    assert np.abs(X - make_solver("ctzd", tau=tau, h=h).reset(J, X0=X0)).max() > 1e-4  # it did move


def test_power_activation_loses_the_order() -> None:
    """φ'(0) = 0: no linear regime near E = 0; measured slope 1.00 (8.2e-3, 8.1e-4, 8.1e-5 at
    τ = 1e-2, 1e-3, 1e-4), not the linear model's 2."""
    residual = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        for tau in (1e-2, 1e-3):
            Js, Jds = samples(2, 5, tau, 1.0)
            Xs = run_loop(make_solver("edtzd-k", tau=tau, h=0.3, activation="power:3"), Js, Jds)
            residual.append(np.linalg.norm(Js @ Xs - np.eye(2), axis=(1, 2))[len(Js) // 2 :].max())
    assert math.log10(residual[0] / residual[1]) < 1.3


def test_sign_bi_power_chatters_at_a_level_set_by_h() -> None:
    """φ'(0) = ∞: the discrete model chatters near E = 0 at a level that depends on h, not τ."""
    residual = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        for tau in (1e-2, 1e-3):
            Js, Jds = samples(2, 5, tau, 1.0)
            Xs = run_loop(make_solver("edtzd-k", tau=tau, h=0.3, activation="sign-bi-power:0.5"), Js, Jds)
            residual.append(np.linalg.norm(Js @ Xs - np.eye(2), axis=(1, 2))[len(Js) // 2 :].max())
    assert residual[1] > 1e-3 and abs(math.log10(residual[0] / residual[1])) < 0.3  # order 0


def test_integral_range_follows_the_activation_slope() -> None:
    """With sigmoid:ξ the linearised step is h ξ/2, and the h₂ range is that of h ξ/2."""
    hi_plain = TAYLOR.integral_range(0.1)[1]
    hi_sigmoid = TAYLOR.integral_range(0.1 * 1.5)[1]  # sigmoid:3 → φ'(0) = 1.5
    assert hi_sigmoid != pytest.approx(hi_plain)
    make_solver("tdtzd-u", tau=1e-3, h=0.1, activation="sigmoid:3", integral=0.98 * hi_sigmoid)
    with pytest.raises(ConfigError, match=rf"0 < h2 < {hi_sigmoid:.4g} .* with activation sigmoid:3"):
        make_solver("tdtzd-u", tau=1e-3, h=0.1, activation="sigmoid:3", integral=1.02 * hi_sigmoid)
