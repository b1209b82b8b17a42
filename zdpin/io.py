"""Result files: JSON records and per-step time series (.npz, .csv, .mat), written atomically.

Every file is written to a temporary file in the target's folder and renamed over the target, so a
crash never leaves a half-written file where a complete one stood. Outputs are regular files only:
a path naming a device, a FIFO, a socket or a folder is refused, and a symbolic link is written
*through*: its target is replaced atomically and the link stays (:func:`output_target`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import stat
import sys
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from zdpin.control import RunResult
from zdpin.control.records import SERIES
from zdpin.errors import ConfigError, ZdpinError, ZdpinWarning
from zdpin.robot import Robot

EXPORT_FORMATS = (".npz", ".csv", ".mat")

_KINDS = {
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a directory",
}


class OutputPathError(ConfigError):
    """An output path that cannot take a regular file: empty, a device, a folder, a missing folder."""


class OutputWriteError(ZdpinError, OSError):
    """An output that could not be written (disk full, file too large, I/O error); names the file.

    Attributes:
        reason: Why, without the file's name (``None``: only the message says), so that a caller
            may name the file as the user gave it (e.g. not a temporary name).
    """

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason


def _kind(mode: int) -> str | None:
    """What a file of this mode is, when it is not a regular file."""
    return None if stat.S_ISREG(mode) else _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def _resolve(path: Path, what: str) -> Path:
    """The file ``path`` names once every symbolic link is followed (it may not exist yet)."""
    target = Path(os.path.realpath(path))
    try:
        target.lstat()
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OutputPathError(f"{what} {path}: {exc.strerror or exc}") from None
    if target.is_symlink():  # realpath stops at a loop
        raise OutputPathError(f"{what} {path} is a loop of symbolic links; give a regular file")
    return target


def _regular_target(path: str | os.PathLike[str], what: str) -> Path:
    """The file ``path`` names, links followed; refused when empty or when it exists and is not a regular file."""
    text = str(os.fspath(path))
    if not text.strip():
        raise OutputPathError(f"{what}: empty file name {text!r}; give a file path")
    p = Path(text)
    target = _resolve(p, what)
    if target.exists():
        kind = _kind(target.stat().st_mode)
        if kind is not None:
            via = f" (the target of the symbolic link {p})" if p.is_symlink() else ""
            raise OutputPathError(
                f"{what} {target}{via} is {kind}, not a regular file; zdpin writes regular files only"
            )
    if not target.parent.is_dir():
        raise OutputPathError(f"cannot write {what} {p}: folder {target.parent} does not exist")
    return target


def output_target(path: str | os.PathLike[str], what: str = "output", *, notice: bool = False) -> Path:
    """The regular file an output named ``path`` is written to; fails early when it cannot be.

    Refused: an empty name, a directory, a device, a FIFO or socket, a missing folder, a folder that
    is not writable. A symbolic link (also a dangling one, or a chain) is followed to its target,
    which is where the file goes (replaced atomically; the link stays).

    Args:
        path: The output path as given.
        what: What the path is for, in messages (e.g. ``--json``).
        notice: Warn (:class:`~zdpin.errors.ZdpinWarning`) when ``path`` is a symbolic link, naming
            the target written.

    Returns:
        The absolute path of the file that will be written.

    Raises:
        OutputPathError: the path cannot take a regular file; the message says why.
    """
    p = Path(os.fspath(path))
    target = _regular_target(path, what)
    folder = target.parent
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".zdpin-check-"):
            pass
    except OSError as exc:
        raise OutputPathError(f"cannot write {what} {p}: {exc.strerror or exc}") from exc
    if notice and p.is_symlink():
        warnings.warn(f"{what} {p} is a symbolic link: writing to its target {target}", ZdpinWarning, stacklevel=2)
    return target


def check_writable(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Fail early (before a run) when ``path`` cannot be written; the target (see :func:`output_target`)."""
    return output_target(path, what)


