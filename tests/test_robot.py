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


@pytest.mark.parametrize("fixture", ["panda", "planar5", "kinova"])
def test_joint_angles_are_one_value_per_velocity(fixture: str, request: pytest.FixtureRequest, rng) -> None:
    """The angles are q where every joint has one coordinate per velocity; atan2(sin, cos) for continuous ones."""
    robot: Robot = request.getfixturevalue(fixture)
    Q = np.array([robot.integrate(robot.q_reference, rng.uniform(-3, 3, robot.nv), 1.0) for _ in range(50)])
    angles = robot.joint_angles(Q)
    assert angles.shape == (50, robot.nv)
    np.testing.assert_array_equal(robot.joint_angles(Q[7]), angles[7])
    if robot.nq == robot.nv:
        np.testing.assert_array_equal(angles, Q)
        assert not np.shares_memory(angles, Q)
    for j in range(1, robot.model.njoints):  # each joint's angle turns it where its coordinates do
        joint = robot.model.joints[j]
        if joint.nq == 2:
            iq, iv = joint.idx_q, joint.idx_v
            np.testing.assert_allclose(np.cos(angles[:, iv]), Q[:, iq], atol=1e-12)
            np.testing.assert_allclose(np.sin(angles[:, iv]), Q[:, iq + 1], atol=1e-12)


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


# -- any URDF: mimic joints, joint values in joint terms, meshes, hostile files --------------------------

DATA = Path(__file__).resolve().parent / "data" / "urdf"
GEN3 = DATA / "kinova_gen3.urdf"
GRIPPER = DATA / "kinova_gen3_robotiq_2f85.urdf"


def _quiet_load(*args, **kwargs) -> Robot:
    import warnings

    from zdpin.errors import ZdpinWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZdpinWarning)
        return load_robot(*args, **kwargs)


def _plain_placement(text: str, values: dict[str, float], frame: str) -> pin.SE3:
    """Placement of ``frame`` on the model without mimic joints, every joint set by name."""
    plain = pin.buildModelFromXML(text)
    q = pin.neutral(plain)
    for name, v in values.items():
        j = plain.joints[plain.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q : j.idx_q + 2] = [math.cos(v), math.sin(v)]
        else:
            q[j.idx_q] = v
    data = plain.createData()
    pin.framesForwardKinematics(plain, data, q)
    return data.oMf[plain.getFrameId(frame)]


def test_mimic_followers_follow_their_leader() -> None:
    robot = _quiet_load(GRIPPER)
    assert (robot.nq, robot.nv) == (12, 8)  # 7 arm joints + the gripper's leader
    assert "right_inner_finger_joint" not in robot.joint_names and "finger_joint" in robot.joint_names
    angles = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.45])
    values = {k: float(v) for k, v in robot.urdf_joint_values(robot.q_from_angles(angles)).items()}
    assert values["right_inner_finger_joint"] == pytest.approx(-0.45) and values["left_inner_knuckle_joint"] == 0.45
    robot.fk(robot.q_from_angles(angles))
    for link in ("left_inner_finger", "right_inner_finger_pad"):
        got = robot.data.oMf[robot.model.getFrameId(link)]
        want = _plain_placement(robot.urdf.text, values, link)
        np.testing.assert_allclose(got.homogeneous, want.homogeneous, atol=1e-12)


def test_locking_a_leader_locks_its_followers() -> None:
    robot = _quiet_load(GRIPPER, lock={"finger_joint": 0.3})
    assert robot.nv == 7 and robot.locked["right_inner_finger_joint"] == pytest.approx(-0.3)
    q = robot.q_from_angles(np.full(7, 0.2))
    robot.fk(q)
    values = {f"joint_{i}": 0.2 for i in range(1, 8)} | {k: v for k, v in robot.locked.items() if k != "finger_joint"}
    values["finger_joint"] = 0.3
    want = _plain_placement(robot.urdf.text, values, "left_inner_finger")
    np.testing.assert_allclose(
        robot.data.oMf[robot.model.getFrameId("left_inner_finger")].homogeneous, want.homogeneous, atol=1e-12
    )
    with pytest.raises(ConfigError, match="mimics 'finger_joint': lock 'finger_joint' instead"):
        _quiet_load(GRIPPER, lock=["right_inner_finger_joint"])


