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

from zdpin.errors import ConfigError, RobotFileError, UnknownNameError, ZdpinWarning
from zdpin.robot.catalog import KNOWN_ROBOTS, KnownRobot, _robot_file, example_robot_data_share
from zdpin.robot.model import TASKS, Robot
from zdpin.robot.urdf import _build_model, _fill_reference, _parse_q, _reference_from_srdf


def load_robot(
    robot: str | os.PathLike[str],
    frame: str | None = None,
    task: str | None = None,
    lock: Mapping[str, float | None] | Sequence[str] | None = None,
    q_reference: Sequence[float] | np.ndarray | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
) -> Robot:
    """Load an arm by name (:data:`KNOWN_ROBOTS`) or from a URDF path.

    Args:
        robot: A known name (``planar5``, ``panda``, …) or the path of a URDF file.
        frame: Task frame; the robot's default, or for a plain URDF the last frame of the chain.
        task: ``planar`` (m = 2), ``position`` (m = 3) or ``pose`` (m = 6); default ``planar`` for the
            planar arms, ``position`` otherwise.
        lock: Joints to lock: names (at their reference value) or name → value. ``None`` keeps the
            robot's default locks (e.g. the Panda's fingers); an empty mapping locks nothing.
        q_reference: Reference configuration of the full (unlocked) model; default from the SRDF or
            the known robot's entry, else neutral clamped into the limits.
        package_dirs: Extra folders for ``package://`` URIs.

    Returns:
        The :class:`Robot`.

    Raises:
        UnknownNameError: unknown robot name, frame or joint name (the message lists those that exist).
        RobotFileError: missing, empty or malformed URDF.
        RobotModelError: floating base, or a task frame no joint moves.
        ConfigError: a configuration of the wrong size or with NaN/inf, an unknown task.
    """
    entry: KnownRobot | None = None
    name = str(robot)
    path = Path(robot)
    if isinstance(robot, str) and robot in KNOWN_ROBOTS:
        entry = KNOWN_ROBOTS[robot]
        path = _robot_file(entry, entry.urdf)
    elif isinstance(robot, str) and not (path.suffix or os.sep in robot or "/" in robot):
        raise UnknownNameError(
            f"unknown robot {robot!r}; known robots: {', '.join(KNOWN_ROBOTS)} (or give the path of a URDF file)"
        )
    else:
        name = path.stem
    full = _build_model(path)
    dirs = [Path(d) for d in package_dirs]
    if entry is None or entry.source == "example-robot-data":
        with contextlib.suppress(RobotFileError):
            dirs.append(example_robot_data_share())
    dirs.append(path.parent)

    task = task or (entry.task if entry else "position")
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    frame = frame or (entry.frame if entry else full.frames[full.nframes - 1].name)

    # reference configuration of the full model
    q_full: np.ndarray | None = None
    if q_reference is not None:
        q_full = _parse_q(q_reference, full.nq, f"q_reference of {name}")
    elif entry is not None and entry.srdf is not None:
        q_full = _reference_from_srdf(full, _robot_file(entry, entry.srdf), entry.reference)
    from_neutral = q_full is None and (entry is None or entry.q_reference is None)
    if q_full is None:
        q_full = np.asarray(pin.neutral(full))
        if entry is not None and entry.q_reference is not None:
            _fill_reference(full, q_full, entry)

    # which joints to lock
    if lock is None:
        lock_map: dict[str, float | None] = dict.fromkeys(entry.lock if entry else ())
    elif isinstance(lock, Mapping):
        lock_map = dict(lock)
    else:
        lock_map = dict.fromkeys(lock)
    joint_ids = []
    locked: dict[str, float] = {}
    moving = [str(n) for n in list(full.names)[1:]]
    for jname, value in lock_map.items():
        if not full.existJointName(jname):
            raise UnknownNameError(f"unknown joint {jname!r} to lock in {path.name}; joints: {', '.join(moving)}")
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        if value is not None:
            if joint.nq != 1:
                raise ConfigError(f"joint {jname!r} has {joint.nq} coordinates; lock it by name only")
            if not math.isfinite(float(value)):
                raise ConfigError(f"lock value of joint {jname!r} must be finite, got {value}")
            q_full[joint.idx_q] = float(value)
        joint_ids.append(jid)
        locked[jname] = float(q_full[joint.idx_q])
    if len(joint_ids) == len(moving):
        raise ConfigError(f"cannot lock every joint of {path.name}: {', '.join(moving)}")
    model = pin.buildReducedModel(full, sorted(joint_ids), q_full) if joint_ids else full

    # reference configuration of the reduced model
    q_ref: np.ndarray | None
    if from_neutral:
        q_ref = None  # Robot clamps the neutral configuration into the limits
    else:
        q_ref = np.empty(model.nq)
        for j in range(1, model.njoints):
            jf = full.getJointId(model.names[j])
            a, b = model.joints[j], full.joints[jf]
            q_ref[a.idx_q : a.idx_q + a.nq] = q_full[b.idx_q : b.idx_q + b.nq]
    robot_obj = Robot(
        model=model,
        frame=frame,
        task=task,
        urdf_path=path.resolve(),
        package_dirs=tuple(dirs),
        locked=locked,
        q_reference=q_ref,
        name=name,
    )
    missing = robot_obj.missing_meshes()
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        warnings.warn(
            f"{path.name}: {len(missing)} mesh file(s) not found ({shown}); kinematics are unaffected, "
            "viewers will not show them (add their folder with package_dirs)",
            ZdpinWarning,
            stacklevel=2,
        )
    return robot_obj
