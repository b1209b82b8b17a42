"""Null-space objectives, velocity limits, limit margins: gradients, task identity, the Panda."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zdpin.control import RunOptions, RunResult, run
from zdpin.errors import ConfigError, UnknownNameError, ZdpinWarning
from zdpin.nullspace import (
    CallableObjective,
    Combined,
    JointCentring,
    JointLimitAvoidance,
    Manipulability,
    Objective,
    PostureTarget,
    limit_margins,
    limited_joints,
    make_nullspace,
    make_objective,
    nullspace_names,
    velocity_limits,
)
from zdpin.paths import Lissajous
from zdpin.robot import Robot
from zdpin.solvers import solver_names

# -- gradients ------------------------------------------------------------------------------------


def _fd_gradient(robot: Robot, objective: Objective, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of w along q ⊕ ±eps e_i (the tangent coordinates)."""
    return np.array(
        [
            (objective.value(robot.integrate(q, e, eps)) - objective.value(robot.integrate(q, e, -eps))) / (2 * eps)
            for e in np.eye(robot.nv)
        ]
    )


@pytest.mark.parametrize("name", nullspace_names())
@pytest.mark.parametrize("arm", ["panda", "kinova", "planar5"])
def test_gradient_matches_finite_differences(
    name: str, arm: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    robot: Robot = request.getfixturevalue(arm)
    objective = make_objective(name, robot)
    for _ in range(5):
        q = robot.integrate(robot.q_reference, rng.uniform(-0.6, 0.6, robot.nv), 1.0)
        g = objective.gradient(q)
        fd = _fd_gradient(robot, objective, q)
        assert g.shape == (robot.nv,)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7 * max(1.0, float(np.abs(fd).max())))
        J = robot.jacobian(q)
        np.testing.assert_allclose(objective(q, 0.0, J), objective.weight * g)


def test_limit_barrier_is_c1_beyond_its_clip(panda: Robot) -> None:
    """Near and past a limit the barrier continues linearly: finite, consistent, pointing inside."""
    barrier = JointLimitAvoidance(panda, weight=1.0)
    i = 3  # joint 4, upper limit −0.07 rad
    for offset in (-0.05, -0.02, 0.0, 0.03):  # inside the clip, at the limit, beyond it
        q = panda.q_reference.copy()
        q[i] = panda.upper[i] + offset
        g = barrier.gradient(q)
        np.testing.assert_allclose(g, _fd_gradient(panda, barrier, q, 1e-7), rtol=1e-5)
        assert np.all(np.isfinite(g)) and g[i] < 0  # back towards the middle


def test_manipulability_hessian_layout_agrees_with_time_variation(kinova: Robot) -> None:
    """The one-pass kinematic Hessian equals J̇ along each e_i (and σ grows along the gradient)."""
    fast = Manipulability(kinova)
    slow = Manipulability(kinova)
    slow._layout = "tv"
    assert fast._layout in ("F", "C")
    q = kinova.integrate(kinova.q_reference, np.linspace(-0.4, 0.4, kinova.nv), 1.0)
    np.testing.assert_allclose(fast.gradient(q), slow.gradient(q), rtol=1e-9, atol=1e-12)
    step = kinova.integrate(q, fast.gradient(q), 1e-3)
    assert fast.value(step) > fast.value(q)


def test_manipulability_is_normalised_at_the_reference(panda: Robot) -> None:
    assert Manipulability(panda).value(panda.q_reference) == pytest.approx(1.0)
    raw = Manipulability(panda, scale=1.0).value(panda.q_reference)
    assert raw == pytest.approx(panda.manipulability(panda.jacobian(panda.q_reference)))


# -- factory, combinations ------------------------------------------------------------------------


def test_make_nullspace_parses_names_and_weights(panda: Robot) -> None:
    assert make_nullspace([], panda) is None
    one = make_nullspace(["centring"], panda)
    assert isinstance(one, JointCentring) and one.weight == 1.0
    both = make_nullspace(["limits:0.2", "posture:3"], panda)
    assert isinstance(both, Combined)
    assert [(t.name, t.weight) for t in both.terms] == [("limits", 0.2), ("posture", 3.0)]
    posture = both.terms[1]
    assert isinstance(posture, PostureTarget)
    np.testing.assert_array_equal(posture.q_target, panda.q_reference)
    q = panda.integrate(panda.q_reference, np.full(7, 0.2), 1.0)
    J = panda.jacobian(q)
    np.testing.assert_allclose(both(q, 0.0, J), both.terms[0](q, 0.0, J) + both.terms[1](q, 0.0, J))
    np.testing.assert_allclose(both.gradient(q), both(q, 0.0, J))
    assert both.value(q) == pytest.approx(0.2 * both.terms[0].value(q) + 3.0 * both.terms[1].value(q))


