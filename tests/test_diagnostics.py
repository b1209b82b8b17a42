"""Tests of zdpin.diagnostics: batched results equal the per-step definitions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zdpin.diagnostics import (
    Residuals,
    conditioning,
    manipulability,
    residuals,
    sigma_min,
    singular_values,
)
from zdpin.errors import ConfigError


def fro(A: np.ndarray) -> float:
    return float(np.sqrt(np.sum(A * A)))


def direct(J: np.ndarray, X: np.ndarray) -> dict[str, float]:
    """The definitions, one step at a time."""
    m = J.shape[0]
    return {
        "right_inverse": fro(J @ X - np.eye(m)),
        "zd": fro(X @ J @ X - X),
        "min_norm": fro(X @ J @ J.T - J.T),
        "penrose1": fro(J @ X @ J - J),
        "penrose2": fro(X @ J @ X - X),
        "penrose3": fro((J @ X).T - J @ X),
        "penrose4": fro((X @ J).T - X @ J),
        "pinv_error": fro(X - np.linalg.pinv(J)),
    }


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


@pytest.mark.parametrize("shape", [(2, 5), (3, 7), (6, 7), (4, 4)])
def test_batched_residuals_equal_per_step_definitions(shape: tuple[int, int], rng: np.random.Generator) -> None:
    m, n = shape
    J = rng.standard_normal((4, 3, m, n))
    X = np.linalg.pinv(J) + 0.01 * rng.standard_normal((4, 3, n, m))
    res = residuals(J, X, pinv_error=True)
    assert isinstance(res, Residuals)
    for field in Residuals._fields:
        values = getattr(res, field)
        assert values.shape == (4, 3), field
        for i in range(4):
            for j in range(3):
                want = direct(J[i, j], X[i, j])[field]
                assert values[i, j] == pytest.approx(want, rel=1e-10, abs=1e-15), field


def test_single_step_and_pinv_error_only_when_asked(rng: np.random.Generator) -> None:
    J = rng.standard_normal((2, 5))
    X = np.linalg.pinv(J) + 0.01 * rng.standard_normal((5, 2))
    res = residuals(J, X)
    assert res.pinv_error is None
    assert np.shape(res.right_inverse) == ()
    assert float(res.min_norm) == pytest.approx(direct(J, X)["min_norm"], rel=1e-12)
    assert float(residuals(J, X, pinv_error=True).pinv_error) == pytest.approx(  # type: ignore[arg-type]
        direct(J, X)["pinv_error"], rel=1e-12
    )


def test_broadcasts_one_jacobian_against_many_estimates(rng: np.random.Generator) -> None:
    J = rng.standard_normal((3, 6))
    X = np.linalg.pinv(J) + 0.01 * rng.standard_normal((10, 6, 3))
    res = residuals(J, X)
    assert res.right_inverse.shape == (10,)
    assert res.right_inverse[3] == pytest.approx(direct(J, X[3])["right_inverse"], rel=1e-12)


def test_a_right_inverse_that_is_not_moore_penrose(rng: np.random.Generator) -> None:
    """X = J⁺ + N with J N = 0: right inverse, but min-norm and Penrose 4 residuals show it."""
    J = rng.standard_normal((2, 5))
    null = np.eye(5) - np.linalg.pinv(J) @ J
    X = np.linalg.pinv(J) + null @ rng.standard_normal((5, 2))
    res = residuals(J, X, pinv_error=True)
    for small in (res.right_inverse, res.zd, res.penrose1, res.penrose2, res.penrose3):
        assert small < 1e-13
    assert res.min_norm > 0.1 and res.penrose4 > 0.1 and res.pinv_error > 0.1  # type: ignore[operator]


@settings(max_examples=30, deadline=None)
@given(
    m=st.integers(1, 6),
    extra=st.integers(0, 4),
    batch=st.integers(1, 5),
    seed=st.integers(0, 2**32 - 1),
)
def test_moore_penrose_inverse_has_zero_residuals(m: int, extra: int, batch: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((batch, m, m + extra)) + 3 * np.eye(m, m + extra)
    res = residuals(J, np.linalg.pinv(J), pinv_error=True)
    for field in Residuals._fields:
        assert np.all(getattr(res, field) < 1e-11), field


def test_shape_mismatch_is_a_config_error(rng: np.random.Generator) -> None:
    J = rng.standard_normal((2, 5))
    with pytest.raises(ConfigError, match=r"X must have shape \(\.\.\., n, m\) = \(\.\.\., 5, 2\)"):
        residuals(J, J)
    with pytest.raises(ConfigError, match="J must have shape"):
        residuals(np.ones(3), np.ones((3, 1)))


def test_conditioning_matches_direct(rng: np.random.Generator) -> None:
    J = rng.standard_normal((50, 3, 7))
    s_direct = np.array([np.linalg.svd(j, compute_uv=False) for j in J])
    np.testing.assert_allclose(singular_values(J), s_direct, rtol=1e-12)
    np.testing.assert_allclose(sigma_min(J), s_direct[:, -1], rtol=1e-12)
    manip = np.array([np.sqrt(np.linalg.det(j @ j.T)) for j in J])
    np.testing.assert_allclose(manipulability(J), manip, rtol=1e-10)
    cond = conditioning(J)
    np.testing.assert_allclose(cond.sigma_max, s_direct[:, 0], rtol=1e-12)
    assert np.shape(sigma_min(J[0])) == ()
    assert manipulability(np.ones((3, 2))) == 0.0  # m > n: det(J Jᵀ) = 0


def test_manipulability_of_planar_arm_jacobian() -> None:
    """Two-link planar arm, unit links: manipulability = |sin θ2| (Yoshikawa)."""
    t2 = np.linspace(-3.0, 3.0, 13)
    t1 = 0.4
    J = np.empty((13, 2, 2))
    J[:, 0, 0] = -np.sin(t1) - np.sin(t1 + t2)
    J[:, 0, 1] = -np.sin(t1 + t2)
    J[:, 1, 0] = np.cos(t1) + np.cos(t1 + t2)
    J[:, 1, 1] = np.cos(t1 + t2)
    np.testing.assert_allclose(manipulability(J), np.abs(np.sin(t2)), atol=1e-14)
