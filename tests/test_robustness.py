"""Bad input, singularities and divergence: clear errors, graceful runs, nothing lost."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_recording import Rrd

from zdpin.cli import main
from zdpin.control import Run, RunInfo, RunOptions, RunResult, Sink, StepBlock, run
from zdpin.errors import (
    ConfigError,
    DivergenceError,
    RobotFileError,
    SingularityError,
    StateError,
    ZdpinError,
    ZdpinWarning,
)
from zdpin.io import write_json
from zdpin.paths import CallablePath, Circle, Line
from zdpin.planar import planar_urdf
from zdpin.robot import Robot, load_robot
from zdpin.solvers import make_solver

# -- URDF ---------------------------------------------------------------------------------------------


def _write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_joint_whose_child_link_is_missing(tmp_path: Path) -> None:
    text = planar_urdf([1.0, 1.0]).replace('<child link="link2"/>', '<child link="link_nowhere"/>')
    with pytest.raises(RobotFileError, match=r"cannot build a model from URDF .*link_nowhere|child"):
        load_robot(_write(tmp_path, text))


def test_missing_mesh_warns_and_the_run_still_works(tmp_path: Path) -> None:
    text = planar_urdf([1.0, 1.0]).replace(
        '<sphere radius="0.06"/>', '<mesh filename="package://nowhere/meshes/tip.stl"/>'
    )
    with pytest.warns(ZdpinWarning, match=r"1 mesh file\(s\) not found \(package://nowhere/meshes/tip.stl\)"):
        robot = load_robot(_write(tmp_path, text), task="planar", q_reference=[0.3, 0.6])
    res = run(robot, Circle(robot.fk(robot.q_reference), 0.1, 1.0), "pinv", options=RunOptions(duration=0.2))
    assert res.status == "ok"


def test_task_rows_that_no_joint_moves(tmp_path: Path) -> None:
    # a planar arm asked for its z coordinate only has a zero Jacobian: caught before any run
    text = planar_urdf([1.0, 1.0]).replace('xyz="0.0 0.0 1.0"', 'xyz="1.0 0.0 0.0"')  # axes along x
    robot_path = _write(tmp_path, text)
    with pytest.raises(ZdpinError, match="does not depend on any joint"):
        load_robot(robot_path, task="planar", q_reference=[0.0, 0.0])


# -- parameters -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tau": 0.0}, "tau must be a finite number > 0 [s], got 0.0"),
        ({"tau": -1e-3}, "tau must be a finite number > 0 [s], got -0.001"),
        ({"duration": 0.0}, "duration must be a finite number > 0, got 0.0"),
        ({"duration": -2.0}, "duration must be a finite number > 0, got -2.0"),
        ({"kappa": -1.0}, "kappa must be a finite number >= 0, got -1.0"),
        ({"tau": math.nan}, "tau must be a finite number > 0 [s], got nan"),
        ({"kappa": math.inf}, "kappa must be a finite number >= 0, got inf"),
    ],
)
def test_bad_run_options(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        RunOptions(**kwargs)


@pytest.mark.parametrize("h", [0.0, -0.5, math.nan])
def test_bad_step_size(h: float) -> None:
    with pytest.raises(ConfigError, match="h"):
        make_solver("edtzd-u", tau=1e-3, h=h)


def test_unstable_step_size_warns() -> None:
    with pytest.warns(ZdpinWarning, match="unstable|stable range"):
        make_solver("edtzd-u", tau=1e-3, h=2.5)


def test_duration_not_a_multiple_of_tau_says_what_is_done(planar3: Robot) -> None:
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    with pytest.warns(ZdpinWarning, match=r"running N = 100 steps to T = 0.1 s"):
        res = run(planar3, path, "pinv", options=RunOptions(tau=1e-3, duration=0.1004))
    assert res.steps == 100


@pytest.mark.parametrize(
    ("q0", "message"), [([0.1, 0.2], "q0 must have 3 values, got 2"), ([0.1, math.nan, 0.2], "q0 must be finite")]
)
def test_bad_q0(planar3: Robot, q0: list[float], message: str) -> None:
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    with pytest.raises(ConfigError, match=message):
        run(planar3, path, "pinv", q0=q0, options=RunOptions(duration=0.1))


def test_q0_outside_the_limits_warns(panda: Robot) -> None:
    q0 = panda.q_reference.copy()
    q0[3] = 0.5  # the Panda's joint 4 lives in [-3.07, -0.07]
    path = Circle(panda.fk(q0), 0.05, 1.0)
    with pytest.warns(ZdpinWarning, match=r"q0 lies outside the joint limits at coordinates \[3\]"):
        run(panda, path, "pinv", q0=q0, options=RunOptions(duration=0.05, kappa=5.0))


def test_path_callable_with_bad_output(planar3: Robot) -> None:
    with pytest.raises(ConfigError, match="expected 2"):
        CallablePath(lambda t: ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), dim=2)
    late_nan = CallablePath(lambda t: ([1.0, 2.0] if t < 0.05 else [math.nan, 2.0], [0.0, 0.0]))
    with pytest.raises(ConfigError, match=r"non-finite value at t=0\.05"):
        run(planar3, late_nan, "pinv", options=RunOptions(duration=0.1, block=20))


# -- reachability and singularities -------------------------------------------------------------------


def _outward(planar3: Robot) -> Line:
    start = planar3.fk(planar3.q_reference)
    # 2 m further from the base: beyond the 3 m reach, through the outstretched singularity
    return Line(start, 2.0 * start / np.linalg.norm(start), 2.0)


def test_unreachable_path_default_never_returns_nan(planar3: Robot) -> None:
    with pytest.warns(ZdpinWarning, match="near singularity"):
        res = run(planar3, _outward(planar3), "tdtzd-u", options=RunOptions(duration=2.0, kappa=5.0))
    # it runs to the end without NaN, and says honestly that it could not follow the path
    assert res.status == "tracking-lost" and res.steps == 2000
    assert res.max_error > res.tolerance and f"{res.max_error:.3g}" in (res.error or "")
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qdot))
    assert res.event_count("singular-enter") >= 1 and res.singular_steps > 0 and res.damped_steps > 0


def test_singularity_stop_policy(planar3: Robot) -> None:
    opts = RunOptions(duration=2.0, kappa=5.0, singular_threshold=0.05, on_singular="stop")
    with pytest.raises(SingularityError, match=r"sigma_min\(J\) = .* < 0.05 at step (\d+)") as info:
        run(planar3, _outward(planar3), "pinv", options=opts)
    partial = info.value.result  # type: ignore[attr-defined]
    assert partial.status == "singular" and partial.steps_done == info.value.step
    assert np.all(partial.sigma_min >= 0.05)


def test_singularity_continue_policy_only_reports(planar3: Robot) -> None:
    opts = RunOptions(duration=2.0, kappa=5.0, singular_threshold=0.05, on_singular="continue")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        res = run(planar3, _outward(planar3), "pinv", options=opts)
    assert res.event_count("singular-enter") >= 1 and res.damped_steps == 0


# -- divergence -----------------------------------------------------------------------------------------


def test_divergence_stops_at_the_first_bad_step(planar5: Robot) -> None:
    path = Circle(planar5.fk(planar5.q_reference), 0.2, 2.0)
    with (
        pytest.warns(ZdpinWarning),
        pytest.raises(DivergenceError, match=r"solver 'edtzd-u' diverged at step (\d+)") as info,
    ):
        run(planar5, path, "edtzd-u", options=RunOptions(duration=2.0, block=64), h=2.5)
    err = info.value
    partial = err.result  # type: ignore[attr-defined]
    assert err.solver == "edtzd-u" and err.step > 0
    assert partial.status == "diverged" and partial.steps_done == err.step
    assert partial.q.shape[0] == err.step and np.all(np.isfinite(partial.qdot))
    assert partial.event_count("divergence") == 1


def test_divergence_in_the_cli_keeps_json_and_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_json, out_rrd = tmp_path / "run.json", tmp_path / "run.rrd"
    code = main(
        [
            "run",
            "--robot",
            "planar5",
            "--path",
            "circle",
            "--radius",
            "0.2",
            "--duration",
            "2",
            "--solver",
            "edtzd-u",
            "--h",
            "2.5",
            "--json",
            str(out_json),
            "--save",
            str(out_rrd),
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert code == 1 and "diverged at step" in err and "Traceback" not in err
    record = json.loads(out_json.read_text())
    assert record["status"] == "diverged" and record["steps"] > 0
    from zdpin.recording import read_scalar_rows

    assert read_scalar_rows(out_rrd, "run/error/eps") == record["steps"] + 1


# -- outputs --------------------------------------------------------------------------------------------


def test_unwritable_output_fails_before_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.perf_counter()
    code = main(["run", "--robot", "planar5", "--duration", "100", "--json", str(tmp_path / "nope" / "r.json")])
    assert code == 2 and time.perf_counter() - t0 < 5.0
    assert "does not exist" in capsys.readouterr().err
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root ignores permission bits
        pytest.skip("running as root: a read-only folder is still writable")
    assert main(["run", "--robot", "planar5", "--save", str(locked / "r.rrd")]) == 2


def test_json_is_written_atomically(tmp_path: Path) -> None:
    target = tmp_path / "r.json"
    write_json(target, {"a": 1})
    with pytest.raises(TypeError):
        write_json(target, {"a": object()})
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_ctrl_c_saves_partial_outputs(tmp_path: Path) -> None:
    out_json, out_rrd = tmp_path / "r.json", tmp_path / "r.rrd"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "zdpin",
            "run",
            "--robot",
            "planar5",
            "--duration",
            "2000",
            "--no-progress",
            "--json",
            str(out_json),
            "--save",
            str(out_rrd),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    # the recording is written under a temporary name beside r.rrd until the command ends
    while not list(tmp_path.glob(".r.rrd.*.partial.rrd")) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.5)  # when exactly does not matter: the run stops at the next block, whatever it was doing
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    record = json.loads(out_json.read_text())
    assert record["status"] == "interrupted" and 0 < record["steps"] < 2_000_000
    from zdpin.recording import read_scalar_rows

    assert read_scalar_rows(out_rrd, "run/error/eps") == record["steps"] + 1  # the partial recording
    assert not list(tmp_path.glob(".*partial*"))  # moved to its name


# -- signals at every phase, deterministically: a sink sends the signal to its own process ------------------

_SIGNAL_SCRIPT = """
import os, signal, sys
from zdpin.recording import Recorder
from zdpin.cli import main

