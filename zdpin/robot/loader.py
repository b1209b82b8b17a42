"""`load_robot`: an arm by name or URDF path, with its task frame, task kind, locks and reference."""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotFileError, RobotModelError, UnknownNameError, ZdpinWarning
from zdpin.robot.catalog import KNOWN_ROBOTS, KnownRobot, example_robot_data_share, robot_file
from zdpin.robot.model import TASKS, Robot
from zdpin.robot.tree import choose_tool_frame
from zdpin.robot.urdf import UrdfText, build_model, fill_reference, parse_q, read_urdf, reference_from_srdf


def load_robot(
    robot: str | os.PathLike[str],
    frame: str | None = None,
    task: str | None = None,
    lock: Mapping[str, float | None] | Sequence[str] | None = None,
    q_reference: Sequence[float] | np.ndarray | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    xacro_args: Mapping[str, str] | None = None,
) -> Robot:
    """Load an arm by name (:data:`KNOWN_ROBOTS`) or from a URDF (or ``.xacro``) path.

    Joint values are in joint terms: one value per joint, a continuous joint as one angle [rad].

    Args:
        robot: A known name (``planar5``, ``panda``, …) or the path of a URDF or xacro file.
        frame: Task frame; default the robot's, or for a plain URDF the tool frame a user would pick
            (:func:`~zdpin.robot.tree.choose_tool_frame`; ``zdpin inspect`` shows why).
        task: ``planar`` (m = 2), ``position`` (m = 3) or ``pose`` (m = 6); default ``planar`` for the
            planar arms, ``position`` otherwise.
        lock: Joints to lock: names (at their reference value) or name → value (continuous joints: an
            angle). Locking a mimicked joint locks its followers. ``None`` keeps the robot's default locks
            (e.g. the Panda's fingers); an empty mapping locks nothing.
        q_reference: Reference configuration: one value per joint that stays unlocked (the robot's
            ``joint_names``; the rule ``--q0`` follows too), or one per independent joint of the whole
            URDF, locked ones included (their values are then the lock values unless ``lock`` gives
            them). Default: an SRDF state, the known robot's entry, else :func:`~zdpin.robot.reference.
            choose_reference` (zero, the middle of the limits or a search, whichever has full rank).
        package_dirs: Folders for ``package://`` URIs and xacro's ``$(find pkg)``, searched before the
            URDF's folder, ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``.
        xacro_args: ``name → value`` arguments of a xacro file (``--xacro-arg name:=value``).

    Returns:
        The :class:`Robot`.

    Raises:
        UnknownNameError: unknown robot name, frame or joint name (the message lists those that exist).
        RobotFileError: missing, empty or malformed URDF (one line naming the element); xacro problems.
        RobotModelError: floating base, no moving joint, too many joints, a task frame no joint moves,
            a branched tree with no single tool frame (:class:`~zdpin.robot.tree.AmbiguousFrameError`).
        ConfigError: a configuration of the wrong size or with NaN/inf, an unknown task.
    """
    entry, name, path, dirs = _source(robot, package_dirs)
    urdf = read_urdf(path, xacro_args, dirs)
    full = build_model(urdf)
    task = task or (entry.task if entry else "position")
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    if frame:
        frame_reason = "given"
    elif entry is not None:
        frame, frame_reason = entry.frame, f"the default of the named robot {name!r}"
    else:
        choice = choose_tool_frame(urdf)
        frame, frame_reason = choice.frame, choice.reason

    q_full, source, given_full = _full_reference(full, urdf, path, entry, name, q_reference)
    joint_ids, locked = _locks(full, urdf, _lock_map(lock, entry), q_full, path.name)
    model = pin.buildReducedModel(full, sorted(joint_ids), q_full) if joint_ids else full
    robot_obj = Robot(
        model=model,
        frame=frame,
        task=task,
        urdf_path=path.resolve(),
        package_dirs=tuple(dirs),
        locked=locked,
        q_reference=_reduced(model, full, q_full) if source else None,
        name=name,
        urdf=urdf,
        reference_source=source,
        frame_reason=frame_reason,
    )
    if q_reference is not None and not given_full:
        robot_obj.q_reference = robot_obj.check_q(q_reference, "q_reference")
    elif entry is None and source.startswith("SRDF") and robot_obj.q_reference is not None:
        # a plain URDF's SRDF state is tried first, under the same full-rank test as the others
        from zdpin.robot.reference import choose_reference

        robot_obj.q_reference, robot_obj.reference_source, _ = choose_reference(
            robot_obj, first=(source, robot_obj.q_reference)
        )
    _warn_missing_meshes(robot_obj, path)
    return robot_obj


