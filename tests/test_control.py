"""The MVN loop: the scheme's identity at every step, error orders, arms with special joints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zdpin.control import RunOptions, RunResult, Sink, StepBlock, mvn_step, run
from zdpin.errors import ConfigError, ZdpinWarning
from zdpin.paths import Circle, PosePath, Square
from zdpin.robot import Robot, load_robot
from zdpin.scenarios import SCENARIOS, run_scenario
from zdpin.solvers import make_solver, solver_names

S2 = SCENARIOS["S2"]


def _s2_path(planar3: Robot) -> Square:
    return S2.path(planar3)


@pytest.mark.parametrize("kappa", [0.0, 5.0])
def test_task_identity_holds_at_every_step(planar5: Robot, kappa: float) -> None:
    path = Square(planar5.fk(planar5.q_reference), 1.0, 2.0)
    res = run(planar5, path, "pinv", options=RunOptions(tau=1e-3, duration=2.0, kappa=kappa, block=128))
    assert res.steps == 2000 and res.q.shape == (2001, 5)
    for k in range(0, 2001, 7):
        J = planar5.jacobian(res.q[k])
        np.testing.assert_allclose(J @ res.qdot[k], res.rdot_d[k] + kappa * res.eps[k], atol=1e-12)
    np.testing.assert_allclose(res.error_norm, np.linalg.norm(res.eps, axis=1))
    np.testing.assert_allclose(res.t, 1e-3 * np.arange(2001))


def test_step_function_is_pure(planar5: Robot) -> None:
    solver = make_solver("pinv", tau=1e-3)
    q = planar5.q_reference
    r, v = planar5.fk(q) + 0.01, np.array([0.1, -0.2])
    a = mvn_step(planar5, solver.estimate, q, r, v, 2.0)
    b = mvn_step(planar5, solver.estimate, q, r, v, 2.0)
    np.testing.assert_array_equal(a.qdot, b.qdot)
    np.testing.assert_allclose(a.J @ a.qdot, v + 2.0 * a.eps, atol=1e-13)


def _max_error(robot: Robot, path: Square, solver: str, tau: float, kappa: float = 0.0, **kw: float) -> float:
    opts = RunOptions(tau=tau, duration=S2.duration, kappa=kappa, progress=False)
    return run(robot, path, solver, q0=S2.q0, options=opts, **kw).max_error


def test_pinv_error_halves_with_tau_and_feedback_bounds_it(planar3: Robot) -> None:
    path = _s2_path(planar3)
    e10 = _max_error(planar3, path, "pinv", 1e-2)
    e5 = _max_error(planar3, path, "pinv", 5e-3)
    assert 0.4 < e5 / e10 < 0.6  # the forward-Euler joint update: O(τ)
    # two laps: without feedback the error accumulates, with κ > 0 it stays bounded and smaller
    laps = {}
    for kappa in (0.0, 10.0):
        opts = RunOptions(tau=1e-2, duration=2 * S2.duration, kappa=kappa, progress=False)
        err = run(planar3, path, "pinv", q0=S2.q0, options=opts).error_norm
        half = err.size // 2
        laps[kappa] = (err[:half].max(), err[half:].max())
    assert laps[0.0][1] > 1.8 * laps[0.0][0]
    assert laps[10.0][1] < 1.05 * laps[10.0][0]
    assert max(laps[10.0]) < 0.05 * laps[0.0][0]


@pytest.mark.parametrize(("tau", "low", "high"), [(1e-2, 10**-4.5, 10**-3.5), (1e-3, 10**-5.5, 10**-4.5)])
def test_s2_edtzd_k_within_the_chapter_orders(tau: float, low: float, high: float) -> None:
    (res,) = run_scenario("S2", solvers=["edtzd-k"], taus=[tau])
    assert low <= res.result.max_error < high, res.result.max_error


@pytest.mark.parametrize("name", ["kinova", "panda"])
def test_special_joints_run_through_the_loop(name: str) -> None:
    robot = load_robot(name)
    path = Circle(robot.fk(robot.q_reference), 0.05, 2.0)
    res = run(robot, path, "tdtzd-u", options=RunOptions(tau=1e-3, duration=1.0, kappa=5.0), h=0.3)
    assert res.status == "ok" and np.all(np.isfinite(res.q))
    assert res.max_error < 1e-3


def test_panda_circle_tracks_below_1e_4() -> None:
    robot = load_robot("panda")
    path = Circle(robot.fk(robot.q_reference), 0.1, 10.0, plane="xz")
    res = run(robot, path, "tdtzd-u", options=RunOptions(tau=1e-3, duration=10.0, kappa=10.0), h=0.3)
    assert res.max_error < 1e-4, res.max_error


def test_pose_task_holds_orientation() -> None:
    robot = load_robot("panda", task="pose")
    start = robot.placement(robot.q_reference)
    path = PosePath(Circle(start.translation, 0.05, 4.0), start.rotation)
    res = run(robot, path, "edtzd-u", options=RunOptions(tau=1e-3, duration=2.0, kappa=10.0), h=0.3)
    assert res.max_error < 1e-3
    assert np.max(np.linalg.norm(res.eps[:, 3:], axis=1)) < 1e-3


class _Counter(Sink):
    def __init__(self) -> None:
        self.rows = 0
        self.ended: RunResult | None = None

    def on_block(self, block: StepBlock) -> None:
        self.rows += len(block)

    def on_end(self, result: RunResult) -> None:
        self.ended = result


def test_sinks_see_every_step_and_streaming_keeps_the_summary(planar5: Robot) -> None:
    path = Square(planar5.fk(planar5.q_reference), 0.5, 1.0)
    sink = _Counter()
    opts = RunOptions(tau=1e-3, duration=1.0, block=300, keep_arrays=False)
    res = run(planar5, path, "edtzd-u", options=opts, sinks=[sink], h=0.3)
    assert sink.rows == 1001 and sink.ended is res
    full = run(planar5, path, "edtzd-u", options=RunOptions(tau=1e-3, duration=1.0), h=0.3)
    assert res.q.size == 0 and res.max_error == full.max_error and res.final_error == full.final_error


class _StopAt(Sink):
    def __init__(self, k: int) -> None:
        self.k = k

    def on_block(self, block: StepBlock) -> None:
        if block.k0 + len(block) > self.k:
            raise RuntimeError("stop here")


def test_a_failing_sink_leaves_the_partial_result(planar5: Robot) -> None:
    path = Square(planar5.fk(planar5.q_reference), 0.5, 1.0)
    with pytest.raises(RuntimeError, match="stop here") as info:
        run(planar5, path, "pinv", options=RunOptions(tau=1e-3, duration=1.0, block=100), sinks=[_StopAt(450)])
    partial: RunResult = info.value.result  # type: ignore[attr-defined]
    assert partial.status == "failed" and partial.steps_done == 500 and partial.q.shape == (500, 5)


def test_warnings(planar5: Robot) -> None:
    path = Square(planar5.fk(planar5.q_reference), 0.5, 1.0)
    with pytest.warns(ZdpinWarning, match="not much larger than kappa"):
        run(planar5, path, "edtzd-u", options=RunOptions(tau=1e-2, duration=0.1, kappa=20.0), h=0.3)
    with pytest.warns(ZdpinWarning, match="not a multiple of tau"):
        run(planar5, path, "pinv", options=RunOptions(tau=1e-3, duration=0.10005))
    with pytest.raises(ConfigError, match="dimension 3"):
        run(planar5, Circle([0, 0, 0], 0.1, 1.0), "pinv", options=RunOptions(duration=0.1))


def test_joint_limit_events_are_counted() -> None:
    robot = load_robot("planar3", q_reference=[0.5, 0.5, 0.5])
    tight = load_robot(robot.urdf_path, frame="end_effector", task="planar", q_reference=[0.5, 0.5, 0.5])
    tight.model.upperPositionLimit[:] = 0.55  # a joint will cross it while tracking the line
    path = Square(tight.fk(tight.q_reference), 0.3, 2.0)
    with pytest.warns(ZdpinWarning, match="left its URDF limits"):
        res = run(tight, path, "pinv", options=RunOptions(tau=1e-3, duration=2.0))
    assert res.event_count("limit-exit") >= 1 and res.limit_violations
    assert all(v["worst_excess"] > 0 for v in res.limit_violations.values())


@pytest.mark.parametrize("solver", solver_names())
def test_every_solver_runs_the_loop(planar5: Robot, solver: str) -> None:
    path = Square(planar5.fk(planar5.q_reference), 0.5, 2.0)
    res = run(planar5, path, solver, options=RunOptions(tau=1e-3, duration=0.5, kappa=5.0))
    assert res.status == "ok" and res.max_error < 1e-2
    assert math.isfinite(res.summary()["max_residual"]["right_inverse"])
