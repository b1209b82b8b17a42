"""The command line, in process (``main(argv)``) and as a subprocess."""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zdpin.cli import build_parser, check_args, main
from zdpin.recording import runs_in
from zdpin.recording._recorder import FLOAT32_RERUN, rerun_version

SHORT = ["--duration", "0.5", "--no-progress"]
#: The recordings' precision where the installed Rerun's viewer draws float32 series right, and its value type.
PRECISION, PRECISION_TYPE = ("float32", "float") if rerun_version() >= FLOAT32_RERUN else ("float64", "double")


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_json_rrd_and_exports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, rrd = tmp_path / "r.json", tmp_path / "r.rrd"
    code, out, err = _run(
        [
            "run",
            "--robot",
            "planar5",
            "--path",
            "square",
            "--side",
            "0.5",
            "--solver",
            "tdtzd-u",
            "--json",
            str(js),
            "--save",
            str(rrd),
            "--export",
            str(tmp_path / "r.npz"),
            *SHORT,
        ],
        capsys,
    )
    assert code == 0, err
    rec = json.loads(js.read_text())
    assert rec["solver"] == "tdtzd-u" and rec["steps"] == 500 and rec["status"] == "ok"
    assert rec["max_error"] < 1e-3 and "robot" in rec and rec["path"]["name"] == "square"
    assert "max ||e||" in out
    assert runs_in(rrd) == ["run"]
    data = np.load(tmp_path / "r.npz")
    assert data["q_joint1"].shape == (501,) and data["error_norm"][-1] == pytest.approx(rec["final_error"])


