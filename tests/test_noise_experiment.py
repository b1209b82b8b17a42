"""Noise in the loop: measurement noise, the recorded noise series, the CLI flags, ``zdpin noise``."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_cli import blueprint_views
from test_recording import Rrd

from zdpin.cli import main
from zdpin.control import Controller, MeasurementNoise, RunOptions, RunResult, run
from zdpin.errors import ConfigError, UnknownNameError
from zdpin.experiments import activations as act
from zdpin.experiments import noise as experiment
from zdpin.io import export_timeseries
from zdpin.paths import Circle
from zdpin.recording import Recorder
from zdpin.recording._recorder import FLOAT32_RERUN, rerun_version
from zdpin.robot import Robot


def _circle(robot: Robot) -> Circle:
    return Circle(robot.fk(np.asarray(robot.q_reference)), 0.1, 2.0)


def _run(robot: Robot, duration: float = 0.3, sinks: list | None = None, measured: MeasurementNoise | None = None,
         **kw: object) -> RunResult:  # fmt: skip
    opts = RunOptions(tau=1e-3, duration=duration, kappa=10.0, progress=False, measurement_noise=measured)
    return run(robot, _circle(robot), "tdtzd-u", options=opts, sinks=sinks or [], h=0.3, **kw)


# -- measurement noise ---------------------------------------------------------------------------------


def test_seeded_measurement_noise_is_reproducible_run_to_run(planar3: Robot) -> None:
    noise = MeasurementNoise(q="uniform:1e-3,1", J="uniform:1e-2,2")
    a, b = _run(planar3, measured=noise), _run(planar3, measured=noise)
    assert a.status == b.status == "ok"
    for name in ("q", "qdot", "eps", "q_noise", "J_noise"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    other = _run(planar3, measured=MeasurementNoise(q="uniform:1e-3,7", J="uniform:1e-2,2"))
    assert not np.array_equal(other.q_noise, a.q_noise)
    assert not np.array_equal(other.q, a.q)


def test_joint_reading_noise_is_drawn_and_the_error_is_the_true_one(planar3: Robot) -> None:
    res = _run(planar3, measured=MeasurementNoise(q="uniform:1e-3,1"))
    assert res.q_noise.shape == (res.t.size, planar3.nv)
    assert np.all(np.abs(res.q_noise) <= 1e-3) and np.std(res.q_noise) > 3e-4  # uniform in ±1e-3: std 5.8e-4
    assert np.all(np.isnan(res.J_noise)) and np.all(np.isnan(res.noise))  # not applied: NaN
    # f and eps are those of the arm's true q, not of the reading the controller was given
    f_true = np.array([planar3.fk(q) for q in res.q])
    np.testing.assert_allclose(res.f, f_true, atol=1e-15)
    np.testing.assert_allclose(res.error_norm, np.linalg.norm(res.r_d - f_true, axis=1), atol=1e-15)
    clean = _run(planar3)
    assert res.max_error > 3 * clean.max_error  # the noisy readings cost accuracy


def test_the_solver_sees_the_noisy_jacobian(planar3: Robot) -> None:
    """Under a constant ΔJ = c·1 the estimate converges to a right inverse of J + ΔJ, not of J."""
    ctrl = Controller(planar3, "edtzd-u", tau=1e-3, kappa=0.0, h=0.5, jacobian_noise="constant:0.05")
    q = np.asarray(planar3.q_reference, dtype=float)
    ctrl.reset(q)
    f0 = planar3.fk(q)
    for k in range(200):
        cmd = ctrl.step(q, f0, np.zeros(2), k * 1e-3)
    np.testing.assert_array_equal(cmd.J_noise, [0.05, 0.05])
    J_seen = cmd.J + 0.05
    X = ctrl.solver.X
    assert np.abs(J_seen @ X - np.eye(2)).max() < 1e-6
    assert np.abs(cmd.J @ X - np.eye(2)).max() > 1e-2


def test_measurement_noise_refuses_bad_specs() -> None:
    with pytest.raises(UnknownNameError, match="unknown noise kind 'gauss'"):
        MeasurementNoise(q="gauss:1")
    with pytest.raises(ConfigError, match="measurement_noise must be a MeasurementNoise"):
        RunOptions(measurement_noise="uniform:1e-3")  # type: ignore[arg-type]


def test_the_compiled_engine_refuses_measurement_noise(planar3: Robot) -> None:
    pytest.importorskip("numba")
    noise = MeasurementNoise(q="uniform:1e-4")
    opts = RunOptions(duration=0.1, progress=False, measurement_noise=noise, engine="numba")
    with pytest.raises(ConfigError, match="engine 'numba' cannot run measurement noise on q"):
        run(planar3, _circle(planar3), "tdtzd-u", options=opts)


# -- the dynamics noise series -------------------------------------------------------------------------


def test_dynamics_noise_series_is_what_the_solver_applied(planar3: Robot) -> None:
    opts = RunOptions(duration=0.2, progress=False)
    res = run(planar3, _circle(planar3), "edtzd-u", options=opts, noise="linear:1,2")
    assert res.settings["noise"] == "linear:1,2"
    np.testing.assert_allclose(res.noise[:-1], np.column_stack([1 + 2 * res.t[:-1]] * 2), rtol=1e-12)
    clean = _run(planar3)
    assert clean.settings["noise"] is None and np.all(np.isnan(clean.noise))


def test_noise_series_reach_the_recording_and_the_export(planar3: Robot, tmp_path: Path) -> None:
    path = tmp_path / "noisy.rrd"
    noisy = MeasurementNoise(q="uniform:1e-4,3", J="harmonic:1e-3,5")
    res = _run(planar3, sinks=[Recorder.to_file(path, prefix="runs/noisy")], measured=noisy, noise="uniform:0.5,4")
    rrd = Rrd(path)
    for name in ("noise", "q_noise", "J_noise"):
        values = rrd.values(f"runs/noisy/signals/{name}", "Scalars:scalars")
        np.testing.assert_array_equal(values.reshape(getattr(res, name).shape), getattr(res, name), err_msg=name)
    np.testing.assert_array_equal(rrd.steps("runs/noisy/signals/noise"), np.arange(res.t.size))
    # a run without noise records none of them
    clean_path = tmp_path / "clean.rrd"
    _run(planar3, sinks=[Recorder.to_file(clean_path, prefix="runs/clean")])
    assert not any("signals/noise" in e or "_noise" in e for e in Rrd(clean_path).temporal)
    cols = np.load(export_timeseries(res, tmp_path / "x.npz"))
    assert "q_noise" not in cols  # per joint, named like qdot
    for i, name in enumerate(planar3.joint_names):
        np.testing.assert_array_equal(cols[f"q_noise_{name}"], res.q_noise[:, i])
    np.testing.assert_array_equal(cols["noise"], res.noise)


# -- the CLI flags -------------------------------------------------------------------------------------


def test_cli_zd_options_reach_the_solver(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    argv = ["run", "--robot", "planar3", "--solver", "tdtzd-u", "--h", "0.1", "--duration", "0.3", "--no-progress"]
    flags = ["--activation", "sigmoid:2", "--integral", "0.2", "--noise", "constant:0.5", "--q-noise", "uniform:1e-5,2",
             "--jacobian-noise", "harmonic:1e-3,2"]  # fmt: skip
    assert main([*argv, *flags, "--json", str(out)]) == 0
    settings = json.loads(out.read_text())["settings"]
    assert settings["noise"] == "constant:0.5" and settings["integral"] == 0.2
    assert settings["activation"].startswith("sigmoid") and settings["q_noise"] == "uniform:1e-05,2"
    assert settings["J_noise"] == "harmonic:0.001,2,0"


def test_cli_zd_option_on_a_solver_without_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--solver", "pinv", "--noise", "constant:0.5", "--duration", "0.1"]) == 2
    assert "--noise does not apply to solver pinv" in capsys.readouterr().err
    assert main(["run", "--solver", "ctzd", "--integral", "0.1", "--duration", "0.1"]) == 2
    assert "--integral does not apply to solver ctzd" in capsys.readouterr().err
    ctzd = ["run", "--robot", "planar3", "--solver", "ctzd", "--activation", "sigmoid:2", "--duration", "0.1"]
    assert main([*ctzd, "--no-progress"]) == 0  # ctzd takes an activation (its constructor's keyword)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["compare", "--robot", "planar3", "--solvers", "edtzd-u,pinv", "--noise", "constant:0.5",
                     "--duration", "0.1", "--no-progress"])  # fmt: skip
    assert code == 0
    assert "--noise applies to edtzd-u only: pinv run without it" in capsys.readouterr().err


# -- the experiment ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def s2_runs() -> list[experiment.NoiseRun]:
    kinds = ["none", "constant", "linear", "uniform"]
    return experiment.run_noise_experiment(["S2"], kinds, quick=True, progress=False)


def test_constant_noise_plain_c_over_gamma_enhanced_rejected(s2_runs: list[experiment.NoiseRun]) -> None:
    plain, enhanced = (r for r in s2_runs if r.noise == "constant")
    predicted = plain.predicted()
    assert predicted is not None and predicted == pytest.approx(2 * 0.5 / 100.0)  # m c / γ, γ = 1/0.01
    assert plain.final_residual() == pytest.approx(predicted, rel=0.02)
    assert enhanced.final_residual() < plain.final_residual() / 1000


def test_linear_noise_plain_grows_enhanced_near_b_over_lambda(s2_runs: list[experiment.NoiseRun]) -> None:
    plain, enhanced = (r for r in s2_runs if r.noise == "linear")
    r = plain.residual()
    assert r[-1] > 1.8 * r[r.size // 2]  # grows as b t / γ
    lam = 0.5 / 1e-4  # h2 / τ²
    assert enhanced.final_residual() == pytest.approx(2 * 0.2 / lam, rel=0.05)


def test_bounded_noise_stays_bounded(s2_runs: list[experiment.NoiseRun]) -> None:
    for r in (r for r in s2_runs if r.noise == "uniform"):
        assert r.result.status == "ok"
        assert r.steady_residual() < 2 * 0.5 / 100.0 * 2  # below twice m·bound/γ


def test_cli_noise_quick_writes_figures_table_and_one_recording(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["noise", "--quick", "--cases", "S2", "--noises", "none,constant", "--out", str(out), "--no-progress"]
    precision, value_type = ("float32", "float") if rerun_version() >= FLOAT32_RERUN else ("float64", "double")
    assert main([*argv, "--record-precision", precision]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"residual_S2.png", "tracking_S2.png", "table.md", "table.json", "noise.rrd"} <= names
    rows = json.loads((out / "table.json").read_text())
    assert [(r["noise"], r["enhanced"]) for r in rows] == [("none", False), ("none", True), ("constant", False),
                                                           ("constant", True)]  # fmt: skip
    rrd = Rrd(out / "noise.rrd")
    prefixes = {e.split("/signals")[0] for e in rrd.temporal if "/signals/" in e}
    assert prefixes == {"/runs/S2/S2-constant-plain", "/runs/S2/S2-constant-enhanced"}  # runs with noise
    assert {"/runs/S2/S2-none-plain/series", "/runs/S2/S2-none-enhanced/series"} <= set(rrd.temporal)
    series = rrd.temporal["/runs/S2/S2-none-plain/series"].schema
    assert {str(f.type.value_type) for f in series if f.name.startswith("zdpin.Series:")} == {value_type}
    first, last = blueprint_views(out / "noise.rrd")  # the first run's layout, then every run's
    assert first == {"robot · S2-none-plain"} and len(last) == 4


def test_cli_noise_refuses_unknown_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["noise", "--cases", "S9", "--out", str(tmp_path)]) == 2
    assert "unknown S9; choose from S1, S2, panda" in capsys.readouterr().err


# -- activations from a large initial error ------------------------------------------------------------


def test_sign_bi_power_settles_in_a_bounded_time_as_the_error_grows() -> None:
    runs = act.settling_times([1.0, 10.0, 100.0], duration=0.6)
    assert [r.status for r in runs] == ["converged"] * 3
    times = [r.time_to_tol for r in runs]
    assert times[0] < times[1] < times[2] < 4.84 / 10.0  # fixed time: below the bound 4.84/γ


def test_activations_converge_at_their_own_pace() -> None:
    runs = act.activation_convergence(["linear", "sign-bi-power:0.5", "power:3"], e0=10.0, duration=2.0)
    by = {r.activation: r for r in runs}
    assert by["linear"].status == by["sign-bi-power:0.5"].status == "converged"
    assert by["sign-bi-power:0.5"].time_to_tol < by["linear"].time_to_tol / 3
    assert by["power:3"].status == "not reached" and "phi'(0) = 0" in by["power:3"].warning