@pytest.mark.parametrize(
    ("specs", "error", "match"),
    [
        (["centre"], UnknownNameError, "centring, limits, manipulability, posture"),
        (["limits:fast"], ConfigError, "must be a number"),
        (["limits:-1"], ConfigError, ">= 0"),
        (["posture", "posture:2"], ConfigError, "given twice"),
    ],
)
def test_make_nullspace_errors_name_what_is_allowed(
    panda: Robot, specs: list[str], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        make_nullspace(specs, panda)


def test_callable_objective_and_sums(panda: Robot) -> None:
    z0 = np.arange(7.0)
    user = CallableObjective(lambda q, t: t * z0, weight=2.0)
    J = panda.jacobian(panda.q_reference)
    np.testing.assert_allclose(user(panda.q_reference, 0.5, J), z0)
    total = JointCentring(panda) + user
    assert isinstance(total, Combined) and len(total.terms) == 2
    with pytest.raises(ConfigError, match="no scalar criterion"):
        total.value(panda.q_reference)
    with pytest.raises(ConfigError, match="7 values"):
        CallableObjective(lambda q, t: np.zeros(3))(panda.q_reference, 0.0, J)
    with pytest.raises(ConfigError, match="callable"):
        CallableObjective(3.0)  # type: ignore[arg-type]


# -- margins, velocity limits ---------------------------------------------------------------------


def test_limit_margins(panda: Robot, kinova: Robot) -> None:
    q = panda.q_reference.copy()
    m = limit_margins(panda, q)
    assert m.shape == (7,) and np.all(m > 0)
    assert m[3] == pytest.approx(min(q[3] - panda.lower[3], panda.upper[3] - q[3]))
    q[3] = panda.upper[3] + 0.1
    Q = np.stack([panda.q_reference, q])
    M = limit_margins(panda, Q)
    assert M.shape == (2, 7) and M[1, 3] == pytest.approx(-0.1)
    assert limit_margins(panda, panda.lower + panda.upper - panda.lower, relative=True).min() == pytest.approx(0.0)
    # the Kinova's continuous joints have no limits: only its three revolute joints count
    assert limited_joints(kinova) == [n for n in kinova.joint_names if n.endswith(("2", "3", "5"))]
    assert limit_margins(kinova, kinova.q_reference).shape == (3,)


def test_velocity_limits_from_the_urdf(panda: Robot) -> None:
    assert velocity_limits(panda, False) is None
    v = velocity_limits(panda)
    assert v is not None and np.allclose(v, panda.velocity_limit)
    path = Lissajous(panda.fk(panda.q_reference), 0.05, 0.05, 1.0, plane="xz")
    unlimited = (math.inf, *v[1:])  # a joint without a limit is allowed
    res = run(panda, path, "pinv", options=RunOptions(tau=2e-3, duration=0.2, velocity_limit=unlimited))
    assert res.status == "ok"


# -- the loop -------------------------------------------------------------------------------------


def _figure_eight(robot: Robot, period: float = 10.0) -> Lissajous:
    """A figure-eight of the tool in the x–z plane, 0.5 m × 0.4 m (pinv alone leaves the limits)."""
    return Lissajous(robot.fk(robot.q_reference), 0.25, 0.2, period, plane="xz")


@pytest.mark.parametrize("solver", solver_names())
def test_task_identity_holds_with_the_nullspace_term(panda: Robot, solver: str) -> None:
    """J θ̇ = ṙ_d + κε up to the solver's right-inverse residual: J θ̇ − b = (JX − I)(b − J z)."""
    kappa = 5.0
    ns = JointCentring(panda, 3.0) + Manipulability(panda, 1.0) + PostureTarget(panda, np.zeros(7), 0.5)
    opts = RunOptions(tau=2e-3, duration=0.6, kappa=kappa, progress=False)
    res = run(panda, _figure_eight(panda, 4.0), solver, options=opts, nullspace=ns)
    assert res.status == "ok"
    assert np.all(res.nullspace_norm > 0.1)  # the secondary objective does act
    task_part_of_z = 0.0
    for k in range(0, res.t.size, 10):
        J = panda.jacobian(res.q[k])
        b = res.rdot_d[k] + kappa * res.eps[k]
        Jz = J @ ns(res.q[k], res.t[k], J)
        gap = np.linalg.norm(J @ res.qdot[k] - b)
        bound = res.residuals["right_inverse"][k] * np.linalg.norm(b - Jz)
        assert gap <= bound * (1 + 1e-6) + 1e-12, (k, gap, bound)
        task_part_of_z = max(task_part_of_z, float(np.linalg.norm(Jz)))
    assert task_part_of_z > 0.5  # unprojected, z would move the tool by this much [m/s]
    if solver == "pinv":
        assert res.residuals["right_inverse"].max() < 1e-12


@pytest.fixture(scope="module")
def figure_eight_runs(panda: Robot) -> dict[str, RunResult]:
    """Three laps (30 s at τ = 2 ms, κ = 0) with and without each objective; deterministic."""
    path = _figure_eight(panda)
    opts = RunOptions(tau=2e-3, duration=30.0, progress=False)
    with pytest.warns(ZdpinWarning, match="left its URDF limits"):
        plain = run(panda, path, "pinv", options=opts)
    runs = {
        "pinv": plain,
        "pinv+centring": run(panda, path, "pinv", options=opts, nullspace=JointCentring(panda)),
        "pinv+manipulability": run(panda, path, "pinv", options=opts, nullspace=Manipulability(panda)),
        "tdtzd-u": run(panda, path, "tdtzd-u", options=opts, h=0.3),
        "tdtzd-u+centring": run(panda, path, "tdtzd-u", options=opts, h=0.3, nullspace=JointCentring(panda)),
    }
    return runs


def test_centring_keeps_the_panda_off_its_limits(panda: Robot, figure_eight_runs: dict[str, RunResult]) -> None:
    runs = figure_eight_runs
    worst = {name: float(limit_margins(panda, r.q).min()) for name, r in runs.items()}
    assert worst["pinv"] < 0 and runs["pinv"].limit_violations  # plain pinv drifts out of its limits
    assert worst["pinv+centring"] > 0.15 and not runs["pinv+centring"].limit_violations
    assert worst["pinv+centring"] > worst["pinv"] + 1.0
    assert worst["tdtzd-u+centring"] > worst["tdtzd-u"] + 0.05
    for name in ("pinv+centring", "tdtzd-u+centring"):  # the path is still followed
        assert runs[name].max_error < 5e-3
        assert runs[name].nullspace_norm.max() > 0


def test_manipulability_keeps_sigma_min_larger(figure_eight_runs: dict[str, RunResult]) -> None:
    runs = figure_eight_runs
    plain, manip = runs["pinv"], runs["pinv+manipulability"]
    assert manip.sigma_min.min() > 1.3 * plain.sigma_min.min()
    assert manip.max_error < 5e-3
    assert runs["pinv"].nullspace_norm.max() == 0.0


def test_velocity_scaling_never_exceeds_the_limits(panda: Robot) -> None:
    path = _figure_eight(panda, 5.0)
    ns = JointCentring(panda)
    base_opts = RunOptions(tau=2e-3, duration=10.0, kappa=5.0, progress=False)
    base = run(panda, path, "pinv", options=base_opts, nullspace=ns)
    peak = np.abs(base.qdot).max(axis=0)
    assert base.scaled_steps == 0 and not np.any(base.scale < 1)
    for fraction in (0.9, 0.3):  # mild, harsh
        limit = fraction * peak
        opts = RunOptions(tau=2e-3, duration=10.0, kappa=5.0, progress=False, velocity_limit=tuple(limit))
        res = run(panda, path, "pinv", options=opts, nullspace=ns)
        assert np.all(np.abs(res.qdot) <= limit * (1 + 1e-12))
        assert res.scaled_steps == int(np.count_nonzero(res.scale < 1)) > 0
        assert res.event_count("velocity-scaled") >= 1
        assert res.summary()["scaled_steps"] == res.scaled_steps
        if fraction == 0.9:  # mild scaling: the path is still followed, and the error recovers
            assert res.max_error < 0.05 and res.final_error < 1e-3