def test_the_recording_animates_mimic_followers() -> None:
    import rerun as rr

    from zdpin.recording._urdf import log_robot

    robot = _quiet_load(GRIPPER)
    rec = rr.RecordingStream("zdpin-test-mimic")
    rec.memory_recording()
    joints, columns = log_robot(rec, robot, "runs/t")
    by_name = {j.name: (j, c) for j, c in zip(joints.joints, columns, strict=True)}
    follower, col = by_name["right_inner_finger_joint"]
    assert col == robot.joint_names.index("finger_joint") and follower.scale == -1.0
    assert len(joints.joints) == 13  # 7 arm joints, the leader and its 5 followers


def test_continuous_joints_take_one_angle_each() -> None:
    robot = _quiet_load(GEN3)
    assert (robot.nq, robot.nv, len(robot.joint_names)) == (11, 7, 7)
    assert robot.coordinate_names[:3] == ["joint_1:cos", "joint_1:sin", "joint_2"]
    a = np.array([0.5, 0.2, -2.5, 1.0, 3.0, -0.4, 0.1])
    q = robot.check_q(a, "--q0")
    assert q.shape == (11,)
    np.testing.assert_allclose(robot.angles(q), a, atol=1e-12)
    np.testing.assert_array_equal(robot.check_q(q), q)  # Pinocchio's q is still accepted
    bad = q.copy()
    bad[:2] = 0.0
    with pytest.raises(ConfigError, match=r"unit circle, got \(0.0, 0.0\); give one angle per joint instead"):
        robot.check_q(bad)
    with pytest.raises(ConfigError, match=r"q0 must have 7 values, got 9 \(one per joint: joint_1, joint_2"):
        robot.check_q(np.zeros(9), "q0")
    locked = _quiet_load(GEN3, lock={"joint_1": 0.5})
    assert locked.locked["joint_1"] == pytest.approx(0.5) and locked.nv == 6


def test_q_reference_counts_like_q0() -> None:
    a = [0.1, -0.3, 0.2, 1.0, 0.4, -0.6, 0.7]
    robot = _quiet_load(GEN3, q_reference=a)
    np.testing.assert_allclose(robot.angles(robot.q_reference), a, atol=1e-12)
    assert robot.reference_source == "given (q_reference)"
    # with a lock: one value per unlocked joint, or one per joint of the whole URDF
    six = _quiet_load(GEN3, lock=["joint_7"], q_reference=a[:6])
    seven = _quiet_load(GEN3, lock=["joint_7"], q_reference=a)
    np.testing.assert_allclose(six.q_reference, seven.q_reference)
    assert seven.locked["joint_7"] == pytest.approx(0.7)


def test_lock_outside_the_limits_warns() -> None:
    from zdpin.errors import ZdpinWarning

    with pytest.warns(ZdpinWarning, match=r"--lock joint2=100 lies outside the joint's limits \[-6.28319, 6.28319\]"):
        load_robot("planar3", lock={"joint2": 100.0})


def test_kinematics_of_nan_and_of_lists(planar5: Robot) -> None:
    with pytest.raises(ConfigError, match="q must be finite"):
        planar5.kinematics(np.full(5, math.nan))
    np.testing.assert_allclose(planar5.fk([0.1] * 5), planar5.fk(np.full(5, 0.1)))
    _f, J = planar5.kinematics([0.1] * 5)  # type: ignore[arg-type]
    assert J.shape == (2, 5)
    with pytest.raises(ConfigError, match=r"q must be an array of nq = 5 numbers, got 4"):
        planar5.fk([0.1] * 4)


def _bad(tmp_path: Path, text: str) -> str:
    p = tmp_path / "bad.urdf"
    p.write_text(text)
    with pytest.raises(ZdpinError) as info:
        load_robot(p)
    msg = str(info.value)
    assert "\n" not in msg and ".cpp" not in msg and "urdfdom/" not in msg
    return msg