@pytest.mark.parametrize("suffix", [".csv", ".mat"])
def test_exports(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"r{suffix}"
    assert _run(["run", "--robot", "planar3", "--export", str(out), *SHORT], capsys)[0] == 0
    if suffix == ".csv":
        header = out.read_text().splitlines()[0].split(",")
        assert header[:2] == ["t", "q_joint1"] and "error_norm" in header
        table = np.loadtxt(out, delimiter=",", skiprows=1)
        assert table.shape[0] == 501
    else:
        from scipy.io import loadmat

        m = loadmat(out)
        assert m["q_joint3"].shape == (501, 1) and m["t"].shape == (501, 1)


def test_run_on_an_example_robot_data_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js = tmp_path / "p.json"
    code, out, err = _run(
        ["run", "--robot", "panda", "--path", "circle", "--radius", "0.05", "--plane", "xz", "--json", str(js), *SHORT],
        capsys,
    )
    assert code == 0, err
    assert json.loads(js.read_text())["max_error"] < 1e-3
    assert "panda" in out


def test_pose_task_and_urdf_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from zdpin.robot import load_robot

    urdf = load_robot("ur5").urdf_path
    code, out, err = _run(
        [
            "run",
            "--urdf",
            str(urdf),
            "--frame",
            "tool0",
            "--task",
            "pose",
            "--q0",
            "0,-1.2,1.5,-1.9,-1.57,0",
            "--path",
            "lissajous",
            "--size",
            "0.05",
            *SHORT,
        ],
        capsys,
    )
    assert code == 0, err
    assert "pose task (m=6)" in out


def test_compare_writes_one_recording_with_every_solver(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd, js = tmp_path / "c.rrd", tmp_path / "c.json"
    code, out, err = _run(
        [
            "compare",
            "--robot",
            "planar5",
            "--solvers",
            "tdtzd-u,newton,pinv",
            "--save",
            str(rrd),
            "--json",
            str(js),
            *SHORT,
        ],
        capsys,
    )
    assert code == 0, err
    assert sorted(runs_in(rrd)) == ["runs/newton", "runs/pinv", "runs/tdtzd-u"]
    assert [r["solver"] for r in json.loads(js.read_text())] == ["tdtzd-u", "newton", "pinv"]
    for name in ("tdtzd-u", "newton", "pinv", "us/step", "max ||JX-I||"):
        assert name in out


def test_compare_on_an_example_robot_data_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd = tmp_path / "panda.rrd"
    code, out, err = _run(
        ["compare", "--robot", "panda", "--solvers", "tdtzd-u,zd-mp-u", "--radius", "0.05", "--save", str(rrd), *SHORT],
        capsys,
    )
    assert code == 0, err
    assert sorted(runs_in(rrd)) == ["runs/tdtzd-u", "runs/zd-mp-u"]
    assert "zd-mp-u" in out and "panda" in out


def test_paper_writes_everything(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_dir = tmp_path / "out"  # as in the Quickstart: the JSON goes into the --save folder, which is new
    code, out, err = _run(
        [
            "paper",
            "--json",
            str(out_dir / "p.json"),
            "--save",
            str(out_dir),
            "--plots",
            str(tmp_path / "fig"),
            "--no-progress",
            "--record-precision",
            PRECISION,
        ],
        capsys,
    )
    assert code == 0, err
    assert _series_types(out_dir / "S1.rrd") == {PRECISION_TYPE} == _series_types(out_dir / "S2.rrd")
    records = json.loads((out_dir / "p.json").read_text())
    assert [(r["scenario"], r["solver"]) for r in records][:4] == [
        ("S1", "tdtzd-u"),
        ("S1", "edtzd-u"),
        ("S1", "edtzd-k"),
        ("S1", "newton"),
    ]
    keys = {
        "scenario",
        "solver",
        "tau",
        "h",
        "kappa",
        "duration",
        "steps",
        "max_error",
        "final_error",
        "chapter_max_error",
        "wall_time_s",
    }
    assert all(keys <= set(r) for r in records) and len(records) == 16
    assert [r["joint_update"] for r in records] == ["euler"] * 8 + ["second-order"] * 8  # then beyond the chapter
    assert len(runs_in(out_dir / "S1.rrd")) == 4 and len(runs_in(out_dir / "S2.rrd")) == 4
    for name in ("S1", "S2"):  # the first run's layout, then every run's
        first, last = blueprint_views(out_dir / f"{name}.rrd")
        assert len(first) == 1 and len(last) == 4 and first < last
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == [
        "S1_fig1.3_joints.png",
        "S1_fig1.4_motion.png",
        "S1_fig1.5_errors.png",
        "S2_fig1.6_errors.png",
        "S2_motion.png",
    ]
    assert "chapter" in out and "S2" in out


def blueprint_views(rrd: Path) -> list[set[str]]:
    """The 3-D views' names ("robot · <run>") of each blueprint a recording file holds, fewest first.

    (The reader gives the blueprints in no particular order; each has the views of the runs so far.)
    """
    import rerun as rr

    reader = rr.chunk.RrdReader(rrd)
    views = []
    for store in reader.blueprints():
        names = set()
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in batch.schema.names:
                names |= {n[0] for n in batch.column("ViewBlueprint:display_name").to_pylist() if n}
        views.append({n for n in names if n.startswith("robot · ")})
    return sorted(views, key=len)


def test_a_file_of_several_runs_gets_the_layout_twice(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The first run's layout, and one with every run at the end: not one per run (each has every run's views)."""
    rrd = tmp_path / "three.rrd"
    code, _, err = _run(["compare", "--solvers", "tdtzd-u,pinv,newton", "--save", str(rrd), *SHORT], capsys)
    assert code == 0, err
    assert blueprint_views(rrd) == [{"robot · tdtzd-u"}, {"robot · tdtzd-u", "robot · pinv", "robot · newton"}]
    code, _, err = _run(["run", "--save", str(tmp_path / "one.rrd"), *SHORT], capsys)
    assert code == 0, err
    assert blueprint_views(tmp_path / "one.rrd") == [{"robot · run"}]  # one run: one layout


def _series_types(rrd: Path) -> set[str]:
    """The value types of the plotted series (``P/series`` components) in a file."""
    import rerun as rr

    return {
        str(field.type.value_type)
        for chunk in rr.chunk.RrdReader(rrd).stream()
        if chunk.entity_path.endswith("/series") and not chunk.is_static
        for field in chunk.to_record_batch().schema
        if field.name.startswith("zdpin.Series:")
    }


@pytest.mark.skipif(rerun_version() < FLOAT32_RERUN, reason="this Rerun's viewer draws float32 series wrong")
def test_record_precision_reaches_every_recorder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, file in (
        (["run", "--record-precision", "float32"], "run32.rrd"),
        (["compare", "--solvers", "tdtzd-u,pinv", "--record-precision", "float32"], "compare32.rrd"),
        (["run"], "run64.rrd"),
    ):
        code, _, err = _run([*argv, "--save", str(tmp_path / file), *SHORT], capsys)
        assert code == 0, err
    assert _series_types(tmp_path / "run32.rrd") == {"float"} == _series_types(tmp_path / "compare32.rrd")
    assert _series_types(tmp_path / "run64.rrd") == {"double"}
    for command in (["paper"], ["noise"]):  # their recorders take it too (test_paper_writes_everything, noise's)
        assert build_parser().parse_args(command).record_precision == "float64"


def test_send_default_blueprint_without_runs_sends_nothing(tmp_path: Path) -> None:
    from zdpin.recording import Recorder, close_recording, open_recording, send_default_blueprint

    rec = open_recording(save=tmp_path / "empty.rrd")
    send_default_blueprint(rec)
    close_recording(rec)
    assert blueprint_views(tmp_path / "empty.rrd") == []
    path = tmp_path / "again.rrd"  # nor when the last one sent shows the runs already
    rec = open_recording(save=path)
    from test_recording import _run, _square

    from zdpin.robot import load_robot

    robot = load_robot("planar5")
    _run(robot, _square(robot), [Recorder(rec, "a")], duration=0.01)
    send_default_blueprint(rec)
    close_recording(rec)
    assert blueprint_views(path) == [{"robot · a"}]


def test_robots_and_solvers(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(["robots"], capsys)
    assert code == 0 and "planar5" in out and "panda_hand_tcp" in out and "kinova" in out
    code, out, _ = _run(["solvers"], capsys)
    assert code == 0 and "tdtzd-u" in out and "Taylor" in out and "zd-mp-k" in out


@pytest.mark.parametrize(
    ("argv", "code", "words"),
    [
        (["run", "--robot", "nope"], 2, "unknown robot 'nope'; known robots: planar5"),
        (["run", "--solver", "fast"], 2, "unknown solver 'fast'"),
        (["run", "--q0", "0.1,x"], 2, "--q0 must be comma-separated numbers"),
        (["run", "--q0", "0.1,0.2"], 2, "--q0 must have 5 values, got 2"),
        (["run", "--lock", "elbow"], 2, "unknown joint 'elbow'"),
        (["run", "--frame", "hand"], 2, "unknown frame 'hand'"),
        (["run", "--tau", "0"], 2, "argument --tau: must be a finite number > 0"),
        (["run", "--kappa", "-1"], 2, "argument --kappa: must be a finite number >= 0"),
        (["run", "--export", "x.xlsx"], 2, "unknown format"),
        (["run", "--json", "/nonexistent/dir/r.json"], 2, "does not exist"),
        (["run", "--urdf", "/nonexistent.urdf"], 2, "URDF file not found"),  # bad input: exit 2
        (
            ["run", "--solver", "edtzd-u", "--h", "2.5", "--path", "circle", "--radius", "0.2", "--duration", "2"],
            1,
            "diverged at step",
        ),
        (["run", "--task", "pose"], 2, "the task has m = 6 rows but the arm only nv = 5 joints"),
        (["paper", "--plots", "/proc/zdpin"], 2, "cannot create --plots folder"),
        (["nosuch"], 2, "invalid choice: 'nosuch'"),
    ],
)
def test_bad_input_gives_one_line(argv: list[str], code: int, words: str, capsys: pytest.CaptureFixture[str]) -> None:
    got, _, err = _run([*argv, "--no-progress"] if argv[0] == "run" else argv, capsys)
    lines = [ln for ln in err.splitlines() if not ln.startswith("zdpin: warning:")]
    assert got == code, err
    assert len(lines) == 1 and words in lines[0], err
    assert "Traceback" not in err


def test_subprocess_entry_points(tmp_path: Path) -> None:
    js = tmp_path / "s.json"
    proc = subprocess.run(
        [sys.executable, "-m", "zdpin", "run", "--robot", "planar3", "--json", str(js), *SHORT],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(js.read_text())["steps"] == 500
    proc = subprocess.run([sys.executable, "-m", "zdpin", "run", "--robot", "nope"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "zdpin", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "paper" in proc.stdout


def test_help_builds_the_parser_without_numpy_or_pinocchio() -> None:
    """``zdpin --help`` (and every subcommand's parser) stays fast: no numerical import at all.

    ``import zdpin.kernels`` and asking whether numba is there do not import numba either.
    """
    code = (
        "import sys\nimport zdpin.kernels\nfrom zdpin.cli import main\n"
        "assert 'numba' not in sys.modules, 'import zdpin.kernels imported numba'\n"
        "for argv in (['--help'], ['noise', '--help'], ['run', '--help']):\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        "assert zdpin.kernels.available()\n"
        "heavy = sorted(m for m in ('numpy', 'pinocchio', 'rerun', 'numba') if m in sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def _blas_setting_and_threads(env: dict[str, str]) -> tuple[str, int]:
    """OPENBLAS_NUM_THREADS after ``main(['solvers'])`` in a new process, and its thread count then."""
    code = (
        "import os, sys\nfrom zdpin.cli import main\nmain(['solvers'])\nimport numpy\n"
        "assert 'numpy' in sys.modules\n"
        "threads = [l for l in open('/proc/self/status') if l.startswith('Threads:')]\n"
        "print(os.environ.get('OPENBLAS_NUM_THREADS'), threads[0].split()[1] if threads else -1)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    setting, threads = proc.stdout.split()[-2:]
    return setting, int(threads)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="counts threads in /proc")
def test_the_command_line_runs_openblas_single_threaded_unless_told() -> None:
    """The CLI sets OPENBLAS_NUM_THREADS=1 before numpy loads (an OpenBLAS pool only spins at zdpin's
    sizes): the process has the threads it has with the variable set by hand; a user's value stays."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    setting, threads = _blas_setting_and_threads(env)
    _, by_hand = _blas_setting_and_threads({**env, "OPENBLAS_NUM_THREADS": "1"})
    assert setting == "1" and threads == by_hand
    assert _blas_setting_and_threads({**env, "OPENBLAS_NUM_THREADS": "2"})[0] == "2"


# -- issue 18: options that do not apply (item 17), the class: CLI option combinations ---------------------

_PLANES = {"xy": ((1, 0, 0), (0, 1, 0)), "xz": ((1, 0, 0), (0, 0, 1)), "yz": ((0, 1, 0), (0, 0, 1))}
_ROBOTS: dict[str, object] = {}


def _robot(name: str) -> object:
    from zdpin.robot import load_robot

    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


@settings(max_examples=120, deadline=None)
@given(
    robot=st.sampled_from(["planar5", "panda"]),
    kind=st.sampled_from(["square", "circle", "line", "lissajous", "figure8"]),
    side=st.none() | st.sampled_from([0.05, 0.3]),
    radius=st.none() | st.sampled_from([0.02, 0.15]),
    size=st.none() | st.sampled_from([0.04, 0.25]),
    period=st.none() | st.sampled_from([0.7, 3.0]),
    plane=st.none() | st.sampled_from(["xy", "xz", "yz"]),
    bind=st.none() | st.just("127.0.0.1"),
    gain=st.none() | st.sampled_from(["--h", "--gamma"]),
    solver=st.sampled_from(["tdtzd-u", "newton", "pinv"]),
    spawn_connect=st.booleans(),
)
def test_no_option_is_silently_dropped(
    robot: str,
    kind: str,
    side: float | None,
    radius: float | None,
    size: float | None,
    period: float | None,
    plane: str | None,
    bind: str | None,
    gain: str | None,
    solver: str,
    spawn_connect: bool,
) -> None:
    """Property: every option given either shows in the path and solver that the run gets, or the command
    fails with an error naming it (``--path circle --side 0.5`` used to keep the radius at 0.1)."""
    from zdpin.cli import build_parser, check_args
    from zdpin.cli.parser import UsageError, check_task_options, takes_gain
    from zdpin.cli.runs import path_from_args

    argv = ["run", "--robot", robot, "--path", kind, "--solver", solver]
    given_opts = {"side": side, "radius": radius, "size": size, "period": period, "plane": plane, "bind": bind}
    for name, value in given_opts.items():
        if value is not None:
            argv += [f"--{name}", str(value)]
    if gain:
        argv += [gain, "0.3" if gain == "--h" else "300"]
    if spawn_connect:
        argv += ["--spawn", "--connect"]
    args = build_parser().parse_args(argv)
    arm = _robot(robot)
    try:
        check_args(args)
        check_task_options(args, arm)
    except UsageError as exc:
        named = [f"--{n}" for n, v in given_opts.items() if v is not None] + ([gain] if gain else [])
        named += ["--spawn"] if spawn_connect else []
        assert any(opt in str(exc) for opt in named), (argv, str(exc))
        return
    path, _ = path_from_args(args, arm, None)
    shape = getattr(path, "position", path)
    length = {"square": "side", "circle": "radius", "lissajous": "a", "figure8": "a"}
    want = side if kind == "square" and side else radius if kind == "circle" and radius else size
    if want is not None:
        got = getattr(shape, length[kind]) if kind in length else np.linalg.norm(shape.points[-1] - shape.points[0])
        assert got == pytest.approx(want), argv
    if period is not None:
        assert shape.period == period, argv
    if plane is not None:
        assert shape.dim == 3, argv  # a planar task refuses --plane
        u = (
            shape.u
            if kind != "line"
            else (shape.points[-1] - shape.points[0]) / np.linalg.norm(shape.points[-1] - shape.points[0])
        )
        np.testing.assert_allclose(u, _PLANES[plane][0], atol=1e-12)
        if kind != "line":
            np.testing.assert_allclose(shape.w, _PLANES[plane][1], atol=1e-12)
    assert bind is None, argv  # --bind without --serve is refused
    assert not spawn_connect, argv
    if gain:
        assert takes_gain(solver), argv


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "--path", "circle", "--side", "0.5"], "--side applies to --path square only"),
        (["run", "--robot", "planar3", "--plane", "xz"], "--plane xz does not apply to the planar task"),
        (["run", "--json", ""], "argument --json: empty file name"),
        (["run", "--save", ""], "argument --save: empty file name"),
        (["run", "--solver", "pinv", "--gamma", "10"], "--gamma does not apply to pinv"),
        (["run", "--path", "line", "--period", "2"], "--period does not apply to --path line"),
        (["run", "--bind", "0.0.0.0"], "--bind 0.0.0.0 applies to --serve only"),
        (["compare", "--solvers", "tdtzd-u,newton", "--allow-unstable"], "--allow-unstable does not apply to tdtzd-u"),
        (["paper", "--save", ""], "argument --save: empty folder name"),
        (["sweep", "--param", "solver=pinv", "--backend", "inline", "--workers", "2"], "--workers does not apply"),
        (["sweep", "--param", "solver=pinv", "--out", ""], "argument --out: empty folder name"),
    ],
)
def test_options_that_do_not_apply(argv: list[str], words: str, capsys: pytest.CaptureFixture[str]) -> None:
    got, _, err = _run([*argv, "--no-progress"], capsys)
    assert got == 2 and len(err.strip().splitlines()) == 1 and words in err, err


