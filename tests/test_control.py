"""The MVN loop: the scheme's identity at every step, error orders, arms with special joints."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from zdpin.control import Command, Controller, RunOptions, RunResult, Sink, StepBlock, mvn_step, run
from zdpin.errors import ConfigError, DivergenceError, SingularityError, StateError, ZdpinWarning
from zdpin.paths import Circle, Line, PosePath, Square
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


# -- one owner of tau: the solver's step size ------------------------------------------------------


def test_a_solver_object_brings_its_tau_to_the_run(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.1, 2.0)
    solver = make_solver("edtzd-k", tau=2e-3)
    res = run(planar5, path, solver, options=RunOptions(duration=0.5))
    assert res.settings["tau"] == 2e-3 and res.steps == 250
    assert np.allclose(np.diff(res.t), 2e-3)
    by_name = run(planar5, path, "edtzd-k", options=RunOptions(tau=2e-3, duration=0.5))
    assert np.array_equal(by_name.q, res.q)  # the same run, τ given once either way
    default = run(planar5, path, "edtzd-k", options=RunOptions(duration=0.5))
    assert default.settings["tau"] == 1e-3 and default.steps == 500


def test_tau_given_twice_is_refused_even_when_equal(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.1, 2.0)
    for tau in (1e-3, 2e-3):  # nothing is reconciled: the solver owns tau
        with pytest.raises(ConfigError, match=r"tau is given twice.*tau = 0\.001 s.*leave RunOptions\.tau unset"):
            run(planar5, path, make_solver("edtzd-k", tau=1e-3), options=RunOptions(tau=tau, duration=0.1))
    with pytest.raises(ConfigError, match="tau is given twice"):
        Controller(planar5, make_solver("edtzd-k", tau=1e-3), tau=1e-3)
    assert Controller(planar5, make_solver("edtzd-k", tau=4e-3)).tau == 4e-3


# -- the controller ---------------------------------------------------------------------------------

#: The README's "Your own control loop" example, run as written (the test below asserts what it reaches).
OWN_LOOP_EXAMPLE = """
import numpy as np

from zdpin import Controller, load_robot
from zdpin.paths import Circle

robot = load_robot("panda")
tau = 1e-3  # the control period [s]
start = robot.fk(robot.q_reference)
path = Circle(start, radius=0.1, period=10.0, plane="xz")
ctrl = Controller(robot, "tdtzd-u", tau=tau, kappa=10.0)

rng = np.random.default_rng(0)
q_arm = robot.q_reference.copy()  # the arm (here simulated; on a robot: its driver)
qdot_arm = np.zeros(robot.nv)  # the velocity it executes: the command of the tick before
ctrl.reset(q_arm)
errors = []
for k in range(10_000):
    t = k * tau
    q_measured = q_arm + rng.normal(0.0, 1e-5, robot.nq)  # encoder noise, 1e-5 rad
    r_d, rdot_d = path(t)
    cmd = ctrl.step(q_measured, r_d, rdot_d, t)  # one tick: kinematics, X, J-dot, guard, advance
    q_arm = robot.integrate(q_arm, qdot_arm, tau)  # one tick of latency
    qdot_arm = cmd.qdot
    errors.append(np.linalg.norm(path(t + tau)[0] - robot.fk(q_arm)))
