"""Joint values in joint terms in every output (exports, JSON, summary, plots), exit codes of bad robots.

Issue 14 items 6, 7 (robot-model errors exit 2, one table of exit codes), 9 (the start's conditioning
at the actual q0) and the record of the chosen tool frame and reference configuration.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from zdpin.cli import EXIT_USAGE, main
from zdpin.cli.parser import EXIT_CODES
from zdpin.control import RunOptions, RunResult, run
from zdpin.errors import ZdpinWarning
from zdpin.io import EXPORT_FORMATS, export_timeseries, joint_column_names, timeseries
from zdpin.paths import make_path
from zdpin.robot import Robot, load_robot

URDF = Path(__file__).parent / "data" / "urdf"
GEN3 = URDF / "kinova_gen3.urdf"
SHORT = ["--duration", "0.05", "--no-progress"]


@pytest.fixture(scope="module")
def gen3() -> Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)  # its meshes are not shipped
        return load_robot(GEN3)


@pytest.fixture(scope="module")
def gen3_run(gen3: Robot) -> RunResult:
    """A short run on the Gen3 from a start whose continuous joints are far from 0 (angles near ±π too)."""
    q0 = gen3.q_from_angles(np.array([3.0, 0.6, -2.9, -1.4, 2.5, -1.2, -3.1]))
    path = make_path("circle", gen3.fk(q0), 0.05, 0.05)
    return run(gen3, path, "tdtzd-u", q0=q0, options=RunOptions(duration=0.05, progress=False))


def _read(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k].reshape(-1) if z[k].ndim == 1 else z[k] for k in z.files}
    if path.suffix == ".mat":
        from scipy.io import loadmat

        return {k: v.reshape(-1) if v.shape[1:] == (1,) else v for k, v in loadmat(path).items() if k[:2] != "__"}
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]]).reshape(len(lines) - 1, len(names))
    return {n: rows[:, i] for i, n in enumerate(names)}


def _first(result: RunResult, n: int) -> RunResult:
    cut = {k: v[:n] for k, v in dataclasses.asdict(result).items() if isinstance(v, np.ndarray) and v.ndim >= 1}
    cut["residuals"] = {k: v[:n] for k, v in result.residuals.items()}
    return dataclasses.replace(result, **cut, steps_done=n)


# -- exports -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", EXPORT_FORMATS)
def test_gen3_export_has_one_column_per_joint(tmp_path: Path, gen3: Robot, gen3_run: RunResult, suffix: str) -> None:
    """Continuous joints: one column per joint, named after it, holding the joint's angle (not cos, sin)."""
    assert gen3.nq == 11 and gen3.nv == 7
    back = _read(export_timeseries(gen3_run, tmp_path / f"g{suffix}", gen3))
    q_cols = [k for k in back if k.startswith("q_")]
    qdot_cols = [k for k in back if k.startswith("qdot_")]
    assert q_cols == [f"q_{n}" for n in gen3.joint_names] == [f"q_joint_{i}" for i in range(1, 8)]
    assert qdot_cols == [f"qdot_{n}" for n in gen3.joint_names]
    assert "q" not in back and "q_0" not in back and "q_10" not in back
    angles = gen3.angles(gen3_run.q)
    for i, name in enumerate(gen3.joint_names):
        np.testing.assert_allclose(back[f"q_{name}"], angles[:, i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(back[f"qdot_{name}"], gen3_run.qdot[:, i], rtol=0, atol=1e-15)
    # the angles are the joint's own: they rebuild Pinocchio's q, and the start is the one given
    np.testing.assert_allclose(gen3.q_from_angles(angles[0]), gen3_run.q[0], atol=1e-12)
    assert back["q_joint_1"][0] == pytest.approx(3.0) and back["q_joint_7"][0] == pytest.approx(-3.1)


@pytest.mark.parametrize("suffix", EXPORT_FORMATS)
@pytest.mark.parametrize("n", [0, 1])
def test_zero_and_one_step_exports_in_joint_terms(
    tmp_path: Path, gen3: Robot, gen3_run: RunResult, suffix: str, n: int
) -> None:
    """A run stopped at 0 or 1 samples still exports every joint column, in every format."""
    result = _first(gen3_run, n)
    back = _read(export_timeseries(result, tmp_path / f"s{suffix}", gen3))
    for name in gen3.joint_names:
        assert back[f"q_{name}"].size == n and back[f"qdot_{name}"].size == n
    if n:
        np.testing.assert_allclose(back["q_joint_3"], gen3.angles(result.q)[:, 2])


def test_io_takes_its_columns_from_the_run(gen3: Robot, gen3_run: RunResult) -> None:
    """The exports are RunResult.columns() (one SERIES declaration): every column but q and qdot as it is."""
    cols, ts = gen3_run.columns(), timeseries(gen3_run, gen3)
    assert [k for k in ts if not k.startswith(("q_", "qdot_"))] == [k for k in cols if k not in ("q", "qdot")]
    assert "nullspace_norm" in ts  # a series io never listed by hand
    gen3_run.guard = np.arange(gen3_run.t.size, dtype=float)  # a new series, as if declared in SERIES
    import zdpin.control.records as records

    extra = records.Series("guard", "", "")
    old = records.SERIES
    records.SERIES = (*old, extra)
    try:
        assert np.array_equal(timeseries(gen3_run, gen3)["guard"], gen3_run.guard)
    finally:
        records.SERIES = old


def test_joint_names_from_the_settings_without_a_robot(gen3: Robot, gen3_run: RunResult) -> None:
    """A run names its joints in its settings, so it exports in joint terms without the robot; else q stays."""
    assert gen3_run.settings["joint_names"] == list(gen3.joint_names)
    ts = timeseries(gen3_run)
    np.testing.assert_allclose(np.column_stack([ts[f"q_{n}"] for n in gen3.joint_names]), gen3.angles(gen3_run.q))
    settings = {k: v for k, v in gen3_run.settings.items() if k not in ("joint_names", "coordinate_names")}
    plain = timeseries(dataclasses.replace(gen3_run, settings=settings))
    assert "q" in plain and plain["q"].shape[1] == 11


def test_column_names_are_safe_and_distinct() -> None:
    assert joint_column_names(["joint-1", "joint_1", "a.b", ""]) == ["joint_1", "joint_1_1", "a_b", "joint3"]


@pytest.mark.parametrize("suffix", EXPORT_FORMATS)
def test_planar5_cli_export_is_named_after_its_joints(
    tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / f"p{suffix}"
    js = tmp_path / "p.json"
    assert main(["run", "--robot", "planar5", *SHORT, "--export", str(out), "--json", str(js)]) == 0
    capsys.readouterr()
    back = _read(out)
    names = [f"joint{i}" for i in range(1, 6)]
    assert [k for k in back if k.startswith("q_")] == [f"q_{n}" for n in names]
    assert [k for k in back if k.startswith("qdot_")] == [f"qdot_{n}" for n in names]
    rec = json.loads(js.read_text())
    assert rec["joint_names"] == names
    assert [back[f"q_{n}"][0] for n in names] == pytest.approx([rec["q0"][n] for n in names])


# -- the JSON record and the summary -------------------------------------------------------------------


def test_gen3_json_and_summary_in_joint_terms(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--q0 in angles comes back in the JSON by joint name; the frame and reference are stated with why."""
    js, csv = tmp_path / "g.json", tmp_path / "g.csv"
    q0 = [2.0, 0.5, -3.0, -1.5, 1.0, -1.0, 3.1]
    code = main(
        ["run", "--urdf", str(GEN3), "--q0", ",".join(map(str, q0)), *SHORT, "--json", str(js), "--export", str(csv)]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    rec = json.loads(js.read_text())
    names = [f"joint_{i}" for i in range(1, 8)]
    assert rec["joint_names"] == names and list(rec["q0"]) == names
    assert list(rec["q0"].values()) == pytest.approx(q0) and rec["q0_source"] == "given"
    assert rec["settings"]["q0"] == rec["q0"]  # no (cos, sin) pair in the record
    assert rec["reference"]["source"].startswith("search") and len(rec["reference"]["q"]) == 7
    assert rec["tool_frame"] == {
        "name": "end_effector_link",
        "reason": "named like a tool ('end_?effector') at the end of the longest chain",
    }
    back = _read(csv)
    assert [back[f"q_{n}"][0] for n in names] == pytest.approx(q0)
    assert "tool frame 'end_effector_link': named like a tool" in out
    assert "reference configuration: search: the best-conditioned of 512 seeded samples" in out
    assert "q0 (given): joint_1 = 2, joint_2 = 0.5" in out


def test_default_start_is_said_to_be_the_reference(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js = tmp_path / "p.json"
    assert main(["run", "--robot", "panda", *SHORT, "--json", str(js)]) == 0
    out = capsys.readouterr().out
    rec = json.loads(js.read_text())
    assert rec["q0_source"] == "the reference configuration" and rec["q0"] == rec["reference"]["q"]
    assert rec["reference"]["source"] == "SRDF state 'default' of panda.srdf"
    assert rec["tool_frame"]["reason"] == "the default of the named robot 'panda'"
    assert "reference configuration: SRDF state 'default' of panda.srdf" in out


# -- plots ---------------------------------------------------------------------------------------------


def test_joint_figure_is_labelled_and_drawn_in_joint_terms(gen3: Robot, gen3_run: RunResult) -> None:
    from zdpin.plots import joint_figure, pyplot

    fig = joint_figure(gen3_run, robot=gen3)
    try:
        ax1, ax2 = fig.axes[:2]
        assert [ln.get_label() for ln in ax1.lines] == gen3.joint_names
        assert [ln.get_label() for ln in ax2.lines] == gen3.joint_names
        np.testing.assert_allclose(ax1.lines[6].get_ydata(), gen3.angles(gen3_run.q)[:, 6])
    finally:
        pyplot().close(fig)


# -- exit codes of bad robots --------------------------------------------------------------------------

_LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
_LOOP = f"""<robot name="loop"><link name="a"/><link name="b"/><link name="c"/>
<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>{_LIMIT}</joint>
<joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/>{_LIMIT}</joint>
<joint name="j3" type="revolute"><parent link="c"/><child link="b"/><axis xyz="0 0 1"/>{_LIMIT}</joint></robot>"""
_FIXED = """<robot name="still"><link name="a"/><link name="b"/>
<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"""


@pytest.mark.parametrize(
    ("text", "args", "message"),
    [
        (_LOOP, [], "has a kinematic loop: link 'b' is the child of joint 'j1' and of joint 'j3'"),
        ('<robot name="x"><link name="a"/><joint name="j"', [], "malformed URDF XML in "),
        (_FIXED, [], "no moving joint"),
        (None, ["--frame", "no_such_frame"], "unknown frame 'no_such_frame'"),
        (None, ["--lock", "no_such_joint"], "no_such_joint"),
    ],
)
def test_bad_robots_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str | None, args: list[str], message: str
) -> None:
    urdf = tmp_path / "bad.urdf"
    if text is None:
        urdf = URDF / "kuka_iiwa14.urdf"
    else:
        urdf.write_text(text)
    code = main(["run", "--urdf", str(urdf), *args, *SHORT])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("zdpin: error:")]
    assert code == EXIT_USAGE == 2, err
    assert len(lines) == 1 and message in lines[0], err
    assert "Traceback" not in err


def test_branched_tree_without_frame_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--urdf", str(URDF / "unitree_h1.urdf"), *SHORT])
    err = capsys.readouterr().err
    assert code == 2 and "branched tree" in err and "right_elbow_link" in err


def test_missing_example_robot_data_style_error_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown robot name is bad input too (exit 2), named with what is allowed."""
    code = main(["run", "--robot", "no_such_robot", *SHORT])
    err = capsys.readouterr().err
    assert code == 2 and "no_such_robot" in err


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["compare", "--help"]])
def test_help_states_the_exit_codes(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert EXIT_CODES.strip().splitlines()[0] in out
    for line in ("2    bad input: an option, a file, a robot model, a path", "1    a run failed", "3    tracking lost"):
        assert line in out


# -- item 9: the start's conditioning is the actual q0's -----------------------------------------------


def test_start_diagnostics_use_the_actual_q0() -> None:
    """σ_min and the manipulability at step 0, and the singular-start event, are those of the q0 given."""
    robot = load_robot("planar5")
    good = robot.q_reference
    J_ref = robot.jacobian(good)
    stretched = np.zeros(robot.nv)  # planar5 stretched out: singular
    assert robot.manipulability(robot.jacobian(stretched)) < 1e-12 < robot.manipulability(J_ref)
    other = good + 0.3
    for q0 in (other, stretched):
        path = make_path("circle", robot.fk(q0), 0.02, 0.01)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZdpinWarning)  # the stretched start is near-singular: damped
            res = run(robot, path, "tdtzd-u", q0=q0, options=RunOptions(duration=0.02, progress=False))
        J0 = robot.jacobian(q0)
        assert res.manipulability[0] == pytest.approx(robot.manipulability(J0), abs=1e-9)
        assert res.sigma_min[0] == pytest.approx(np.linalg.svd(J0, compute_uv=False)[-1], abs=1e-9)
        assert (res.event_count("singular-start") > 0) == (q0 is stretched)
    assert not math.isclose(robot.manipulability(robot.jacobian(other)), robot.manipulability(J_ref))


def test_cli_singular_q0_is_reported_at_q0(capsys: pytest.CaptureFixture[str]) -> None:
    """The reference is well conditioned; a singular --q0 is what `--on-singular stop` reports."""
    code = main(["run", "--robot", "planar5", "--q0", "0,0,0,0,0", "--on-singular", "stop", *SHORT])
    err = capsys.readouterr().err
    assert code == 1 and "singular" in err and "sigma_min(J) = 0" in err, err


def test_mimic_and_locked_joints_are_left_out_of_the_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Gen3 + Robotiq 2F-85: the gripper's mimic followers get no column; a locked joint neither."""
    urdf = URDF / "kinova_gen3_robotiq_2f85.urdf"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        robot = load_robot(urdf)
    assert robot.nv == 8 and len(robot.joint_names) == 8
    out, js = tmp_path / "m.csv", tmp_path / "m.json"
    code = main(["run", "--urdf", str(urdf), "--lock", "joint_7=0.5", *SHORT, "--export", str(out), "--json", str(js)])
    capsys.readouterr()
    assert code == 0
    header = out.read_text().splitlines()[0].split(",")
    expected = [n for n in robot.joint_names if n != "joint_7"]
    assert [h for h in header if h.startswith("q_")] == [f"q_{n}" for n in expected]
    rec = json.loads(js.read_text())
    assert rec["joint_names"] == expected and rec["settings"]["locked"] == {"joint_7": 0.5}


def test_inspect_of_a_bad_robot_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf = tmp_path / "loop.urdf"
    urdf.write_text(_LOOP)
    code = main(["inspect", "--urdf", str(urdf)])
    err = capsys.readouterr().err
    assert code == 2 and "kinematic loop" in err and len(err.strip().splitlines()) == 1, err


def test_a_record_without_the_robot_is_unchanged(gen3_run: RunResult) -> None:
    rec = gen3_run.to_record(robot="gen3")
    assert "joint_names" not in rec and len(rec["settings"]["q0"]) == 11 and rec["robot"] == "gen3"
