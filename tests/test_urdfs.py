"""Public URDFs nobody on the team wrote (tests/data/urdf): the newcomer's first command on each.

``zdpin run --urdf FILE --path circle --duration 2`` with no ``--frame`` and no ``--q0`` must pick a tool
frame and a start that work, and track the 10 cm circle to within 1 mm.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from zdpin.cli import main
from zdpin.errors import ZdpinWarning
from zdpin.robot import load_robot
from zdpin.robot.reference import MARGIN
from zdpin.robot.tree import AmbiguousFrameError

DATA = Path(__file__).resolve().parent / "data" / "urdf"
XACRO = DATA / "xacro" / "abb_irb2400_support" / "urdf" / "irb2400.xacro"

# file, expected default tool frame, xfail reason (None: must pass today)
ARMS = [
    ("kuka_iiwa14.urdf", "iiwa_link_ee", None),  # 7 DoF, singular zero configuration
    ("ur5e.urdf", "tool0", None),  # UR-type 6 DoF
    ("kinova_gen3.urdf", "end_effector_link", None),  # continuous joints; a camera is the last frame
    ("kinova_gen3_robotiq_2f85.urdf", "end_effector_link", None),  # mimic joints (Robotiq 2F-85)
    ("open_manipulator.urdf", "end_effector_link", None),  # a prismatic gripper with a mimic jaw
    ("abb_irb120.urdf", "tool0", None),
    ("abb_irb2400.urdf", "tool0", None),
    ("kuka_kr16_2.urdf", "tool0", None),
    ("sawyer.urdf", "right_hand", None),  # a head chain beside the arm
    ("xacro/abb_irb2400_support/urdf/irb2400.xacro", "tool0", None),  # xacro with $(find pkg)
]


def _run(tmp_path: Path, *args: str) -> tuple[int, dict]:
    out = tmp_path / "r.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)  # their meshes are not shipped
        code = main(["run", *args, "--path", "circle", "--duration", "2", "--no-progress", "--json", str(out)])
    return code, json.loads(out.read_text()) if out.exists() else {}


def _params() -> list:
    out = []
    for file, frame, reason in ARMS:
        marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
        out.append(pytest.param(file, frame, marks=marks, id=file.split("/")[-1]))
    return out


@pytest.mark.parametrize(("file", "frame"), _params())
def test_newcomers_first_command_tracks_the_circle(tmp_path: Path, file: str, frame: str) -> None:
    code, rec = _run(tmp_path, "--urdf", str(DATA / file))
    assert rec["path"]["radius"] == pytest.approx(0.1)
    assert f"on {frame!r}" in rec["robot"]
    assert (code, rec["status"]) == (0, "ok"), rec.get("error")
    assert rec["max_error"] < 1e-3


def test_the_ur5e_from_its_zero_configuration(tmp_path: Path) -> None:
    """From its stretched zero pose the chapter models' X drifts off J+; re-anchoring brings it back."""
    code, rec = _run(tmp_path, "--urdf", str(DATA / "ur5e.urdf"), "--q0", "0,0,0,0,0,0")
    assert (code, rec["status"]) == (0, "ok") and rec["max_error"] < 1e-3


