"""The robot model: Pinocchio against the analytic planar arm and finite differences; bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from zdpin.errors import ConfigError, RobotFileError, RobotModelError, UnknownNameError, ZdpinError
from zdpin.planar import planar_jacobian, planar_tip, planar_urdf
from zdpin.robot import KNOWN_ROBOTS, Robot, load_robot, shipped_robots_dir

S1_Q0 = np.array([math.pi / 4, math.pi / 12, math.pi / 4, math.pi / 12, math.pi / 4])
S2_Q0 = np.array([math.pi / 6] * 3)
ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"


def test_shipped_urdfs_are_up_to_date() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("generate", ROBOTS_DIR / "generate.py")
    assert spec and spec.loader
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for file_name, text in gen.render().items():
        assert (ROBOTS_DIR / file_name).read_text(encoding="utf-8") == text, f"rerun robots/generate.py: {file_name}"


def test_shipped_robots_are_found() -> None:
    assert (shipped_robots_dir() / "planar5.urdf").is_file()


@pytest.mark.parametrize(("fixture", "n"), [("planar5", 5), ("planar3", 3)])
def test_planar_jacobian_matches_analytic(fixture: str, n: int, request: pytest.FixtureRequest, rng) -> None:
    robot: Robot = request.getfixturevalue(fixture)
    assert (robot.nq, robot.nv, robot.m) == (n, n, 2)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, n)
        f, J = robot.kinematics(q)
        np.testing.assert_allclose(J, planar_jacobian([1.0] * n, q), atol=1e-12)
        np.testing.assert_allclose(f, planar_tip([1.0] * n, q), atol=1e-12)


def test_tip_at_the_chapter_start(planar5: Robot, planar3: Robot) -> None:
    # five-link: angles π/4, π/3, 7π/12, 2π/3, 11π/12 summed over unit links
    phi = np.cumsum(S1_Q0)
    np.testing.assert_allclose(planar5.fk(S1_Q0), [np.cos(phi).sum(), np.sin(phi).sum()], atol=1e-12)
    # three-link: absolute angles π/6, π/3, π/2
    s3 = math.sqrt(3) / 2
    np.testing.assert_allclose(planar3.fk(S2_Q0), [s3 + 0.5 + 0.0, 0.5 + s3 + 1.0], atol=1e-12)


def _fd_check(robot: Robot, q: np.ndarray, v: np.ndarray, eps: float = 1e-6) -> None:
    _f0, J0 = robot.kinematics(q)
    fp, Jp = robot.kinematics(robot.integrate(q, v, eps))
    fm, Jm = robot.kinematics(robot.integrate(q, v, -eps))
    if robot.task == "pose":  # the orientation part: compare the world angular velocity
        Rp, Rm = pin.exp3(fp[3:]), pin.exp3(fm[3:])
        dw = pin.log3(Rp @ Rm.T) / (2 * eps)
        np.testing.assert_allclose(J0[3:] @ v, dw, atol=1e-6)
        np.testing.assert_allclose(J0[:3] @ v, (fp[:3] - fm[:3]) / (2 * eps), atol=1e-6)
    else:
        np.testing.assert_allclose(J0 @ v, (fp - fm) / (2 * eps), atol=1e-6)
    dJ = robot.jacobian_dot(q, v)
    np.testing.assert_allclose(dJ, (Jp - Jm) / (2 * eps), atol=1e-6)


@pytest.mark.parametrize("task", ["position", "pose"])
@pytest.mark.parametrize("fixture", ["panda", "kinova"])
def test_jacobian_and_jdot_match_finite_differences(fixture: str, task: str, rng) -> None:
    robot = load_robot(fixture, task=task)
    for _ in range(5):
        v = rng.normal(size=robot.nv)
        q = robot.integrate(robot.q_reference, rng.normal(size=robot.nv), 0.3)
        _fd_check(robot, q, v)


def test_kinova_has_continuous_joints(kinova: Robot) -> None:
    assert (kinova.nq, kinova.nv) == (9, 6)
    q = kinova.integrate(kinova.q_reference, np.full(6, 10.0), 1.0)  # many turns: stays on the circle
    cs = q[[0, 1]]
    assert abs(cs @ cs - 1.0) < 1e-12


def test_panda_fingers_locked(panda: Robot) -> None:
    assert panda.nv == 7
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert "panda_finger_joint1" not in panda.joint_names


def test_lock_at_value() -> None:
    free = load_robot("planar3", lock={})
    locked = load_robot("planar3", lock={"joint2": 0.5})
    assert locked.nv == 2 and locked.locked == {"joint2": 0.5}
    np.testing.assert_allclose(locked.fk(np.array([0.1, 0.2])), free.fk(np.array([0.1, 0.5, 0.2])), atol=1e-12)


@pytest.mark.parametrize("name", list(KNOWN_ROBOTS))
def test_every_named_arm_loads_with_full_row_rank(name: str) -> None:
    robot = load_robot(name)
    assert robot.frame == KNOWN_ROBOTS[name].frame
    J = robot.jacobian(robot.q_reference)
    assert J.shape == (robot.m, robot.nv)
    assert np.linalg.matrix_rank(J) == robot.m
    assert robot.singular_values(J)[-1] > 1e-2
    assert not np.any(robot.limit_violations(robot.q_reference))


def test_meshes_resolve_for_example_robot_data(panda: Robot) -> None:
    uris = panda.mesh_uris()
    assert uris and all(u.startswith("package://") for u in uris)
    assert panda.missing_meshes() == []


def test_tasks_have_their_dimensions() -> None:
    assert load_robot("panda", task="planar").m == 2
    assert load_robot("panda", task="position").m == 3
    assert load_robot("panda", task="pose").m == 6


def test_manipulability_and_singular_values(planar5: Robot) -> None:
    J = planar5.jacobian(S1_Q0)
    s = planar5.singular_values(J)
    assert planar5.manipulability(J) == pytest.approx(math.sqrt(np.linalg.det(J @ J.T)))
    assert s[0] >= s[1] > 0


# -- bad input ------------------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RobotFileError, match="not found"):
        load_robot(tmp_path / "nope.urdf")


def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.urdf"
    p.write_text("  \n")
    with pytest.raises(RobotFileError, match="empty"):
        load_robot(p)


def test_malformed_xml_names_the_parser_reason(tmp_path: Path) -> None:
    p = tmp_path / "bad.urdf"
    p.write_text(planar_urdf([1.0, 1.0]).replace("</robot>", ""))
    with pytest.raises(RobotFileError, match=r"malformed URDF XML .*(no element found|line \d+)"):
        load_robot(p)


def test_urdfdom_reason_is_in_the_message(tmp_path: Path) -> None:
    p = tmp_path / "badjoint.urdf"
    p.write_text(planar_urdf([1.0, 1.0]).replace('type="revolute"', 'type="twisty"', 1))
    with pytest.raises(RobotFileError) as info:
        load_robot(p)
    assert "twisty" in str(info.value) or "type" in str(info.value).lower()


def test_unknown_frame_lists_the_frames() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown frame 'tool'.*end_effector"):
        load_robot("planar5", frame="tool")


def test_unknown_joint_lists_the_joints() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown joint 'elbow'.*joint1, joint2"):
        load_robot("planar3", lock=["elbow"])


def test_unknown_robot_lists_the_names() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown robot 'pandax'.*planar5.*panda"):
        load_robot("pandax")


def test_unknown_task() -> None:
    with pytest.raises(ConfigError, match=r"unknown task 'orient'.*planar, position, pose"):
        load_robot("planar5", task="orient")


def test_floating_base_is_refused(tmp_path: Path) -> None:
    text = planar_urdf([1.0, 1.0]).replace(
        '<link name="base_link">',
        '<link name="world"/>\n  <joint name="float" type="floating">'
        '<parent link="world"/><child link="base_link"/></joint>\n  <link name="base_link">',
        1,
    )
    p = tmp_path / "floating.urdf"
    p.write_text(text)
    with pytest.raises(RobotModelError, match="floating-base"):
        load_robot(p)


def test_frame_moved_by_no_joint() -> None:
    with pytest.raises(RobotModelError, match="no joint moves it"):
        load_robot("planar3", frame="base_link")


@pytest.mark.parametrize("q", [[0.1, 0.2], [0.1, math.nan, 0.3], [0.1, 0.2, math.inf]])
def test_bad_configuration(planar3: Robot, q: list[float]) -> None:
    with pytest.raises(ConfigError, match=r"q must (have 3 values|be finite)"):
        planar3.check_q(q)


def test_all_errors_share_a_base() -> None:
    for cls in (ConfigError, RobotFileError, RobotModelError, UnknownNameError):
        assert issubclass(cls, ZdpinError)