# -- issue 18: viewers (items 5, 8, 12, 13, 14, 24) ----------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_connect_to_nothing_listening(tmp_path: Path) -> None:
    """Item 5: bounded in time, one error naming the URL, and the JSON still written."""
    js = tmp_path / "r.json"
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    proc = subprocess.run(
        [sys.executable, "-m", "zdpin", "run", *SHORT, "--connect", url, "--json", str(js)],
        capture_output=True,
        text=True,
        timeout=60,  # it hung for over 400 s
    )
    assert proc.returncode == 1, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("zdpin: error:")]
    assert len(errors) == 1 and url in errors[0] and "nothing listening" in errors[0], proc.stderr
    assert json.loads(js.read_text())["status"] == "ok"


@pytest.mark.parametrize(
    "url",
    ["not a url", "http://127.0.0.1:9876", "rerun+http://127.0.0.1/proxy", "rerun+http://127.0.0.1:9876/x", ""],
)
def test_connect_url_is_validated(url: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 8: a bad URL says which form is expected (it was a RuntimeError: invalid endpoint)."""
    got, _, err = _run(["run", *SHORT, "--connect", url], capsys)
    assert got == 2 and "rerun+http://HOST:PORT/proxy" in err and len(err.strip().splitlines()) == 1, err


def test_spawn_without_a_display(tmp_path: Path) -> None:
    """Item 12: no display: say so at once (it printed "spawn() call ignored" and hung)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        [sys.executable, "-m", "zdpin", "run", *SHORT, "--spawn"], capture_output=True, text=True, timeout=60, env=env
    )
    assert proc.returncode == 2 and "no display" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.parametrize("bind", ["999.1.1.1", "localhost:80", "example", ""])