_TWO = planar_urdf([1.0, 1.0])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('<robot name="r"/>', "defines no <link>"),
        (_TWO.replace('<link name="link2">', '<link name="link1">', 1), "defines link 'link1' twice"),
        (_TWO.replace('xyz="1.0 0.0 0.0"', 'xyz="nan 0.0 0.0"', 1), "must be 3 finite numbers, got 'nan 0.0 0.0'"),
        (_TWO.replace("</robot>", '<link name="stray"/></robot>'), "has 2 root links (base_link, stray)"),
        (_TWO.replace('type="revolute"', 'type="fixed"'), "has no moving joint (its 3 joints are all fixed)"),
        (_TWO.replace('type="revolute"', 'type="twisty"', 1), "has type 'twisty'; URDF joint types are"),
    ],
    ids=["empty", "duplicate-link", "nan-origin", "two-roots", "all-fixed", "bad-type"],
)
def test_urdf_errors_are_one_line_in_urdf_terms(tmp_path: Path, text: str, expected: str) -> None:
    assert expected in _bad(tmp_path, text)


def test_a_kinematic_loop_names_the_joint(tmp_path: Path) -> None:
    loop = _TWO.replace(
        "</robot>",
        '<joint name="closing" type="revolute"><parent link="base_link"/><child link="link2"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>',
    )
    msg = _bad(tmp_path, loop)
    assert "kinematic loop" in msg and "'closing'" in msg and "'link2'" in msg