def _source(
    robot: str | os.PathLike[str], package_dirs: Sequence[str | os.PathLike[str]]
) -> tuple[KnownRobot | None, str, Path, list[Path]]:
    """The known robot's entry (or None), the robot's name, its URDF path and the package folders."""
    entry: KnownRobot | None = None
    name = str(robot)
    path = Path(robot)
    if isinstance(robot, str) and robot in KNOWN_ROBOTS:
        entry = KNOWN_ROBOTS[robot]
        path = robot_file(entry, entry.urdf)
    elif isinstance(robot, str) and not (path.suffix or os.sep in robot or "/" in robot):
        raise UnknownNameError(
            f"unknown robot {robot!r}; known robots: {', '.join(KNOWN_ROBOTS)} (or give the path of a URDF file)"
        )
    else:
        name = path.name.split(".")[0]
    dirs = [Path(d).resolve() for d in package_dirs]
    if entry is None or entry.source == "example-robot-data":
        with contextlib.suppress(RobotFileError):
            dirs.append(example_robot_data_share())
    return entry, name, path, dirs


def _full_reference(
    full: pin.Model,
    urdf: UrdfText,
    path: Path,
    entry: KnownRobot | None,
    name: str,
    q_reference: Sequence[float] | np.ndarray | None,
) -> tuple[np.ndarray, str, bool]:
    """The reference configuration of the whole model, where it came from ("" : none yet), and
    whether ``q_reference`` was given for the whole model (locked joints included)."""
    q_full = np.asarray(pin.neutral(full))
    srdf = _srdf_for(path, entry)
    if q_reference is not None:
        return q_full, "given (q_reference)", _fill_given(full, q_full, q_reference)
    if srdf is not None and (found := reference_from_srdf(full, urdf, srdf, entry.reference if entry else None)):
        return found[0], f"SRDF state {found[1]!r} of {srdf.name}", False
    if entry is not None and entry.q_reference is not None:
        fill_reference(full, q_full, entry)
        return q_full, f"the reference of the named robot {name!r}", False
    return q_full, "", False


def _reduced(model: pin.Model, full: pin.Model, q_full: np.ndarray) -> np.ndarray:
    """The part of a configuration of the whole model that the reduced (locked) model keeps."""
    q = np.empty(model.nq)
    for j in range(1, model.njoints):
        a, b = model.joints[j], full.joints[full.getJointId(model.names[j])]
        q[a.idx_q : a.idx_q + a.nq] = q_full[b.idx_q : b.idx_q + b.nq]
    return q


def _warn_missing_meshes(robot: Robot, path: Path) -> None:
    missing = robot.missing_meshes()
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        warnings.warn(
            f"{path.name}: {len(missing)} mesh file(s) not found ({shown}); kinematics are unaffected, "
            "viewers will not show them (add the folder that holds their package with --package-dir DIR, "
            "package_dirs= in Python, or ROS_PACKAGE_PATH)",
            ZdpinWarning,
            stacklevel=3,
        )