phase, signum, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
method = {"start": "on_start", "block": "on_block", "send": "_send", "end": "on_end"}[phase]
original = getattr(Recorder, method)
calls = []

def signalling(self, *args):
    calls.append(1)
    if phase in ("start", "end") or len(calls) == (1 if phase == "send" else 3):  # set-up, 3rd block, 1st send
        if phase == "send":  # inside the send: after part of the entities got the block
            self.recording.send_columns = _interrupting(self.recording.send_columns, signum)
        else:
            os.kill(os.getpid(), signum)
    return original(self, *args)

def _interrupting(send, signum):
    count = []
    def wrapped(*a, **k):
        count.append(1)
        if len(count) == 4:
            os.kill(os.getpid(), signum)
        return send(*a, **k)
    return wrapped

setattr(Recorder, method, signalling)
Recorder.__init__.__kwdefaults__["flush_steps"] = 2000  # the CLI's recorder sends mid-run: its 1st send is not its last
sys.exit(main(["run", "--robot", "planar3", "--duration", "5", "--no-progress", "--json", out + ".json",
               "--save", out + ".rrd", "--export", out + ".npz"]))
"""


@pytest.mark.parametrize("phase", ["start", "block", "send", "end"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_every_signal_at_every_phase_leaves_agreeing_outputs(tmp_path: Path, phase: str, signum: int) -> None:
    out = tmp_path / "r"
    (tmp_path / "r.json").write_text('{"old": true}')  # an older record is replaced, never left beside
    proc = subprocess.run(
        [sys.executable, "-c", _SIGNAL_SCRIPT, phase, str(int(signum)), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 128 + signum, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("zdpin:") and "warning" not in ln]
    assert len(lines) == 1 and signal.Signals(signum).name in lines[0] and "Traceback" not in proc.stderr
    record = json.loads((tmp_path / "r.json").read_text())
    from zdpin.recording import read_scalar_rows

    rows = read_scalar_rows(tmp_path / "r.rrd", "run/error/eps")
    assert rows == record["steps_done"]  # the JSON and the recording hold the same steps
    assert np.load(tmp_path / "r.npz")["t"].size == record["steps_done"]
    if phase == "end":  # the run had finished: it is complete, the command was interrupted after
        assert record["status"] == "ok" and record["steps_done"] == 5001
    else:
        assert record["status"] == "interrupted" and record["steps_done"] < 5001
        if phase == "start":
            assert record["steps_done"] == 0
    assert not list(tmp_path.glob(".*partial*"))


class _FailAt(Sink):
    def __init__(self, phase: str) -> None:
        self.phase = phase

    def on_start(self, info: RunInfo) -> None:
        if self.phase == "start":
            raise RuntimeError("sink failed at start")

    def on_block(self, block: StepBlock) -> None:
        if self.phase == "block":
            raise RuntimeError("sink failed at a block")

    def on_end(self, result: RunResult) -> None:
        if self.phase == "end":
            raise RuntimeError("sink failed at the end")


@pytest.mark.parametrize("phase", ["start", "block", "end"])
def test_a_sink_failing_at_any_phase_leaves_a_result(planar3: Robot, phase: str) -> None:
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    job = Run(
        planar3, path, "pinv", options=RunOptions(duration=0.5, block=100, progress=False), sinks=[_FailAt(phase)]
    )
    assert job.result.status == "running"
    with pytest.raises(RuntimeError, match="sink failed at") as info:
        job.execute()
    assert info.value.result is job.result  # type: ignore[attr-defined]
    assert job.result.status == "failed"
    assert job.result.steps_done == {"start": 0, "block": 100, "end": 501}[phase]


def test_a_recorder_on_a_closed_recording_is_an_error(tmp_path: Path) -> None:
    from zdpin.recording import Recorder, close_recording, open_recording

    rec = open_recording(save=tmp_path / "r.rrd")
    close_recording(rec)
    with pytest.raises(StateError, match="recording was closed"):
        Recorder(rec)


def test_a_failing_recorder_send_loses_no_step(planar3: Robot, tmp_path: Path) -> None:
    from zdpin.recording import Recorder, read_scalar_rows

    rec = Recorder.to_file(tmp_path / "r.rrd", flush_steps=100, flush_seconds=1e9)
    send = rec.recording.send_columns
    calls = []

    def flaky(entity: str, *args: object, **kwargs: object) -> None:
        if entity.endswith("/series"):
            calls.append(1)
            if len(calls) == 2:  # in the middle of the second send: its joints and drawings went
                raise KeyboardInterrupt
        send(entity, *args, **kwargs)  # type: ignore[arg-type]

    rec.recording.send_columns = flaky  # type: ignore[method-assign]
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    with pytest.raises(KeyboardInterrupt) as info:
        run(planar3, path, "pinv", options=RunOptions(duration=1.0, block=100, progress=False), sinks=[rec])
    result = info.value.result  # type: ignore[attr-defined]
    assert result.status == "interrupted"
    # the plots once each (the send resumed at them), the drawings sent before them not twice
    assert read_scalar_rows(tmp_path / "r.rrd", "runs/pinv/error/eps") == result.steps_done == 200
    recording = Rrd(tmp_path / "r.rrd")
    for entity in ("trace", "robot/joints/joint1"):
        steps = recording.steps(f"runs/pinv/{entity}")
        assert steps.size == np.unique(steps).size > 0, entity


# -- properties -----------------------------------------------------------------------------------------


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    lengths=st.lists(st.floats(0.2, 1.5), min_size=2, max_size=10),
    seed=st.integers(0, 2**31 - 1),
    radius_share=st.floats(0.02, 0.3),
)
def test_random_planar_chains_never_produce_nan(
    tmp_path_factory: pytest.TempPathFactory, lengths: list[float], seed: int, radius_share: float
) -> None:
    rng = np.random.default_rng(seed)
    p = tmp_path_factory.mktemp("chain") / "chain.urdf"
    p.write_text(planar_urdf(lengths))
    q0 = rng.uniform(-1.0, 1.0, len(lengths))
    robot = load_robot(p, task="planar", q_reference=q0)
    start = robot.fk(q0)
    reach = sum(lengths)
    # a circle inside the reachable annulus: radius a share of the distance to the workspace boundary
    radius = radius_share * max(min(reach - np.linalg.norm(start), np.linalg.norm(start)), 1e-3)
    path = Circle(start, radius, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        res = run(robot, path, "pinv", options=RunOptions(tau=2e-3, duration=2.0, kappa=10.0, progress=False))
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qdot))
    if res.damped_steps == 0:
        assert res.max_error < 0.05 * max(radius, 1e-3) + 1e-4


_VALID = planar_urdf([1.0, 0.8, 0.6])


# CI runs a fixed set of 60 mutations (derandomized in conftest.py); ZDPIN_FUZZ_EXAMPLES=5000 with
# HYPOTHESIS_PROFILE=explore searches further
@settings(
    max_examples=int(os.environ.get("ZDPIN_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_urdf_fuzz_raises_only_library_errors(tmp_path: Path, data: st.DataObject) -> None:
    text = _VALID
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["delete", "insert", "swap_lines", "drop_line", "replace_word"]))
        i = data.draw(st.integers(0, len(text) - 1))
        if kind == "delete":
            text = text[:i] + text[i + data.draw(st.integers(1, 40)) :]
        elif kind == "insert":
            text = text[:i] + data.draw(st.sampled_from(["<", ">", '"', "/", "link", "-1e309", "nan", " "])) + text[i:]
        else:
            lines = text.splitlines()
            j = data.draw(st.integers(0, len(lines) - 1))
            if kind == "swap_lines":
                k = data.draw(st.integers(0, len(lines) - 1))
                lines[j], lines[k] = lines[k], lines[j]
            elif kind == "drop_line":
                del lines[j]
            else:
                word = data.draw(st.sampled_from(["revolute", "fixed", "link1", "joint2", "end_effector", "0.0"]))
                lines[j] = lines[j].replace(word, data.draw(st.sampled_from(["prismatic", "floating", "x", "", "1e3"])))
            text = "\n".join(lines)
    p = tmp_path / "fuzz.urdf"
    p.write_text(text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = load_robot(p, task="planar", frame="end_effector")
        robot.kinematics(robot.q_reference)
    except ZdpinError:
        pass


# -- honest status and exit codes -----------------------------------------------------------------------


def test_tracking_lost_is_said_and_has_its_exit_code(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    args = ["run", "--robot", "planar3", "--duration", "1", "--no-progress", "--json", str(out)]
    assert main([*args, "--tolerance", "1e-9"]) == 3
    err = capsys.readouterr().err
    assert "tracking lost: max ||e|| =" in err and "exceeds the tolerance 1e-09" in err
    record = json.loads(out.read_text())
    assert record["status"] == "tracking-lost" and record["max_error"] > 1e-9 and record["max_error_t"] >= 0
    assert main(args) == 0 and json.loads(out.read_text())["status"] == "ok"


def test_singular_start_in_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    base = ["run", "--robot", "planar5", "--duration", "0.5", "--no-progress", "--json", str(out)]
    # exactly rank-deficient (stretched out) and near-singular: the --on-singular policy from step 0
    for q0 in ("0,0,0,0,0", "0,0.001,0,0,0"):
        assert main([*base, "--q0", q0, "--on-singular", "stop"]) == 1
        captured = capsys.readouterr()
        assert "singular start: sigma_min(J) =" in captured.err and "diverged" not in captured.err
        assert "no steps" in captured.out and "nan" not in captured.out
        assert json.loads(out.read_text())["status"] == "singular"
        code = main([*base, "--q0", q0])  # the default policy starts damped
        captured = capsys.readouterr()
        assert code in (0, 3) and "diverged" not in captured.err
        assert json.loads(out.read_text())["events"][0]["kind"] == "singular-start"


def test_help_lists_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--help"]) == 0
    text = capsys.readouterr().out
    for line in ("0    ok", "1    a run failed", "2    bad input", "3    tracking lost", "130  interrupted"):
        assert line in text


def test_second_order_update_from_the_cli(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    base = ["run", "--robot", "planar3", "--duration", "2", "--no-progress", "--solver", "pinv", "--json", str(out)]
    assert main(base) == 0
    euler = json.loads(out.read_text())["max_error"]
    assert main([*base, "--joint-update", "second-order", "--feedforward", "displacement"]) == 0
    record = json.loads(out.read_text())
    assert record["settings"]["joint_update"] == "second-order" and record["max_error"] < 1e-3 * euler


class _Signal(Sink):
    """Sends SIGINT to its own process at a chosen phase (deterministic: the handler runs at once)."""

    def __init__(self, phase: str, block: int = 3) -> None:
        self.phase, self.block, self.blocks = phase, block, 0

    def _send(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)

    def on_start(self, info: RunInfo) -> None:
        if self.phase == "start":
            self._send()

    def on_block(self, block: StepBlock) -> None:
        self.blocks += 1
        if self.phase == "block" and self.blocks == self.block:
            self._send()

    def on_end(self, result: RunResult) -> None:
        if self.phase == "end":
            self._send()


@pytest.fixture
def python_sigint() -> Iterator[None]:
    """Python's own SIGINT handler during the test.

    A process started in the background (``cmd &``) inherits SIGINT ignored, and Python then installs
    no handler of its own. Another handler in place skips the test.
    """
    before = signal.getsignal(signal.SIGINT)
    if before not in (signal.default_int_handler, signal.SIG_IGN, signal.SIG_DFL):
        pytest.skip(f"SIGINT is handled by {before!r}")
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.usefixtures("python_sigint")
@pytest.mark.parametrize(
    ("phase", "done", "status"), [("start", 0, "interrupted"), ("block", 300, "interrupted"), ("end", 1001, "ok")]
)
def test_ctrl_c_in_the_python_api_stops_between_blocks(planar3: Robot, phase: str, done: int, status: str) -> None:
    path = Circle(planar3.fk(planar3.q_reference), 0.1, 1.0)
    opts = RunOptions(duration=1.0, block=100, progress=False)
    counter = _Counter()
    with pytest.raises(KeyboardInterrupt) as info:
        run(planar3, path, "pinv", options=opts, sinks=[_Signal(phase), counter])
    result = info.value.result  # type: ignore[attr-defined]
    assert result.status == status and result.steps_done == done == counter.rows
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


class _Counter(Sink):
    def __init__(self) -> None:
        self.rows = 0

    def on_block(self, block: StepBlock) -> None:
        self.rows += len(block)


def test_outputs_are_never_written_over_a_device_or_pipe(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for flag in ("--save", "--json", "--export"):
        assert main(["run", "--robot", "planar3", "--duration", "0.1", "--no-progress", flag, str(fifo)]) == 2
        assert "regular file" in capsys.readouterr().err  # the parser's or the output check's words
        assert fifo.is_fifo()


def test_a_saved_recording_behind_a_symlink_replaces_the_target(tmp_path: Path) -> None:
    target = tmp_path / "real.rrd"
    target.write_bytes(b"old")
    link = tmp_path / "link.rrd"
    link.symlink_to(target)
    assert main(["run", "--robot", "planar3", "--duration", "0.1", "--no-progress", "--save", str(link)]) == 0
    assert link.is_symlink() and target.stat().st_size > 3
    from zdpin.recording import read_scalar_rows

    assert read_scalar_rows(link, "run/error/eps") == 101
