"""Paths: the chapter's square exactly, and ṙ_d = d/dt r_d for every path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zdpin.errors import ConfigError, UnknownNameError
from zdpin.paths import (
    CallablePath,
    Circle,
    DesiredPath,
    Line,
    Lissajous,
    PlanarShape,
    PosePath,
    Square,
    Waypoints,
    make_path,
)


def test_square_corners_direction_and_timing() -> None:
    start, a, T = np.array([0.3, 2.0]), 2.4, 20.0
    sq = Square(start, a, T)
    corners = {0.0: (0, 0), 5.0: (-a, 0), 10.0: (-a, -a), 15.0: (0, -a), 20.0: (0, 0)}
    for t, (du, dw) in corners.items():
        np.testing.assert_allclose(sq(t)[0], start + np.array([du, dw]), atol=1e-12)
    # each side at constant speed a / (T/4), counterclockwise: −x, −y, +x, +y
    speed = a / (T / 4)
    for t, v in {2.5: (-1, 0), 7.5: (0, -1), 12.5: (1, 0), 17.5: (0, 1)}.items():
        np.testing.assert_allclose(sq(t)[1], speed * np.array(v), atol=1e-12)
    # the start is the top-right corner: the square lies at −x and −y of it
    r, _ = sq.evaluate(np.linspace(0, T, 2001))
    assert np.all(r <= start + 1e-12) and np.all(r >= start - a - 1e-12)
    np.testing.assert_allclose(r[1000], start + np.array([-a, -a]), atol=1e-12)  # t = 10 s
    side_lengths = [
        np.linalg.norm(np.array(c1) - np.array(c0))
        for c0, c1 in zip(list(corners.values())[:-1], list(corners.values())[1:], strict=False)
    ]
    np.testing.assert_allclose(side_lengths, a)


PATHS: dict[str, DesiredPath] = {
    "square": Square([0.5, 1.0], 0.4, 4.0),
    "circle2d": Circle([0.5, 1.0], 0.2, 3.0),
    "circle3d": Circle([0.3, 0.1, 0.5], 0.1, 10.0, plane="xz"),
    "line": Line([0.3, 0.1, 0.5], [0.1, -0.2, 0.05], 2.0),
    "lissajous": Lissajous([0.3, 0.1, 0.5], 0.1, 0.05, 4.0, p=3, q=2, delta=0.4, plane="yz"),
    "figure8": make_path("figure8", [1.0, 1.0], 5.0),
    "waypoints": Waypoints([[0.1, 0.0], [0.1, 0.1], [0.0, 0.0]], [1.0, 2.5, 3.0], start=[1.0, 1.0]),
    "callable": CallablePath(lambda t: ([math.sin(t), t**2], [math.cos(t), 2 * t])),
    "pose": PosePath(Circle([0.3, 0.1, 0.5], 0.1, 10.0), np.eye(3), omega=[0.0, 0.0, 0.3]),
}


@pytest.mark.parametrize("name", list(PATHS))
def test_velocity_is_the_derivative(name: str) -> None:
    path = PATHS[name]
    # avoid the square's corners, where the velocity jumps
    t = np.linspace(0.013, 2.9, 200)
    h = 1e-6
    rp, _ = path.evaluate(t + h)
    rm, _ = path.evaluate(t - h)
    _, v = path.evaluate(t)
    fd = (rp - rm) / (2 * h)
    if name == "pose":  # the orientation rate is the world angular velocity
        fd[:, 3:] = v[:, 3:]
    np.testing.assert_allclose(v, fd, atol=1e-6)


@pytest.mark.parametrize("name", [n for n in PATHS if n not in ("callable",)])
def test_paths_start_at_the_start(name: str) -> None:
    path = PATHS[name]
    r0, _ = path(0.0)
    start = getattr(path, "start", None)
    if start is None:
        start = getattr(path, "points", None)
        start = start[0] if start is not None else path.position.start  # type: ignore[attr-defined]
    np.testing.assert_allclose(r0[: start.size], start, atol=1e-12)


@pytest.mark.parametrize("name", list(PATHS))
def test_a_period_is_one_the_path_repeats_with(name: str) -> None:
    """r_d(t + period) = r_d(t) where a path names a period; the others name none."""
    path = PATHS[name]
    periodic = {"square", "circle2d", "circle3d", "lissajous", "figure8"}
    assert (path.period is not None) == (name in periodic)
    if path.period is not None:
        t = np.linspace(0.0, 3 * path.period, 777)
        np.testing.assert_allclose(path.evaluate(t + path.period)[0], path.evaluate(t)[0], atol=1e-12)
    held = PosePath(Circle([0.3, 0.1, 0.5], 0.1, 10.0), np.eye(3))  # a held orientation repeats with the position
    assert held.period == 10.0 and PATHS["pose"].period is None


def test_waypoints_rest_at_each_waypoint() -> None:
    wp = PATHS["waypoints"]
    for t in (0.0, 1.0, 2.5, 3.0, 4.0):
        assert np.linalg.norm(wp(t)[1]) < 1e-12


def test_pose_path_holds_orientation() -> None:
    p = PosePath(Circle([0.3, 0.1, 0.5], 0.1, 10.0), np.eye(3))
    r, v = p.evaluate(np.array([0.0, 1.0, 5.0]))
    np.testing.assert_allclose(r[:, 3:], 0.0)
    np.testing.assert_allclose(v[:, 3:], 0.0)


def test_bad_paths() -> None:
    with pytest.raises(ConfigError, match="side must be a finite number > 0, got -1"):
        Square([0, 0], -1, 1)
    with pytest.raises(UnknownNameError, match=r"unknown path 'spiral'.*square, circle"):
        make_path("spiral", [0, 0], 1.0)
    with pytest.raises(ConfigError, match="expected 2"):
        CallablePath(lambda t: ([0.0, 0.0], [0.0]))
    with pytest.raises(ConfigError, match="non-finite"):
        CallablePath(lambda t: ([math.nan, 0.0], [0.0, 0.0]))
    bad_later = CallablePath(lambda t: ([0.0, 0.0] if t < 1 else [0.0], [0.0, 0.0]))
    with pytest.raises(ConfigError, match="at t=1"):
        bad_later.evaluate(np.array([0.0, 1.0]))


@pytest.mark.parametrize(
    "path",
    [
        Square(np.array([1.0, 2.0]), 1.3, 4.0),
        Circle(np.array([0.3, 0.1, 0.5]), 0.1, 10.0, plane="xz"),
        Lissajous(np.array([0.3, 0.1, 0.5]), 0.1, 0.2, 5.0, p=3, q=2, delta=0.4, plane="yz"),
        Circle(np.array([0.3, 0.1, 0.5]), 0.1, 3.0, plane=([1.0, 1.0, 0.3], [-1.0, 1.0, 0.0])),  # tilted
        PosePath(Circle(np.array([0.3, 0.1, 0.5]), 0.1, 3.0), np.array([0.1, -0.2, 0.3])),
        PosePath(Square(np.array([0.3, 0.1, 0.5]), 0.2, 4.0, "xz"), np.eye(3), omega=[0.0, 0.4, 0.1]),
    ],
    ids=["square", "circle", "lissajous", "tilted-circle", "pose-held", "pose-turning"],
)
def test_one_sample_is_what_evaluate_gives_bit_for_bit(path: DesiredPath) -> None:
    """``path(t)`` (one time, scalar arithmetic) gives what ``evaluate`` gives at that time, to the last bit."""
    rng = np.random.default_rng(3)
    period = path.period or 4.0  # a turning pose path has none: its position path's laps
    corners = np.arange(0.0, 3 * period, period / 4)  # the square's corners, laps' ends
    ts = np.concatenate([rng.uniform(0.0, 3 * period, 500), corners, np.nextafter(corners, -1.0)[1:]])
    R, V = path.evaluate(ts)
    for t, r, v in zip(ts, R, V, strict=True):
        got_r, got_v = path(float(t))
        assert got_r.shape == r.shape and np.array_equal(got_r, r) and np.array_equal(got_v, v), t


def test_a_shape_for_arrays_only_still_gives_one_sample() -> None:
    class Ramp(PlanarShape):  # a user's shape that indexes its times: it cannot take a float
        name, period = "ramp", 2.0

        def shape(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            one = np.ones(t.shape[0])
            return t * one, 0 * one, one, 0 * one

    ramp = Ramp(np.array([1.0, 2.0]))
    r, v = ramp(0.5)
    assert np.array_equal(r, [1.5, 2.0]) and np.array_equal(v, [1.0, 0.0])
