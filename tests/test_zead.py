"""Tests of the ZeaD family: formulas as data (checks, order, stable h), the models, their start-up.

The measured residual slopes of the registered ZeaD models are in the solver contract
(``tests/test_solvers.py::test_convergence_order``, driven by the traits: residual order q + 1,
fitted at τ = 5e-3, 2.5e-3, 1e-3 on a 2 s run for orders above 3, within ±0.4).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_solvers import fro, run_loop, samples

from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.solvers import (
    FORMULAS,
    ZeaDFormula,
    ZeaDKnown,
    ZeaDUnknown,
    backward_difference,
    four_instant,
    make_solver,
    solver_class,
    solver_names,
)
from zdpin.solvers.formulas import EULER, TAYLOR

Array = np.ndarray

# name: (q, upper end of the stable interval of h, tolerance) as the theory states them
TABLE = {
    "zead4": (2, 2.0, 1e-9),
    "zead5": (3, (math.sqrt(17.0) - 3.0) / 4.0, 1e-9),
    "zead6": (3, 2.0 / 3.0, 1e-9),
    "zead7": (4, 0.133, 5e-4),
}


@pytest.mark.parametrize("key", sorted(TABLE))
def test_named_formulas_pass_the_checks_with_the_stated_order_and_interval(key: str) -> None:
    q, h_max, tol = TABLE[key]
    f = FORMULAS[key]
    c = np.array(f.coefficients)
    j = np.arange(len(c))
    assert abs(c.sum()) < 1e-15 and abs(np.sum(c * (1 - j)) - 1) < 1e-15  # consistency
    assert f.order == q
    assert f.stable_h[0] == 0.0 and f.stable_h[1] == pytest.approx(h_max, abs=tol)
    # at the computed bound a root reaches the unit circle; just inside every root is inside
    assert f.spectral_radius(f.stable_h[1] * (1 - 1e-6)) < 1 <= f.spectral_radius(f.stable_h[1] * (1 + 1e-6))
    for variant in ("k", "u"):
        t = solver_class(f"{key}-{variant}").traits
        assert t.order == q + 1 and t.stable_h == f.stable_h and t.needs_jdot == (variant == "k")
        assert f.stable_h[0] < t.default_h < f.stable_h[1]


def test_four_instant_family() -> None:
    assert four_instant(0.25).coefficients == FORMULAS["zead4"].coefficients
    assert four_instant(0.5).coefficients == TAYLOR.coefficients
    assert TAYLOR.order == 2 and TAYLOR.stable_h[1] == pytest.approx(1.0, abs=1e-9)
    assert EULER.order == 1 and EULER.stable_h[1] == pytest.approx(2.0, abs=1e-9)
    for a in (0.2, 0.3, 0.4):  # the interval shrinks as a grows from 1/4
        assert four_instant(a).stable_h[1] < 2.0


def test_backward_differences() -> None:
    assert backward_difference(1) == (1.0, -1.0)
    np.testing.assert_allclose(backward_difference(2), np.array([3, -4, 1]) / 2, rtol=1e-15)
    np.testing.assert_allclose(backward_difference(3), np.array([11, -18, 9, -2]) / 6, rtol=1e-15)
    np.testing.assert_allclose(backward_difference(4), np.array([25, -48, 36, -16, 3]) / 12, rtol=1e-15)
    for p in range(1, 6):  # exact on polynomials of degree p
        d = backward_difference(p)
        approx = sum(dj * (1.3 - j * 0.1) ** p for j, dj in enumerate(d)) / 0.1
        assert approx == pytest.approx(p * 1.3 ** (p - 1), rel=1e-9), p
    with pytest.raises(ConfigError, match="integer >= 1"):
        backward_difference(0)


@pytest.mark.parametrize(
    ("coefficients", "condition"),
    [
        ((1.0, -1.2), r"sum c_j must be 0, got -0\.2"),
        ((1.0, -2.0, 1.0), r"sum c_j \(1 - j\) must be 1, got 0"),
        ((0.4, 0.2, -0.6), r"not zero-stable: the root .* \(\|z\| = 1\.5\)"),
        ((0.5, 0.0, -0.5), r"not zero-stable: .*\|z\| = 1\)"),  # roots ±1: weakly unstable
        ((0.0, 1.0, -1.0), "c_0 .* must not be 0"),
        ((1.0,), "at least two finite coefficients"),
        ((1.0, math.nan), "at least two finite coefficients"),
        (("a", 1.0), "coefficients must be numbers"),
    ],
)
def test_bad_formula_is_refused_with_the_failed_condition(coefficients: tuple[float, ...], condition: str) -> None:
    with pytest.raises(ConfigError, match=condition):
        ZeaDFormula(coefficients)
    with pytest.raises(ConfigError, match=condition):
        ZeaDKnown(coefficients=coefficients, tau=1e-3)


@pytest.mark.parametrize("name", [n for n in solver_names() if n.startswith("zead")])
def test_unstable_h_is_refused_with_the_interval(name: str) -> None:
    hi = solver_class(name).traits.stable_h[1]  # type: ignore[index]
    for h in (1.01 * hi, 3.0):
        with pytest.raises(ConfigError, match=rf"h={h:g} is outside the stable interval 0 < h < {hi:.4g}"):
            make_solver(name, tau=1e-3, h=h)
    with pytest.warns(ZdpinWarning, match=rf"h={1.01 * hi:g} is outside .* '{name}' .*; the estimate may diverge"):
        assert make_solver(name, tau=1e-3, h=1.01 * hi, check_h=False).h == pytest.approx(1.01 * hi)
    assert make_solver(name, tau=1e-3, h=0.99 * hi).h == pytest.approx(0.99 * hi)
    with pytest.raises(ConfigError, match="has its own coefficients"):
        make_solver(name, tau=1e-3, coefficients=[1.0, -1.0])


def test_user_formula_as_data() -> None:
    f = four_instant(0.3)
    s = ZeaDUnknown(coefficients=list(f.coefficients), tau=1e-3)
    assert s.traits.order == 3.0 and s.traits.stable_h == f.stable_h
    assert s.traits.stable_h is not None and 0 < s.h < s.traits.stable_h[1]
    assert s.name == "zead-u"
    with pytest.raises(ConfigError, match="needs coefficients"):
        ZeaDKnown(tau=1e-3)
    with pytest.raises(ConfigError, match="start must be one of euler, newton"):
        make_solver("zead4-k", tau=1e-3, start="taylor")
    with pytest.raises(ConfigError, match="difference_order applies"):
        make_solver("zead4-k", tau=1e-3, difference_order=3)
    Js, Jds = samples(2, 5, 1e-3, 1.0)
    r = fro(Js @ run_loop(s, Js, Jds) - np.eye(2))
    assert r[500:].max() < 1e-6


@pytest.mark.parametrize("tau", [1e-2, 1e-3])
def test_taylor_member_equals_the_chapter_tdtzd(tau: float) -> None:
    """a = 1/2 with the chapter's Newton start (and its 4-point J̇ difference) is tdtzd-k / tdtzd-u."""
    Js, Jds = samples(2, 5, tau, 1.0)
    for cls, ref, kw in [(ZeaDKnown, "tdtzd-k", {}), (ZeaDUnknown, "tdtzd-u", {"difference_order": 3})]:
        zead = run_loop(cls(coefficients=four_instant(0.5), tau=tau, h=0.3, start="newton", **kw), Js, Jds)
        chapter = run_loop(make_solver(ref, tau=tau, h=0.3), Js, Jds)
        assert np.abs(zead - chapter).max() <= 1e-14 * np.abs(chapter).max(), ref