def _srdf_for(path: Path, entry: KnownRobot | None) -> Path | None:
    """The SRDF of a known robot, or one beside a plain URDF (``arm.srdf`` or ``../srdf/arm.srdf``)."""
    if entry is not None:
        return robot_file(entry, entry.srdf) if entry.srdf else None
    stem = path.name.split(".")[0]
    for candidate in (path.with_name(stem + ".srdf"), path.parent.parent / "srdf" / (stem + ".srdf")):
        if candidate.is_file():
            return candidate
    return None


def _lock_map(
    lock: Mapping[str, float | None] | Sequence[str] | None, entry: KnownRobot | None
) -> dict[str, float | None]:
    if lock is None:
        return dict.fromkeys(entry.lock if entry else ())
    if isinstance(lock, Mapping):
        return dict(lock)
    return dict.fromkeys(lock)


def _locks(
    full: pin.Model, urdf: UrdfText, lock_map: Mapping[str, float | None], q_full: np.ndarray, file_name: str
) -> tuple[list[int], dict[str, float]]:
    """The joint ids to lock (followers of locked leaders included) and name → locked value (joint terms);
    writes the lock values into ``q_full``."""
    moving = [str(full.names[j]) for j in range(1, full.njoints) if full.joints[j].shortname() != "JointModelMimic"]
    joint_ids: list[int] = []
    locked: dict[str, float] = {}
    for jname, value in lock_map.items():
        if not full.existJointName(jname):
            raise UnknownNameError(f"unknown joint {jname!r} to lock in {file_name}; joints: {', '.join(moving)}")
        uj = urdf.joint(jname)
        if uj.mimic is not None and uj.mimic[0] in lock_map:
            continue  # locked with its leader
        if uj.mimic is not None:
            raise ConfigError(
                f"joint {jname!r} mimics {uj.mimic[0]!r}: lock {uj.mimic[0]!r} instead (its followers follow)"
            )
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        if value is not None:
            v = float(value)
            if not math.isfinite(v):
                raise ConfigError(f"lock value of joint {jname!r} must be finite, got {value}")
            lo, hi = uj.lower, uj.upper
            if uj.type != "continuous" and lo is not None and hi is not None and not lo <= v <= hi:
                warnings.warn(
                    f"--lock {jname}={v:g} lies outside the joint's limits [{lo:g}, {hi:g}]",
                    ZdpinWarning,
                    stacklevel=3,
                )
            if joint.nq == 2:
                q_full[joint.idx_q], q_full[joint.idx_q + 1] = math.cos(v), math.sin(v)
            else:
                q_full[joint.idx_q] = v
        if joint.nq == 2:
            locked[jname] = math.atan2(q_full[joint.idx_q + 1], q_full[joint.idx_q])
        else:
            locked[jname] = float(q_full[joint.idx_q])
        joint_ids.append(jid)
        for follower in urdf.followers(jname):
            if full.existJointName(follower):
                joint_ids.append(full.getJointId(follower))
                fj = urdf.joint(follower)
                assert fj.mimic is not None
                locked[follower] = fj.mimic[1] * locked[jname] + fj.mimic[2]
    if lock_map and all(n in lock_map for n in moving):
        raise RobotModelError(
            f"cannot lock every moving joint of {file_name} ({', '.join(moving)}): nothing would move"
        )
    return joint_ids, locked


def _fill_given(full: pin.Model, q_full: np.ndarray, values: Sequence[float] | np.ndarray) -> bool:
    """Write a q_reference given for every independent joint of the whole URDF (joint terms) into
    q_full; ``False`` if it has another size (then it is one value per unlocked joint)."""
    try:
        a = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"q_reference must be an array of numbers, got {values!r}") from None
    independent = [j for j in range(1, full.njoints) if full.joints[j].shortname() != "JointModelMimic"]
    if a.size != len(independent):
        return False
    a = parse_q(a, a.size, "q_reference")
    for i, j in enumerate(independent):
        joint = full.joints[j]
        if joint.nq == 2:
            q_full[joint.idx_q], q_full[joint.idx_q + 1] = math.cos(a[i]), math.sin(a[i])
        else:
            q_full[joint.idx_q] = a[i]
    return True
