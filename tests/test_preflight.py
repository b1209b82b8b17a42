"""Pre-flight checks (zdpin.preflight): the task is blamed, not the solver (issue 18, item 20)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zdpin.cli import main
from zdpin.errors import ConfigError, SingularityError
from zdpin.paths import make_path
from zdpin.preflight import (
    MAX_STEP_FRACTION,
    PathTooFastError,
    SingularStartError,
    TaskError,
    UnreachablePathError,
    check_path,
    check_start,
    check_task,
    reach,
)
from zdpin.robot import Robot, load_robot

SHORT = ["--duration", "0.5", "--no-progress"]


def test_error_types() -> None:
    """Each error is a ConfigError (bad input, exit 2); a singular start is also a SingularityError."""
    assert issubclass(SingularStartError, SingularityError) and issubclass(SingularStartError, ConfigError)
    assert all(issubclass(e, TaskError) for e in (SingularStartError, UnreachablePathError, PathTooFastError))


def test_singular_start(planar5: Robot) -> None:
    with pytest.raises(SingularStartError, match="singular start") as info:
        check_start(planar5, np.zeros(5))  # stretched out
    assert not info.value.structural and info.value.sigma_min < 1e-9
    assert check_start(planar5, planar5.q_reference).shape == (5,)


def test_a_frame_that_cannot_move_in_every_direction() -> None:
    robot = load_robot("planar3", frame="joint2")  # moved by joint1 only: rank 1 everywhere
    with pytest.raises(SingularStartError, match="at most 1 of them at any configuration") as info:
        check_start(robot, robot.q_reference)
    assert info.value.structural


def test_unreachable_path_says_how_far(planar5: Robot) -> None:
    f = planar5.fk(planar5.q_reference)
    path = make_path("circle", f, 10.0, size=1e6)
    with pytest.raises(UnreachablePathError, match="leaves the workspace by") as info:
        check_path(planar5, path, 1e-3, duration=10.0)
    e = info.value
    assert e.reach == pytest.approx(5.0)  # planar5: five 1 m links
    assert e.distance == pytest.approx(np.linalg.norm(f - np.array([2e6, 0.0])), rel=1e-3)
    assert f"{e.distance - e.reach:.4g}" in str(e)


def test_path_too_fast_for_tau(planar5: Robot) -> None:
    f = planar5.fk(planar5.q_reference)
    with pytest.raises(PathTooFastError, match="1e-06 steps"):
        check_path(planar5, make_path("circle", f, 10.0, size=0.1, period=1e-9), 1e-3, duration=10.0)
    # a slow-enough period but a speed of 0.6 m/step against a 5 m reach
    fast = make_path("circle", f, 10.0, size=0.5, period=5e-3)
    with pytest.raises(PathTooFastError, match="m/s") as info:
        check_path(planar5, fast, 1e-3, duration=10.0)
    assert info.value.speed == pytest.approx(2 * math.pi * 0.5 / 5e-3, rel=1e-6) and info.value.tau == 1e-3
    check_path(planar5, fast, 1e-5, duration=0.05)  # the same path with a shorter tau is fine


def test_m_greater_than_nv(planar5: Robot) -> None:
    robot = load_robot("planar5", task="pose")
    with pytest.raises(TaskError, match="m = 6 rows but the arm only nv = 5"):
        check_start(robot, robot.q_reference)


@pytest.mark.parametrize("name", ["planar5", "planar3", "panda", "ur5", "kinova"])
def test_reach_is_a_bound(name: str) -> None:
    """Property: ‖f(q) − centre‖ ≤ reach at random configurations (so a point beyond it is unreachable)."""
    import pinocchio as pin

    robot = load_robot(name)
    bound = reach(robot)
    assert bound is not None
    centre, radius = bound
    rng = np.random.default_rng(7)
    q0 = pin.neutral(robot.model)
    for _ in range(200):
        q = pin.integrate(robot.model, q0, rng.uniform(-math.pi, math.pi, robot.nv))
        p = robot.placement(q).translation
        assert np.linalg.norm(p - centre) <= radius * (1 + 1e-9)


@settings(max_examples=40, deadline=None)
@given(
    path=st.sampled_from(["square", "circle", "line", "lissajous"]),
    size=st.floats(1e-3, 20.0),
    period=st.floats(1e-4, 20.0),
    tau=st.sampled_from([1e-2, 1e-3, 1e-4]),
)
def test_check_path_property(path: str, size: float, period: float, tau: float) -> None:
    """Property: the check passes or raises one of its errors; its verdicts hold against the sampled path."""
    robot = load_robot("planar5")
    centre, radius = reach(robot)  # type: ignore[misc]
    p = make_path(path, robot.fk(robot.q_reference), 2.0, size=size, period=period)
    t = np.arange(0, round(2.0 / tau) + 1) * tau
    r, v = p.evaluate(t)
    dist = np.linalg.norm(r - centre[:2], axis=1).max()
    speed = np.linalg.norm(v, axis=1).max()
    try:
        check_path(robot, p, tau, duration=2.0)
    except UnreachablePathError as e:  # a real point of the path, beyond the bound
        assert e.distance > radius
        assert np.linalg.norm(p(e.t)[0] - centre[:2]) == pytest.approx(e.distance, rel=1e-9)
    except PathTooFastError as e:
        assert e.speed == math.inf or e.speed * tau > MAX_STEP_FRACTION * radius
    else:
        assert dist <= radius * (1 + 1e-9) and speed * tau <= MAX_STEP_FRACTION * radius * (1 + 1e-9)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--robot", "planar3", "--frame", "joint2"], "at any configuration"),
        (["--radius", "1e6"], "unreachable path"),
        (["--period", "1e-9"], "path too fast for tau"),
    ],
)
def test_cli_blames_the_task(argv: list[str], words: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's cases refused before the run: one line naming the task's fault, no "solver ... diverged"."""
    code = main(["run", *argv, *SHORT])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("zdpin: warning:")]
    assert code == 2 and len(lines) == 1 and words in lines[0], err
    assert "diverged" not in err and "solver '" not in err  # the old message: solver 'tdtzd-u' diverged ...