@pytest.mark.parametrize(("file", "frame"), [(f, fr) for f, fr, _ in ARMS])
def test_default_tool_frame_and_a_reference_with_full_rank(file: str, frame: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        robot = load_robot(DATA / file)
    assert robot.frame == frame
    s = np.linalg.svd(robot.jacobian(robot.q_reference), compute_uv=False)
    assert s[-1] / s[0] >= MARGIN
    assert robot.reference_source.split(" ")[0] in ("zero", "middle", "search:")


def test_the_iiwa_zero_pose_is_singular_so_the_search_chooses() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        robot = load_robot(DATA / "kuka_iiwa14.urdf")
        again = load_robot(DATA / "kuka_iiwa14.urdf")
    s = np.linalg.svd(robot.jacobian(robot.q_from_angles(np.zeros(7))), compute_uv=False)
    assert s[-1] < 1e-9  # straight up: singular
    assert robot.reference_source.startswith("search: the best-conditioned of 512 seeded samples")
    assert "zero configuration: σ_min(J) = " in robot.reference_source
    np.testing.assert_array_equal(again.q_reference, robot.q_reference)


# -- branched trees ------------------------------------------------------------------------------------


def test_a_humanoid_has_no_single_tool_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(AmbiguousFrameError) as info:
        load_robot(DATA / "unitree_h1.urdf")
    tips = sorted(t for v in info.value.candidates.values() for t in v)
    assert tips == ["left_ankle_link", "left_elbow_link", "right_ankle_link", "right_elbow_link"]
    msg = str(info.value)
    assert "branched tree with 4 chains of 5 moving joints" in msg and "--frame" in msg
    code, _ = _run(tmp_path, "--urdf", str(DATA / "unitree_h1.urdf"))
    err = capsys.readouterr().err
    assert code != 0 and "Candidate tip frames: chain 1 (5 joints left_hip_yaw_joint … left_ankle_joint)" in err


@pytest.mark.parametrize("frame", ["right_elbow_link", "left_ankle_link"])
def test_a_humanoid_tracks_with_a_frame_given(tmp_path: Path, frame: str) -> None:
    code, rec = _run(tmp_path, "--urdf", str(DATA / "unitree_h1.urdf"), "--frame", frame)
    assert (code, rec["status"]) == (0, "ok") and rec["max_error"] < 1e-3


# -- inspect ---------------------------------------------------------------------------------------------


def test_inspect_prints_joints_chains_frames_reference_and_meshes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "--urdf", str(DATA / "kinova_gen3_robotiq_2f85.urdf")]) == 0
    out = capsys.readouterr().out
    assert "joint_1                          continuous  unlimited" in out
    assert "right_inner_finger_joint" in out and "mimics finger_joint (× -1 + 0)" in out
    assert "1. 7 joints joint_1 … joint_7: tip frames bracelet_link, end_effector_link" in out
    assert "default tool frame: end_effector_link  (named like a tool" in out
    assert "camera_depth_frame (a sensor)" in out
    assert "reference configuration: search:" in out and "sigma_min(J) = " in out
    assert "meshes: 18 files named, 0 found, 18 missing" in out


def test_inspect_a_branched_tree_lists_the_candidates(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "--urdf", str(DATA / "unitree_h1.urdf")]) == 0
    out = capsys.readouterr().out
    assert "default tool frame: none, the tree is branched" in out and "right_elbow_link" in out
    assert "reference configuration" not in out


def test_inspect_a_named_robot(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "--robot", "panda"]) == 0
    out = capsys.readouterr().out
    assert "default tool frame: panda_hand_tcp" in out
    assert "reference configuration: SRDF state 'default' of panda.srdf" in out
    assert "panda_finger_joint2" in out and "mimics panda_finger_joint1" in out


# -- xacro -----------------------------------------------------------------------------------------------


