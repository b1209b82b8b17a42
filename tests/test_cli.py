"""The command line, in process (``main(argv)``) and as a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zdpin.cli import main
from zdpin.recording import runs_in

SHORT = ["--duration", "0.5", "--no-progress"]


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
    assert data["q"].shape == (501, 5) and data["error_norm"][-1] == pytest.approx(rec["final_error"])


@pytest.mark.parametrize("suffix", [".csv", ".mat"])
def test_exports(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"r{suffix}"
    assert _run(["run", "--robot", "planar3", "--export", str(out), *SHORT], capsys)[0] == 0
    if suffix == ".csv":
        header = out.read_text().splitlines()[0].split(",")
        assert header[:2] == ["t", "q_0"] and "error_norm" in header
        table = np.loadtxt(out, delimiter=",", skiprows=1)
        assert table.shape[0] == 501
    else:
        from scipy.io import loadmat

        m = loadmat(out)
        assert m["q"].shape == (501, 3) and m["t"].shape == (501, 1)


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
    code, out, err = _run(
        [
            "paper",
            "--json",
            str(tmp_path / "p.json"),
            "--save",
            str(tmp_path),
            "--plots",
            str(tmp_path / "fig"),
            "--no-progress",
        ],
        capsys,
    )
    assert code == 0, err
    records = json.loads((tmp_path / "p.json").read_text())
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
    assert all(keys <= set(r) for r in records) and len(records) == 8
    assert len(runs_in(tmp_path / "S1.rrd")) == 4 and len(runs_in(tmp_path / "S2.rrd")) == 4
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == [
        "S1_fig1.3_joints.png",
        "S1_fig1.4_motion.png",
        "S1_fig1.5_errors.png",
        "S2_fig1.6_errors.png",
        "S2_motion.png",
    ]
    assert "chapter" in out and "S2" in out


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
        (["run", "--urdf", "/nonexistent.urdf"], 1, "URDF file not found"),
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
