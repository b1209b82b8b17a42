"""The two engines through the public API: ``run(..., options=RunOptions(engine=...))`` and ``Controller``.

engine="numba" runs the compiled tick of :mod:`zdpin.kernels` inside the same controller and loop
as engine="numpy": the same trajectories to 1e-12, the same events (damped fallback, re-anchoring,
singularities, scaling), the same errors and statuses, the same partial results.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np
import pytest

pytest.importorskip("numba")

from zdpin.control import Controller, RunOptions, RunResult, Sink, run
from zdpin.control import controller as controller_module
from zdpin.errors import ConfigError, DivergenceError, SingularityError, ZdpinWarning
from zdpin.paths import Circle, Line, PosePath
from zdpin.robot import Robot, load_robot
from zdpin.scenarios import get_scenario
from zdpin.solvers import make_solver, solver_names

TAU = 1e-3
KERNEL_SOLVERS = [
    n
    for n in solver_names()
    if n in {"ctzd", "dls", "edtzd-k", "edtzd-u", "gd", "newton", "pinv", "tdtzd-k", "tdtzd-u", "zd-mp-k", "zd-mp-u"}
    or n.startswith("zead")
]


def _events(result: RunResult) -> list[tuple[int, str]]:
    return [(int(e.step), e.kind) for e in result.events]


def _same_arrays(a: RunResult, b: RunResult, rows: slice, tol: float) -> None:
    for name in ("q", "qdot", "f", "eps", "error_norm", "scale", "nullspace_norm"):
        np.testing.assert_allclose(getattr(b, name)[rows], getattr(a, name)[rows], rtol=tol, atol=tol, err_msg=name)
    # σ: the numpy engine takes it from the Gram matrix J Jᵀ (diagnostics.gram_conditioning, its stated
    # accuracy 1e-8 relative), the numba engine by a Jacobi SVD of J (tests/test_kernels.py checks it
    # against numpy's SVD to 1e-12 σ_max)
    for name in ("sigma_min", "manipulability"):
        np.testing.assert_allclose(getattr(b, name)[rows], getattr(a, name)[rows], rtol=1e-8, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(a.damped[rows], b.damped[rows])
    for name in a.residuals:
        np.testing.assert_allclose(b.residuals[name][rows], a.residuals[name][rows], rtol=tol, atol=tol, err_msg=name)


def _same_run(a: RunResult, b: RunResult, tol: float = 1e-12) -> None:
    """The numba run b is the numpy run a: the same decisions, summary and numbers; only the engine differs."""
    assert (a.settings["engine"], b.settings["engine"]) == ("numpy", "numba")
    assert repr({k: v for k, v in a.settings.items() if k != "engine"}) == repr(
        {k: v for k, v in b.settings.items() if k != "engine"}
    )  # repr: NaN settings (h of dls) compare equal
    assert (a.status, a.steps_done, a.damped_steps, a.scaled_steps, a.singular_steps) == (
        b.status,
        b.steps_done,
        b.damped_steps,
        b.scaled_steps,
        b.singular_steps,
    )
    assert _events(a) == _events(b)
    assert (a.error is None) == (b.error is None)
    if a.status == "diverged":  # an unstable model amplifies rounding: 1e-12 up to 50 steps before its loss
        n = max(a.steps_done - 50, 0)
        _same_arrays(a, b, slice(0, n), tol)
        _same_arrays(a, b, slice(n, None), 1e3 * tol)
        return
    _same_arrays(a, b, slice(None), tol)
    assert b.max_error == pytest.approx(a.max_error, rel=tol, abs=tol, nan_ok=True)


def _both(robot: Robot, path, solver: str, q0=None, nullspace=None, tol: float = 1e-12, **opts):  # type: ignore[no-untyped-def]
    """Run both engines with the same options (every loop policy on: re-anchoring, tolerance)."""
    results = []
    for engine in ("numpy", "numba"):
        options = RunOptions(tau=TAU, progress=False, block=128, engine=engine, **opts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)
            try:
                results.append(run(robot, path, solver, q0=q0, options=options, nullspace=nullspace))
            except (DivergenceError, SingularityError) as exc:
                results.append(exc.result)  # type: ignore[attr-defined]
    _same_run(results[0], results[1], tol)
    return results[0], results[1]


@pytest.fixture(scope="module")
def panda_pose() -> Robot:
    return load_robot("panda", task="pose")


# -- every solver the kernels cover, on three tasks -----------------------------------------------------


@pytest.mark.parametrize("solver", KERNEL_SOLVERS)
def test_run_engines_agree_on_s1(solver: str, planar5: Robot) -> None:
    sc = get_scenario("S1")
    _both(planar5, sc.path(planar5), solver, q0=np.array(sc.q0), duration=0.4)


@pytest.mark.parametrize("solver", KERNEL_SOLVERS)
def test_run_engines_agree_on_the_panda(solver: str, panda: Robot) -> None:
    _both(panda, Circle(panda.fk(panda.q_reference), 0.1, 2.0), solver, duration=0.3, kappa=10.0)


@pytest.mark.parametrize("solver", KERNEL_SOLVERS)
def test_run_engines_agree_on_the_panda_pose(solver: str, panda_pose: Robot) -> None:
    M = panda_pose.placement(panda_pose.q_reference)
    path = PosePath(Circle(M.translation, 0.1, 2.0), M.rotation, omega=(0.0, 0.0, 0.3))
    _both(panda_pose, path, solver, duration=0.3, kappa=10.0)


@pytest.mark.parametrize(
    ("solver", "joint_update"), [("tdtzd-u", "euler"), ("edtzd-k", "euler"), ("edtzd-k", "second-order")]
)
def test_run_engines_agree_on_a_continuous_joint_arm(solver: str, joint_update: str, kinova: Robot) -> None:
    assert kinova.nq > kinova.nv  # continuous joints: q holds (cos, sin) pairs
    _both(kinova, Circle(kinova.fk(kinova.q_reference), 0.05, 2.0), solver, duration=0.3, kappa=10.0,
          joint_update=joint_update)  # fmt: skip


@pytest.mark.parametrize(
    ("solver", "joint_update", "feedforward"),
    [
        ("tdtzd-u", "euler", "rate"),
        ("edtzd-k", "euler", "rate"),
        ("zd-mp-k", "second-order", "rate"),
        ("pinv", "euler", "displacement"),
    ],
)
def test_run_engines_agree_with_nullspace_and_velocity_limits(
    solver: str, joint_update: str, feedforward: str, panda: Robot
) -> None:
    centre = panda.q_reference.copy()

    def towards_centre(q: np.ndarray, t: float, J: np.ndarray) -> np.ndarray:
        return 2.0 * (centre + 0.3 * np.sin(t) - q)

    a, _ = _both(panda, Circle(panda.fk(panda.q_reference), 0.1, 1.0), solver, nullspace=towards_centre,
                 duration=0.3, kappa=10.0, velocity_limit=(0.3,) * 7, joint_update=joint_update,
                 feedforward=feedforward)  # fmt: skip
    assert a.scaled_steps > 0 and np.max(a.nullspace_norm) > 0  # both features are exercised
    assert a.event_count("velocity-scaled") >= 1


# -- the loop's policies: drift re-anchoring, tracking lost, singularities, divergence -------------------


def test_run_engines_reanchor_at_the_same_ticks(panda: Robot) -> None:
    # a 0.25 m circle from the reference: the estimate drifts off J⁺ and is re-anchored (the controller's test)
    a, _ = _both(panda, Circle(panda.fk(panda.q_reference), 0.25, 2.0), "tdtzd-u", duration=2.4, kappa=10.0)
    assert a.event_count("reanchor") >= 1


def test_run_engines_agree_on_tracking_lost(planar5: Robot) -> None:
    a, _ = _both(planar5, Circle(planar5.fk(planar5.q_reference), 0.2, 2.0), "tdtzd-u", duration=0.2,
                 tolerance=1e-6)  # fmt: skip
    assert a.status == "tracking-lost"


def _outward(planar3: Robot) -> Line:
    start = planar3.fk(planar3.q_reference)
    return Line(start, 2.0 * start / np.linalg.norm(start), 2.0)


@pytest.mark.parametrize(("policy", "solver"), [("damp", "tdtzd-u"), ("damp", "pinv"), ("continue", "edtzd-k")])
def test_run_engines_agree_through_a_singularity(policy: str, solver: str, planar3: Robot) -> None:
    # 1.2 s: held at the outstretched singularity (σ_min ~ 1e-11, the damped solve amplifies rounding
    # ~400×): 1e-9 under damp, see tests/test_kernels.py
    a, _ = _both(planar3, _outward(planar3), solver, duration=1.2, kappa=5.0, on_singular=policy,
                 tol=1e-12 if policy == "continue" else 1e-9)  # fmt: skip
    assert a.event_count("singular-enter") >= 1
    if policy == "damp":
        assert a.damped_steps > 0 and a.event_count("damped-start") >= 1


def test_run_engines_stop_at_the_same_singular_step(planar3: Robot) -> None:
    errors = []
    for engine in ("numpy", "numba"):
        opts = RunOptions(duration=2.0, kappa=5.0, on_singular="stop", progress=False, engine=engine)
        with pytest.raises(SingularityError) as info:
            run(planar3, _outward(planar3), "pinv", options=opts)
        errors.append(info.value)
    assert errors[0].step == errors[1].step
    assert str(errors[0]) == str(errors[1])
    _same_run(errors[0].result, errors[1].result)  # type: ignore[attr-defined]


@pytest.mark.parametrize("policy", ["damp", "stop"])
def test_run_engines_agree_on_a_singular_start(policy: str, planar3: Robot) -> None:
    q0 = np.zeros(planar3.nq)  # outstretched: σ_min(J) = 0
    path = Circle(planar3.fk(q0) * 0.9, 0.05, 2.0)
    a, _ = _both(planar3, path, "tdtzd-u", q0=q0, duration=0.3, kappa=5.0, on_singular=policy)
    if policy == "damp":
        assert a.events[0].kind == "singular-start" and a.damped_steps > 0
    else:
        assert a.status == "singular" and a.steps_done == 0


# h = 2.5: J⁺ lost (the per-block residual check); limit 0.62: ‖X‖_F crosses it mid-run
@pytest.mark.parametrize(("h", "limit"), [(2.5, 1e8), (0.3, 0.62)])
def test_run_engines_diverge_at_the_same_step(h: float, limit: float, planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    errors = []
    for engine in ("numpy", "numba"):
        opts = RunOptions(duration=2.0, block=64, divergence_limit=limit, progress=False, engine=engine)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)
            with pytest.raises(DivergenceError) as info:
                run(planar5, path, "edtzd-u", options=opts, h=h)
        errors.append(info.value)
    assert errors[0].step == errors[1].step
    assert str(errors[0]).split(":")[0] == str(errors[1]).split(":")[0]
    a, b = (e.result for e in errors)  # type: ignore[attr-defined]
    assert a.status == b.status == "diverged"
    _same_run(a, b, tol=1e-9)  # an unstable model amplifies rounding near its loss


# -- the controller in a user loop --------------------------------------------------------------------


@pytest.mark.parametrize(("solver", "joint_update"), [("tdtzd-u", "euler"), ("edtzd-k", "second-order")])
def test_controller_engines_agree_at_a_measured_configuration(
    solver: str, joint_update: str, panda: Robot, rng: np.random.Generator
) -> None:
    """Noise and one tick of latency; the residual check and re-anchoring on; blocks wrap (block=64)."""
    path = Circle(panda.fk(panda.q_reference), 0.25, 2.0)
    ctrls = [
        Controller(panda, solver, tau=TAU, kappa=10.0, joint_update=joint_update, engine=e, block=64)
        for e in ("numpy", "numba")
    ]
    assert [c.engine for c in ctrls] == ["numpy", "numba"]
    q_arm, qdot_arm = panda.q_reference.copy(), np.zeros(panda.nv)
    for c in ctrls:
        c.reset(q_arm)
    events: list[list[tuple[int, str]]] = [[], []]
    for k in range(2400):
        t = k * TAU
        measured = q_arm + 1e-5 * rng.normal(size=panda.nq)
        r_d, rdot_d = path(t)
        cmds = [c.step(measured, r_d, rdot_d, t) for c in ctrls]
        for name in ("qdot", "f", "J", "X", "eps"):
            np.testing.assert_allclose(getattr(cmds[1], name), getattr(cmds[0], name), rtol=1e-12, atol=1e-12)
        assert cmds[0].damped == cmds[1].damped and cmds[0].scale == cmds[1].scale
        for i in (0, 1):
            events[i] += [(e.step, e.kind) for e in cmds[i].events]
        q_arm = panda.integrate(q_arm, qdot_arm, TAU)
        qdot_arm = cmds[1].qdot.copy()  # a view into the kernel's buffer: copied to keep
    assert events[0] == events[1]
    if solver == "tdtzd-u":
        assert "reanchor" in {kind for _, kind in events[0]}  # the drift policy was exercised


def test_controller_engines_agree_through_the_damped_fallback(planar3: Robot) -> None:
    path = _outward(planar3)
    ctrls = [Controller(planar3, "tdtzd-u", tau=TAU, kappa=5.0, engine=e) for e in ("numpy", "numba")]
    q = planar3.q_reference.copy()
    for c in ctrls:
        c.reset(q)
    kinds: list[list[str]] = [[], []]
    for k in range(800):
        r_d, rdot_d = path(k * TAU)
        cmds = [c.step(q, r_d, rdot_d, k * TAU) for c in ctrls]
        np.testing.assert_allclose(cmds[1].qdot, cmds[0].qdot, rtol=1e-9, atol=1e-9)
        assert cmds[0].damped == cmds[1].damped
        assert ctrls[0].damping_active == ctrls[1].damping_active
        for i in (0, 1):
            kinds[i] += [e.kind for e in cmds[i].events]
        q = planar3.integrate(q, cmds[0].qdot, TAU)
    assert kinds[0] == kinds[1] and "damped-start" in kinds[0]


@pytest.mark.filterwarnings("ignore:h=2.5 is outside the stable range")
def test_controller_numba_checks_the_residual_and_inputs(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    errors = []
    for engine in ("numpy", "numba"):
        ctrl = Controller(planar5, "edtzd-u", tau=TAU, h=2.5, engine=engine)
        q = planar5.q_reference.copy()
        ctrl.reset(q)
        with pytest.raises(DivergenceError) as info:
            for k in range(2000):
                r_d, rdot_d = path(k * TAU)
                q = planar5.integrate(q, ctrl.step(q, r_d, rdot_d, k * TAU).qdot.copy(), TAU)
        errors.append(info.value)
    assert errors[0].step == errors[1].step and "lost the pseudoinverse" in str(errors[1])
    ctrl = Controller(planar5, "pinv", tau=TAU, engine="numba")
    ctrl.reset(planar5.q_reference)
    with pytest.raises(ConfigError, match="q given at tick 0 is not finite"):
        ctrl.step(np.full(planar5.nq, np.nan), np.zeros(2), np.zeros(2))


# -- choosing the engine ----------------------------------------------------------------------------------


def test_engine_is_validated(planar5: Robot) -> None:
    with pytest.raises(ConfigError, match="engine must be one of numpy, numba, auto, got 'jax'"):
        RunOptions(engine="jax")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="engine must be one of"):
        Controller(planar5, "pinv", engine="C")


def test_numba_refuses_what_the_kernels_do_not_cover(planar5: Robot) -> None:
    solver = make_solver("edtzd-k", tau=TAU)
    plain = solver.options if hasattr(solver, "options") else None
    if (
        plain is None
        or not dataclasses.is_dataclass(plain)
        or "activation" not in {f.name for f in dataclasses.fields(plain)}
    ):
        pytest.skip("no solver options with an activation here")
    with pytest.raises(ConfigError, match=r"engine 'numba' cannot run solver 'edtzd-k'.*activation"):
        Controller(planar5, "edtzd-k", tau=TAU, activation="power-sigmoid", engine="numba")
    auto = Controller(planar5, "edtzd-k", tau=TAU, activation="power-sigmoid", engine="auto")
    assert auto.engine == "numpy" and "activation" in str(auto.engine_reason)


def test_auto_uses_numpy_until_the_cache_is_filled(planar5: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    from zdpin.kernels import warmup

    path = Circle(planar5.fk(planar5.q_reference), 0.05, 2.0)
    opts = RunOptions(duration=0.01, progress=False, engine="auto")
    started: list[int] = []
    monkeypatch.setattr(warmup, "fill_in_background", lambda: started.append(1) or object())  # no process here
    monkeypatch.setattr(controller_module, "_kernels_ready", lambda: False)
    controller_module._fill_kernels.cache_clear()
    try:
        for _ in range(2):
            result = run(planar5, path, "tdtzd-u", options=opts)
            assert result.settings["engine"] == "numpy"
            assert result.settings["engine_fallback"] == (
                "the compiled kernels are not in numba's cache yet (a background process was started to compile them)"
            )
    finally:
        controller_module._fill_kernels.cache_clear()
    assert started == [1]  # the background compilation is started once per process
    monkeypatch.setattr(controller_module, "_kernels_ready", lambda: True)
    result = run(planar5, path, "tdtzd-u", options=opts)
    assert result.settings["engine"] == "numba" and "engine_fallback" not in result.settings
    numpy = run(planar5, path, "tdtzd-u", options=RunOptions(duration=0.01, progress=False))
    assert numpy.settings["engine"] == "numpy" and "engine_fallback" not in numpy.settings  # the default


def test_measurement_noise_is_numpy_only(planar5: Robot) -> None:
    from zdpin.control import MeasurementNoise

    path = Circle(planar5.fk(planar5.q_reference), 0.05, 2.0)
    for noise, what in (
        (MeasurementNoise(q="uniform:1e-4,2"), "on q"),
        (MeasurementNoise(J="uniform:1e-4,2"), "jacobian"),
    ):
        with pytest.raises(ConfigError, match=f"engine 'numba' cannot run .*{what}"):
            run(planar5, path, "tdtzd-u", options=RunOptions(duration=0.01, progress=False, engine="numba",
                                                             measurement_noise=noise))  # fmt: skip
        result = run(planar5, path, "tdtzd-u", options=RunOptions(duration=0.01, progress=False, engine="auto",
                                                                  measurement_noise=noise))  # fmt: skip
        assert result.settings["engine"] == "numpy" and "noise" in result.settings["engine_fallback"]
    with pytest.raises(ConfigError, match="jacobian_noise"):
        Controller(planar5, "pinv", jacobian_noise="uniform:1e-4,2", engine="numba")


class _SlowStart(Sink):
    """A sink whose start takes ``seconds`` (a recording's robot and blueprint, say)."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def on_start(self, info: object) -> None:
        time.sleep(self.seconds)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_the_start_up_is_timed_apart(planar5: Robot, engine: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from zdpin.kernels.engine import CompiledTick

    loads: list[float] = []
    load = CompiledTick.load
    monkeypatch.setattr(
        CompiledTick, "load", lambda self, *a, **k: (loads.append(time.perf_counter()), load(self, *a))[1]
    )
    path = get_scenario("S1").path(planar5)
    opts = RunOptions(tau=TAU, duration=0.05, progress=False, engine=engine)
    res = run(planar5, path, "tdtzd-u", options=opts, sinks=[_SlowStart(0.3)], h=0.3)
    assert len(loads) == (engine == "numba")  # the kernels are loaded before the first step
    assert 0.3 <= res.start_time_s < res.wall_time_s
    assert res.wall_time_s - res.start_time_s < 0.3  # 51 steps, not the sink's start
    assert res.time_per_step_us == pytest.approx(1e6 * (res.wall_time_s - res.start_time_s) / 51, rel=1e-12)
    assert res.summary()["start_time_s"] == res.start_time_s
    assert res.summary()["time_per_step_us"] == res.time_per_step_us