def check_writable_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Create ``path`` if needed and check that files can be written in it."""
    if not str(os.fspath(path)).strip():
        raise OutputPathError(f"{what}: empty folder name; give a folder path")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what} {p} exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"cannot create {what} {p}: {exc.strerror or exc}") from exc
    output_target(p / "probe", what)
    return p


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside the target of ``path``; on success rename it over the target.

    A symbolic link is written through (its target is replaced, the link stays); a device, FIFO,
    socket or folder is refused. The file keeps the permissions of the file it replaces.

    Raises:
        OutputPathError: the path cannot take a regular file.
        OutputWriteError: writing failed (disk full, ...); the target is left as it was.
    """
    target = _regular_target(path, "output")
    old_mode = None
    with contextlib.suppress(FileNotFoundError):
        old_mode = stat.S_IMODE(target.stat().st_mode)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    except OSError as exc:
        raise OutputWriteError(f"cannot write {path}: {_reason(exc)}", reason=_reason(exc)) from exc
    if old_mode is None:
        umask = os.umask(0)
        os.umask(umask)
        old_mode = 0o666 & ~umask  # mkstemp makes 0600; a result file gets the usual permissions
    try:
        os.chmod(tmp, old_mode)
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, ZdpinError):
            raise OutputWriteError(f"cannot write {path}: {_reason(exc)}", reason=_reason(exc)) from exc
        raise


class OutputAttempts:
    """Attempt every output of a command even when one fails; one line per failure.

    >>> outputs = OutputAttempts()
    >>> with outputs.attempt("--json", "r.json"):
    ...     write_json("r.json", {})  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self.failures: list[str] = []

    @contextlib.contextmanager
    def attempt(self, what: str, path: Any) -> Iterator[None]:
        """Run the block that writes one output; a failure is recorded, not raised."""
        try:
            yield
        except (OSError, RuntimeError, ZdpinError) as exc:  # RuntimeError: Rerun's file writer
            reason = getattr(exc, "reason", None) if isinstance(exc, OutputWriteError) else None
            text = _reason(exc)
            if path is not None and reason is not None:  # the file as the user named it, not a temporary one
                self.failures.append(f"cannot write {what} {path}: {reason}")
            elif isinstance(exc, OutputWriteError) or path is None or str(path) in text:
                self.failures.append(text)
            else:
                self.failures.append(f"cannot write {what} {path}: {text}")

    def report(self, status: int, failed: int = 1) -> int:
        """Print the failures (one line each) and return ``status``, or ``failed`` if it was 0."""
        for line in self.failures:
            print(f"zdpin: error: {line}", file=sys.stderr)
        return failed if self.failures and status == 0 else status


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite(obj: Any) -> Any:
    """Replace NaN/inf floats by None so the JSON is standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write JSON atomically (NaN and inf become null)."""
    text = json.dumps(_finite(json.loads(json.dumps(data, default=_json_default))), indent=2)
    with atomic_open(path) as fh:
        fh.write(text + "\n")
    return Path(path)


def joint_column_names(names: Sequence[str]) -> list[str]:
    """Column-safe forms of joint names: every character outside ``[A-Za-z0-9_]`` becomes ``_``.

    The same names in every format (a ``.mat`` variable must be an identifier); a name that would
    repeat an earlier one gets the joint's index appended (``joint_1`` and ``joint-1``: ``joint_1``,
    ``joint_1_2``).
    """
    out: list[str] = []
    for i, name in enumerate(names):
        safe = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or f"joint{i}"
        out.append(safe if safe not in out else f"{safe}_{i}")
    return out


def _rows(values: np.ndarray) -> np.ndarray:
    """``values`` as a 2-D float array of one row per sample (also for 0 samples)."""
    v = np.asarray(values, dtype=float)
    return v.reshape(v.shape[0], int(np.prod(v.shape[1:], dtype=int)))


def _angles_from_coordinates(q: np.ndarray, coordinates: Sequence[str]) -> np.ndarray:
    """One value per joint from Pinocchio's q, given its coordinate names (``NAME:cos``, ``NAME:sin``)."""
    cols, i = [], 0
    while i < len(coordinates):
        if coordinates[i].endswith(":cos"):
            cols.append(np.arctan2(q[:, i + 1], q[:, i]))
            i += 2
        else:
            cols.append(q[:, i])
            i += 1
    return np.column_stack(cols) if cols else np.empty((q.shape[0], 0))


def _joint_terms(result: RunResult, robot: Robot | None) -> tuple[list[str], np.ndarray] | None:
    """The joint names and the angles (N + 1, nv) of a run, or None when the run does not say them.

    From ``robot`` when given, else from the run's settings (``joint_names`` and ``coordinate_names``).
    """
    q = _rows(result.q)
    if robot is not None:
        if q.shape[1] != robot.nq:
            raise ConfigError(f"the run has q of width {q.shape[1]} but robot {robot.name!r} has nq = {robot.nq}")
        angles = robot.angles(q) if q.shape[0] else np.empty((0, robot.nv))
        return list(robot.joint_names), angles
    names, coords = result.settings.get("joint_names"), result.settings.get("coordinate_names")
    if not names or not coords or len(coords) != q.shape[1]:
        return None
    angles = _angles_from_coordinates(q, list(coords))
    return (list(names), angles) if angles.shape[1] == len(names) else None