def test_zead5_rule_and_start_written_out(rng: np.random.Generator) -> None:
    """zead5-k/-u step by step: Euler steps for k < 3, then the formula; τJ̇ from J̇ or differences."""
    c = FORMULAS["zead5"].coefficients
    tau, h = 1e-2, 0.2
    J = [rng.standard_normal((3, 6))]
    for _ in range(9):
        J.append(J[-1] + 0.05 * rng.standard_normal((3, 6)))
    Jd = [rng.standard_normal((3, 6)) for _ in range(10)]
    X0 = np.linalg.pinv(J[0]) + 0.05 * rng.standard_normal((6, 3))
    d3 = backward_difference(3)

    def tauJd_u(k: int) -> Array:
        if k >= 3:
            return sum(d3[j] * J[k - j] for j in range(4))  # type: ignore[return-value]
        return J[k] - J[k - 1] if k else np.zeros_like(J[0])

    for variant, tauJd in [("k", lambda k: tau * Jd[k]), ("u", tauJd_u)]:
        s = make_solver(f"zead5-{variant}", tau=tau, h=h)
        X = [s.reset(J[0], X0=X0)]
        for k in range(10):
            X.append(s.step(J[k], Jd[k] if variant == "k" else None))
        for k in range(10):
            F = -X[k] @ tauJd(k) @ X[k] - h * (X[k] @ J[k] @ X[k] - X[k])
            history = sum(c[j] * X[k + 1 - j] for j in range(1, 5)) if k >= 3 else -X[k]
            want = (F - history) / (c[0] if k >= 3 else 1.0)  # Euler start: X_k + F
            np.testing.assert_allclose(X[k + 1], want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_sweep_views_show_each_models_interval_and_order(tmp_path: Path) -> None:
    from zdpin.sweep import format_slopes, format_stability, residual_slopes, run_sweep, stability_map
    from zdpin.sweep.views import plot_stability_map

    grid = {"solver": ["tdtzd-u", "zead7-k"], "h": [0.1, 0.2, 1.5], "tau": 1e-3, "duration": 0.2}
    entries = stability_map(run_sweep(grid, backend="inline").rows)
    cells = {(e["solver"], e["h"]): e["status"] for e in entries}
    assert cells == {
        ("tdtzd-u", 0.1): "ok",
        ("tdtzd-u", 0.2): "ok",
        ("tdtzd-u", 1.5): "diverged",
        ("zead7-k", 0.1): "ok",
        ("zead7-k", 0.2): "refused",  # outside its computed interval (0, 0.1333)
        ("zead7-k", 1.5): "refused",
    }
    lines = format_stability(entries).splitlines()
    assert lines[1].split() == ["tdtzd-u", "[0<h<1]", *lines[1].split()[2:4], "div"]
    assert lines[2].split()[:2] == ["zead7-k", "[0<h<0.133]"] and lines[2].split()[-2:] == ["refused"] * 2
    assert plot_stability_map(entries, tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"
    rows = run_sweep({"solver": ["zead6-u"], "tau": [2e-3, 1e-3], "duration": 0.3}, backend="inline").rows
    (slope,) = residual_slopes(rows)
    assert slope["order"] == 4.0 and format_slopes([slope]).splitlines()[1].split()[-1] == "4"
