"""URDF and SRDF reading into Pinocchio models, with readable errors; frame lookup, configuration checks."""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from zdpin.errors import ConfigError, RobotFileError
from zdpin.robot.catalog import KnownRobot


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom reports its errors there)."""
    out: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no real stderr (some notebook kernels): nothing to capture
        yield out
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace").strip())


def _check_urdf_text(path: Path) -> None:
    """Raise RobotFileError for a missing, empty or malformed URDF, with the parser's reason."""
    if not path.exists():
        raise RobotFileError(f"URDF file not found: {path}")
    if not path.is_file():
        raise RobotFileError(f"URDF path is not a file: {path}")
    text = path.read_bytes()
    if not text.strip():
        raise RobotFileError(f"URDF file is empty: {path}")
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, LookupError, ValueError) as exc:  # LookupError: an unknown declared encoding
        raise RobotFileError(f"malformed URDF XML in {path}: {exc}") from exc
    if root.tag != "robot":
        raise RobotFileError(f"{path} is not a URDF: its root element is <{root.tag}>, expected <robot>")


def _build_model(path: Path) -> pin.Model:
    _check_urdf_text(path)
    with _captured_stderr() as err:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    if failure is not None:
        detail = " ".join(s for s in [*err, str(failure)] if s)
        raise RobotFileError(f"cannot build a model from URDF {path}: {detail}") from failure
    return model


def _reference_from_srdf(model: pin.Model, srdf: Path, state: str) -> np.ndarray | None:
    with _captured_stderr():
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except (ValueError, RuntimeError):
            return None
    refs = model.referenceConfigurations
    return np.array(refs[state]) if state in refs else None


def _frame_id(model: pin.Model, name: str) -> int:
    """Index of the frame called ``name``; a body frame wins where a joint frame shares its name."""
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    order = [pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT]
    return min(matches, key=lambda i: order.index(model.frames[i].type) if model.frames[i].type in order else 9)


def _fill_reference(full: pin.Model, q_full: np.ndarray, entry: KnownRobot) -> None:
    """Write a known robot's reference (of the joints it does not lock by default) into q_full."""
    values = np.array(entry.q_reference, dtype=float)
    i = 0
    for j in range(1, full.njoints):
        if full.names[j] in entry.lock:
            continue
        joint = full.joints[j]
        q_full[joint.idx_q : joint.idx_q + joint.nq] = values[i : i + joint.nq]
        i += joint.nq
    if i != values.size:
        raise ConfigError(f"reference of {entry.urdf} has {values.size} values, expected {i}")


def _parse_q(values: Sequence[float] | np.ndarray, size: int, what: str) -> np.ndarray:
    q = np.asarray(values, dtype=float).reshape(-1)
    if q.shape != (size,):
        raise ConfigError(f"{what} must have {size} values, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ConfigError(f"{what} must be finite, got {q.tolist()}")
    return q
