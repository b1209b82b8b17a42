"""The compiled kernels against the numpy engine: same estimates, trajectories, diagnostics, decisions.

Whole runs go through ``run(..., options=RunOptions(engine="numba"))`` (the kernels' only loop);
tests/test_engines.py holds the engine-equality contract over every solver, this file the kernels'
own pieces (the update, the block diagnostics, SO(3), :class:`CompiledTick`) and formulas.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from test_chain import tick_by_tick

from zdpin import diagnostics
from zdpin.control import RunOptions, RunResult, run
from zdpin.errors import ConfigError, DivergenceError, SingularityError, ZdpinWarning
from zdpin.kernels import CompiledTick, KernelModel, model_for
from zdpin.kernels import layout as L  # noqa: N812
from zdpin.kernels.diagnostics import COLUMNS, block_diagnostics
from zdpin.kernels.models import TAYLOR
from zdpin.kernels.tick import TickSettings, allocate, buffer, estimate, start, view
from zdpin.kernels.update import update
from zdpin.paths import Circle, Line, PosePath
from zdpin.robot import Robot
from zdpin.solvers import make_solver, solver_names

TAU = 1e-3
KERNEL_SOLVERS = [
    n
    for n in solver_names()
    if n in {"ctzd", "dls", "edtzd-k", "edtzd-u", "gd", "newton", "pinv", "tdtzd-k", "tdtzd-u", "zd-mp-k", "zd-mp-u"}
]


def _smooth_jacobian(rng: np.random.Generator, m: int, n: int):  # type: ignore[no-untyped-def]
    A0, A1, A2 = rng.normal(size=(3, m, n))
    A0 += 3.0 * np.eye(m, n)  # well conditioned along the whole motion

    def J(t: float) -> np.ndarray:
        return A0 + np.sin(3 * t) * A1 + np.cos(2 * t) * A2

    def Jdot(t: float) -> np.ndarray:
        return 3 * np.cos(3 * t) * A1 - 2 * np.sin(2 * t) * A2

    return J, Jdot


def _state(model: KernelModel, m: int, n: int) -> np.ndarray:
    return allocate(model, L.BufferLayout(n, n, m), TickSettings(tau=TAU, steps=10**6), block=4)


# -- the update alone ----------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(2, 5), (3, 7), (6, 7)])
@pytest.mark.parametrize("name", [n for n in KERNEL_SOLVERS if n not in ("pinv", "dls")])
def test_update_equals_the_solver(name: str, shape: tuple[int, int], rng: np.random.Generator) -> None:
    m, n = shape
    J, Jdot = _smooth_jacobian(rng, m, n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        solver = make_solver(name, tau=TAU)
    S = _state(model_for(solver), m, n)
    start(S, solver.reset(J(0.0)), J(0.0))
    Jk = view(S, L.O_JK, m * n)
    worst = 0.0
    for k in range(300):
        t = k * TAU
        Jk[:] = J(t).ravel()
        Jd6 = np.zeros((6, n))
        Jd6[:m] = Jdot(t)
        solver.step(J(t), Jdot(t))
        update(S, Jd6)
        worst = max(worst, float(np.max(np.abs(estimate(S) - solver.X)) / np.max(np.abs(solver.X))))
    assert worst < 1e-12, f"{name}: relative difference {worst:.2e}"


def test_taylor_from_coefficients_is_tdtzd_k(rng: np.random.Generator) -> None:
    m, n = 3, 7
    J, Jdot = _smooth_jacobian(rng, m, n)
    from zdpin.kernels.models import Row

    newton = Row(1.0, (1.0, -1.0), (1.0,))
    general = KernelModel.zead("taylor", TAYLOR, 0.3, startup=(newton, newton))
    S1, S2 = _state(general, m, n), _state(model_for(make_solver("tdtzd-k", tau=TAU, h=0.3)), m, n)
    for S in (S1, S2):
        start(S, np.linalg.pinv(J(0.0)), J(0.0))
    for k in range(50):
        for S in (S1, S2):
            view(S, L.O_JK, m * n)[:] = J(k * TAU).ravel()
            update(S, np.vstack([Jdot(k * TAU), np.zeros((6 - m, n))]))
    np.testing.assert_array_equal(estimate(S1), estimate(S2))


def test_zead_rejects_bad_coefficients() -> None:
    with pytest.raises(ConfigError, match="c_0 != 0"):
        KernelModel.zead("bad", (0.0, 1.0), 0.3)
    with pytest.raises(ConfigError, match="needs the difference coefficients"):
        KernelModel.zead("bad", (1.0, -1.0), 0.3, jdot="difference")
    with pytest.raises(ConfigError, match="'known' or 'difference'"):
        KernelModel.zead("bad", (1.0, -1.0), 0.3, jdot="sometimes")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("tau", 0.0, r"tau must be a finite number > 0 \[s\], got 0.0"),
        ("kappa", -1.0, "kappa must be a finite number >= 0, got -1.0"),
        ("steps", 1.5, "steps must be an integer >= 0, got 1.5"),
        ("on_singular", "pray", "on_singular must be one of damp, continue, stop, got 'pray'"),
        ("velocity_limit", (1.0, 0.0), r"velocity_limit must be values > 0, got \(1.0, 0.0\)"),
    ],
)
def test_tick_settings_are_validated(field: str, value: object, message: str) -> None:
    settings = {"tau": TAU, "steps": 10, field: value}
    with pytest.raises(ConfigError, match=message):
        TickSettings(**settings)  # type: ignore[arg-type]


def test_allocate_checks_the_velocity_limits_and_block() -> None:
    model = model_for(make_solver("pinv", tau=TAU))
    with pytest.raises(ConfigError, match="velocity_limit must have nv = 7 values, got 2"):
        allocate(model, L.BufferLayout(7, 7, 3), TickSettings(tau=TAU, steps=1, velocity_limit=(1.0, 1.0)))
    with pytest.raises(ConfigError, match="block must be an integer >= 1, got 0"):
        allocate(model, L.BufferLayout(7, 7, 3), TickSettings(tau=TAU, steps=1), block=0)


def test_a_solver_with_zd_options_is_refused() -> None:
    from types import SimpleNamespace

    class WithOptions:
        name = "edtzd-k"
        h = 0.3
        options = SimpleNamespace(plain=False)

    class Activated:
        name = "ctzd"
        h = 0.3
        activation = SimpleNamespace(is_linear=False)

    for solver in (WithOptions(), Activated()):
        with pytest.raises(ConfigError, match="has an activation, integral term or noise"):
            model_for(solver)
    WithOptions.options = SimpleNamespace(plain=True)
    assert model_for(WithOptions()).kind == L.ZEAD


def test_a_solver_without_kernel_is_refused_with_the_list() -> None:
    class Mine:  # model_for reads the name (and h, options) of any solver object
        name = "mine"
        h = 0.3

    with pytest.raises(ConfigError, match=r"no compiled kernel for solver 'mine'; the kernels cover: ctzd, dls"):
        model_for(Mine())


def test_so3_exp_and_log_equal_pinocchios(rng: np.random.Generator) -> None:
    import numba
    import pinocchio as pin

    from zdpin.kernels.so3 import exp3, log3

    @numba.njit
    def both(w: np.ndarray, R: np.ndarray, out: np.ndarray) -> None:
        exp3(w, 0, out, 0)
        log3(R.ravel(), 0, out, 9)

    out = np.zeros(12)
    # not within 0.1 of a half turn: there the rotation vector itself is ill-defined (see so3's docstring)
    for angle in (1e-9, 1e-6, 1e-3, 0.3, 1.5, 3.0):
        for _ in range(50):
            axis = rng.normal(size=3)
            w = angle * axis / np.linalg.norm(axis)
            R = pin.exp3(w)
            both(w, np.ascontiguousarray(R), out)
            np.testing.assert_allclose(out[:9].reshape(3, 3), R, rtol=0, atol=1e-15)
            np.testing.assert_allclose(out[9:], pin.log3(R), rtol=0, atol=1e-12)  # 7e-14 seen at 3 rad


# -- block diagnostics -----------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(2, 5), (3, 7), (6, 7)])
def test_block_diagnostics_equal_the_numpy_ones(shape: tuple[int, int], rng: np.random.Generator) -> None:
    m, n = shape
    B = 40
    J, _ = _smooth_jacobian(rng, m, n)
    Js = np.array([J(0.01 * k) for k in range(B)])
    Xs = np.linalg.pinv(Js) + 1e-3 * rng.normal(size=(B, n, m))  # not exactly J⁺: every residual ≠ 0
    Js[-1, -1] *= 1e-6  # one ill-conditioned row
    lay = L.BufferLayout(n, n, m)
    S = allocate(model_for(make_solver("pinv", tau=TAU)), lay, TickSettings(tau=TAU, steps=B), block=B)
    buf = buffer(S)
    buf[:, slice(*_span(lay, "J"))] = Js.reshape(B, -1)
    buf[:, slice(*_span(lay, "X"))] = Xs.reshape(B, -1)
    out = np.zeros((B, len(COLUMNS)))
    block_diagnostics(S, B, True, out)
    col = {name: out[:, i] for i, name in enumerate(COLUMNS)}
    ref = diagnostics.residuals(Js, Xs, pinv_error=True)
    scale = np.linalg.norm(Js, axis=(1, 2)) * np.linalg.norm(Xs, axis=(1, 2))
    for name in ("right_inverse", "zd", "min_norm", "penrose1", "penrose3", "penrose4"):
        err = np.abs(col[name] - getattr(ref, name)) / np.maximum(scale, 1.0)
        assert np.max(err) < 1e-12, f"{name}: {np.max(err):.2e}"
    # J⁺ itself is only defined to ε κ(J) ‖J⁺‖ (perturbation bound): compare in those units
    s = np.linalg.svd(Js, compute_uv=False)
    pinv_scale = np.maximum(s[:, 0] / s[:, -1] ** 2, 1.0)
    err = np.abs(col["pinv_error"] - ref.pinv_error) / pinv_scale
    assert np.max(err) < 1e-12, f"pinv_error: {np.max(err):.2e}"
    # singular values: any SVD is exact to ε σ_max (backward stable), i.e. σ_min to ε κ(J) relative
    cond = diagnostics.conditioning(Js)
    kappa = cond.sigma_max / cond.sigma_min
    for name, unit in (("sigma_min", cond.sigma_max), ("sigma_max", cond.sigma_max), ("manipulability", None)):
        ref_v = getattr(cond, name)
        err = np.abs(col[name] - ref_v) / (unit if unit is not None else ref_v * kappa)
        assert np.max(err) < 1e-12, f"{name}: {np.max(err):.2e}"
    well = kappa < 100
    assert np.count_nonzero(well) >= B - 1
    rel = np.abs(col["sigma_min"] - cond.sigma_min)[well] / cond.sigma_min[well]
    assert np.max(rel) < 1e-12, f"sigma_min, well-conditioned rows: {np.max(rel):.2e}"


def _span(lay: L.BufferLayout, name: str) -> tuple[int, int]:
    first, size = lay.columns[name]
    return first, first + size


# -- whole runs: the two engines ------------------------------------------------------------------------


#: The event kinds both engines report (a loop may add its own, e.g. damped-start, reanchor).
COMMON_EVENTS = {"singular-enter", "singular-exit", "velocity-scaled", "velocity-unscaled", "limit-exit",
                 "limit-enter", "divergence"}  # fmt: skip


def _events(result: RunResult) -> list[tuple[int, str]]:
    return [(int(e.step), e.kind) for e in result.events if e.kind in COMMON_EVENTS]


def _same_run(a: RunResult, b: RunResult, tol: float = 1e-12) -> None:
    """The numba run b reproduces the numpy run a: the same decisions and the same numbers."""
    assert (a.settings["engine"], b.settings["engine"]) == ("numpy", "numba")
    assert (a.status, a.damped_steps, a.scaled_steps) == (b.status, b.damped_steps, b.scaled_steps)
    assert a.steps_done == b.steps_done
    assert _events(a) == _events(b)
    for name in ("q", "qdot", "f", "eps", "error_norm", "scale", "nullspace_norm"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=tol, atol=tol, err_msg=name)
    np.testing.assert_array_equal(a.damped, b.damped)
    for name in a.residuals:
        np.testing.assert_allclose(b.residuals[name], a.residuals[name], rtol=tol, atol=tol, err_msg=name)
    # σ: the numpy engine's comes from the Gram matrix J Jᵀ (1e-8 relative), the kernel's from a Jacobi SVD
    for name in ("sigma_min", "manipulability"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-8, atol=1e-12, err_msg=name)


def _options(**opts: object) -> RunOptions:
    """RunOptions without the loop's own policies a formula written out here does not have.

    No tracking tolerance, no drift re-anchoring, no progress bar; τ = 1 ms unless given.
    """
    return RunOptions(**{"tau": TAU, "tolerance": 1e9, "reanchor": False, "progress": False, **opts})  # type: ignore[arg-type]


def _numba(robot: Robot, path, solver: str, options: RunOptions, **kw):  # type: ignore[no-untyped-def]
    """The run on the compiled engine (``run(..., options=RunOptions(engine="numba"))``)."""
    return run(robot, path, solver, options=dataclasses.replace(options, engine="numba"), **kw)


def _both(robot: Robot, path, solver: str, q0=None, **opts):  # type: ignore[no-untyped-def]
    results = []
    for engine in ("numpy", "numba"):
        options = _options(block=128, engine=engine, **opts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)
            try:
                results.append(run(robot, path, solver, q0=q0, options=options))
            except (DivergenceError, SingularityError) as exc:
                results.append(exc.result)  # type: ignore[attr-defined]
    return results[0], results[1]


@pytest.fixture(scope="module")
def panda_pose() -> Robot:
    from zdpin.robot import load_robot

    return load_robot("panda", task="pose")


# -- the second-order joint update ---------------------------------------------------------------------


def _second_order_reference(  # type: ignore[no-untyped-def]
    robot: Robot, path, solver_name: str, steps: int, kappa: float, displacement: bool = False
) -> np.ndarray:
    """θ̇⁰ = Xv, θ̇ = X(v − ½τJ̇(θ, θ̇⁰)θ̇⁰), written out with the numpy solver and Robot's calls.

    With ``displacement``, v's feed-forward is (r_d(t_{k+1}) ⊖ r_d(t_k))/τ instead of ṙ_d(t_k).
    """
    solver = make_solver(solver_name, tau=TAU)
    q = robot.q_reference.copy()
    solver.reset(robot.jacobian(q))
    R, V = path.evaluate(TAU * np.arange(steps + 2))
    if displacement:
        V = np.array([robot.task_error(R[k + 1], R[k]) / TAU for k in range(steps + 1)])
    out = []
    for k in range(steps + 1):
        f, J = robot.kinematics(q)
        X = solver.estimate(J)
        v = V[k] + robot.task_error(R[k], f) * kappa
        qdot0 = X.dot(v)
        qdot = X.dot(v - (0.5 * TAU) * robot.jacobian_dot(q, qdot0).dot(qdot0))
        out.append(q)
        if k == steps:
            break
        solver.step(J, robot.jacobian_dot(q, qdot) if solver.needs_jdot else None)
        q = robot.integrate(q, qdot, TAU)
    return np.array(out)


@pytest.mark.parametrize("solver", ["tdtzd-u", "edtzd-k", "pinv", "zd-mp-k"])
def test_second_order_update_equals_its_formula(solver: str, planar5: Robot, panda: Robot) -> None:
    for robot in (planar5, panda):
        path = Circle(robot.fk(robot.q_reference), 0.1, 2.0)
        options = _options(duration=0.3, kappa=10.0, block=128)
        got = _numba(robot, path, solver, dataclasses.replace(options, joint_update="second-order"))
        ref = _second_order_reference(robot, path, solver, options.steps, 10.0)
        np.testing.assert_allclose(got.q, ref, rtol=1e-12, atol=1e-12)
        euler = _numba(robot, path, solver, options)
        assert np.max(np.abs(euler.q - got.q)) > 1e-9  # the correction is applied


@pytest.mark.parametrize("solver", ["tdtzd-u", "edtzd-k"])
def test_displacement_feedforward_equals_its_formula(solver: str, planar5: Robot, panda_pose: Robot) -> None:
    for robot in (planar5, panda_pose):
        start = robot.fk(robot.q_reference)
        if robot.task == "pose":
            M = robot.placement(robot.q_reference)
            path = PosePath(Circle(M.translation, 0.1, 2.0), M.rotation, omega=(0.0, 0.0, 0.3))
        else:
            path = Circle(start, 0.1, 2.0)
        options = _options(duration=0.3, kappa=10.0, block=128, joint_update="second-order", feedforward="displacement")
        got = _numba(robot, path, solver, options)
        ref = _second_order_reference(robot, path, solver, options.steps, 10.0, displacement=True)
        np.testing.assert_allclose(got.q, ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(got.rdot_d, path.evaluate(got.t)[1])  # the record keeps ṙ_d
        assert got.settings["feedforward"] == "displacement"


def test_second_order_update_through_the_damped_fallback(planar3: Robot) -> None:
    opts = _options(duration=1.2, kappa=5.0, joint_update="second-order")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        res = _numba(planar3, _outward(planar3), "tdtzd-u", opts)
    assert res.status == "ok" and res.damped_steps > 0 and np.all(np.isfinite(res.qdot))
    assert res.settings["joint_update"] == "second-order" and res.settings["engine"] == "numba"
    with pytest.raises(ConfigError, match="joint_update must be one of euler, second-order, got 'rk2'"):
        RunOptions(engine="numba", joint_update="rk2")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="feedforward must be one of rate, displacement, got 'guess'"):
        RunOptions(engine="numba", feedforward="guess")  # type: ignore[arg-type]


# -- CompiledTick: the controller's handle ------------------------------------------------------------


@pytest.mark.parametrize(
    ("solver", "joint_update"), [("tdtzd-u", "euler"), ("edtzd-k", "euler"), ("edtzd-k", "second-order")]
)
def test_compiled_tick_driven_as_a_loop_is_the_numba_run(
    solver: str, joint_update: str, panda: Robot, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The loop a user writes around ``CompiledTick.step`` is the run's tick-by-tick loop, bit for bit.

    Both take Pinocchio's J and J̇. (The run's blocks in one call, with the kernel's own J and J̇, are
    held to that loop in tests/test_chain.py.)
    """
    path = Circle(panda.fk(panda.q_reference), 0.1, 2.0)
    options = _options(duration=0.25, kappa=10.0, block=1000, joint_update=joint_update)
    with tick_by_tick(monkeypatch):
        ref = _numba(panda, path, solver, options)
    N = options.steps
    settings = TickSettings(tau=TAU, steps=N, kappa=10.0, second_order=joint_update == "second-order")
    ct = CompiledTick(panda, make_solver(solver, tau=TAU), settings, block=N + 1)
    q = panda.q_reference.copy()
    ct.reset(q)
    R, V = path.evaluate(TAU * np.arange(N + 1))
    qs = []
    for k in range(N + 1):
        code = ct.step(q, R[k], V[k])
        qs.append(q)
        if code == L.LAST_STEP:
            break
        assert code == L.OK
        q = ct.next_q(q)
    np.testing.assert_array_equal(np.array(qs), ref.q)
    diag = ct.diagnostics()
    np.testing.assert_allclose(diag["right_inverse"], ref.residuals["right_inverse"], rtol=1e-12, atol=1e-15)
    assert ct.rows == 0


