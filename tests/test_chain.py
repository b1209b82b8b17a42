"""The kernels' own frame Jacobian and its time variation (:mod:`zdpin.kernels.chain`) against Pinocchio's.

And the block of ticks they run in one call against the tick-by-tick loop with Pinocchio's J and J̇.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("numba")

from zdpin.control import RunOptions, RunResult, run
from zdpin.errors import ConfigError
from zdpin.kernels import CompiledTick
from zdpin.kernels.chain import frame_jacobian, frame_jacobian_dot, pack
from zdpin.paths import Circle, Line
from zdpin.robot import Robot, load_robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Prismatic joints along z and along another axis, revolute joints about x, y and another axis,
#: each behind a placement with a rotation of its own: (type, origin xyz, origin rpy, axis).
MIXED_JOINTS = [
    ("prismatic", "0.1 0.2 0.3", "0.3 -0.2 0.5", "0 0 1"),
    ("revolute", "0.3 0 0.1", "1.0 0.2 -0.4", "0.3 0.5 0.8"),
    ("prismatic", "0 0.2 0.1", "0 0.7 0", "0.6 -0.8 0"),
    ("revolute", "0.2 0.1 0", "-0.5 0 1.2", "1 0 0"),
    ("revolute", "0.1 0.1 0.1", "0 0 0", "0 1 0"),
]


def _mixed_urdf() -> str:
    links = ["base", *(f"l{i}" for i in range(1, len(MIXED_JOINTS))), "tool"]
    joints = [
        f'<joint name="j{i + 1}" type="{kind}"><parent link="{links[i]}"/><child link="{links[i + 1]}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
        f'<limit lower="{-1 if kind == "prismatic" else -3}" upper="{1 if kind == "prismatic" else 3}" '
        'effort="1" velocity="1"/></joint>'
        for i, (kind, xyz, rpy, axis) in enumerate(MIXED_JOINTS)
    ]
    return '<robot name="mixed">' + "".join(f'<link name="{n}"/>' for n in links) + "".join(joints) + "</robot>\n"


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> Robot:
    path = Path(tmp_path_factory.mktemp("mixed")) / "mixed.urdf"
    path.write_text(_mixed_urdf(), encoding="utf-8")
    return load_robot(str(path))


def _worst(robot: Robot, samples: int = 100) -> tuple[float, float]:
    """The largest |J − Pinocchio's J| and |p − Pinocchio's p| over random configurations."""
    C = pack(robot.model, robot.frame_id)
    J6, fe = np.zeros((6, robot.nv)), np.zeros(12)
    rng = np.random.default_rng(0)
    worst_j = worst_p = 0.0
    lo = np.maximum(robot.model.lowerPositionLimit, -3.0)
    hi = np.minimum(robot.model.upperPositionLimit, 3.0)
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        frame_jacobian(C, q, J6, fe)
        expected = pin.computeFrameJacobian(robot.model, robot.data, q, robot.frame_id, LWA)
        position = robot.data.oMf[robot.frame_id].translation
        worst_j = max(worst_j, float(np.abs(J6 - expected).max()))
        worst_p = max(worst_p, float(np.abs(fe[:3] - position).max()))
    return worst_j, worst_p


@pytest.mark.parametrize("name", ["planar5", "planar3", "panda", "ur5", "xarm7", "so101"])
def test_the_chain_jacobian_is_pinocchios(name: str) -> None:
    worst_j, worst_p = _worst(load_robot(name))
    assert worst_j <= 1e-14 and worst_p <= 1e-14, (worst_j, worst_p)


def test_the_chain_jacobian_is_pinocchios_for_prismatic_and_unaligned_joints(mixed: Robot) -> None:
    kinds = [mixed.model.joints[j].shortname() for j in range(1, mixed.model.njoints)]
    assert {"JointModelPZ", "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"} <= set(kinds)
    worst_j, worst_p = _worst(mixed)
    assert worst_j <= 1e-14 and worst_p <= 1e-14, (worst_j, worst_p)


@pytest.mark.parametrize("name", ["planar5", "panda", "ur5", "xarm7", "mixed"])
def test_the_chain_jacobian_time_variation_is_pinocchios(name: str, mixed: Robot) -> None:
    robot = mixed if name == "mixed" else load_robot(name)
    C = pack(robot.model, robot.frame_id)
    J6, fe, Jd6 = np.zeros((6, robot.nv)), np.zeros(12), np.zeros((6, robot.nv))
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, v = rng.uniform(-2.0, 2.0, robot.nq), rng.uniform(-2.0, 2.0, robot.nv)
        frame_jacobian(C, q, J6, fe)
        frame_jacobian_dot(C, v, J6, fe, Jd6)
        pin.computeJointJacobiansTimeVariation(robot.model, robot.data, q, v)
        pin.updateFramePlacement(robot.model, robot.data, robot.frame_id)
        expected = pin.getFrameJacobianTimeVariation(robot.model, robot.data, robot.frame_id, LWA)
        np.testing.assert_allclose(Jd6, expected, rtol=0, atol=1e-14 * max(1.0, float(np.abs(expected).max())))


def test_the_chain_refuses_other_joints(kinova: Robot) -> None:
    with pytest.raises(ConfigError, match="only revolute and prismatic joints"):
        pack(kinova.model, kinova.frame_id)


def test_the_chain_runs_position_tasks_of_additive_chains_only(panda: Robot, kinova: Robot) -> None:
    from zdpin.kernels import TickSettings
    from zdpin.solvers import make_solver

    solver = make_solver("tdtzd-u", tau=1e-3)
    assert CompiledTick(panda, solver, TickSettings(tau=1e-3, steps=10))._chain is not None
    assert CompiledTick(kinova, solver, TickSettings(tau=1e-3, steps=10))._chain is None  # continuous joints
    pose = load_robot("panda", task="pose")
    assert CompiledTick(pose, solver, TickSettings(tau=1e-3, steps=10, eps_given=True))._chain is None
    assert CompiledTick(panda, solver, TickSettings(tau=1e-3, steps=10), integrate=False)._chain is None


@contextlib.contextmanager
def tick_by_tick(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """CompiledTicks made inside it call Pinocchio for J (and J̇) every tick, as without this module."""
    init = CompiledTick.__init__

    def without_chain(self: CompiledTick, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        self._chain = None

    with monkeypatch.context() as m:
        m.setattr(CompiledTick, "__init__", without_chain)
        yield


def _run(robot: Robot, path: Any, solver: str, chain: bool, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> RunResult:
    """A numba run, the block of ticks in one call (``chain``) or tick by tick with Pinocchio's Jacobian."""
    calls = []
    block = CompiledTick._run_block

    def counted(self: CompiledTick, i: int, count: int) -> tuple[int, int, float]:
        calls.append(i)
        return block(self, i, count)

    with monkeypatch.context() as m, contextlib.ExitStack() as stack:
        m.setattr(CompiledTick, "_run_block", counted)
        if not chain:
            stack.enter_context(tick_by_tick(monkeypatch))
        result = run(robot, path, solver, options=RunOptions(progress=False, engine="numba", **kw))
    assert bool(calls) == chain
    return result