def test_a_2000_link_chain_is_refused_before_pinocchio_allocates(tmp_path: Path) -> None:
    p = tmp_path / "long.urdf"
    joint = (
        '<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{p}"/><child link="l{i}"/>'
        '<origin xyz="0 0 0.01"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )
    p.write_text(
        '<robot name="long"><link name="l0"/>'
        + "".join(joint.format(i=i, p=i - 1) for i in range(1, 2001))
        + "</robot>"
    )
    with pytest.raises(RobotModelError, match=r"has 2000 moving joints: too large.*about 440 GB.*at most 256"):
        load_robot(p)


def test_a_huge_comment_is_parsed_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import xml.etree.ElementTree as ET

    big = _TWO.replace("<robot", "<!--" + "x" * 8_000_000 + "-->\n<robot", 1)
    p = tmp_path / "big.urdf"
    p.write_text(big)
    calls: list[int] = []
    real = ET.fromstring

    def counting(text, *args, **kwargs):
        if len(text) > 1_000_000:
            calls.append(len(text))
        return real(text, *args, **kwargs)

    monkeypatch.setattr(ET, "fromstring", counting)
    monkeypatch.setattr(ET, "parse", lambda *a, **k: pytest.fail("ET.parse is quadratic on huge comments"))
    robot = _quiet_load(p, task="planar")
    assert len(calls) == 1 and robot.nv == 2
    assert robot.missing_meshes() == [] and len(calls) == 1  # the mesh list reuses the parse


def test_xml_entities_are_refused(tmp_path: Path) -> None:
    text = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa">]>' + _TWO.split("?>", 1)[1]
    assert "declares XML entities" in _bad(tmp_path, text)


def test_mimic_joints_pinocchio_cannot_model_move_independently(tmp_path: Path) -> None:
    from zdpin.errors import ZdpinWarning

    joint = (
        '<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/><origin xyz="0.5 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="5"/>{m}</joint>'
    )
    text = (
        '<robot name="r"><link name="base"/><link name="a"/><link name="x"/><link name="b"/><link name="tool0"/>'
        + joint.format(n="follower", p="base", c="a", m='<mimic joint="leader"/>')  # before its leader
        + joint.format(n="shoulder", p="base", c="x", m="")
        + joint.format(n="leader", p="x", c="b", m="")
        + '<joint name="t" type="fixed"><parent link="b"/><child link="tool0"/></joint></robot>'
    )
    p = tmp_path / "order.urdf"
    p.write_text(text)
    with pytest.warns(ZdpinWarning, match="cannot model its mimic joints .*they move as independent joints"):
        robot = load_robot(p, task="planar")
    assert robot.nv == 3 and robot.frame == "tool0"


def test_an_implicit_world_link_is_accepted(tmp_path: Path) -> None:
    text = _TWO.replace(
        '<link name="base_link">',
        '<joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/></joint>\n'
        '  <link name="base_link">',
        1,
    )
    p = tmp_path / "gazebo.urdf"
    p.write_text(text)
    robot = load_robot(p, task="planar", q_reference=[0.3, 0.6])
    assert robot.urdf is not None and robot.urdf.root == "world" and robot.frame == "end_effector"


@pytest.mark.parametrize("seed", range(40))
def test_random_trees_load_or_fail_in_one_line(tmp_path: Path, seed: int) -> None:
    """Random link trees (branches, loops, fixed and mimic joints, odd names, file references):
    either a Robot whose default frame a joint moves, or one ZdpinError line."""
    import warnings

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 12))
    names = [
        "base",
        *[str(rng.choice(["link", "tool0", "camera", "finger", "ee", "flange"])) + f"_{i}" for i in range(n)],
    ]
    parts = [f'<robot name="r{seed}">']
    uris = ["meshes/a.stl", "file:///etc/passwd", "package://nowhere/b.dae", "/tmp/none.obj"]
    for lk in names:
        mesh = (
            f'<visual><geometry><mesh filename="{rng.choice(uris)}"/></geometry></visual>' if rng.random() < 0.3 else ""
        )
        parts.append(f'<link name="{lk}">{mesh}</link>')
    for i in range(1, n + 1):
        parent = int(rng.integers(0, i)) if rng.random() > 0.05 else int(rng.integers(0, n + 1))  # a loop, rarely
        kind = str(rng.choice(["revolute", "continuous", "prismatic", "fixed"], p=[0.5, 0.15, 0.1, 0.25]))
        mimic = f'<mimic joint="j{int(rng.integers(1, i))}"/>' if i > 1 and rng.random() < 0.15 else ""
        parts.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{names[parent]}"/><child link="{names[i]}"/>'
            f'<origin xyz="0.3 0 0.1"/><axis xyz="0 {rng.integers(0, 2)} 1"/>'
            f'<limit lower="-2" upper="2" effort="1" velocity="1"/>{mimic}</joint>'
        )
    parts.append("</robot>")
    p = tmp_path / "random.urdf"
    p.write_text("".join(parts))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = load_robot(p)
    except ZdpinError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    assert robot.model.frames[robot.frame_id].parentJoint != 0
    assert robot.frame.split("_")[0] not in ("camera", "finger")
    assert robot.check_q(robot.q_reference).shape == (robot.nq,)


def test_a_one_joint_arm_has_a_two_dimensional_jacobian(tmp_path: Path) -> None:
    p = tmp_path / "one.urdf"
    p.write_text(planar_urdf([1.0]))
    robot = load_robot(p, task="planar", q_reference=[0.4])
    _f, J = robot.kinematics(robot.q_reference)
    assert J.shape == (2, 1) and robot.jacobian_dot(robot.q_reference, np.ones(1)).shape == (2, 1)
    np.testing.assert_allclose(J[:, 0], [-math.sin(0.4), math.cos(0.4)], atol=1e-12)


def test_limit_margins_live_on_the_robot(panda: Robot, kinova: Robot) -> None:
    """The limited joints and their margins are the robot's (recording and objectives ask it)."""
    assert panda.limited.names == panda.joint_names  # every Panda joint has finite limits
    assert kinova.limited.names == [n for n in kinova.joint_names if n.endswith(("2", "3", "5"))]
    beyond = panda.upper + 0.1
    np.testing.assert_allclose(panda.limit_margins(beyond), -0.1)
    np.testing.assert_allclose(panda.limit_violations(beyond), 0.1)
    mid = 0.5 * (panda.lower + panda.upper)
    np.testing.assert_allclose(panda.limit_margins(mid, relative=True), 1.0)
    assert panda.limit_margins(np.stack([mid, beyond])).shape == (2, 7)