@pytest.mark.parametrize("urdf", [False, True])
def test_cli_singular_start_is_left_to_the_policy(urdf: bool, capsys: pytest.CaptureFixture[str]) -> None:
    """A singular start (planar5 stretched out, a planar URDF at its neutral pose) passes the pre-flight
    check, since other configurations are not singular: ``--on-singular stop`` stops with "singular start",
    never "diverged" (the default policy starts damped: the controller's tests)."""
    robot = load_robot("planar3") if urdf else load_robot("planar5")
    source = ["--urdf", str(robot.urdf_path), "--task", "planar"] if urdf else ["--robot", "planar5"]
    q0 = ",".join("0" for _ in range(robot.nq))
    code = main(["run", *source, "--q0", q0, *SHORT, "--on-singular", "stop"])
    err = capsys.readouterr().err
    assert code == 1 and "singular start" in err and "diverged" not in err, err
    with pytest.raises(SingularStartError, match="singular start"):  # the strict library check says so too
        check_start(robot, np.zeros(robot.nq))


def test_check_task_returns_q0(planar5: Robot) -> None:
    path = make_path("circle", planar5.fk(planar5.q_reference), 1.0)
    np.testing.assert_array_equal(check_task(planar5, path, 1e-3, 1.0), planar5.q_reference)


def test_sweep_rows_blame_the_task() -> None:
    from zdpin.sweep import Grid, run_point

    grid = {"solver": "tdtzd-u", "robot": "planar3", "frame": "joint2", "duration": 0.5}
    (point,) = Grid.of(grid).points()
    row = run_point(point)
    assert row["status"] == "failed" and row["error_type"] == "SingularStartError", row
    assert "at any configuration" in row["error"]
    (far,) = Grid.of({"solver": "tdtzd-u", "path": "circle", "size": 1e6, "duration": 0.5}).points()
    assert run_point(far)["error_type"] == "UnreachablePathError"


def test_allow_singular_still_refuses_a_frame_singular_everywhere(planar5: Robot) -> None:
    np.testing.assert_array_equal(check_start(planar5, np.zeros(5), allow_singular=True), np.zeros(5))
    robot = load_robot("planar3", frame="joint2")
    with pytest.raises(SingularStartError, match="at any configuration"):
        check_start(robot, robot.q_reference, allow_singular=True)