def test_bind_is_validated_first(bind: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Item 24: a bad address is an error before anything else (no "anyone can read" warning)."""
    got, _, err = _run(["run", *SHORT, "--serve", "--bind", bind], capsys)
    assert got == 2 and "is not an IP address" in err and "anyone" not in err, err


def test_serve_refuses_ports_in_use() -> None:
    """Item 13: a port already listened on is detected (a second server seemed to start, its data went
    to the first)."""
    from zdpin.errors import ConfigError
    from zdpin.recording import open_recording

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ConfigError, match=f"port {port} on 127.0.0.1 is already in use"):
            open_recording(serve=True, web_port=_free_port(), grpc_port=port)
        with pytest.raises(ConfigError, match=f"port {port} on 127.0.0.1 is already in use"):
            open_recording(serve=True, web_port=port, grpc_port=_free_port())


_SERVE_SCRIPT = """
import signal, sys, time
# Ctrl-C as in a terminal: a test session started as a background job hands its children SIGINT ignored
signal.signal(signal.SIGINT, signal.default_int_handler)
from zdpin.recording import open_recording, wait_for_viewers
rec = open_recording(serve=True, web_port=int(sys.argv[1]), grpc_port=int(sys.argv[2]))
print("ready", flush=True)
if sys.argv[3] == "running":
    time.sleep(120)  # busy, as during the run: no handler of ours is installed
wait_for_viewers(rec)
"""


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (children, their children, ...)."""
    out: list[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(x) for x in (task / "children").read_text().split()]
            except OSError:
                continue
            out += kids
            todo += kids
    return out


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state == "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("phase", ["running", "waiting"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_served_viewer_dies_with_zdpin(sig: str, phase: str) -> None:
    """Item 14: the rerun server, a child, does not outlive zdpin, whatever the signal (SIGKILL included),
    during the run or while serving afterwards."""
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVE_SCRIPT, str(web), str(grpc), phase],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    servers: list[int] = []
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready", proc.stderr
        servers = _children(proc.pid)
        assert servers, "no server child"
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=30)
        deadline = time.monotonic() + 20
        while not all(_gone(p) for p in servers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert all(_gone(p) for p in servers), f"server {servers} outlived zdpin after {sig}"
    finally:  # a failed test leaves nothing running: the processes it started, by their ids
        servers += _children(proc.pid) if proc.poll() is None else []
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        for p in servers:
            if not _gone(p):
                os.kill(p, signal.SIGKILL)


def test_a_gain_that_applies_to_some_solvers_warns(capsys: pytest.CaptureFixture[str]) -> None:
    """``compare --h`` with gainless solvers among them: it runs, and says which solvers the gain skips."""
    got, _, err = _run(
        ["compare", "--solvers", "tdtzd-u,newton", "--h", "0.4", "--duration", "0.1", "--no-progress"], capsys
    )
    assert got == 0, err
    assert "warning: --h applies to tdtzd-u only: newton run without a ZD gain" in err, err


def test_allow_unstable_runs_a_zead_model_outside_its_stable_interval(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Refused with the interval and the flag named; with the flag a warning, and the run ends diverged."""
    argv = ["run", "--solver", "zead6-u", "--h", "0.9", "--duration", "0.2", "--no-progress"]
    got, _, err = _run(argv, capsys)
    assert got == 2 and "outside the stable interval 0 < h < 0.6667" in err and "--allow-unstable" in err, err
    got, _, err = _run([*argv, "--allow-unstable", "--json", str(tmp_path / "r.json")], capsys)
    assert "warning: h=0.9 is outside the stable interval" in err and "may diverge" in err, err
    record = json.loads((tmp_path / "r.json").read_text())
    assert got == 1 and record["status"] == "diverged" and record["h"] == 0.9, err
    got, _, err = _run([*argv[:4], "0.5", *argv[5:], "--allow-unstable"], capsys)  # inside: as without the flag
    assert got == 0 and "warning" not in err, err


# -- Rerun's script flags ---------------------------------------------------------------------------


def test_every_rerun_script_flag_is_a_zdpin_run_flag() -> None:
    """The flags come from ``rr.script_add_args`` itself: a flag Rerun adds fails this test."""
    import rerun as rr

    theirs = argparse.ArgumentParser()
    rr.script_add_args(theirs)
    flags = {s for a in theirs._actions for s in a.option_strings if s not in ("-h", "--help")}
    assert {"--connect", "--url", "--save", "--serve", "--stdout", "--headless"} <= flags
    for command in ("run", "compare"):
        sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
        ours = {s for a in sub._actions for s in a.option_strings}
        assert flags <= ours, f"zdpin {command} lacks {sorted(flags - ours)}"


@pytest.mark.parametrize(
    ("argv", "connect"),
    [
        (["--connect", "--url", "rerun+http://10.0.0.2:9876/proxy"], "rerun+http://10.0.0.2:9876/proxy"),
        (["--url", "rerun+http://10.0.0.2:9876/proxy"], "rerun+http://10.0.0.2:9876/proxy"),
        (["--connect"], "rerun+http://127.0.0.1:9876/proxy"),
        (["--headless"], None),
    ],
)
def test_rerun_spellings_mean_what_they_mean_in_rerun(argv: list[str], connect: str | None) -> None:
    args = build_parser().parse_args(["run", *argv])
    check_args(args)
    assert args.connect == connect


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--connect", "rerun+http://a:1/proxy", "--url", "rerun+http://b:2/proxy"], "name two viewers"),
        (["--headless", "--spawn"], "--headless opens no viewer, --spawn opens one"),
        (["--stdout", "--save", "x.rrd"], "does not combine with --save"),
        (["--stdout", "--connect"], "does not combine with --connect"),
    ],
)
def test_contradicting_rerun_flags_are_usage_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--duration", "0.01", *argv]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(signal, "SIGPIPE"), reason="POSIX pipes")
def test_stdout_reader_going_away_ends_zdpin_as_a_pipeline_writer() -> None:
    """`zdpin run --stdout | head -c 100`: zdpin ends (SIGPIPE), it does not wait on the closed pipe.

    The recording (about 1 MB) is far larger than a pipe's buffer, so zdpin is still writing when
    the reader closes its end: no timing is involved (the timeout only bounds a hang).
    """
    proc = subprocess.Popen(
        [sys.executable, "-m", "zdpin", "run", "--duration", "2", "--stdout", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    head = proc.stdout.read(100)
    proc.stdout.close()  # what `head` does once it has its bytes
    try:
        assert proc.wait(timeout=120) == -signal.SIGPIPE, proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        proc.stderr.close()
    assert head.startswith(b"RRF")  # it was an .rrd stream


def test_stdout_is_a_readable_recording_and_the_text_goes_to_stderr(tmp_path: Path) -> None:
    from zdpin.recording import read_scalars

    out = tmp_path / "piped.rrd"
    with out.open("wb") as f:
        proc = subprocess.run(
            [sys.executable, "-m", "zdpin", "run", "--duration", "0.05", "--stdout"],
            stdout=f,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            check=False,
        )
    assert proc.returncode == 0, proc.stderr
    assert "status ok, 50 steps" in proc.stderr
    steps, _ = read_scalars(out, "run/error/eps")
    assert steps.tolist() == list(range(51))
