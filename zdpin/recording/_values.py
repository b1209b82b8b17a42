"""Helpers of the recorder: task values as 3-D points, the camera, settings as JSON and properties."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from zdpin.control import StepBlock
from zdpin.recording._common import Array, View

if TYPE_CHECKING:
    from zdpin.robot import Robot


class TaskPositions:
    """Task values (N, m) → 3-D points (N, 3): planar tasks at the frame's height z."""

    def __init__(self, m: int, planar: bool, z: float) -> None:
        self.m, self.planar, self.z = m, planar, z

    def __call__(self, values: Array) -> Array:
        # float32: what Points3D stores anyway, and the cheapest to hand over
        if not self.planar:
            return np.asarray(values[:, :3], dtype=np.float32)
        pts = np.empty((values.shape[0], 3), dtype=np.float32)
        pts[:, :2] = values[:, :2]
        pts[:, 2] = self.z
        return pts


def task_positions(robot: Robot, q0: Array) -> TaskPositions:
    z = float(robot.placement(q0).translation[2])
    return TaskPositions(robot.m, robot.task == "planar", z)


def flat(values: dict[str, Any]) -> dict[str, Any]:
    """Property values: numbers as floats (NaN stays NaN), text, lists and dicts as JSON; no None.

    Rerun fixes the type of an ``AnyValues`` field by its first use in a process, so a field keeps
    one type from run to run.
    """
    out: dict[str, Any] = {}
    for key, value in values.items():
        if value is None:
            continue
        if isinstance(value, (bool, np.bool_)):
            out[key] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            out[key] = float(value)
        elif isinstance(value, str):
            out[key] = value
        else:
            out[key] = json.dumps(jsonable(value))
    return out


def camera(robot: Robot, q0: Array, path: Array) -> View:
    """A camera that frames the arm at q0 and the whole path: from above for planar arms."""
    robot.placement(q0)  # updates every frame placement
    frames = np.array([robot.data.oMf[i].translation for i in range(robot.model.nframes)])
    pts = np.vstack([frames, path[:, :3]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    size = max(float(np.linalg.norm(hi - lo)), 0.5)
    direction = np.array([0.25, -0.8, 1.6] if robot.task == "planar" else [1.2, -1.4, 0.9])
    eye = center + 1.1 * size * direction / np.linalg.norm(direction)
    return (
        (float(eye[0]), float(eye[1]), float(eye[2])),
        (float(center[0]), float(center[1]), float(center[2])),
    )


def jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def nullspace_norm(block: StepBlock) -> Array:
    """‖(I − XJ) z‖ per step (zeros when the run has no secondary objective)."""
    v = block.nullspace_norm
    return np.asarray(v, dtype=float) if len(v) == len(block) else np.zeros(len(block))