def test_compiled_tick_at_a_measured_configuration(panda: Robot, rng: np.random.Generator) -> None:
    """Noise and one tick of latency on q: the same numbers as the numpy step at the same measured q."""
    from zdpin.control import mvn_step

    path = Circle(panda.fk(panda.q_reference), 0.1, 2.0)
    N = 200
    R, V = path.evaluate(TAU * np.arange(N + 1))
    numpy_solver = make_solver("edtzd-k", tau=TAU)
    ct = CompiledTick(panda, make_solver("edtzd-k", tau=TAU), TickSettings(tau=TAU, steps=10**9, kappa=10.0), block=64)
    q_true = panda.q_reference.copy()
    ct.reset(q_true)
    numpy_solver.reset(panda.jacobian(q_true))
    previous = q_true.copy()
    for k in range(N):
        measured = previous + 1e-4 * rng.normal(size=panda.nq)  # one tick late, noisy
        assert ct.step(measured, R[k], V[k]) == L.OK
        st = mvn_step(panda, numpy_solver.estimate, measured, R[k], V[k], 10.0)
        numpy_solver.step(st.J, panda.jacobian_dot(measured, st.qdot))
        np.testing.assert_allclose(ct.qdot, st.qdot, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ct.row("X"), st.X, rtol=1e-12, atol=1e-12)
        previous = q_true
        q_true = panda.integrate(q_true, ct.qdot, TAU)
        if ct.rows == 64:
            ct.diagnostics()