def test_xacro_without_the_extra_is_one_clear_line(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "xacro", None)
    assert main(["run", "--urdf", str(XACRO), "--duration", "0.1", "--no-progress"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'zdpin[xacro]'" in err


def test_xacro_args_and_missing_packages(tmp_path: Path) -> None:
    pytest.importorskip("xacro")
    from zdpin.errors import ConfigError, RobotFileError
    from zdpin.robot.xacro import parse_xacro_args

    with pytest.raises(ConfigError, match="--xacro-arg must be NAME:=VALUE, got 'prefix'"):
        parse_xacro_args(["prefix"])
    arm = tmp_path / "arm.urdf.xacro"
    arm.write_text(
        '<robot name="a" xmlns:xacro="http://ros.org/wiki/xacro"><xacro:arg name="prefix" default=""/>'
        '<xacro:include filename="$(find abb_irb2400_support)/urdf/irb2400_macro.xacro"/>'
        '<xacro:abb_irb2400 prefix="$(arg prefix)"/></robot>'
    )
    with pytest.raises(RobotFileError, match=r"\$\(find abb_irb2400_support\) found no package.*--package-dir"):
        load_robot(arm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        robot = load_robot(arm, package_dirs=[DATA / "xacro"], xacro_args={"prefix": "left_"})
    assert robot.frame == "left_tool0" and robot.joint_names[0] == "left_joint_1"


def test_xacro_arg_on_the_command_line(tmp_path: Path) -> None:
    pytest.importorskip("xacro")
    arm = tmp_path / "arm.urdf.xacro"
    arm.write_text(
        '<robot name="a" xmlns:xacro="http://ros.org/wiki/xacro"><xacro:arg name="prefix" default=""/>'
        '<xacro:include filename="$(find abb_irb2400_support)/urdf/irb2400_macro.xacro"/>'
        '<xacro:abb_irb2400 prefix="$(arg prefix)"/></robot>'
    )
    code, rec = _run(tmp_path, "--urdf", str(arm), "--package-dir", str(DATA / "xacro"), "--xacro-arg", "prefix:=r_")
    assert code == 0 and "on 'r_tool0'" in rec["robot"]


def test_first_command_from_another_folder_in_a_subprocess(tmp_path: Path) -> None:
    """The installed entry point, a relative URDF path, another working directory."""
    rel = os.path.relpath(DATA / "kinova_gen3.urdf", tmp_path)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.run(
        [sys.executable, "-m", "zdpin", "run", "--urdf", rel, "--path", "circle", "--duration", "0.5", "--no-progress"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "status ok" in proc.stdout and "on 'end_effector_link'" in proc.stdout


# -- meshes ------------------------------------------------------------------------------------------------

STL = DATA / "meshes" / "link_5.stl"


def _arm(visuals: dict[str, str], collision: str | None = None) -> str:
    """A two-joint arm whose links show the given mesh URIs (and one collision mesh on link1)."""

    def link(name: str) -> str:
        vis = f'<visual><geometry><mesh filename="{visuals[name]}"/></geometry></visual>' if name in visuals else ""
        col = f'<collision><geometry><mesh filename="{collision}"/></geometry></collision>' if collision else ""
        return f'<link name="{name}">{vis}{col if name == "link1" else ""}</link>'

    joint = (
        '<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/><origin xyz="{x} 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="5"/></joint>'
    )
    return (
        '<robot name="arm">'
        + "".join(link(n) for n in ("base_link", "link1", "link2", "tool0"))
        + joint.format(n="joint1", p="base_link", c="link1", x=0.0)
        + joint.format(n="joint2", p="link1", c="link2", x=0.5)
        + '<joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool0"/>'
        '<origin xyz="0.5 0 0"/></joint></robot>'
    )


def _mesh_entities(rrd: Path) -> set[str]:
    import rerun as rr

    out = set()
    for chunk in rr.chunk.RrdReader(rrd).stream():
        if "/visual_geometries/" in chunk.entity_path and "Asset3D:blob" in chunk.to_record_batch().schema.names:
            out.add(chunk.entity_path.split("/visual_geometries/")[1].split("/")[0])  # the link
    return out


def test_only_real_meshes_go_into_a_recording_made_from_another_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "robots" / "meshes").mkdir(parents=True)
    (tmp_path / "robots" / "meshes" / "link_5.stl").write_bytes(STL.read_bytes())
    pkg = tmp_path / "pkgs" / "demo_description" / "meshes"
    pkg.mkdir(parents=True)
    (pkg / "link_5.stl").write_bytes(STL.read_bytes())
    fake = tmp_path / "notes.stl"
    fake.write_text("solid? no: hello secret-token-42\n")
    arm = tmp_path / "robots" / "arm" / "arm.urdf"
    arm.parent.mkdir()
    arm.write_text(
        _arm(
            {
                "base_link": str(fake),  # an absolute path to a file that is not a mesh
                "link1": "../meshes/link_5.stl",  # relative to the URDF's folder
                "link2": "package://demo_description/meshes/link_5.stl",  # through --package-dir
                "tool0": "file:///etc/passwd",
            }
        )
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    args = ["run", "--urdf", os.path.relpath(arm), "--package-dir", os.path.relpath(tmp_path / "pkgs")]
    code = main([*args, "--task", "planar", "--duration", "0.2", "--no-progress", "--save", "out.rrd"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "not found" not in err  # every file resolves; two of them are not meshes
    assert "leaves out 2 file(s) the URDF names that are not meshes" in err
    assert str(fake) in err and "file:///etc/passwd" in err
    assert _mesh_entities(elsewhere / "out.rrd") == {"link1", "link2"}
    data = (elsewhere / "out.rrd").read_bytes()
    assert b"secret-token-42" not in data and b"root:x:0" not in data


def test_is_mesh_file_checks_extension_and_content(tmp_path: Path) -> None:
    from zdpin.robot.meshes import is_mesh_file

    assert is_mesh_file(STL)
    cases = {
        "ascii.stl": b"solid t\nfacet normal 0 0 1\nendsolid t\n",
        "cube.obj": b"# cube\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        "s.dae": b'<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema"/>',
        "s.gltf": b'{"asset": {"version": "2.0"}}',
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        assert is_mesh_file(tmp_path / name), name
    glb = b"glTF" + (2).to_bytes(4, "little") + (20).to_bytes(4, "little") + b"\0" * 8
    (tmp_path / "s.glb").write_bytes(glb)
    assert is_mesh_file(tmp_path / "s.glb")
    bad = {
        "passwd.stl": b"root:x:0:0:root:/root:/bin/bash\n",
        "x.dae": b"<html/>",
        "cut.dae": b'<?xml version="1.0"?><COLLADA><asset></COLLADA>',  # the root is right, the XML is not
        "x.obj": b"hello world\n",
    }
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
        assert not is_mesh_file(tmp_path / name), name
    assert not is_mesh_file(Path("/etc/passwd"))
    (tmp_path / "mesh.txt").write_bytes(STL.read_bytes())
    assert not is_mesh_file(tmp_path / "mesh.txt")  # the content is right, the extension is not


def test_one_warning_lists_each_missing_mesh_once(tmp_path: Path) -> None:
    arm = tmp_path / "arm.urdf"
    arm.write_text(_arm({"link1": "package://nowhere/a.stl", "link2": "b.stl"}, collision="package://nowhere/a.stl"))
    with pytest.warns(ZdpinWarning) as caught:
        load_robot(arm)
    texts = [str(w.message) for w in caught if "mesh" in str(w.message)]
    assert len(texts) == 1
    assert "2 mesh file(s) not found (package://nowhere/a.stl, b.stl)" in texts[0] and "--package-dir" in texts[0]


@pytest.mark.parametrize("variable", ["ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"])
def test_packages_found_through_the_environment_do_not_warn(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, variable: str
) -> None:
    root = tmp_path / ("share" if variable == "AMENT_PREFIX_PATH" else "src")
    (root / "demo" / "meshes").mkdir(parents=True)
    (root / "demo" / "meshes" / "m.stl").write_bytes(STL.read_bytes())
    arm = tmp_path / "elsewhere" / "arm.urdf"
    arm.parent.mkdir()
    arm.write_text(_arm({"link1": "package://demo/meshes/m.stl"}))
    monkeypatch.setenv(variable, str(tmp_path if variable == "AMENT_PREFIX_PATH" else root))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZdpinWarning)
        robot = load_robot(arm)
    assert robot.resolve_uri("package://demo/meshes/m.stl") == (root / "demo" / "meshes" / "m.stl").resolve()


def test_q0_and_lock_in_joint_terms_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gen3 = str(DATA / "kinova_gen3.urdf")
    code, rec = _run(tmp_path, "--urdf", gen3, "--q0", "0.1,-0.3,0.2,1.0,0.4,-0.6,0.7")  # 7 joints, 7 values
    assert (code, rec["status"]) == (0, "ok") and rec["max_error"] < 1e-3
    code, rec = _run(tmp_path, "--urdf", gen3, "--lock", "joint_7=0.5")  # a continuous joint, one angle
    assert code == 0 and rec["settings"]["locked"] == {"joint_7": 0.5}
    capsys.readouterr()
    code, _ = _run(tmp_path, "--urdf", gen3, "--q0", "1,0,0,0,0,0,0,0,0,0,0,0")
    assert code == 2 and "--q0 must have 7 values, got 12 (one per joint: joint_1, joint_2" in capsys.readouterr().err


def test_inspect_prints_the_tree(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "--urdf", str(DATA / "sawyer.urdf")]) == 0
    out = capsys.readouterr().out
    assert "      right_j0 (revolute) → right_l0\n        head_pan (revolute) → head\n" in out
    assert "2. right_j0 → head_pan: tip frames head, screen" in out


@pytest.mark.parametrize(
    ("relative", "frame"),
    [
        ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),  # prismatic fingers, mimic
        ("z1_description/urdf/z1.urdf", "gripperStator"),  # a revolute gripper joint at the end
        ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),  # gripper_link is the wrist's child
        ("talos_data/robots/talos_left_arm.urdf", "gripper_left_base_link"),  # behind a force-torque sensor
        ("tiago_description/robots/tiago.urdf", "hand_tool_link"),  # a mobile base, a head, a hand
        ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    ],
)
def test_default_frames_of_example_robot_data_files_given_as_paths(relative: str, frame: str) -> None:
    from zdpin.robot import example_robot_data_share

    path = example_robot_data_share() / "example-robot-data" / "robots" / relative
    assert _quiet(path).frame == frame


def test_an_srdf_state_beside_a_plain_urdf_must_pass_the_rank_test() -> None:
    from zdpin.robot import example_robot_data_share

    robot = _quiet(example_robot_data_share() / "example-robot-data" / "robots" / "z1_description/urdf/z1.urdf")
    assert robot.reference_source.startswith("middle of the joint limits")
    assert "SRDF state 'home' of z1.srdf: σ_min(J) = 0.056, σ_min/σ_max = 0.13 < 0.2" in robot.reference_source


def _quiet(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        return load_robot(path)


def test_inspect_names_files_that_are_not_meshes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "m.stl").write_bytes(STL.read_bytes())
    arm = tmp_path / "arm.urdf"
    arm.write_text(_arm({"link1": "m.stl", "link2": "file:///etc/passwd", "tool0": "gone.obj"}))
    assert main(["inspect", "--urdf", str(arm)]) == 0
    out = capsys.readouterr().out
    assert "meshes: 3 files named, 2 found, 1 missing" in out and "missing: gone.obj" in out
    assert "not a mesh (left out of recordings): file:///etc/passwd" in out