print(f"max error {max(errors):.2e} m, final {errors[-1]:.2e} m")
"""


def test_own_control_loop_example_tracks_from_noisy_late_measurements() -> None:
    scope: dict[str, object] = {}
    exec(compile(OWN_LOOP_EXAMPLE, "own_loop_example", "exec"), scope)
    errors = np.asarray(scope["errors"])
    # one tick of latency costs about the path's advance per tick at the start (0.063 m/s × 1 ms);
    # feedback then holds the error well below it despite the noise
    assert errors.size == 10_000 and np.all(np.isfinite(errors))
    assert errors.max() < 1e-4, errors.max()
    assert np.max(errors[1000:]) < 2e-5, np.max(errors[1000:])  # measured 9.4e-6


def test_readme_example_is_the_tested_one() -> None:
    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text(encoding="utf-8")
    heading = re.search(r"^#+ Your own control loop\s*$", text, flags=re.MULTILINE)
    if heading is None:
        pytest.skip("the README has no 'Your own control loop' section yet")
    block = text[heading.end() :].split("```python\n", 1)[1].split("```", 1)[0]
    assert block.strip() == OWN_LOOP_EXAMPLE.strip()


def test_controller_gives_the_loops_commands(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    opts = RunOptions(tau=1e-3, duration=0.5, kappa=5.0, progress=False)
    res = run(planar5, path, "tdtzd-u", options=opts, h=0.3)
    ctrl = Controller(planar5, "tdtzd-u", tau=1e-3, kappa=5.0, h=0.3)
    ctrl.reset(res.q[0])
    R, V = path.evaluate(res.t)
    for k in range(res.t.size):
        cmd = ctrl.step(res.q[k], R[k], V[k], res.t[k])
        np.testing.assert_array_equal(cmd.qdot, res.qdot[k])
    assert isinstance(cmd, Command) and cmd.damped is False and math.isnan(cmd.sigma_min)
    assert ctrl.ticks == res.t.size


def test_controller_settings_are_checked(planar5: Robot) -> None:
    with pytest.raises(ConfigError, match="kappa must be a finite number >= 0"):
        Controller(planar5, "pinv", kappa=-1.0)
    with pytest.raises(ConfigError, match="joint_update must be one of euler, second-order"):
        Controller(planar5, "pinv", joint_update="rk4")
    solver = make_solver("pinv", tau=1e-3)
    with pytest.raises(ConfigError, match="solver options"):
        Controller(planar5, solver, h=0.3)
    with pytest.raises(StateError):
        Controller(planar5, "tdtzd-u").step(planar5.q_reference, np.zeros(2), np.zeros(2))


def test_controller_measured_q_off_the_commanded_one(panda: Robot, rng: np.random.Generator) -> None:
    # the measured configuration jumps away from where the commands led: the next ticks use J there
    path = Circle(panda.fk(panda.q_reference), 0.05, 4.0)
    ctrl = Controller(panda, "edtzd-u", tau=1e-3, kappa=20.0)
    q = panda.q_reference.copy()
    ctrl.reset(q)
    errors, residuals = [], []
    for k in range(3000):
        t = k * 1e-3
        if k == 1000:
            q = q + rng.normal(0.0, 2e-3, panda.nq)  # a disturbance the controller never commanded
        r_d, v = path(t)
        cmd = ctrl.step(q, r_d, v, t)
        q = panda.integrate(q, cmd.qdot, 1e-3)
        errors.append(np.linalg.norm(cmd.eps))
        residuals.append(np.linalg.norm(cmd.J @ cmd.X - np.eye(3)))
    # the estimate is one tick behind the jump, then follows J at the measured q again
    before = max(residuals[500:1000])  # the model's own lag along the motion
    assert before < 1e-5 and residuals[1000] > 100 * before and max(residuals[1100:]) < 2 * before
    assert errors[1000] > 1e-4 and errors[-1] < 1e-5


def test_singular_start_is_damped_or_stops_never_diverges(planar3: Robot) -> None:
    straight = np.zeros(3)  # outstretched: J has rank 1
    path = Circle(planar3.fk(straight) - np.array([0.3, 0.0]), 0.1, 2.0)
    with pytest.warns(ZdpinWarning):
        res = run(planar3, path, "tdtzd-u", q0=straight, options=RunOptions(duration=1.0, kappa=5.0, progress=False))
    assert res.status in ("ok", "tracking-lost") and res.event_count("singular-start") == 1
    assert res.damped[0] and res.damped_steps > 0 and res.event_count("divergence") == 0
    with pytest.raises(SingularityError, match=r"singular start: sigma_min\(J\) = .* < 0.05") as info:
        run(planar3, path, "pinv", q0=straight, options=RunOptions(duration=1.0, on_singular="stop", progress=False))
    assert info.value.result.status == "singular"  # type: ignore[attr-defined]
    ctrl = Controller(planar3, "tdtzd-u", on_singular="stop")
    with pytest.raises(SingularityError, match="sigma_min"):
        ctrl.reset(straight)


def test_dls_is_never_diverged_for_being_damped(planar3: Robot) -> None:
    start = planar3.fk(planar3.q_reference)
    far = Line(start, 2.0 * start / np.linalg.norm(start), 2.0)  # out of reach, through the singularity
    opts = RunOptions(duration=2.0, kappa=5.0, progress=False, on_singular="continue")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        res = run(planar3, far, "dls", options=opts, damping=0.2)
    assert res.status == "tracking-lost" and res.event_count("divergence") == 0
    assert res.max_residual["right_inverse"] > 0.5  # damped far from a right inverse, and still not "diverged"


def test_reanchoring_brings_a_drifted_estimate_back_to_the_pseudoinverse(panda: Robot) -> None:
    # started at q_a and moved (by someone else) to a far q_b, a ZD model follows J_aᵀ(J_k J_aᵀ)⁻¹,
    # a right inverse that is not J_k⁺
    q_a = panda.q_reference.copy()
    q_b = q_a + np.array([0.1, -0.9, 0.9, 0.9, 0.4, 0.8, 0.7])  # σ_min(J_b) = 0.23: well-conditioned
    for every in (0, 50):
        ctrl = Controller(panda, "edtzd-u", tau=1e-3, h=0.5, reanchor_every=every)
        ctrl.reset(q_a)
        events = []
        for k in range(1000):
            q = q_a + min(k / 600, 1.0) * (q_b - q_a)
            events += ctrl.step(q, panda.fk(q), np.zeros(3), k * 1e-3).events
        J = panda.jacobian(q_b)
        X = ctrl.solver.X
        drift = np.linalg.norm(X @ J @ J.T - J.T) / np.linalg.norm(J)
        ratio = np.linalg.svd(J, compute_uv=False)[-1] * np.linalg.norm(X) / np.sqrt(3)  # ≤ 1 for J⁺
        if every == 0:
            oblique = panda.jacobian(q_a).T @ np.linalg.inv(J @ panda.jacobian(q_a).T)
            assert np.linalg.norm(X - oblique) < 1e-3 * np.linalg.norm(oblique)  # the drift, as explained
            assert ratio > 5 and drift > 0.5 and not events
        else:
            # re-anchored whenever it grew past the limit: it ends within it, far closer to J⁺
            assert events and {e.kind for e in events} == {"reanchor"} and ratio <= ctrl.safety.reanchor_limit
            assert drift < 0.2 and np.linalg.norm(X - np.linalg.pinv(J)) < 0.2 * np.linalg.norm(np.linalg.pinv(J))


def test_chapter_scenarios_never_reanchor() -> None:
    for r in run_scenario("S1") + run_scenario("S2"):
        assert r.result.event_count("reanchor") == 0, r.spec.solver


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_default_solver_completes_a_circle(name: str) -> None:
    robot = load_robot(name)
    path = Circle(robot.fk(robot.q_reference), 0.1, 2.0, plane="xz")
    res = run(robot, path, "tdtzd-u", options=RunOptions(duration=2.0, kappa=10.0, progress=False))
    assert res.status == "ok" and res.max_error < 1e-3


# -- joint update and feed-forward ------------------------------------------------------------------


def _one_step_error(robot: Robot, update: str, tau: float) -> float:
    q = np.array([0.5, 0.6, 0.7])
    v = np.array([0.3, -0.4])
    ctrl = Controller(robot, "pinv", tau=tau, joint_update=update)  # X = J⁺: only the update's error
    ctrl.reset(q)
    f = robot.fk(q)
    cmd = ctrl.step(q, f, v)
    return float(np.linalg.norm(robot.fk(robot.integrate(q, cmd.qdot, tau)) - f - tau * v))


@pytest.mark.parametrize(("update", "order"), [("euler", 2.0), ("second-order", 3.0)])
def test_joint_update_per_step_error_order(planar3: Robot, update: str, order: float) -> None:
    taus = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    errors = [_one_step_error(planar3, update, tau) for tau in taus]
    slope = np.polyfit(np.log(taus), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.2, slope


def test_displacement_feedforward_removes_the_rate_error(planar3: Robot) -> None:
    q0 = np.array([0.5, 0.6, 0.7])
    radius, period, tau, kappa = 0.2, 4.0, 1e-3, 10.0
    path = Circle(planar3.fk(q0), radius, period)
    steady = {}
    for ff in ("rate", "displacement"):
        opts = RunOptions(
            tau=tau, duration=2 * period, kappa=kappa, joint_update="second-order", feedforward=ff, progress=False
        )
        res = run(planar3, path, "pinv", q0=q0, options=opts)
        steady[ff] = float(np.max(res.error_norm[res.t.size // 2 :]))
    rate_error = tau * radius * (2 * np.pi / period) ** 2 / (2 * kappa)  # τ r̈_d / (2κ)
    assert steady["rate"] == pytest.approx(rate_error, rel=0.05)
    assert steady["displacement"] < 1e-3 * steady["rate"]


def test_pose_task_displacement_feedforward() -> None:
    robot = load_robot("panda", task="pose")
    start = robot.placement(robot.q_reference)
    path = PosePath(Circle(start.translation, 0.05, 2.0), start.rotation)
    errs = {}
    for ff in ("rate", "displacement"):
        opts = RunOptions(duration=2.0, kappa=10.0, joint_update="second-order", feedforward=ff, progress=False)
        errs[ff] = run(robot, path, "pinv", options=opts).max_error
    assert errs["displacement"] < 0.1 * errs["rate"]


def test_options_accept_numpy_scalars(planar3: Robot) -> None:
    opts = RunOptions(duration=np.float32(0.1), tau=np.float64(1e-3), block=np.int64(40), kappa=np.int32(2))
    assert opts.block == 40 and type(opts.block) is int and type(opts.duration) is float
    res = run(planar3, Circle(planar3.fk(planar3.q_reference), 0.1, 1.0), "pinv", options=opts)
    assert res.steps == 100
    with pytest.raises(ConfigError, match=r"block must be an integer >= 1, got 2\.5"):
        RunOptions(block=2.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="duration must be a finite number > 0, got True"):
        RunOptions(duration=True)


def test_a_result_too_large_for_memory_is_refused_before_allocating(planar3: Robot) -> None:
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    with pytest.raises(ConfigError, match=r"needs .* GiB.*stream it"):
        run(planar3, path, "pinv", options=RunOptions(tau=1e-3, duration=1e7))


def test_absurd_step_counts_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"1e\+300 steps, more than the 1e\+10"):
        RunOptions(tau=1e-300, duration=1.0)
    with pytest.raises(ConfigError, match=r"1e\+12 steps"):
        RunOptions(tau=1e-3, duration=1e9)
    assert RunOptions(tau=1e-3, duration=1e6, keep_arrays=False).steps == 10**9  # streamed: allowed


def test_controller_stops_an_estimate_that_left_the_pseudoinverse(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    with pytest.warns(ZdpinWarning, match="stable range"):
        ctrl = Controller(planar5, "edtzd-u", tau=1e-3, h=2.5)  # an Euler model beyond its stable h
    q = planar5.q_reference.copy()
    ctrl.reset(q)
    with pytest.raises(DivergenceError, match=r"diverged at step \d+") as info:
        for k in range(2000):
            r_d, v = path(k * 1e-3)
            q = planar5.integrate(q, ctrl.step(q, r_d, v, k * 1e-3).qdot, 1e-3)
    assert 0 < info.value.step < 2000


def test_settings_are_frozen_and_kept_apart(planar5: Robot) -> None:
    from dataclasses import FrozenInstanceError

    from zdpin.control import ControlSettings, SafetyPolicy

    ctrl = Controller(planar5, "pinv", kappa=3.0, on_singular="stop", damping=0.1)
    assert ctrl.settings.kappa == 3.0 and ctrl.safety == SafetyPolicy(on_singular="stop", damping=0.1)
    with pytest.raises(FrozenInstanceError):
        ctrl.settings.kappa = 1.0  # type: ignore[misc]
    with pytest.raises(ConfigError, match="given with a ControlSettings object"):
        Controller(planar5, "pinv", ControlSettings(), on_singular="stop")
    with pytest.raises(ConfigError, match="on_singular must be one of damp, continue, stop, got 'halt'"):
        SafetyPolicy(on_singular="halt")  # type: ignore[arg-type]
    assert ctrl.tau == ctrl.solver.tau  # τ has one owner: the solver


UR5E = Path(__file__).resolve().parent / "data" / "urdf" / "ur5e.urdf"  # a copy of the robot tests' file


def test_reanchoring_lets_the_default_solver_complete_the_ur5e_circle() -> None:
    # from its zero configuration the UR5e is well conditioned (σ_min(J) ≥ 0.086 along the way), yet
    # the chapter's models drift to an oblique right inverse that blows up at t = 0.84 s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)  # its meshes are not shipped
        robot = load_robot(UR5E, frame="tool0", task="position", q_reference=np.zeros(6))
    path = Circle(robot.fk(robot.q_reference), 0.1, 2.0)
    opts = RunOptions(duration=2.0, kappa=10.0, progress=False)
    with pytest.raises(DivergenceError, match=r"diverged at step 83\d"):
        run(robot, path, "tdtzd-u", options=replace(opts, reanchor=False))
    res = run(robot, path, "tdtzd-u", options=opts)
    assert res.status == "ok" and res.max_error < 1e-3 and res.event_count("reanchor") >= 1
    first = next(e for e in res.events if e.kind == "reanchor")
    assert 0.7 < first.t < 0.84 and "estimate restarted from J+" in first.message


def test_a_nan_measurement_is_named_not_blamed_on_the_solver(planar3: Robot) -> None:
    ctrl = Controller(planar3, "tdtzd-u")
    q = planar3.q_reference.copy()
    ctrl.reset(q)
    f = planar3.fk(q)
    ctrl.step(q, f, np.zeros(2))
    with pytest.raises(ConfigError, match=r"q given at tick 1 is not finite"):
        ctrl.step(np.array([0.1, np.nan, 0.2]), f, np.zeros(2))
    with pytest.raises(ConfigError, match=r"rdot_d given at tick 2 is not finite"):
        ctrl.step(q, f, np.array([np.inf, 0.0]))


def test_the_progress_bar_counts_from_the_first_block(
    planar5: Robot, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The kernels' start-up (a first compilation shows its own bar) is not in the run's bar's time or rate."""
    import time

    from zdpin.kernels import CompiledTick

    load = CompiledTick.load
    monkeypatch.setattr(CompiledTick, "load", lambda self, progress=False: (time.sleep(1.5), load(self, progress)))

    class Slow(Sink):
        blocks = 0

        def on_block(self, block: StepBlock) -> None:
            self.blocks += 1
            if self.blocks == 2:
                time.sleep(1.1)  # the steps take over a second: the bar shows

    path = Square(planar5.fk(planar5.q_reference), 0.2, 1.0)
    opts = RunOptions(duration=0.3, progress=True, block=100, engine="numba")
    run(planar5, path, "tdtzd-u", options=opts, sinks=[Slow()], h=0.3)
    err = capsys.readouterr().err
    shown = re.findall(r"tdtzd-u: .*?\[(\d\d):(\d\d)<", err)
    assert shown, err
    assert int(shown[-1][1]) == 1, err  # 1.1 s of steps, without the 1.5 s start-up before them