def test_compiled_tick_refuses_a_full_block_and_a_wrong_task(panda: Robot, panda_pose: Robot) -> None:
    ct = CompiledTick(panda, make_solver("pinv", tau=TAU), TickSettings(tau=TAU, steps=100), block=2)
    q = panda.q_reference.copy()
    ct.reset(q)
    r = panda.fk(q)
    ct.step(q, r, np.zeros(3))
    ct.step(q, r, np.zeros(3))
    with pytest.raises(ConfigError, match=r"the block buffer is full \(2 rows\)"):
        ct.step(q, r, np.zeros(3))
    ct.new_block()
    assert ct.step(q, r, np.zeros(3)) == L.OK
    with pytest.raises(ConfigError, match=r"settings\.eps_given must be True for the pose task"):
        CompiledTick(panda_pose, make_solver("pinv", tau=TAU), TickSettings(tau=TAU, steps=10))


def _drive(robot: Robot, path, solver: str, settings: TickSettings, steps: int, integrate: bool | None):  # type: ignore[no-untyped-def]
    """The numba engine's block loop over :meth:`CompiledTick.run_ticks`: every row's q and every stop."""
    ct = CompiledTick(robot, make_solver(solver, tau=TAU), settings, block=128, integrate=integrate)
    q = robot.q_reference.copy()
    ct.reset(q)
    rows, stops = [], []
    for k0 in range(0, steps + 1, 128):
        n = min(128, steps + 1 - k0)
        t = TAU * np.arange(k0, k0 + n)
        R, V = path.evaluate(t)
        ct.fill_block(R, V)
        more, i = k0 + n <= steps, 0
        while i < n:
            q, i, code, _ = ct.run_ticks(q, i, n, t, more)
            if i == n:
                break
            stops.append((k0 + i, code, ct.reanchored))
            if code == L.LAST_STEP:
                break
            assert code == L.OK
            if i < n - 1 or more:
                q = ct.next_q(q)
            i += 1
        rows.append(ct.layout.view(ct.buf, "q", ct.rows).copy())
        ct.new_block()
    return np.concatenate(rows), stops, ct.integrates