def _same(a: RunResult, b: RunResult) -> None:
    counts = ("status", "steps_done", "damped_steps", "scaled_steps")
    assert [getattr(a, c) for c in counts] == [getattr(b, c) for c in counts]
    assert [(e.step, e.kind) for e in a.events] == [(e.step, e.kind) for e in b.events]
    for name in ("q", "qdot", "f", "eps", "sigma_min", "scale"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-13, atol=1e-13, err_msg=name)


@pytest.mark.parametrize(
    ("solver", "joint_update"),
    [("tdtzd-u", "euler"), ("edtzd-k", "euler"), ("zead5-u", "euler"), ("tdtzd-k", "second-order")],
)
def test_a_block_in_one_call_is_the_tick_by_tick_loop(
    solver: str, joint_update: str, panda: Robot, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = Circle(panda.fk(panda.q_reference), 0.1, 2.0)
    kw: dict[str, Any] = {"duration": 0.3, "kappa": 10.0, "joint_update": joint_update, "block": 128}
    kw["velocity_limit"] = np.full(panda.nv, 0.4)  # scaled steps too
    a = _run(panda, path, solver, False, monkeypatch, **kw)
    b = _run(panda, path, solver, True, monkeypatch, **kw)
    assert a.scaled_steps > 0
    _same(a, b)


@pytest.mark.filterwarnings("ignore:near singularity")
def test_a_block_in_one_call_goes_through_the_damped_fallback(planar3: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    start = planar3.fk(planar3.q_reference)
    path = Line(start, 2.0 * start / np.linalg.norm(start), 2.0)  # outward, into the outstretched arm
    kw: dict[str, Any] = {"duration": 1.2, "kappa": 5.0, "on_singular": "damp"}
    a = _run(planar3, path, "tdtzd-u", False, monkeypatch, **kw)
    b = _run(planar3, path, "tdtzd-u", True, monkeypatch, **kw)
    assert b.damped_steps > 0 and b.event_count("damped-start") >= 1
    _same(a, b)