def timeseries(result: RunResult, robot: Robot | None = None) -> dict[str, np.ndarray]:
    """Every per-step series of a run as flat columns: name → (N + 1,) or (N + 1, k).

    The columns are :meth:`RunResult.columns` (so a series declared in
    :data:`zdpin.control.records.SERIES` is exported without an edit here), with the joint values in
    joint terms: ``q`` and every series one value per velocity coordinate (``qdot``, ``q_noise``)
    become one column per joint of ``robot.joint_names``, ``q_<joint>`` [rad or m] (a continuous
    joint as one angle, never Pinocchio's (cos, sin)), ``qdot_<joint>`` [rad/s or m/s] and
    ``q_noise_<joint>``, names made column-safe by :func:`joint_column_names`.

    Args:
        result: The run (its arrays kept).
        robot: The robot it ran on; without it, the joint names come from the run's settings
            (``joint_names``, ``coordinate_names``) when they hold them, else ``q`` and ``qdot``
            stay as they are (exported as ``q_0``, ``q_1``, ...).
    """
    cols = result.columns()
    terms = _joint_terms(result, robot)
    if terms is None:
        return cols
    names, angles = terms
    safe = joint_column_names(names)
    per_joint = {s.export or s.name for s in SERIES if s.width == "nv"}  # qdot, q_noise, ...: one per joint
    out: dict[str, np.ndarray] = {}
    for key, value in cols.items():
        rows = _rows(value) if key in per_joint else None
        if key == "q":
            out.update({f"q_{n}": angles[:, i] for i, n in enumerate(safe)})
        elif rows is not None and rows.shape[1] == len(safe):
            out.update({f"{key}_{n}": rows[:, i] for i, n in enumerate(safe)})
        else:
            out[key] = value
    return out


def export_timeseries(result: RunResult, path: str | os.PathLike[str], robot: Robot | None = None) -> Path:
    """Write the run's per-step time series as ``.npz``, ``.csv`` or ``.mat`` (by the suffix).

    The columns are :func:`timeseries` (joint values in joint terms, named after the joints, when
    ``robot`` is given or the run's settings name the joints). Every format holds every column also
    for a run of 0 or 1 samples (a run that failed at its first step): the CSV then has its header
    and no row or one.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in EXPORT_FORMATS:
        raise ConfigError(f"unknown export format {p.suffix!r} for {p}; use one of: {', '.join(EXPORT_FORMATS)}")
    if result.t.size == 0 and result.steps_done:
        raise ConfigError("this run was streamed (keep_arrays=False): there are no per-step arrays to export")
    cols = timeseries(result, robot)
    if suffix == ".npz":
        with atomic_open(p, "wb") as fh:
            np.savez_compressed(fh, **cols)  # type: ignore[arg-type]
    elif suffix == ".mat":
        from scipy.io import savemat

        with atomic_open(p, "wb") as fh:
            savemat(fh, {k: np.atleast_2d(v.T).T if v.ndim == 1 else v for k, v in cols.items()})
    else:
        names: list[str] = []
        blocks = []
        for name, v in cols.items():
            arr = v.reshape(v.shape[0], int(np.prod(v.shape[1:], dtype=int)))  # also for 0 rows
            names += [name] if arr.shape[1] == 1 and v.ndim == 1 else [f"{name}_{i}" for i in range(arr.shape[1])]
            blocks.append(arr)
        table = np.hstack(blocks) if blocks else np.empty((0, 0))
        with atomic_open(p) as fh:
            np.savetxt(fh, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return p


def export_path(path: str | os.PathLike[str], solver: str) -> Path:
    """The export file of one solver of several: ``cx.csv`` → ``cx-<solver>.csv``."""
    p = Path(path)
    return p.with_name(f"{p.stem}-{solver}{p.suffix}")


def export_runs(
    results: Sequence[tuple[str, RunResult]],
    path: str | os.PathLike[str],
    per_solver: bool = False,
    robot: Robot | None = None,
) -> list[Path]:
    """Export one run to ``path``, or (``per_solver``, ``compare``) one file per solver (:func:`export_path`).

    ``robot``: the robot the runs ran on, for columns in joint terms (:func:`timeseries`).
    """
    if not per_solver:
        if len(results) != 1:
            raise ConfigError(f"one export file {path} for {len(results)} runs: export them per solver")
        return [export_timeseries(results[0][1], path, robot)]
    return [export_timeseries(result, export_path(path, name), robot) for name, result in results]