def test_entry_point_skips_numbas_dispatch_only_for_c_contiguous_arguments() -> None:
    import numba

    from zdpin.kernels.engine import entry_point

    @numba.njit
    def weighted(a, b):  # type: ignore[no-untyped-def]
        return a.sum() + 2.0 * b.sum()

    a, b = np.arange(3.0), np.ones((2, 2))
    direct = entry_point(weighted, a, b)
    assert direct is not weighted and direct(a, b) == weighted(a, b) == 11.0
    assert entry_point(weighted, np.arange(6.0)[::2], b) is weighted  # a strided view: numba dispatches
    assert entry_point(weighted, a, np.ones((2, 2), order="F")) is weighted


@pytest.mark.parametrize("solver", ["tdtzd-u", "edtzd-k"])
def test_integrate_in_the_tick_is_pinocchios_bit_for_bit(
    solver: str, planar5: Robot, panda: Robot, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a 0.25 m circle on the Panda re-anchors: run_ticks stops after an integrated tick and undoes it.
    # Both tick by tick with Pinocchio's J and J̇, so that only the integrate differs (the kernel's own
    # J and J̇ of the integrating run's blocks are held to this loop in tests/test_chain.py)
    for robot, radius in ((planar5, 0.1), (panda, 0.25)):
        path = Circle(robot.fk(robot.q_reference), radius, 3.0)
        settings = TickSettings(tau=TAU, steps=1500, kappa=10.0, reanchor_every=50)
        with tick_by_tick(monkeypatch):
            a, stops_a, in_a = _drive(robot, path, solver, settings, 1500, integrate=False)
            b, stops_b, in_b = _drive(robot, path, solver, settings, 1500, integrate=None)
        assert (in_a, in_b) == (False, True) and len(a) == 1501
        np.testing.assert_array_equal(a, b)
        assert stops_a == stops_b and stops_a[-1][1] == L.LAST_STEP
        if robot is panda:
            assert any(reanchored for _, _, reanchored in stops_a[:-1])


def test_integrate_in_the_tick_needs_an_additive_chain(kinova: Robot) -> None:
    settings = TickSettings(tau=TAU, steps=10)
    assert not CompiledTick(kinova, make_solver("pinv", tau=TAU), settings).integrates  # continuous joints
    with pytest.raises(ConfigError, match="integrate=True needs a chain of revolute/prismatic joints"):
        CompiledTick(kinova, make_solver("pinv", tau=TAU), settings, integrate=True)
    with pytest.raises(ConfigError, match=r"settings\.integrate"):
        CompiledTick(kinova, make_solver("pinv", tau=TAU), dataclasses.replace(settings, integrate=True))


def _drift_reference(robot: Robot, path, solver_name: str, steps: int, every: int, limit: float):  # type: ignore[no-untyped-def]
    """The drift re-anchoring policy written out in numpy.

    After the update, at k % every == every − 1 or when ‖X_k‖_F² exceeds the bound of the last
    check, restart from J_k⁺ if σ_min(J_k)‖X_{k+1}‖_F/√m > limit.
    """
    from zdpin.control import mvn_step

    solver = make_solver(solver_name, tau=TAU)
    q = robot.q_reference.copy()
    J0 = robot.jacobian(q)
    solver.reset(J0)
    m = robot.m
    bound = limit**2 * m / np.linalg.svd(J0, compute_uv=False)[-1] ** 2
    R, V = path.evaluate(TAU * np.arange(steps))
    qdots, anchors = [], []
    for k in range(steps):
        st = mvn_step(robot, solver.estimate, q, R[k], V[k], 10.0)
        xx = float(np.vdot(st.X, st.X))
        solver.step(st.J, robot.jacobian_dot(q, st.qdot) if solver.needs_jdot else None)
        if xx > bound or k % every == every - 1:
            sig = np.linalg.svd(st.J, compute_uv=False)[-1]
            bound = limit**2 * m / sig**2
            if np.sqrt(sig**2 * float(np.vdot(solver.X, solver.X)) / m) > limit:
                solver.reset(st.J)
                anchors.append(k)
        qdots.append(st.qdot)
        q = robot.integrate(q, st.qdot, TAU)
    return np.array(qdots), anchors


@pytest.mark.parametrize("solver", ["tdtzd-u", "edtzd-k"])
def test_compiled_tick_reanchors_as_the_policy_says(solver: str, panda: Robot) -> None:
    path = Circle(panda.fk(panda.q_reference), 0.25, 3.0)  # a large circle: the estimate drifts off J⁺
    steps = 2400
    ref_qdot, ref_anchors = _drift_reference(panda, path, solver, steps, 50, 1.3)
    assert len(ref_anchors) >= 1
    settings = TickSettings(tau=TAU, steps=10**9, kappa=10.0, reanchor_every=50, reanchor_limit=1.3)
    ct = CompiledTick(panda, make_solver(solver, tau=TAU), settings, block=steps)
    q = panda.q_reference.copy()
    ct.reset(q)
    R, V = path.evaluate(TAU * np.arange(steps))
    anchors = []
    for k in range(steps):
        assert ct.step(q, R[k], V[k]) == L.OK
        np.testing.assert_allclose(ct.qdot, ref_qdot[k], rtol=1e-12, atol=1e-12)
        if ct.reanchored:
            anchors.append(k)
        q = panda.integrate(q, ct.qdot, TAU)
    assert anchors == ref_anchors


def test_compiled_tick_checks_the_residual_every_few_ticks(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    opts = RunOptions(duration=2.0, block=64, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        with pytest.raises(DivergenceError, match="lost the pseudoinverse") as info:
            _numba(planar5, path, "edtzd-u", opts, h=2.5)  # the run checks every step (per block)
        solver = make_solver("edtzd-u", tau=TAU, h=2.5)
    lost_at = info.value.step
    ct = CompiledTick(planar5, solver, TickSettings(tau=TAU, steps=10**9, residual_every=10), block=4000)
    q = planar5.q_reference.copy()
    ct.reset(q)
    R, V = path.evaluate(TAU * np.arange(2000))
    for k in range(2000):
        code = ct.step(q, R[k], V[k])
        if code == L.LOST:
            break
        q = ct.next_q(q)
    assert code == L.LOST and k == 10 * -(-lost_at // 10) and ct.residual > 0.5  # the next multiple of 10


def test_compiled_tick_equals_the_controller() -> None:
    from zdpin.control import controller
    from zdpin.robot import load_robot

    panda = load_robot("panda")
    path = Circle(panda.fk(panda.q_reference), 0.25, 3.0)
    steps = 2400
    R, V = path.evaluate(TAU * np.arange(steps))
    ctrl = controller.Controller(panda, make_solver("tdtzd-u", tau=TAU), controller.ControlSettings(kappa=10.0))
    settings = TickSettings(
        tau=TAU, steps=10**9, kappa=10.0, residual_every=controller.RESIDUAL_EVERY, reanchor_every=50
    )
    ct = CompiledTick(panda, make_solver("tdtzd-u", tau=TAU), settings, block=steps)
    q = panda.q_reference.copy()
    ctrl.reset(q)
    ct.reset(q)
    for k in range(steps):
        cmd = ctrl.step(q, R[k], V[k], k * TAU)
        assert ct.step(q, R[k], V[k]) == L.OK
        np.testing.assert_allclose(ct.qdot, cmd.qdot, rtol=1e-12, atol=1e-12)
        assert ct.reanchored == any(e.kind == "reanchor" for e in cmd.events)
        q = panda.integrate(q, cmd.qdot, TAU)


# -- the same decisions ----------------------------------------------------------------------------------


def _outward(planar3: Robot) -> Line:
    start = planar3.fk(planar3.q_reference)
    return Line(start, 2.0 * start / np.linalg.norm(start), 2.0)


@pytest.mark.parametrize(
    ("policy", "solver"),
    # not pinv under "continue": it commands up to 1.6e3 rad/s through the singularity, where the
    # trajectory depends on every rounding (the two engines part within 5 steps of σ_min < 0.05)
    [("damp", "tdtzd-u"), ("damp", "pinv"), ("damp", "edtzd-k"), ("continue", "tdtzd-u"), ("continue", "edtzd-k")],
)
def test_same_singularity_handling(policy: str, solver: str, planar3: Robot) -> None:
    # 1.2 s: the arm reaches the outstretched singularity at ~0.55 s and is held there (σ_min down to
    # 4e-11) by a target out of reach; from ~1.3 s that state amplifies rounding ~1e8 per 100 steps,
    # so any two engines (or two BLAS builds) part there, and only the decisions can be compared
    a, b = _both(planar3, _outward(planar3), solver, duration=1.2, kappa=5.0, on_singular=policy)
    assert a.event_count("singular-enter") >= 1
    if policy == "damp":
        assert a.damped_steps > 0 and np.min(a.sigma_min) < 1e-6
    # steps at σ_min ~ 1e-11 (damped: ‖(JJᵀ + λ²I)⁻¹‖ = 1/λ² = 400) amplify rounding: 1e-9 there
    _same_run(a, b, tol=1e-12 if policy == "continue" else 1e-9)
    a, b = _both(planar3, _outward(planar3), solver, duration=2.0, kappa=5.0, on_singular=policy)
    n = min(a.steps_done, b.steps_done)
    assert [e for e in _events(a) if e[0] < n] == [e for e in _events(b) if e[0] < n]
    np.testing.assert_array_equal(a.damped[:n], b.damped[:n])


# the singular stop and the divergences: tests/test_engines.py (the same step, message and partial result)


# -- imports --------------------------------------------------------------------------------------------


def test_ready_tells_an_empty_cache_from_a_filled_one(tmp_path, planar3: Robot) -> None:  # type: ignore[no-untyped-def]
    from zdpin.kernels.warmup import fill

    fill()  # every entry point, compiled or loaded here
    code = "import zdpin.kernels as k; print(k.ready())"
    for env, expected in (({}, "True"), ({"NUMBA_CACHE_DIR": str(tmp_path)}, "False")):
        proc = subprocess.run(
            [sys.executable, "-c", code],
            env=_child_env(**env),
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.stdout.strip() == expected, proc.stderr


def test_ready_needs_machine_code_for_this_cpu(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from zdpin.kernels import warmup

    warmup.fill()
    assert warmup.cached() and warmup.missing() == []
    # a cache filled on another CPU (a wheel built elsewhere, a venv shared over NFS) would compile on
    # first use: it is not ready
    codegen = warmup.entry_points()["tick"].targetctx.codegen()
    other = (*codegen.magic_tuple()[:1], "some-other-cpu", "")
    monkeypatch.setattr(codegen, "magic_tuple", lambda: other)
    assert not warmup.cached() and warmup.missing(["tick", "advance"]) == ["tick", "advance"]


def test_a_compilation_shows_its_bar_from_the_start_and_a_cache_load_shows_none(monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    from zdpin.kernels import warmup

    compiled: list[str] = []
    shown_before: list[bool] = []  # whether the bar was on the screen when each kernel began

    class Dispatcher:
        def __init__(self, name: str) -> None:
            self.name = name

        def compile(self, argtypes: tuple[object, ...]) -> None:
            shown_before.append(warmup.COMPILING in capsys.readouterr().err)
            compiled.append(self.name)

    monkeypatch.setattr(warmup, "entry_points", lambda: {n: Dispatcher(n) for n in ("tick", "advance")})
    monkeypatch.setattr(warmup, "signatures", lambda: {"tick": (), "advance": ()})
    lacking: list[str] = ["advance"]
    monkeypatch.setattr(warmup, "missing", lambda names=None: [n for n in (names or ()) if n in lacking])
    warmup.compile_entry_points(progress=True)
    assert compiled == ["tick", "advance"] and shown_before[0]
    for progress, lacks in ((False, ["advance"]), (True, [])):  # switched off; all in the cache
        lacking[:] = lacks
        compiled.clear()
        capsys.readouterr()
        warmup.compile_entry_points(["advance"], progress=progress)
        assert compiled == ["advance"] and capsys.readouterr().err == ""


def test_the_wheel_ships_the_kernels_compiled_and_an_install_of_it_compiles_nothing(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``pip install .`` builds the wheel with ``hatch_build.py``: numba's cache files go in it.

    The wheel is unpacked elsewhere (new paths and modification times, as pip's install gives them)
    and a child with numba's default cache locations runs :func:`fill` there: every entry point
    must come from the shipped cache, none compiled. The wheel built with the hook off has none.
    """
    wheel_builder = pytest.importorskip("hatchling.builders.wheel")
    import zipfile

    root = Path(__file__).resolve().parents[1]
    if not (root / "hatch_build.py").exists():
        pytest.skip("not a source tree")
    names, site = {}, tmp_path / "site"
    for prebuild in ("1", "0"):
        monkeypatch.setenv("ZDPIN_PREBUILD_KERNELS", prebuild)
        wheel = next(iter(wheel_builder.WheelBuilder(str(root)).build(directory=str(tmp_path / prebuild))))
        with zipfile.ZipFile(wheel) as archive:
            names[prebuild] = [n for n in archive.namelist() if n.endswith((".nbi", ".nbc"))]
            if prebuild == "1":
                archive.extractall(site)
    assert names["0"] == []
    shipped = {Path(n).name.split("-")[0] for n in names["1"] if n.startswith("zdpin/kernels/__pycache__/")}
    assert {"tick.tick", "tick.tick_at", "tick.correct", "tick.advance", "diagnostics.block_diagnostics"} <= shipped
    assert "chain.run_block" in shipped
    code = (
        "import zdpin, zdpin.kernels as k\n"
        "from zdpin.kernels import warmup\n"
        "print(zdpin.__file__, k.ready())\n"
        "warmup.fill()\n"
        "print(sum(sum(f.stats.cache_misses.values()) for f in warmup.entry_points().values()))\n"
    )
    env = {key: value for key, value in os.environ.items() if key != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(site)
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    where, ready, compiled = proc.stdout.split()
    assert Path(where).is_relative_to(site) and ready == "True"
    assert compiled == "0", "an entry point was compiled instead of loaded from the wheel's cache"
    # a package folder the user cannot write (numba refuses it and caches in the user's folder, here
    # XDG_CACHE_HOME): the shipped files are copied there, and still nothing compiles
    refuse = (
        "import numba.core.caching as c\n"
        "def refuse(self):\n"
        "    raise OSError('read-only')\n"
        "c.InTreeCacheLocator.ensure_cache_path = refuse\n"
    )
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")
    proc = subprocess.run(
        [sys.executable, "-c", refuse + code], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[1:] == ["True", "0"], proc.stdout
    copied = {f.name for f in (tmp_path / "user-cache" / "numba").rglob("*.nb[ic]")}
    assert {Path(n).name for n in names["1"]} <= copied


def test_the_kernels_compile_with_numpy_and_numba_alone() -> None:
    """The build hook's environment has numba and numpy only (pyproject.toml).

    So the entry points, and everything they import, must not need Pinocchio, Rerun or any other
    dependency (a kernel module that imported Pinocchio left the wheel without its kernels).
    """
    code = (
        "import sys\n"
        "for name in ('pinocchio', 'rerun', 'scipy', 'trimesh', 'yourdfpy', 'example_robot_data'):\n"
        "    sys.modules[name] = None  # importing it raises ImportError\n"
        "from zdpin.kernels.warmup import entry_points, signatures\n"
        "assert set(entry_points()) == set(signatures())\n"
        "print(sorted(entry_points()))\n"
    )
    proc = _python(code)
    assert "run_block" in proc.stdout


def test_numbas_blas_check_does_not_import_scipy_linalg_and_blas_still_works() -> None:
    """Loading the kernels leaves ``scipy.linalg`` unimported (0.16-0.19 s); numba still finds a BLAS.

    A new process: numba as the kernels import it, a function compiled (numba's CPU target starts),
    then ``np.dot`` in numba code and ``scipy.linalg`` imported as usual, with one ``cython_blas``.
    """
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from zdpin.kernels._jit import _numba\n"
        "numba = _numba()\n"
        "assert numba.njit(lambda x: x + 1)(1) == 2\n"
        "import numba.np.arraymath\n"
        "blas = 'scipy.linalg.cython_blas'\n"
        "print(numba.np.arraymath._HAVE_BLAS, 'scipy.linalg' in sys.modules, blas in sys.modules)\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "a = np.arange(9.0).reshape(3, 3)\n"
        "assert np.array_equal(dot(a, a), a @ a)\n"
        "import scipy.linalg\n"
        "import scipy.linalg.cython_blas as cb\n"
        "print(scipy.linalg.cython_blas is cb is sys.modules[blas], 'dgemm' in cb.__pyx_capi__)\n"
    )
    proc = _python(code)
    assert proc.stdout.split() == ["True", "False", "False", "True", "True"], proc.stdout


def test_a_controllers_first_reset_loads_what_its_ticks_call() -> None:
    """So that its first tick is on time: the kernels of a tick, and numpy.ma (numba's typeof looks at it)."""
    code = (
        "import sys\n"
        "from zdpin import Controller, load_robot\n"
        "from zdpin.kernels.tick import advance, correct, tick_at\n"
        "robot = load_robot('planar3')\n"
        "ctrl = Controller(robot, 'edtzd-k', tau=1e-3, kappa=1.0, engine='numba', joint_update='second-order')\n"
        "before = [len(k.overloads) for k in (tick_at, correct, advance)] + ['numpy.ma' in sys.modules]\n"
        "ctrl.reset(robot.q_reference)\n"
        "after = [len(k.overloads) for k in (tick_at, correct, advance)] + ['numpy.ma' in sys.modules]\n"
        "print(*before, *after)\n"
    )
    assert _python(code).stdout.split() == ["0", "0", "0", "False", "1", "1", "1", "True"]  # edtzd-k: J̇, 2nd order


def test_the_build_hook_never_fails_the_build(tmp_path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("hatchling")
    root = Path(__file__).resolve().parents[1]
    if not (root / "hatch_build.py").exists():
        pytest.skip("not a source tree")
    import importlib.util

    spec = importlib.util.spec_from_file_location("hatch_build", root / "hatch_build.py")
    assert spec is not None and spec.loader is not None
    hatch_build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hatch_build)
    said: list[str] = []
    broken = tmp_path / "tree" / "zdpin" / "kernels"  # a source tree whose kernels fail to compile
    broken.mkdir(parents=True)
    (broken.parent / "__init__.py").write_text("", encoding="utf-8")
    (broken / "__init__.py").write_text("", encoding="utf-8")
    (broken / "warmup.py").write_text("raise RuntimeError('broken kernels')\n", encoding="utf-8")
    files = hatch_build.compile_kernels(broken.parents[1], tmp_path / "cache", said.append)
    assert files == []  # the wheel is built without the cache, the build goes on
    assert len(said) == 1 and "not compiled into the wheel" in said[0], said
    assert "RuntimeError: broken kernels" in said[0]  # the tree it was given, not an installed zdpin


def _python(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` run by a new Python with this zdpin; asserts that it succeeded (its stderr shown if not)."""
    proc = subprocess.run([sys.executable, "-c", code], env=_child_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc


def _child_env(**extra: str) -> dict[str, str]:
    """The environment of a child that imports the zdpin this process imported."""
    here = str(Path(diagnostics.__file__).resolve().parents[1])
    path = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, **extra}


@pytest.mark.skipif(os.name != "posix", reason="the background compilation needs POSIX file locks")
def test_background_fill_is_one_at_a_time_and_can_be_switched_off(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from zdpin.kernels import warmup

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # a lock of this test's own (the key names the cache)
    monkeypatch.setenv(warmup.BACKGROUND_VARIABLE, "0")
    assert warmup.fill_in_background() is None
    monkeypatch.delenv(warmup.BACKGROUND_VARIABLE)
    held = warmup.try_lock()
    assert held is not None
    try:
        assert warmup.filling() and warmup.fill_in_background() is None
        # the child itself: with the lock taken it exits at once, having compiled nothing (this process
        # may have touched the cache folder itself: numba rereads NUMBA_CACHE_DIR at every compile)
        before = sorted(tmp_path.rglob("*"))
        proc = subprocess.run(
            [sys.executable, "-m", "zdpin.kernels", "--background"],
            env=_child_env(NUMBA_CACHE_DIR=str(tmp_path)),
            cwd=Path(warmup.__file__).resolve().parents[2],  # `-m` imports the zdpin of its working folder
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0 and proc.stdout == "", proc.stderr
        assert sorted(tmp_path.rglob("*")) == before, "the background child wrote into the cache"
    finally:
        held.close()
    assert not warmup.filling()
    warmup.lock_path().write_text("failed: OSError: no space left\n", encoding="utf-8")
    assert warmup.last_failure() == "failed: OSError: no space left"
    assert warmup.fill_in_background() is None  # a failed compilation is not started again
    warmup.clear_failure()
    assert warmup.last_failure() is None
    warmup.lock_path().unlink()


def test_the_background_fill_waits_for_its_parent_to_close_the_pipe() -> None:
    from zdpin.kernels import warmup

    read, write = os.pipe()
    os.write(write, b"ignored")
    os.close(write)  # what the parent's exit does to the child's stdin
    with os.fdopen(read, "rb") as stream:
        warmup.wait_for_eof(stream, timeout=600.0)  # returns at the end of the stream, not at the timeout
        assert stream.read() == b""


@pytest.mark.skipif(os.name != "posix", reason="the background compilation needs POSIX file locks")
def test_the_background_child_imports_this_zdpin_whatever_the_working_folder(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The background child starts in the folder that holds this zdpin.

    `python -m` imports from its working folder first: a zdpin source tree there (a clone beside an
    installed copy) must not be what the child compiles, nor hold a lock of its own.
    """
    from zdpin.kernels import warmup

    started: list[dict[str, object]] = []

    class _Child:
        def __init__(self, args: list[str], **kwargs: object) -> None:
            started.append({"args": args, **kwargs})

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(warmup.BACKGROUND_VARIABLE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(warmup.subprocess, "Popen", _Child)
    monkeypatch.setattr(warmup, "_STARTED", [])
    assert warmup.fill_in_background() is not None
    (call,) = started
    package_parent = Path(warmup.__file__).resolve().parents[2]
    assert call["cwd"] == str(package_parent) and (package_parent / "zdpin" / "kernels" / "warmup.py").exists()
